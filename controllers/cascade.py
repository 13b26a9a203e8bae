"""Cascaded PID flight controller and X mixer for N quadrotors, written once in numba.

Loop chain (docs/physics.md, "Low-level control"):

1. position P with velocity feedforward: v_cmd = v_ref + K_p (p_ref - p); the horizontal norm
   of v_cmd is clipped to the reference's speed limit (the cruise speed V) and to
   ``max_speed_xy_mps``, the vertical part to ``max_speed_z_mps``;
2. velocity PI with conditional-integration anti-windup, plus acceleration feedforward a_ref
   and fuselage-drag feedforward c |v_ref| v_ref / m. The vertical command is clipped first,
   then the horizontal norm to the smallest of ``max_accel_xy_mps2``, the tilt limit
   (a_z + g) tan(max_tilt) and the collective-thrust limit;
3. thrust vector F = m (a_cmd + g z_world) gives the desired body z axis; with the yaw
   reference it defines the desired attitude. The collective thrust is F projected on the
   current body z axis;
4. tilt-prioritised attitude P (reduced-attitude quaternion for roll/pitch, heading error about
   the thrust axis for yaw) -> body-rate command;
5. body-rate PID -> angular acceleration -> torque I alpha (+ omega x I omega);
6. X mixer with saturation priority roll/pitch > collective > yaw, clipped to [0, T_max].

Every numba function here also runs as plain Python through ``.py_func`` (or
``NUMBA_DISABLE_JIT=1``). The fused MuJoCo slot loop (:func:`maup_mj.compiled.fused_slot_kernel`,
through the two halves of :func:`cascade_step`: :func:`attitude_step`, steps 1-4, and
:func:`rate_step`, steps 5-6) and :class:`~maup_mj.controllers.pid.CascadedPIDController` use
this one implementation; tests/oracles/numpy_cascade.py is an independent NumPy formulation the
tests compare it with.

The data (constants, memory, diagnostics, references) are the named tuples of
:mod:`maup_mj.controllers.cascade_data`. The kernels check array shapes themselves (numba does
not bounds-check indexing); they accept C-contiguous arrays or strided views, float64 only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maup_mj import numba_cache
from maup_mj.numba_cache import INLINED_OPTIONS, KERNEL_OPTIONS, drop_stale_cache

from . import cascade_data, governor
from .cascade_data import CascadeDiagnostics, CascadeMemory, CascadeParams, ReferenceSample
from .governor import GovernorState, governor_step

# The kernels call the governor's numba functions and take cascade_data's tuples.
drop_stale_cache(__file__, [governor.__file__, cascade_data.__file__, numba_cache.__file__])

# Loop kernels (called from Python or once per slot loop call) and the per-drone functions
# they inline (see numba_cache.INLINED_OPTIONS).
_jit = njit(**KERNEL_OPTIONS)
_jit_inline = njit(**INLINED_OPTIONS)


# --- Small vector helpers (3-tuples of float64) ----------------------------------------------
@_jit_inline
def dot(a: tuple, b: tuple) -> float:
    """a . b of two 3-tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit_inline
def cross(a: tuple, b: tuple) -> tuple:
    """a x b of two 3-tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@_jit_inline
def norm(a: tuple) -> float:
    """|a| of a 3-tuple."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@_jit_inline
def clip(x: float, low: float, high: float) -> float:
    """max(min(x, high), low): the order of np.minimum then np.maximum."""
    return max(min(x, high), low)


@_jit_inline
def quaternion_rows(qw: float, qx: float, qy: float, qz: float) -> tuple:
    """Rotation matrix (body to world) of a (w, x, y, z) quaternion as three row 3-tuples.

    Divided by |q|^2 like :func:`maup_mj.controllers.quaternion_to_matrix`; columns are the
    body axes in the world frame.
    """
    ww, xx, yy, zz = qw * qw, qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    inv = 1.0 / (ww + xx + yy + zz)
    row0 = ((ww + xx - yy - zz) * inv, 2.0 * (xy - wz) * inv, 2.0 * (xz + wy) * inv)
    row1 = (2.0 * (xy + wz) * inv, (ww - xx + yy - zz) * inv, 2.0 * (yz - wx) * inv)
    row2 = (2.0 * (xz - wy) * inv, 2.0 * (yz + wx) * inv, (ww - xx - yy + zz) * inv)
    return row0, row1, row2


@_jit_inline
def rotate(rows: tuple, v: tuple) -> tuple:
    """R v (body to world) for R given by :func:`quaternion_rows`."""
    return (dot(rows[0], v), dot(rows[1], v), dot(rows[2], v))


@_jit_inline
def rotate_transposed(rows: tuple, v: tuple) -> tuple:
    """R^T v (world to body) for R given by :func:`quaternion_rows`."""
    r0, r1, r2 = rows
    return (
        r0[0] * v[0] + r1[0] * v[1] + r2[0] * v[2],
        r0[1] * v[0] + r1[1] * v[1] + r2[1] * v[2],
        r0[2] * v[0] + r1[2] * v[1] + r2[2] * v[2],
    )


@_jit_inline
def not_shape(a: np.ndarray, rows: int, columns: int) -> bool:
    """True unless the 2-D array ``a`` has shape (rows, columns)."""
    return a.shape[0] != rows or a.shape[1] != columns


@_jit_inline
def _row3(a: np.ndarray, i: int) -> tuple:
    return (a[i, 0], a[i, 1], a[i, 2])


# --- Cascade ---------------------------------------------------------------------------------
@_jit_inline
def velocity_command(
    params: CascadeParams,
    position: tuple,
    ref_position: tuple,
    ref_velocity: tuple,
    speed_limit: float,
) -> tuple:
    """Position P + velocity feedforward, horizontal norm and vertical part limited [m/s]."""
    kp = params.kp_pos
    vx = ref_velocity[0] + kp[0] * (ref_position[0] - position[0])
    vy = ref_velocity[1] + kp[1] * (ref_position[1] - position[1])
    vz = ref_velocity[2] + kp[2] * (ref_position[2] - position[2])
    limit = min(speed_limit, params.max_speed_xy)
    scale = min(1.0, limit / max(math.sqrt(vx * vx + vy * vy), 1e-9))  # hypot is slower
    max_z = params.max_speed_z
    return (vx * scale, vy * scale, clip(vz, -max_z, max_z))


@_jit_inline
def acceleration_command(
    params: CascadeParams,
    integral: np.ndarray,
    i: int,
    velocity: tuple,
    v_cmd: tuple,
    ref_velocity: tuple,
    ref_acceleration: tuple,
) -> tuple:
    """Velocity PI + feedforward with limits; updates drone ``i``'s velocity integral.

    ``integral`` is :attr:`CascadeMemory.velocity_integral_mps2`.

    Returns:
        Limited acceleration command (3-tuple) [m/s^2].
    """
    kp = params.kp_vel
    err = (v_cmd[0] - velocity[0], v_cmd[1] - velocity[1], v_cmd[2] - velocity[2])
    drag = params.drag_per_mass * norm(ref_velocity)
    ax = ref_acceleration[0] + drag * ref_velocity[0] + kp[0] * err[0] + integral[i, 0]
    ay = ref_acceleration[1] + drag * ref_velocity[1] + kp[1] * err[1] + integral[i, 1]
    az_free = ref_acceleration[2] + drag * ref_velocity[2] + kp[2] * err[2] + integral[i, 2]
    az = clip(az_free, -params.max_accel_down, params.max_accel_up)
    lift = az + params.gravity
    max_thrust_accel = params.max_thrust_accel
    xy_limit = min(
        min(params.max_accel_xy, lift * params.tan_tilt),
        math.sqrt(max(max_thrust_accel * max_thrust_accel - lift * lift, 0.0)),
    )
    xy_scale = min(1.0, xy_limit / max(math.sqrt(ax * ax + ay * ay), 1e-9))
    ax *= xy_scale
    ay *= xy_scale
    # Conditional integration: freeze the axes whose command was limited.
    free = (xy_scale >= 1.0, xy_scale >= 1.0, az == az_free)
    for k in range(3):
        value = integral[i, k]
        if free[k]:
            value += params.ki_vel_dt[k] * err[k]
        limit = params.vel_integral_limit[k]
        integral[i, k] = clip(value, -limit, limit)
    return (ax, ay, az)


@_jit_inline
def attitude_rate_command(
    params: CascadeParams, rows: tuple, z_des: tuple, yaw_ref: float
) -> tuple:
    """Tilt-prioritised attitude P: body-rate command (3-tuple, clipped) [rad/s]."""
    # Roll/pitch: body-frame quaternion (w, a, b, 0) taking body z onto z_des.
    z_des_body = rotate_transposed(rows, z_des)
    qw = 1.0 + z_des_body[2]
    qa = -z_des_body[1]
    qb = z_des_body[0]
    q_norm = math.sqrt(qw * qw + qa * qa + qb * qb)
    if q_norm < 1e-9:  # upside down: any horizontal axis; roll about body x
        qa = 1.0
        q_norm = 1.0
    qw, qa, qb = qw / q_norm, qa / q_norm, qb / q_norm
    # Yaw: heading error about z_des between the tilt-corrected body x and the desired x.
    heading = (math.cos(yaw_ref), math.sin(yaw_ref), 0.0)
    y_des = cross(z_des, heading)
    y_norm = max(norm(y_des), 1e-9)
    y_des = (y_des[0] / y_norm, y_des[1] / y_norm, y_des[2] / y_norm)
    x_des = cross(y_des, z_des)
    tilt_x_body = (1.0 - 2.0 * qb * qb, 2.0 * qa * qb, -2.0 * qw * qb)
    x_tilted = rotate(rows, tilt_x_body)
    yaw_error = math.atan2(dot(cross(x_tilted, x_des), z_des), dot(x_tilted, x_des))
    two_kp = params.two_kp_tilt
    rate = (two_kp * qa, two_kp * qb, params.kp_yaw * yaw_error)
    bound = params.max_rate
    return (
        clip(rate[0], -bound[0], bound[0]),
        clip(rate[1], -bound[1], bound[1]),
        clip(rate[2], -bound[2], bound[2]),
    )


@_jit_inline
def mix(params: CascadeParams, collective: float, torques: tuple, out: np.ndarray, i: int) -> bool:
    """X mixer with saturation priority roll/pitch > collective > yaw.

    1. roll/pitch: if the spread of the roll/pitch part alone exceeds [0, T_max], both
       torques are scaled down together (their ratio and signs are kept);
    2. collective: shifted along the pure-collective direction into the range that leaves the
       roll/pitch part inside [0, T_max];
    3. yaw: scaled down (towards zero) until every rotor fits.

    Writes rotor thrusts [N] into ``out[i, :4]`` (used as scratch on the way).

    Returns:
        True where the unconstrained allocation had to be changed.
    """
    t_max = params.thrust_max
    roll, pitch = params.mix_roll, params.mix_pitch
    collective_dir, yaw_dir = params.mix_collective, params.mix_yaw
    saturated = False
    low = math.inf
    high = -math.inf
    for r in range(4):
        roll_pitch = torques[0] * roll[r] + torques[1] * pitch[r]
        direction = collective_dir[r]
        raw = roll_pitch + collective * direction + torques[2] * yaw_dir[r]
        saturated = saturated or raw < -1e-9 or raw > t_max + 1e-9
        scaled = roll_pitch / direction
        low = min(low, scaled)
        high = max(high, scaled)
        out[i, r] = roll_pitch
    # 1. roll/pitch alone must fit: scale its spread (in collective-normalised units).
    rp_scale = min(1.0, params.roll_pitch_room / max(high - low, 1e-12))
    low *= rp_scale
    # 2. collective: the shift c with 0 <= rp + c v <= T_max for every rotor.
    c_max = math.inf
    for r in range(4):
        out[i, r] *= rp_scale
        c_max = min(c_max, (t_max - out[i, r]) / collective_dir[r])
    c_min = -low
    c = max(min(collective, max(c_max, c_min)), c_min)
    # 3. yaw: largest k in [0, 1] keeping base + k yaw inside [0, T_max].
    ratio = math.inf
    for r in range(4):
        base = out[i, r] + c * collective_dir[r]
        out[i, r] = base
        yaw = torques[2] * yaw_dir[r]
        if abs(yaw) > 1e-15:
            headroom = t_max - base if yaw > 0.0 else -base
            ratio = min(ratio, headroom / yaw)
    k = max(min(ratio, 1.0), 0.0)
    for r in range(4):
        thrust = out[i, r] + k * (torques[2] * yaw_dir[r])
        out[i, r] = max(min(thrust, t_max), 0.0)
    return saturated


@_jit_inline
def _rate_pid_axis(
    params: CascadeParams,
    k: int,
    rate_err: float,
    omega: float,
    previous_omega: float,
    has_previous: float,
    integral: float,
) -> float:
    """Angular acceleration command of body axis ``k`` [rad/s^2] (before the update)."""
    omega_dot = (omega - previous_omega) * has_previous
    return params.kp_rate[k] * rate_err + integral - params.kd_rate_per_dt[k] * omega_dot


# The hot path's cascade (per drone, per control period), inlined into the loop kernels.
@_jit_inline
def cascade_step(
    params: CascadeParams,
    memory: CascadeMemory,
    i: int,
    state: tuple,
    reference: tuple,
    yaw_ref: float,
    out_thrust: np.ndarray,
    diagnostics: CascadeDiagnostics,
) -> None:
    """One cascade + mixer step of drone ``i``: :func:`attitude_step`, then :func:`rate_step`
    (their arguments); rotor thrusts [N] in ``out_thrust[i]``, ``diagnostics`` row ``i``."""
    attitude_step(params, memory, i, state, reference, yaw_ref, diagnostics)
    rate_step(params, memory, i, state, out_thrust, diagnostics)


@_jit_inline
def attitude_step(
    params: CascadeParams,
    memory: CascadeMemory,
    i: int,
    state: tuple,
    reference: tuple,
    yaw_ref: float,
    diagnostics: CascadeDiagnostics,
) -> None:
    """Position, velocity and attitude loops of drone ``i``: its acceleration command,
    collective and body-rate command (and tilt), written to row ``i`` of ``diagnostics``.

    Args:
        params: Constants. memory: Updated in row ``i``.
        i: Drone row.
        state: (position [m], velocity [m/s], quaternion (w, x, y, z), body rates [rad/s]),
            3-tuples (the quaternion a 4-tuple).
        reference: (position [m], velocity [m/s], acceleration [m/s^2] 3-tuples, horizontal
            speed limit [m/s]), as :func:`maup_mj.controllers.governor.governor_step` returns.
        yaw_ref: Heading reference [rad].
    """
    position, velocity, quat, _ = state
    ref_position, ref_velocity, ref_acceleration, speed_limit = reference
    rows = quaternion_rows(quat[0], quat[1], quat[2], quat[3])
    v_cmd = velocity_command(params, position, ref_position, ref_velocity, speed_limit)
    accel = acceleration_command(
        params, memory.velocity_integral_mps2, i, velocity, v_cmd, ref_velocity, ref_acceleration
    )

    # Thrust vector -> desired body z; collective on the current body z.
    mass = params.mass
    force = (accel[0] * mass, accel[1] * mass, accel[2] * mass + mass * params.gravity)
    force_norm = norm(force)
    z_des = (force[0] / force_norm, force[1] / force_norm, force[2] / force_norm)
    body_z = (rows[0][2], rows[1][2], rows[2][2])
    collective = max(dot(force, body_z), 0.0)
    rate_cmd = attitude_rate_command(params, rows, z_des, yaw_ref)
    accel_cmd, rate_out = diagnostics.accel_cmd_mps2, diagnostics.rate_cmd_radps
    diagnostics.tilt_rad[i] = math.acos(clip(rows[2][2], -1.0, 1.0))
    diagnostics.collective_n[i] = collective
    for k in range(3):
        accel_cmd[i, k] = accel[k]
        rate_out[i, k] = rate_cmd[k]


@_jit_inline
def rate_step(
    params: CascadeParams,
    memory: CascadeMemory,
    i: int,
    state: tuple,
    out_thrust: np.ndarray,
    diagnostics: CascadeDiagnostics,
) -> None:
    """Body-rate PID and mixer of drone ``i`` on the collective and rate command that
    :func:`attitude_step` left in ``diagnostics``: rotor thrusts [N] in ``out_thrust[i]``."""
    omega = state[3]
    rate_cmd = _row3(diagnostics.rate_cmd_radps, i)
    collective = diagnostics.collective_n[i]
    rate_integral = memory.rate_integral_radps2
    previous_omega = memory.previous_omega_radps
    has_previous = memory.has_previous[i]

    # Body-rate PID (derivative on measurement) -> torque.
    rate_err = (rate_cmd[0] - omega[0], rate_cmd[1] - omega[1], rate_cmd[2] - omega[2])
    inertia = params.inertia
    torques = (
        inertia[0] * _rate_pid_axis(
            params, 0, rate_err[0], omega[0], previous_omega[i, 0], has_previous,
            rate_integral[i, 0],
        ),
        inertia[1] * _rate_pid_axis(
            params, 1, rate_err[1], omega[1], previous_omega[i, 1], has_previous,
            rate_integral[i, 1],
        ),
        inertia[2] * _rate_pid_axis(
            params, 2, rate_err[2], omega[2], previous_omega[i, 2], has_previous,
            rate_integral[i, 2],
        ),
    )  # fmt: skip
    if params.gyroscopic:
        gyro = cross(omega, (inertia[0] * omega[0], inertia[1] * omega[1], inertia[2] * omega[2]))
        torques = (torques[0] + gyro[0], torques[1] + gyro[1], torques[2] + gyro[2])
    saturated = mix(params, collective, torques, out_thrust, i)

    limit = params.rate_integral_limit
    for k in range(3):
        value = rate_integral[i, k]
        if not saturated:
            value += params.ki_rate_dt[k] * rate_err[k]
        rate_integral[i, k] = clip(value, -limit, limit)
        previous_omega[i, k] = omega[k]
    memory.has_previous[i] = 1.0

    diagnostics.saturated[i] = saturated
    for k in range(3):
        diagnostics.torques_nm[i, k] = torques[k]


@_jit_inline
def state_row(
    position: np.ndarray, velocity: np.ndarray, quat: np.ndarray, omega: np.ndarray, i: int
) -> tuple:
    return (
        _row3(position, i),
        _row3(velocity, i),
        (quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]),
        _row3(omega, i),
    )


@_jit
def _check_arrays(
    position: np.ndarray,
    velocity: np.ndarray,
    quat: np.ndarray,
    omega: np.ndarray,
    yaw_ref: np.ndarray,
    params: CascadeParams,
    memory: CascadeMemory,
    out_thrust: np.ndarray,
    diagnostics: CascadeDiagnostics,
) -> int:
    """Number of drones N after checking every shape the kernels index."""
    n = position.shape[0]
    if not_shape(position, n, 3) or not_shape(velocity, n, 3) or not_shape(omega, n, 3):
        raise ValueError("position, velocity and omega must have shape (N, 3)")
    if not_shape(quat, n, 4):
        raise ValueError("quat must have shape (N, 4)")
    if yaw_ref.shape[0] != n:
        raise ValueError("yaw_ref must have shape (N,)")
    if (
        not_shape(memory.velocity_integral_mps2, n, 3)
        or not_shape(memory.rate_integral_radps2, n, 3)
        or not_shape(memory.previous_omega_radps, n, 3)
        or memory.has_previous.shape[0] != n
    ):
        raise ValueError("memory must have N rows")
    if not_shape(out_thrust, n, 4):
        raise ValueError("out_thrust must have shape (N, 4)")
    if (
        diagnostics.tilt_rad.shape[0] != n
        or not_shape(diagnostics.accel_cmd_mps2, n, 3)
        or diagnostics.collective_n.shape[0] != n
        or not_shape(diagnostics.torques_nm, n, 3)
        or not_shape(diagnostics.rate_cmd_radps, n, 3)
        or diagnostics.saturated.shape[0] != n
    ):
        raise ValueError("diagnostics must have N rows")
    return n


@_jit
def _check_reference(reference: ReferenceSample, n: int) -> None:
    if (
        not_shape(reference.position_m, n, 3)
        or not_shape(reference.velocity_mps, n, 3)
        or not_shape(reference.acceleration_mps2, n, 3)
        or reference.speed_limit_mps.shape[0] != n
    ):
        raise ValueError("reference arrays must have shape (N, 3) and (N,)")


@_jit
def cascade_kernel(
    params: CascadeParams,
    memory: CascadeMemory,
    position: np.ndarray,
    velocity: np.ndarray,
    quat: np.ndarray,
    omega: np.ndarray,
    reference: ReferenceSample,
    yaw_ref: np.ndarray,
    out_thrust: np.ndarray,
    diagnostics: CascadeDiagnostics,
) -> None:
    """Cascade + mixer for N drones towards given references.

    Args:
        params: Constants (:func:`cascade_params`). memory: Updated in place.
        position: (N, 3) world [m]. velocity: (N, 3) world [m/s]. quat: (N, 4) (w, x, y, z)
            body to world. omega: (N, 3) body [rad/s].
        reference: Every field an array (speed limit inf: none).
        yaw_ref: (N,) heading reference [rad].
        out_thrust: (N, 4) rotor thrusts [N], written. diagnostics: Written.
    """
    n = _check_arrays(
        position, velocity, quat, omega, yaw_ref, params, memory, out_thrust, diagnostics
    )
    _check_reference(reference, n)
    for i in range(n):
        sample = (
            _row3(reference.position_m, i),
            _row3(reference.velocity_mps, i),
            _row3(reference.acceleration_mps2, i),
            reference.speed_limit_mps[i],
        )
        cascade_step(
            params,
            memory,
            i,
            state_row(position, velocity, quat, omega, i),
            sample,
            yaw_ref[i],
            out_thrust,
            diagnostics,
        )


@_jit_inline
def store_reference(out: ReferenceSample, i: int, reference: tuple) -> None:
    position, velocity, acceleration, speed_limit = reference
    for k in range(3):
        out.position_m[i, k] = position[k]
        out.velocity_mps[i, k] = velocity[k]
        out.acceleration_mps2[i, k] = acceleration[k]
    out.speed_limit_mps[i] = speed_limit


@_jit_inline
def reference_row(reference: ReferenceSample, i: int) -> tuple:
    """Row ``i`` of ``reference`` as the tuple :func:`store_reference` stored."""
    position, velocity = _row3(reference.position_m, i), _row3(reference.velocity_mps, i)
    acceleration = _row3(reference.acceleration_mps2, i)
    return position, velocity, acceleration, reference.speed_limit_mps[i]


@_jit
def check_governed_control(
    governor: GovernorState,
    position: np.ndarray,
    velocity: np.ndarray,
    quat: np.ndarray,
    omega: np.ndarray,
    yaw_ref: np.ndarray,
    params: CascadeParams,
    memory: CascadeMemory,
    out_reference: ReferenceSample,
    out_thrust: np.ndarray,
    diagnostics: CascadeDiagnostics,
) -> int:
    """Number of drones N after checking every shape :func:`governed_control_kernel` indexes.

    Raises:
        ValueError: An array does not have N rows or its expected columns.
    """
    n = _check_arrays(
        position, velocity, quat, omega, yaw_ref, params, memory, out_thrust, diagnostics
    )
    _check_reference(out_reference, n)
    if not_shape(governor.position_m, n, 3):
        raise ValueError("governor must have N rows")
    return n


@_jit
def governed_control_kernel(
    governor: GovernorState,
    t_s: float,
    period_s: float,
    lead_s: float,
    through_speed_factor: float,
    position: np.ndarray,
    velocity: np.ndarray,
    quat: np.ndarray,
    omega: np.ndarray,
    yaw_ref: np.ndarray,
    params: CascadeParams,
    memory: CascadeMemory,
    out_reference: ReferenceSample,
    out_thrust: np.ndarray,
    diagnostics: CascadeDiagnostics,
) -> None:
    """Reference governor step at ``t_s`` [s] + cascade + mixer for N drones.

    The governor (:func:`maup_mj.controllers.governor.governor_step`) gives each drone's
    reference at ``t_s`` and advances it by ``period_s`` [s] with the acceleration preview
    ``lead_s`` [s]; the sample is written to ``out_reference``. Other arguments as in
    :func:`cascade_kernel`.
    """
    check_governed_control(
        governor, position, velocity, quat, omega, yaw_ref, params, memory, out_reference,
        out_thrust, diagnostics,
    )  # fmt: skip
    for i in range(position.shape[0]):
        reference = governor_step(governor, i, t_s, period_s, lead_s, through_speed_factor)
        store_reference(out_reference, i, reference)
        cascade_step(
            params,
            memory,
            i,
            state_row(position, velocity, quat, omega, i),
            reference,
            yaw_ref[i],
            out_thrust,
            diagnostics,
        )
