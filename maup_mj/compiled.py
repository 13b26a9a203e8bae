"""Numba-compiled hot path: the fused MuJoCo slot loop.

The controller math lives once in :mod:`maup_mj.controllers` (the waypoint governor and the
cascaded PID + X mixer of :mod:`maup_mj.controllers.cascade`, numba functions that also run as
plain Python); this module strings those kernels, the rotor models and MuJoCo's ``mj_step``
together with the loop over drones inside compiled code (docs/physics.md, "One slot loop").

* the governor + cascade step is :func:`maup_mj.controllers.governor.governor_step` and
  :func:`maup_mj.controllers.cascade.cascade_step` (the loop of
  :func:`~maup_mj.controllers.cascade.governed_control_kernel`; the fused loop runs their
  pieces, the governor's start, preview substeps, preview and advance and the cascade's
  :func:`~maup_mj.controllers.cascade.attitude_step` and
  :func:`~maup_mj.controllers.cascade.rate_step`, as passes of their own),
  taking the :class:`~maup_mj.controllers.cascade_data.CascadeParams`,
  :class:`~maup_mj.controllers.cascade_data.CascadeMemory`,
  :class:`~maup_mj.controllers.cascade_data.ReferenceSample` and
  :class:`~maup_mj.controllers.cascade_data.CascadeDiagnostics` of a
  :class:`~maup_mj.controllers.CascadedPIDController`.
* the momentum rotor power comes from :func:`maup_mj.rotor_power.rotor_power_kernel` (its one
  implementation), inlined into the fused loop.
* the bemt rotor's physics step is :func:`maup_mj.bemt_step.bemt_physics_step`, inlined.
* :func:`fused_slot_kernel`: a whole range of physics steps of one MuJoCo model (a slot, or
  the part of it up to the next observer time) in one call, MuJoCo's C ``mj_step`` included
  (through :mod:`maup_mj.mj_step_call`); it calls the kernels above. Its state is the named
  tuples of per-drone arrays of :mod:`maup_mj.fused_state`.

Compilation: the first use of the module on a machine compiles every kernel; later processes
load them from numba's on-disk cache.

The kernels check array shapes themselves (numba does not bounds-check indexing); they accept
C-contiguous arrays or strided views (for example columns of ``MjData.qpos``), float64 only.
Each distinct combination of array layouts compiles once and is cached on disk
(``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maup_mj import (
    bemt,
    bemt_step,
    fused_state,
    induced_velocity,
    mj_step_call,
    motor,
    numba_cache,
    propeller,
    rotor_power,
    slot_checks,
)
from maup_mj.bemt_step import bemt_physics_step
from maup_mj.controllers import cascade, cascade_data, governor
from maup_mj.controllers.cascade import (
    attitude_step,
    rate_step,
    reference_row,
    state_row,
    store_reference,
)
from maup_mj.controllers.cascade import clip as _clip
from maup_mj.controllers.cascade import cross as _cross
from maup_mj.controllers.cascade_data import ReferenceSample
from maup_mj.controllers.governor import (
    PREVIEW_SUBSTEPS,
    GovernorState,
    advance_governor,
    governor_start,
    preview_result,
    preview_substep,
)
from maup_mj.fused_state import N_ROTORS as _N_ROTORS
from maup_mj.fused_state import (
    SLOT_NON_FINITE,
    SLOT_OK,
    SLOT_TILTED,
    BemtRotors,
    ControlRows,
    DroneIndex,
    MjArrays,
    MomentumPower,
    PeriodState,
    SlotTotals,
)
from maup_mj.mj_step_call import call_mj_step_intrinsic
from maup_mj.numba_cache import INLINED_OPTIONS, KERNEL_OPTIONS, drop_stale_cache
from maup_mj.rotor_power import rotor_power_kernel
from maup_mj.slot_checks import check_slot_arrays

# The fused loop calls or inlines numba functions of these modules (see maup_mj.numba_cache).
_CALLED_MODULES = (
    governor,
    cascade,
    cascade_data,
    bemt,
    bemt_step,
    motor,
    rotor_power,
    slot_checks,
)
_USED_MODULES = (fused_state, mj_step_call, induced_velocity, propeller, numba_cache)
drop_stale_cache(__file__, [module.__file__ for module in (*_CALLED_MODULES, *_USED_MODULES)])

_jit = njit(**KERNEL_OPTIONS)
# Helpers of the fused slot loop, inlined into it at the numba IR level.
_jit_inline = njit(**INLINED_OPTIONS)


# --- Fused slot loop: MuJoCo stepped from compiled code ---------------------------------------
# One call of fused_slot_kernel runs a range of physics steps of one physics chunk (one MjModel
# and its MjData): at every control period start it reads the drones' state, checks it, books
# the drag work, runs the reference + cascade + mixer, writes the motor commands and the drag
# force into MjData; then it calls MuJoCo's C mj_step once per physics step and samples the
# rotor power after every ``steps_per_sample`` steps (or, with the bemt rotor, computes the
# rotor loads and motor speeds itself and writes them to qfrc_applied).
#
# mj_step is called through its address (a runtime argument) with an LLVM indirect call
# instead of a ctypes function object: numba refuses to cache functions that hold ctypes
# pointers (they are "dynamic globals"), and the address changes from process to process.


# The rotor power kernel, compiled a second time for inlining into the fused loop (the same
# Python function, so the math has one source).
_rotor_power_inlined = _jit_inline(rotor_power_kernel.py_func)


@_jit_inline
def _read_state(index: DroneIndex, qpos: np.ndarray, qvel: np.ndarray, held: PeriodState) -> int:
    """Copy every drone's qpos and qvel rows into ``held``; the first non-finite row or -1."""
    # Arrays are taken out of the named tuples once (see bemt_step.bemt_physics_step).
    index_qpos, index_qvel = index.qpos, index.qvel
    held_qpos, held_qvel = held.qpos, held.qvel
    first_bad = -1
    for i in range(index_qpos.shape[0]):
        finite = True
        for c in range(7):
            value = qpos[index_qpos[i, c]]
            held_qpos[i, c] = value
            finite = finite and math.isfinite(value)
        for c in range(6):
            value = qvel[index_qvel[i, c]]
            held_qvel[i, c] = value
            finite = finite and math.isfinite(value)
        if not finite and first_bad < 0:
            first_bad = i
    return first_bad


@_jit_inline
def _add_drag_work(held: PeriodState, totals: SlotTotals) -> None:
    """Drag loss += -F . displacement (the drag force was constant over the period) [J]."""
    qpos, drag_n, previous_m, drag_j = held.qpos, held.drag_n, held.previous_m, totals.drag_j
    for i in range(qpos.shape[0]):
        work = 0.0
        for c in range(3):
            work += drag_n[i, c] * (qpos[i, c] - previous_m[i, c])
        drag_j[i] -= work


@_jit_inline
def _wind_in_body(qpos: np.ndarray, i: int, wind: np.ndarray) -> tuple:
    """The world wind in drone ``i``'s body frame, R^T w (quaternion form) [m/s].

    ``qpos`` holds the drones' (x, y, z, qw, qx, qy, qz) rows (``PeriodState.qpos``).
    """
    w = qpos[i, 3]
    u = (-qpos[i, 4], -qpos[i, 5], -qpos[i, 6])
    v = (wind[0], wind[1], wind[2])
    cross = _cross(u, v)
    twice = _cross(u, cross)
    return (
        v[0] + 2.0 * (w * cross[0] + twice[0]),
        v[1] + 2.0 * (w * cross[1] + twice[1]),
        v[2] + 2.0 * (w * cross[2] + twice[2]),
    )


@_jit_inline
def _governor_passes(
    governor: GovernorState,
    scratch: np.ndarray,
    t_s: float,
    step_s: float,
    lead_s: float,
    through_speed_factor: float,
    reference: ReferenceSample,
) -> None:
    """:func:`~maup_mj.controllers.governor.governor_step` of every drone, its results in
    ``reference``, as passes over the drones (the step's acceleration, each preview substep,
    the preview and the advance; ``scratch`` is ``PeriodState.preview``)."""
    sub = lead_s / PREVIEW_SUBSTEPS
    factor = through_speed_factor
    for i in range(scratch.shape[0]):
        accel, stop_in = governor_start(governor, i, t_s, step_s, factor)
        previewing = lead_s > 0.0 and not governor.arrival_s[i] <= t_s
        for k in range(3):
            scratch[i, k] = governor.position_m[i, k]
            scratch[i, 3 + k] = governor.velocity_mps[i, k]
            scratch[i, 8 + k] = accel[k]
        scratch[i, 6] = t_s
        scratch[i, 7] = 1.0 if previewing else 0.0
        scratch[i, 11] = stop_in
    for _ in range(PREVIEW_SUBSTEPS):
        for i in range(scratch.shape[0]):
            if scratch[i, 7] == 1.0:
                p, v, t, stopped = preview_substep(
                    governor, i, _columns3(scratch, i, 0), _columns3(scratch, i, 3),
                    scratch[i, 6], sub, factor,
                )  # fmt: skip
                for k in range(3):
                    scratch[i, k] = p[k]
                    scratch[i, 3 + k] = v[k]
                scratch[i, 6] = t
                if stopped:
                    scratch[i, 7] = 2.0
    for i in range(scratch.shape[0]):
        position = _columns3(governor.position_m, i, 0)
        velocity = _columns3(governor.velocity_mps, i, 0)
        accel = _columns3(scratch, i, 8)
        preview = accel
        if scratch[i, 7] != 0.0:
            preview = preview_result(
                governor, i, _columns3(scratch, i, 0), _columns3(scratch, i, 3),
                scratch[i, 6], scratch[i, 7] == 2.0, sub, factor,
            )  # fmt: skip
        advance_governor(governor, i, t_s, step_s, accel, scratch[i, 11])
        store_reference(reference, i, (position, velocity, preview, governor.speed_limit_mps[i]))


@_jit_inline
def _columns3(a: np.ndarray, i: int, first: int) -> tuple:
    return (a[i, first], a[i, first + 1], a[i, first + 2])


# Inlined into the fused loop, once per control period. The controller runs in passes over
# the drones (the governor and its preview substeps, the attitude loops, the rate loops and
# mixer), so that the drones' independent chains of dependent operations follow each other
# closely enough for the CPU to overlap them (as in bemt_step.bemt_physics_step;
# bit-identical to one pass per drone).
@_jit_inline
def _start_control_period(  # noqa: C901
    step: int,
    t_s: float,
    period_s: float,
    drag_c: float,
    wind: np.ndarray,
    lead_s: float,
    through_speed_factor: float,
    actuators: bool,
    index: DroneIndex,
    mj_arrays: MjArrays,
    controller: ControlRows,
    held: PeriodState,
    arrival_s: np.ndarray,
    totals: SlotTotals,
    status: np.ndarray,
) -> int:
    """State read and checks, drag work, controller, held commands (one control period start).

    With ``actuators`` the mixer's thrusts are written to the motor actuators' controls (the
    momentum rotor models); otherwise the rotor model applies its own forces and the
    actuators stay at zero.
    """
    qpos, qvel, ctrl, qfrc, _ = mj_arrays
    governor, params, memory, reference, thrust, diagnostics, yaw_ref = controller
    bad = _read_state(index, qpos, qvel, held)
    if bad >= 0:
        status[0] = bad
        return SLOT_NON_FINITE
    if step > 0:
        _add_drag_work(held, totals)
    # Arrays are taken out of the named tuples once (see bemt_step.bemt_physics_step).
    held_qpos, held_qvel, previous_m = held.qpos, held.qvel, held.previous_m
    n = held_qpos.shape[0]
    for i in range(n):
        for c in range(3):
            previous_m[i, c] = held_qpos[i, c]
    # The loop of governed_control_kernel, written out: passing the control tuples through one
    # more inlined call costs more than the loop (measured), and the shapes were checked once
    # by check_slot_arrays.
    position, velocity = held_qpos[:, 0:3], held_qvel[:, 0:3]
    quaternion, body_rate = held_qpos[:, 3:7], held_qvel[:, 3:6]
    _governor_passes(governor, held.preview, t_s, period_s, lead_s, through_speed_factor, reference)
    for i in range(n):
        attitude_step(
            params,
            memory,
            i,
            state_row(position, velocity, quaternion, body_rate, i),
            reference_row(reference, i),
            yaw_ref[i],
            diagnostics,
        )
    for i in range(n):
        rate_step(
            params,
            memory,
            i,
            state_row(position, velocity, quaternion, body_rate, i),
            thrust,
            diagnostics,
        )
    tilt, saturated = diagnostics.tilt_rad, diagnostics.saturated
    # np.argmax semantics: the first drone with the largest tilt.
    worst = 0
    for i in range(1, n):
        if tilt[i] > tilt[worst]:
            worst = i
    if tilt[worst] > 0.5 * math.pi:
        status[0] = worst
        status[2] = tilt[worst]
        return SLOT_TILTED
    index_force, index_ctrl = index.force, index.ctrl
    drag_n, ref_velocity, in_flight, wind_body_mps = (
        held.drag_n,
        held.ref_velocity_mps,
        held.in_flight,
        held.wind_body_mps,
    )
    ref_position_m, ref_velocity_mps = reference.position_m, reference.velocity_mps
    peak_tilt, max_tracking = totals.peak_tilt_rad, totals.max_tracking_m
    speed_jump, saturated_periods = totals.speed_jump_mps, totals.saturated_periods
    has_wind = wind[0] != 0.0 or wind[1] != 0.0 or wind[2] != 0.0
    inverse_period = 1.0 / period_s
    for i in range(n):
        air = (
            held_qvel[i, 0] - wind[0],
            held_qvel[i, 1] - wind[1],
            held_qvel[i, 2] - wind[2],
        )
        scale = -drag_c * math.sqrt(air[0] * air[0] + air[1] * air[1] + air[2] * air[2])
        for c in range(3):
            drag_n[i, c] = air[c] * scale
            qfrc[index_force[i, c]] = drag_n[i, c]
        if actuators:
            for r in range(_N_ROTORS):
                ctrl[index_ctrl[i, r]] = thrust[i, r]
        peak_tilt[i] = max(peak_tilt[i], tilt[i])
        error = 0.0
        jump = 0.0
        for c in range(3):
            error += (held_qpos[i, c] - ref_position_m[i, c]) ** 2
            v_ref = ref_velocity_mps[i, c]
            jump += (v_ref - ref_velocity[i, c]) ** 2
            ref_velocity[i, c] = v_ref
        max_tracking[i] = max(max_tracking[i], math.sqrt(error))
        if step == 0:
            speed_jump[i] = math.sqrt(jump)
        if saturated[i]:
            saturated_periods[i] += 1.0
        # Fraction of the period before the reference arrives (arrival_s is inf until then).
        in_flight[i] = _clip((arrival_s[i] - t_s) * inverse_period, 0.0, 1.0)
        if has_wind:
            wind_body = _wind_in_body(held_qpos, i, wind)
            for c in range(3):
                wind_body_mps[i, c] = wind_body[c]
        else:
            for c in range(3):
                wind_body_mps[i, c] = 0.0
    return SLOT_OK


@_jit_inline
def _sample_power(
    sample_dt_s: float,
    index: DroneIndex,
    sensordata: np.ndarray,
    power: MomentumPower,
    held: PeriodState,
    totals: SlotTotals,
) -> None:
    """Rotor power from the current sensor values; accumulate energy, terms and peaks."""
    thrust, v_perp, v_par = held.thrust_n, held.v_perp_mps, held.v_par_mps
    n = index.qpos.shape[0]
    for i in range(n):
        for r in range(_N_ROTORS):
            x = sensordata[index.hub[i, r, 0]] - held.wind_body_mps[i, 0]
            y = sensordata[index.hub[i, r, 1]] - held.wind_body_mps[i, 1]
            z = sensordata[index.hub[i, r, 2]] - held.wind_body_mps[i, 2]
            thrust[i, r] = sensordata[index.thrust[i, r]]
            v_perp[i, r] = z
            v_par[i, r] = math.hypot(x, y)
    _rotor_power_inlined(
        power.constants,
        thrust,
        v_perp,
        v_par,
        True,
        sample_dt_s,
        power.scratch,
        power.induced_w,
        power.axial_w,
        power.profile_w,
        power.induced_velocity_mps,
        power.vortex_ring,
        power.shaft_w,
        power.unclamped_w,
        power.energy_j,
        power.unclamped_energy_j,
        power.vortex_ring_time_s,
    )
    for i in range(n):
        for r in range(_N_ROTORS):
            totals.induced[i, r] += power.induced_w[i, r]
            totals.axial[i, r] += power.axial_w[i, r]
            totals.profile[i, r] += power.profile_w[i, r]
        totals.flight[i] += power.shaft_w[i] * held.in_flight[i]
        totals.peak_power_w[i] = max(totals.peak_power_w[i], power.shaft_w[i])


# The fused loop itself: one compiled call per chunk and segment (see the comment above).
@_jit
def fused_slot_kernel(
    mj_step_function: int,
    model_address: int,
    data_address: int,
    step_begin: int,
    step_end: int,
    finish: bool,
    steps_per_control: int,
    steps_per_sample: int,
    t0_s: float,
    period_s: float,
    sample_dt_s: float,
    drag_c: float,
    wind: np.ndarray,
    lead_s: float,
    through_speed_factor: float,
    index: DroneIndex,
    mj_arrays: MjArrays,
    controller: ControlRows,
    power: MomentumPower,
    rotor: BemtRotors,
    bemt: bool,
    physics_dt_s: float,
    held: PeriodState,
    arrival_s: np.ndarray,
    totals: SlotTotals,
    status: np.ndarray,
) -> int:
    """Physics steps ``[step_begin, step_end)`` of a slot of one physics chunk, in compiled code.

    Physics step s (counted from the slot start) begins control period s // steps_per_control
    when s is a multiple of ``steps_per_control``; the rotor power is sampled after every
    ``steps_per_sample`` steps. With ``finish`` the end-of-slot state check and the last
    period's drag work follow. Calls can split a slot anywhere (for observers in between) as
    long as they cover the steps in order; ``held`` carries what a period holds.

    Args:
        mj_step_function: Address of the C ``mj_step`` (:func:`mj_step_address`).
        model_address, data_address: ``MjModel._address`` and ``MjData._address`` of the chunk.
        step_begin, step_end: Physics step range, counted from the slot start.
        finish: Run the end-of-slot check and bookkeeping after the range.
        steps_per_control: Physics steps per control period k.
        steps_per_sample: Physics steps per power sample (k or 1).
        t0_s: Slot start time [s]. period_s: Control period [s].
        sample_dt_s: Duration credited to each power sample [s].
        drag_c: 0.5 rho S_FP [kg/m]. wind: (3,) world wind [m/s]. lead_s: Reference
            acceleration preview [s]. through_speed_factor: ``through``-mode speed bound
            as a multiple of V (see :mod:`maup_mj.controllers.governor`).
        index: The chunk's drones' MjData indices.
        mj_arrays: The chunk's MjData buffers.
        controller: The chunk's governor and cascade rows (see
            :func:`maup_mj.controllers.cascade.cascade_step`, checked once per call).
        power: The chunk's rows of the momentum rotor power buffers (warm-started from
            the induced velocity; used unless ``bemt``).
        rotor: The blade-element rotors on their motors (used when ``bemt``).
        bemt: Rotor model "bemt": forces from the rotor table and motors (see
            :func:`_bemt_physics_step`, evaluated every ``steps_per_sample`` physics steps and
            held in between) instead of the actuators and the momentum power model.
        physics_dt_s: Physics timestep [s].
        held: The chunk's period state (read, held and carried between calls).
        arrival_s: (n,) reference arrival times [s] (the governor's, inf until arrival).
        totals: The slot accumulators of the chunk's drones.
        status: (3,) float64: on failure (drone row, control period index, tilt [rad]).

    Returns:
        SLOT_OK, or SLOT_NON_FINITE / SLOT_TILTED (the kernel stops at the failure).
    """
    check_slot_arrays(
        index,
        mj_arrays,
        controller,
        held,
        arrival_s,
        totals,
        status,
        steps_per_control,
        steps_per_sample,
    )
    sensordata = mj_arrays.sensordata
    for s in range(step_begin, step_end):
        if s % steps_per_control == 0:
            step = s // steps_per_control
            code = _start_control_period(
                step,
                t0_s + step * period_s,
                period_s,
                drag_c,
                wind,
                lead_s,
                through_speed_factor,
                not bemt,
                index,
                mj_arrays,
                controller,
                held,
                arrival_s,
                totals,
                status,
            )
            if code != SLOT_OK:
                status[1] = step
                return code
        if bemt and s % steps_per_sample == 0:
            # Rotor loads and motor speeds, held over the sample like the actuator commands;
            # at a control period start the mixer's thrusts become rotor speed commands.
            bemt_physics_step(
                sample_dt_s,
                s % steps_per_control == 0,
                s % steps_per_control != 0,
                controller.thrust_n,
                wind,
                index,
                mj_arrays,
                rotor,
                held,
                totals,
            )
        call_mj_step_intrinsic(mj_step_function, model_address, data_address)
        if not bemt and (s + 1) % steps_per_sample == 0:
            _sample_power(sample_dt_s, index, sensordata, power, held, totals)
    if finish:
        bad = _read_state(index, mj_arrays.qpos, mj_arrays.qvel, held)
        if bad >= 0:
            status[0] = bad
            status[1] = step_end // steps_per_control
            return SLOT_NON_FINITE
        _add_drag_work(held, totals)
    return SLOT_OK
