"""One physics step of the blade-element rotors on their motors, as MuJoCo forces.

The rotor model "bemt" of the fused slot loop (:func:`maup_mj.compiled.fused_slot_kernel`):
rotor loads from the rotor table at the inflow each hub measures, one motor + ESC step, and the
resulting forces and torques written to the free joint's ``qfrc_applied``. Inlined into the
fused loop (numba IR level).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maup_mj import numba_cache
from maup_mj.bemt import TableGrid, rotor_loads_from_table
from maup_mj.controllers.cascade import cross as _cross
from maup_mj.controllers.cascade import quaternion_rows as _quaternion_to_rows
from maup_mj.controllers.cascade import rotate as _rotate
from maup_mj.controllers.cascade import rotate_transposed as _rotate_transposed
from maup_mj.fused_state import N_ROTORS as _N_ROTORS
from maup_mj.fused_state import BemtRotors, DroneIndex, MjArrays, PeriodState, SlotTotals
from maup_mj.motor import MotorConstants, motor_step, unsaturated_motor_step
from maup_mj.numba_cache import INLINED_OPTIONS, drop_stale_cache

drop_stale_cache(__file__, [numba_cache.__file__])
_jit_inline = njit(**INLINED_OPTIONS)

_SLOPE_STEP = 1.01
"""Relative rotor speed of the speed command's second table lookup (its slope) [-]."""


@_jit_inline
def speed_for_thrust(
    tables: tuple,
    grid: TableGrid,
    thrust_command_n: float,
    omega_radps: float,
    thrust_n: float,
    v_perp_mps: float,
    v_par_mps: float,
    floor_per_speed_sq: float,
) -> float:
    """Rotor speed [rad/s] for a commanded thrust at the rotor's current inflow.

    One Newton step from the current speed on the table's thrust curve at this inflow:
    Omega_cmd = Omega + (T_cmd - T) / (dT/dOmega), with the slope measured by a second table
    lookup 1 % faster. At a fixed inflow velocity the local exponent n = dln T / dln Omega is
    not 2, since the inflow ratios change with Omega; assuming 2 makes the command overshoot
    and the motors chatter at high speed. The slope is bounded to n in [1, 4], which also
    keeps the command positive (Omega_cmd >= Omega (1 - 1/n)). The step is linear rather than
    in log space (Omega (T_cmd / T)^(1/n)), which needs no ``log`` or ``pow``; the two agree to
    second order in T_cmd / T - 1, and the ESC and the outer loops absorb the rest.
    """
    if not thrust_command_n > 0.0:
        return 0.0
    if not (omega_radps > 1.0 and thrust_n > floor_per_speed_sq * omega_radps * omega_radps):
        return math.sqrt(thrust_command_n / floor_per_speed_sq)
    faster, _, _ = rotor_loads_from_table(
        tables[0], tables[1], tables[2], grid.mu_z_min, grid.mu_z_step,
        grid.mu_x_min, grid.mu_x_step, _SLOPE_STEP * omega_radps, v_perp_mps, v_par_mps,
        grid.air_density, grid.radius,
    )  # fmt: skip
    # n = (dT / T) / (dOmega / Omega), from the finite difference, bounded to [1, 4].
    exponent = (faster - thrust_n) / ((_SLOPE_STEP - 1.0) * thrust_n)
    exponent = min(max(exponent, 1.0), 4.0)
    return omega_radps * (1.0 + (thrust_command_n / thrust_n - 1.0) / exponent)


# The step runs in three passes over the drones (the rotors' loads, their speed commands, the
# motors and forces), each rotor's values kept in PeriodState.rotor_sample between passes:
# every rotor's long chain of dependent operations (table lookups, the speed command, the
# motor step) is then independent of its neighbours' in the instruction stream,
# so the CPU overlaps them; one pass per drone ran each rotor's chain after the previous
# rotor's (docs/scaling.md has the measurement; the results are bit-identical, since every
# rotor's own operations run in the same order).
@_jit_inline
def bemt_physics_step(
    dt_s: float,
    command: bool,
    read_state: bool,
    thrust_command: np.ndarray,
    wind: np.ndarray,
    index: DroneIndex,
    mj_arrays: MjArrays,
    rotor: BemtRotors,
    held: PeriodState,
    totals: SlotTotals,
) -> None:
    """Rotor loads from the table and the motors' speed over one physics step, as forces.

    For every drone: the hub air velocity of each rotor from qvel (rigid-body kinematics, wind
    removed), thrust, torque and H-force from the rotor table at the rotor's speed, one motor +
    ESC step towards the commanded speed; the thrusts and H-forces (world frame) and their
    moments plus the motors' reaction torques (body frame) are written to the free joint's
    ``qfrc_applied`` together with the held fuselage drag. Electrical and shaft energy and
    the axial power are accumulated.

    With ``command`` the mixer's thrusts ``thrust_command`` (n, 4) [N] become rotor speed
    commands by :func:`speed_for_thrust`: one Newton step on the table's thrust curve at the
    rotor's current inflow, Omega_cmd = Omega (1 + (T_cmd / T(Omega) - 1) / n) with the local
    exponent n measured 1 % faster (the ESC and the outer loops absorb the rest).
    ``read_state`` re-reads qpos and qvel (False right after a control period start, which has
    just read them).
    """
    _sample_rotors(read_state, wind, index, mj_arrays, rotor, held)
    if command:
        _command_speeds(thrust_command, rotor, held.rotor_sample)
    _step_motors_and_apply(dt_s, index, mj_arrays, rotor, held, totals)


# Every array is taken out of its named tuple once per call, at the top of each pass, so that
# the loops only index arrays (no reference counting either way: numba_cache.KERNEL_OPTIONS).
@_jit_inline
def _sample_rotors(
    read_state: bool,
    wind: np.ndarray,
    index: DroneIndex,
    mj_arrays: MjArrays,
    rotor: BemtRotors,
    held: PeriodState,
) -> None:
    """Each rotor's hub air velocity and table loads at its current speed, into
    ``held.rotor_sample`` (:data:`~maup_mj.fused_state.ROTOR_SAMPLE_FIELDS`), and each
    drone's rotation matrix into ``held.body_rows``; re-reads qpos and qvel with
    ``read_state``."""
    qpos, qvel, _, _, _ = mj_arrays
    ct_table, cq_table, ch_table = rotor.tables
    grid = rotor.grid
    positions, omega = rotor.positions_m, rotor.speed_radps
    held_qpos, held_qvel, sample = held.qpos, held.qvel, held.rotor_sample
    body_rows = held.body_rows
    index_qpos, index_qvel = index.qpos, index.qvel
    for i in range(index_qpos.shape[0]):
        if read_state:
            for c in range(7):
                held_qpos[i, c] = qpos[index_qpos[i, c]]
            for c in range(6):
                held_qvel[i, c] = qvel[index_qvel[i, c]]
        rows = _quaternion_to_rows(
            held_qpos[i, 3], held_qpos[i, 4], held_qpos[i, 5], held_qpos[i, 6]
        )
        for a in range(3):
            for b in range(3):
                body_rows[i, 3 * a + b] = rows[a][b]
        wind_body = _rotate_transposed(rows, (wind[0], wind[1], wind[2]))
        # Hub air velocity (body frame): body velocity + omega x r_hub - wind.
        v_body = _rotate_transposed(rows, (held_qvel[i, 0], held_qvel[i, 1], held_qvel[i, 2]))
        body_rate = (held_qvel[i, 3], held_qvel[i, 4], held_qvel[i, 5])
        for r in range(_N_ROTORS):
            spin = _cross(body_rate, (positions[r, 0], positions[r, 1], positions[r, 2]))
            hub = (
                v_body[0] + spin[0] - wind_body[0],
                v_body[1] + spin[1] - wind_body[1],
                v_body[2] + spin[2] - wind_body[2],
            )
            # Not math.hypot: libm's overflow-safe hypot is slow, and no speed here overflows.
            v_par = math.sqrt(hub[0] * hub[0] + hub[1] * hub[1])
            thrust, q_aero, h_force = rotor_loads_from_table(
                ct_table, cq_table, ch_table, grid.mu_z_min, grid.mu_z_step,
                grid.mu_x_min, grid.mu_x_step, omega[i, r], hub[2], v_par,
                grid.air_density, grid.radius,
            )  # fmt: skip
            values = (hub[0], hub[1], hub[2], v_par, thrust, q_aero, h_force)
            for k in range(len(values)):
                sample[k, i, r] = values[k]


@_jit_inline
def _command_speeds(thrust_command: np.ndarray, rotor: BemtRotors, sample: np.ndarray) -> None:
    """The mixer's thrusts (n, 4) [N] as rotor speed commands (:func:`speed_for_thrust`) at
    each rotor's sampled inflow and thrust."""
    tables, grid = rotor.tables, rotor.grid
    omega, omega_cmd = rotor.speed_radps, rotor.command_radps
    floor_ct = 0.25 * grid.hover_ct * grid.air_density * math.pi * grid.radius**4  # T / Omega^2
    for i in range(omega.shape[0]):
        for r in range(_N_ROTORS):
            omega_cmd[i, r] = speed_for_thrust(
                tables, grid, thrust_command[i, r], omega[i, r], sample[4, i, r],
                sample[2, i, r], sample[3, i, r], floor_ct,
            )  # fmt: skip


@_jit_inline
def _step_motors_and_apply(
    dt_s: float,
    index: DroneIndex,
    mj_arrays: MjArrays,
    rotor: BemtRotors,
    held: PeriodState,
    totals: SlotTotals,
) -> None:
    """One motor + ESC step per rotor against its sampled torque; the rotors' forces and
    torques (with the held drag) into ``qfrc_applied``; energies and peaks accumulated.

    The motor steps run first as one pass over all rotors of :func:`unsaturated_motor_step`
    (free of branches that the compiler cannot turn into selects, so it runs in SIMD lanes);
    a rotor whose speed law saturates is stepped again by :func:`motor_step` in the pass
    over the drones."""
    qfrc = mj_arrays.qfrc_applied
    motor, positions, yaw_signs = rotor.motor, rotor.positions_m, rotor.yaw_signs
    omega, omega_cmd = rotor.speed_radps, rotor.command_radps
    electrical_j, shaft_j, electrical_w = rotor.electrical_j, rotor.shaft_j, rotor.electrical_w
    body_rows, drag_n, in_flight = held.body_rows, held.drag_n, held.in_flight
    sample = held.rotor_sample
    index_qvel, index_force = index.qvel, index.force
    axial_j, flight_j, peak_power_w = totals.axial, totals.flight, totals.peak_power_w
    inertia = motor.inertia
    _unsaturated_motor_pass(dt_s, motor, omega, omega_cmd, sample)
    for i in range(index_qvel.shape[0]):
        force = (0.0, 0.0, 0.0)
        torque = (0.0, 0.0, 0.0)
        power_in = 0.0
        power_shaft = 0.0
        for r in range(_N_ROTORS):
            hub_x, hub_y, hub_z = sample[0, i, r], sample[1, i, r], sample[2, i, r]
            v_par = sample[3, i, r]
            thrust, q_aero, h_force = sample[4, i, r], sample[5, i, r], sample[6, i, r]
            w = omega[i, r]
            if sample[9, i, r] == 1.0:
                w_new, p_el = sample[7, i, r], sample[8, i, r]
            else:
                w_new, _, _, _, p_el = motor_step(w, omega_cmd[i, r], q_aero, dt_s, motor)
            # Reaction on the airframe: aerodynamic torque plus the torque that spun the
            # rotor up (J dOmega/dt), i.e. the motor's electromagnetic torque net of friction.
            q_motor = q_aero + inertia * (w_new - w) / dt_s
            omega[i, r] = w_new
            if v_par > 1e-9:
                hx, hy = -h_force * hub_x / v_par, -h_force * hub_y / v_par
            else:
                hx, hy = 0.0, 0.0
            f = (hx, hy, thrust)
            moment = _cross((positions[r, 0], positions[r, 1], positions[r, 2]), f)
            force = (force[0] + f[0], force[1] + f[1], force[2] + f[2])
            torque = (
                torque[0] + moment[0],
                torque[1] + moment[1],
                torque[2] + moment[2] + yaw_signs[r] * q_motor,
            )
            power_in += p_el
            power_shaft += q_aero * w
            axial_j[i, r] += thrust * hub_z * dt_s
        rows = (
            (body_rows[i, 0], body_rows[i, 1], body_rows[i, 2]),
            (body_rows[i, 3], body_rows[i, 4], body_rows[i, 5]),
            (body_rows[i, 6], body_rows[i, 7], body_rows[i, 8]),
        )
        force_world = _rotate(rows, force)
        for c in range(3):
            qfrc[index_force[i, c]] = drag_n[i, c] + force_world[c]
            qfrc[index_qvel[i, 3 + c]] = torque[c]
        electrical_j[i] += power_in * dt_s
        shaft_j[i] += power_shaft * dt_s
        electrical_w[i] = power_in
        flight_j[i] += power_in * dt_s * in_flight[i]
        peak_power_w[i] = max(peak_power_w[i], power_in)


@_jit_inline
def _unsaturated_motor_pass(
    dt_s: float,
    motor: MotorConstants,
    omega: np.ndarray,
    omega_cmd: np.ndarray,
    sample: np.ndarray,
) -> None:
    """:func:`unsaturated_motor_step` of every rotor against its sampled torque, into the
    sample's fields 7-9 (new speed, electrical power, solved), as one flat loop over the
    rotors so that the compiler vectorises it."""
    speed, command = omega.reshape(-1), omega_cmd.reshape(-1)
    torque, new_speed = sample[5].reshape(-1), sample[7].reshape(-1)
    power, solved = sample[8].reshape(-1), sample[9].reshape(-1)
    for j in range(speed.shape[0]):
        done, w_new, p_el = unsaturated_motor_step(speed[j], command[j], torque[j], dt_s, motor)
        new_speed[j] = w_new
        power[j] = p_el
        solved[j] = 1.0 if done else 0.0
