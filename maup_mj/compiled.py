"""Numba-compiled hot path: the fused MuJoCo slot loop.

The controller math lives once in :mod:`maup_mj.controllers` (the waypoint governor and the
cascaded PID + X mixer of :mod:`maup_mj.controllers.cascade`, numba functions that also run as
plain Python); this module strings those kernels, the rotor models and MuJoCo's ``mj_step``
together with the loop over drones inside compiled code (docs/physics.md, "One slot loop").

* the governor + cascade step is :func:`maup_mj.controllers.governor.governor_step` and
  :func:`maup_mj.controllers.cascade.cascade_step` (the loop of
  :func:`~maup_mj.controllers.cascade.governed_control_rows`),
  taking the :class:`~maup_mj.controllers.cascade_data.CascadeParams`,
  :class:`~maup_mj.controllers.cascade_data.CascadeMemory`,
  :class:`~maup_mj.controllers.cascade_data.ReferenceSample` and
  :class:`~maup_mj.controllers.cascade_data.CascadeDiagnostics` of a
  :class:`~maup_mj.controllers.CascadedPIDController`.
* the momentum rotor power comes from :func:`maup_mj.rotor_power.rotor_power_kernel` (its one
  implementation), inlined into the fused loop.
* :func:`fused_slot_kernel`: a whole range of physics steps of one MuJoCo model (a slot, or
  the part of it up to the next observer time) in one call, MuJoCo's C ``mj_step`` included
  (through :func:`mj_step_address`); it calls the kernels above. Its state is a few named tuples of per-drone arrays (:class:`DroneIndex`,
  :class:`PeriodState`, :class:`SlotTotals`, :class:`MomentumPower`, :class:`BemtRotors`):
  numba resolves their fields at compile time, so there are no column offsets to keep.

Compilation: the first use of the module on a machine compiles every kernel, about 10 to 15 s
for the fused slot loop and its callees (measured on this 2-core machine under load); later
processes load them from numba's on-disk cache in under a second.

The kernels check array shapes themselves (numba does not bounds-check indexing); they accept
C-contiguous arrays or strided views (for example columns of ``MjData.qpos``), float64 only.
Each distinct combination of array layouts compiles once and is cached on disk
(``cache=True``).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import math
import os
from typing import NamedTuple

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, types
from numba.extending import intrinsic

from maup_mj.bemt import TableGrid, rotor_loads_from_table
from maup_mj.controllers.cascade import (
    cascade_step,
    check_governed_control,
    state_row,
    store_reference,
)
from maup_mj.controllers.cascade import clip as _clip
from maup_mj.controllers.cascade import cross as _cross
from maup_mj.controllers.cascade import not_shape as _not_shape
from maup_mj.controllers.cascade import quaternion_rows as _quaternion_to_rows
from maup_mj.controllers.cascade import rotate as _rotate
from maup_mj.controllers.cascade import rotate_transposed as _rotate_transposed
from maup_mj.controllers.governor import governor_step
from maup_mj.motor import MotorConstants, motor_step
from maup_mj.rotor_power import MomentumRotorConstants, rotor_power_kernel


def _drop_stale_kernel_cache() -> None:
    """Delete this module's numba cache when a module its kernels inline has changed.

    numba keys a cached kernel on its own source file only, so after an edit (or a pull) of
    the governor, cascade, BEMT, motor or rotor power module the fused loop would keep running
    the old code. The
    hash of those sources is kept next to the cache; a mismatch removes this module's entries.
    """
    import hashlib
    from pathlib import Path

    from maup_mj import bemt, motor, rotor_power
    from maup_mj.controllers import cascade, cascade_data, governor

    digest = hashlib.sha256()
    for module in (governor, cascade, cascade_data, bemt, motor, rotor_power):
        digest.update(Path(module.__file__).read_bytes())
    cache = Path(__file__).resolve().parent / "__pycache__"
    stamp = cache / "compiled.dependencies.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        for entry in cache.glob("compiled.*.nb[ic]"):
            entry.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        pass  # a read-only install: numba then does not cache here either


_drop_stale_kernel_cache()

# error_model="numpy": a float division by zero gives inf/nan as in NumPy instead of raising.
_jit = njit(cache=True, nogil=True, error_model="numpy")
# Helpers of the fused slot loop, inlined into it at the numba IR level.
_jit_inline = njit(cache=True, nogil=True, error_model="numpy", inline="always")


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


# Shared state of the fused loop, one row per drone of the chunk (named tuples of arrays:
# numba reads the fields by name at compile time, so there are no column offsets to keep).
class DroneIndex(NamedTuple):
    """Where each drone of a chunk lives in its MjData arrays (int64 indices).

    Attributes:
        qpos: (n, 7) into ``qpos``: x, y, z, qw, qx, qy, qz.
        qvel: (n, 6) into ``qvel`` (and ``qfrc_applied``): world linear, body angular velocity.
        ctrl: (n, 4) into ``ctrl``: the motor actuators.
        force: (n, 3) into ``qfrc_applied``: the free joint's translational dofs.
        hub: (n, 4, 3) into ``sensordata``: hub velocimeter of rotor r, body axis c.
        thrust: (n, 4) into ``sensordata``: the motor force sensors.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    force: np.ndarray
    hub: np.ndarray
    thrust: np.ndarray


class PeriodState(NamedTuple):
    """What the loop reads at a control period start and holds over the period and between
    calls (scratch of one chunk, float64).

    Attributes:
        qpos: (n, 7) state copied from MjData. qvel: (n, 6).
        thrust_n: (n, 4) sampled rotor thrusts [N] (momentum models).
        v_perp_mps: (n, 4) sampled axial inflow [m/s]. v_par_mps: (n, 4) edgewise speed [m/s].
        drag_n: (n, 3) fuselage drag applied over the period [N].
        previous_m: (n, 3) position at the period start [m].
        wind_body_mps: (n, 3) wind in the body frame at the period start [m/s].
        in_flight: (n,) fraction of the period before the reference arrives [-].
        ref_velocity_mps: (n, 3) reference velocity of the last control period [m/s].
    """

    qpos: np.ndarray
    qvel: np.ndarray
    thrust_n: np.ndarray
    v_perp_mps: np.ndarray
    v_par_mps: np.ndarray
    drag_n: np.ndarray
    previous_m: np.ndarray
    wind_body_mps: np.ndarray
    in_flight: np.ndarray
    ref_velocity_mps: np.ndarray


class SlotTotals(NamedTuple):
    """Per-drone accumulators of one slot (zeroed by the backend at each slot start).

    Attributes:
        flight: (n,) in-flight energy: shaft power x in-flight fraction summed over samples
            [W] with the momentum models, electrical energy [J] with bemt.
        drag_j: (n,) drag work [J].
        peak_power_w: (n,) largest sampled power [W].
        peak_tilt_rad: (n,) largest tilt at a control period [rad].
        saturated_periods: (n,) control periods with a saturated mixer.
        max_tracking_m: (n,) largest |position - reference position| at a period start [m].
        speed_jump_mps: (n,) reference velocity change across the slot boundary [m/s].
        induced: (n, 4) per-rotor induced power summed over samples [W].
        axial: (n, 4) per-rotor axial power summed over samples [W] (bemt: energy [J]).
        profile: (n, 4) per-rotor profile power summed over samples [W].
    """

    flight: np.ndarray
    drag_j: np.ndarray
    peak_power_w: np.ndarray
    peak_tilt_rad: np.ndarray
    saturated_periods: np.ndarray
    max_tracking_m: np.ndarray
    speed_jump_mps: np.ndarray
    induced: np.ndarray
    axial: np.ndarray
    profile: np.ndarray


class MjArrays(NamedTuple):
    """The chunk's MjData buffers the loop reads and writes (live views)."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc_applied: np.ndarray
    sensordata: np.ndarray


class ControlRows(NamedTuple):
    """The chunk's rows of the waypoint governor and the cascaded PID controller.

    Attributes:
        governor: :class:`~maup_mj.controllers.governor.GovernorState` rows.
        params: :class:`~maup_mj.controllers.cascade_data.CascadeParams` (shared).
        memory: :class:`~maup_mj.controllers.cascade_data.CascadeMemory` rows.
        reference: :class:`~maup_mj.controllers.cascade_data.ReferenceSample` rows (written).
        thrust_n: (n, 4) mixer thrust commands [N] (written).
        diagnostics: :class:`~maup_mj.controllers.cascade_data.CascadeDiagnostics` rows.
        yaw_ref_rad: (n,) heading references [rad].
    """

    governor: tuple
    params: tuple
    memory: tuple
    reference: tuple
    thrust_n: np.ndarray
    diagnostics: tuple
    yaw_ref_rad: np.ndarray


class MomentumPower(NamedTuple):
    """The chunk's rows of a :class:`~maup_mj.rotor_power.RotorPowerBuffers` (see there)."""

    constants: MomentumRotorConstants
    scratch: np.ndarray  # (3, n, 4)
    induced_w: np.ndarray
    axial_w: np.ndarray
    profile_w: np.ndarray
    induced_velocity_mps: np.ndarray
    vortex_ring: np.ndarray
    shaft_w: np.ndarray
    unclamped_w: np.ndarray
    energy_j: np.ndarray
    unclamped_energy_j: np.ndarray
    vortex_ring_time_s: np.ndarray


class BemtRotors(NamedTuple):
    """The blade-element rotors on their motors (rotor model "bemt").

    Attributes:
        tables: (C_T, C_Q, C_H) on the grid of ``grid``.
        grid: The tables' grid and air constants.
        motor: The motor's kernel constants.
        positions_m: (4, 3) rotor hub positions in the body frame [m].
        yaw_signs: (4,) direction of each rotor's reaction torque about body z.
        speed_radps: (n, 4) rotor speeds [rad/s] (state).
        command_radps: (n, 4) commanded speeds [rad/s].
        electrical_j: (n,) battery energy of the slot [J]. shaft_j: (n,) shaft energy [J].
        electrical_w: (n,) battery power of the latest sample [W].
    """

    tables: tuple
    grid: TableGrid
    motor: MotorConstants
    positions_m: np.ndarray
    yaw_signs: np.ndarray
    speed_radps: np.ndarray
    command_radps: np.ndarray
    electrical_j: np.ndarray
    shaft_j: np.ndarray
    electrical_w: np.ndarray


_N_ROTORS = 4


# Return codes; on a failure ``status`` holds (drone row, control period index, tilt [rad]).
SLOT_OK = 0
SLOT_NON_FINITE = 1  # a drone's qpos or qvel is not finite at a control period start
SLOT_TILTED = 2  # the largest tilt exceeds 90 deg after the controller step


@intrinsic
def _call_mj_step(typingctx, function_address, model_address, data_address):
    """``mj_step(model, data)`` through the C function at ``function_address`` (all uintp)."""
    signature = types.void(types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, sig, args):
        function, model, data = args
        pointer = llvm_ir.IntType(8).as_pointer()
        prototype = llvm_ir.FunctionType(llvm_ir.VoidType(), [pointer, pointer])
        callee = builder.inttoptr(function, prototype.as_pointer())
        builder.call(callee, [builder.inttoptr(model, pointer), builder.inttoptr(data, pointer)])
        return context.get_dummy_value()

    return signature, codegen


@functools.cache
def mj_step_address() -> int:
    """Address of MuJoCo's C ``mj_step`` in the library the ``mujoco`` bindings use.

    The library is looked up among the already loaded ones (``RTLD_NOLOAD`` where the platform
    has it), so the kernels step with the very instance the Python bindings use.

    Raises:
        RuntimeError: If no MuJoCo shared library is found next to the ``mujoco`` package.
    """
    import mujoco

    directory = os.path.dirname(mujoco.__file__)
    paths = sorted(
        path
        for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")
        for path in glob.glob(os.path.join(directory, pattern))
    )
    if not paths:
        raise RuntimeError(f"no MuJoCo shared library (libmujoco.so*) found in {directory}")
    mode = getattr(os, "RTLD_NOLOAD", 0) or ctypes.DEFAULT_MODE
    try:
        library = ctypes.CDLL(paths[0], mode=mode)
    except OSError:
        library = ctypes.CDLL(paths[0])
    address = ctypes.cast(library.mj_step, ctypes.c_void_p).value
    if not address:
        raise RuntimeError(f"mj_step not found in {paths[0]}")
    return int(address)


@_jit
def call_mj_step(function_address: int, model_address: int, data_address: int) -> None:
    """One ``mj_step`` through its C address (for tests of :func:`mj_step_address`)."""
    _call_mj_step(function_address, model_address, data_address)


# The rotor power kernel, compiled a second time for inlining into the fused loop (the same
# Python function, so the math has one source).
_rotor_power_inlined = _jit_inline(rotor_power_kernel.py_func)


@_jit_inline
def _read_state(index: DroneIndex, qpos: np.ndarray, qvel: np.ndarray, held: PeriodState) -> int:
    """Copy every drone's qpos and qvel rows into ``held``; the first non-finite row or -1."""
    # Arrays are taken out of the named tuples once (see _bemt_physics_step).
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
    """The world wind in drone ``i``'s body frame (MujocoBackend._wind_in_body) [m/s].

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
def _start_control_period(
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
    # Arrays are taken out of the named tuples once (see _bemt_physics_step).
    held_qpos, held_qvel, previous_m = held.qpos, held.qvel, held.previous_m
    n = held_qpos.shape[0]
    for i in range(n):
        for c in range(3):
            previous_m[i, c] = held_qpos[i, c]
    # The loop of governed_control_rows, written out: passing the control tuples through one
    # more inlined call costs more than the loop (measured), and the shapes were checked once
    # by _check_slot_arrays.
    position, velocity = held_qpos[:, 0:3], held_qvel[:, 0:3]
    quaternion, body_rate = held_qpos[:, 3:7], held_qvel[:, 3:6]
    for i in range(n):
        sample = governor_step(governor, i, t_s, period_s, lead_s, through_speed_factor)
        store_reference(reference, i, sample)
        cascade_step(
            params,
            memory,
            i,
            state_row(position, velocity, quaternion, body_rate, i),
            sample,
            yaw_ref[i],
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


@_jit_inline
def _check_indices(index: np.ndarray, rows: int, size: int) -> None:
    if index.shape[0] != rows:
        raise ValueError("every DroneIndex field must have one row per drone")
    for value in index.ravel():
        if value < 0 or value >= size:
            raise ValueError("a DroneIndex field holds an index outside its MjData array")


@_jit_inline
def _check_slot_arrays(
    index: DroneIndex,
    mj_arrays: MjArrays,
    controller: ControlRows,
    held: PeriodState,
    arrival_s: np.ndarray,
    totals: SlotTotals,
    status: np.ndarray,
    steps_per_control: int,
    steps_per_sample: int,
) -> None:
    n = index.qpos.shape[0]
    qpos, qvel, ctrl, qfrc, sensordata = mj_arrays
    _check_indices(index.qpos, n, qpos.shape[0])
    _check_indices(index.qvel, n, qvel.shape[0])
    _check_indices(index.ctrl, n, ctrl.shape[0])
    _check_indices(index.force, n, qfrc.shape[0])
    _check_indices(index.hub, n, sensordata.shape[0])
    _check_indices(index.thrust, n, sensordata.shape[0])
    if (
        index.qpos.shape[1] != 7
        or index.qvel.shape[1] != 6
        or index.ctrl.shape[1] != _N_ROTORS
        or index.force.shape[1] != 3
        or index.hub.shape[1] != _N_ROTORS
        or index.hub.shape[2] != 3
        or index.thrust.shape[1] != _N_ROTORS
    ):
        raise ValueError(
            "DroneIndex fields must have shapes (n, 7), (n, 6), (n, 4), (n, 3), (n, 4, 3), (n, 4)"
        )
    if _not_shape(held.qpos, n, 7) or _not_shape(held.qvel, n, 6):
        raise ValueError("PeriodState.qpos and .qvel must have shapes (n, 7) and (n, 6)")
    for rotor_rows in (held.thrust_n, held.v_perp_mps, held.v_par_mps):
        if _not_shape(rotor_rows, n, _N_ROTORS):
            raise ValueError("PeriodState rotor samples must have shape (n, 4)")
    for vector in (held.drag_n, held.previous_m, held.wind_body_mps, held.ref_velocity_mps):
        if _not_shape(vector, n, 3):
            raise ValueError("PeriodState vectors must have shape (n, 3)")
    if held.in_flight.shape[0] != n or arrival_s.shape[0] != n:
        raise ValueError("PeriodState.in_flight and arrival_s must have shape (n,)")
    for per_drone in (
        totals.flight,
        totals.drag_j,
        totals.peak_power_w,
        totals.peak_tilt_rad,
        totals.saturated_periods,
        totals.max_tracking_m,
        totals.speed_jump_mps,
    ):
        if per_drone.shape[0] != n:
            raise ValueError("SlotTotals per-drone fields must have shape (n,)")
    for per_rotor in (totals.induced, totals.axial, totals.profile):
        if _not_shape(per_rotor, n, _N_ROTORS):
            raise ValueError("SlotTotals per-rotor fields must have shape (n, 4)")
    if status.shape[0] != 3:
        raise ValueError("status must have shape (3,)")
    # The control rows are checked here, once per call, not at every control period.
    governor, params, memory, reference, thrust, diagnostics, yaw_ref = controller
    qpos_rows, qvel_rows = held.qpos, held.qvel
    check_governed_control(
        governor, qpos_rows[:, 0:3], qvel_rows[:, 0:3], qpos_rows[:, 3:7], qvel_rows[:, 3:6],
        yaw_ref, params, memory, reference, thrust, diagnostics,
    )  # fmt: skip
    if steps_per_control < 1 or steps_per_sample < 1 or steps_per_control % steps_per_sample:
        raise ValueError("steps_per_sample must divide steps_per_control (both >= 1)")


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
            :func:`maup_mj.controllers.cascade.governed_control_rows`, checked once per call).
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
    _check_slot_arrays(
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
            _bemt_physics_step(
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
        _call_mj_step(mj_step_function, model_address, data_address)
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


# --- Blade-element rotor on a motor (rotor_model="bemt") -------------------------------------


@_jit_inline
def _speed_for_thrust(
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

    One Newton step in log space from the current speed: T ~ Omega^n locally, with the
    exponent n measured by a second table lookup 1 % faster (at a fixed inflow velocity n is
    not 2, since the inflow ratios change with Omega; assuming 2 makes the command overshoot
    and the motors chatter at high speed).
    """
    if not thrust_command_n > 0.0:
        return 0.0
    if not (omega_radps > 1.0 and thrust_n > floor_per_speed_sq * omega_radps * omega_radps):
        return math.sqrt(thrust_command_n / floor_per_speed_sq)
    faster, _, _ = rotor_loads_from_table(
        tables[0], tables[1], tables[2], grid.mu_z_min, grid.mu_z_step,
        grid.mu_x_min, grid.mu_x_step, 1.01 * omega_radps, v_perp_mps, v_par_mps,
        grid.air_density, grid.radius,
    )  # fmt: skip
    exponent = math.log(max(faster, 1e-9) / thrust_n) / math.log(1.01)
    exponent = min(max(exponent, 1.0), 4.0)
    return omega_radps * (thrust_command_n / thrust_n) ** (1.0 / exponent)


@_jit_inline
def _bemt_physics_step(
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
    commands: at the rotor's current inflow ratio, thrust scales as Omega^2, so
    Omega_cmd = Omega sqrt(T_cmd / T(Omega)) (one fixed-point step of the table inverse; the
    ESC and the outer loops absorb the rest). ``read_state`` re-reads qpos and qvel (False
    right after a control period start, which has just read them).
    """
    # Every array is taken out of its named tuple once, here: an array read from a tuple
    # inside the loops costs a reference count increment and decrement per access.
    qpos, qvel, _, qfrc, _ = mj_arrays
    tables, grid, motor = rotor.tables, rotor.grid, rotor.motor
    ct_table, cq_table, ch_table = tables
    positions, yaw_signs = rotor.positions_m, rotor.yaw_signs
    omega, omega_cmd = rotor.speed_radps, rotor.command_radps
    electrical_j, shaft_j, electrical_w = rotor.electrical_j, rotor.shaft_j, rotor.electrical_w
    held_qpos, held_qvel, drag_n, in_flight = held.qpos, held.qvel, held.drag_n, held.in_flight
    index_qpos, index_qvel, index_force = index.qpos, index.qvel, index.force
    axial_j, flight_j, peak_power_w = totals.axial, totals.flight, totals.peak_power_w
    mu_z_min, mu_z_step = grid.mu_z_min, grid.mu_z_step
    mu_x_min, mu_x_step = grid.mu_x_min, grid.mu_x_step
    radius = grid.radius
    rho = grid.air_density
    inertia = motor.inertia
    floor_ct = 0.25 * grid.hover_ct * rho * math.pi * radius**4  # T / Omega^2 floor
    for i in range(index_qpos.shape[0]):
        if read_state:
            for c in range(7):
                held_qpos[i, c] = qpos[index_qpos[i, c]]
            for c in range(6):
                held_qvel[i, c] = qvel[index_qvel[i, c]]
        rows = _quaternion_to_rows(
            held_qpos[i, 3], held_qpos[i, 4], held_qpos[i, 5], held_qpos[i, 6]
        )
        wind_body = _rotate_transposed(rows, (wind[0], wind[1], wind[2]))
        # Hub air velocity (body frame): body velocity + omega x r_hub - wind.
        v_body = _rotate_transposed(rows, (held_qvel[i, 0], held_qvel[i, 1], held_qvel[i, 2]))
        body_rate = (held_qvel[i, 3], held_qvel[i, 4], held_qvel[i, 5])
        force = (0.0, 0.0, 0.0)
        torque = (0.0, 0.0, 0.0)
        power_in = 0.0
        power_shaft = 0.0
        for r in range(_N_ROTORS):
            r_pos = (positions[r, 0], positions[r, 1], positions[r, 2])
            spin = _cross(body_rate, r_pos)
            hub = (
                v_body[0] + spin[0] - wind_body[0],
                v_body[1] + spin[1] - wind_body[1],
                v_body[2] + spin[2] - wind_body[2],
            )
            v_par = math.hypot(hub[0], hub[1])
            w = omega[i, r]
            thrust, q_aero, h_force = rotor_loads_from_table(
                ct_table, cq_table, ch_table, mu_z_min, mu_z_step,
                mu_x_min, mu_x_step, w, hub[2], v_par, rho, radius,
            )  # fmt: skip
            if command:
                omega_cmd[i, r] = _speed_for_thrust(
                    tables, grid, thrust_command[i, r], w, thrust, hub[2], v_par, floor_ct
                )
            w_new, _, _, _, p_el = motor_step(w, omega_cmd[i, r], q_aero, dt_s, motor)
            # Reaction on the airframe: aerodynamic torque plus the torque that spun the
            # rotor up (J dOmega/dt), i.e. the motor's electromagnetic torque net of friction.
            q_motor = q_aero + inertia * (w_new - w) / dt_s
            omega[i, r] = w_new
            if v_par > 1e-9:
                hx, hy = -h_force * hub[0] / v_par, -h_force * hub[1] / v_par
            else:
                hx, hy = 0.0, 0.0
            f = (hx, hy, thrust)
            moment = _cross(r_pos, f)
            force = (force[0] + f[0], force[1] + f[1], force[2] + f[2])
            torque = (
                torque[0] + moment[0],
                torque[1] + moment[1],
                torque[2] + moment[2] + yaw_signs[r] * q_motor,
            )
            power_in += p_el
            power_shaft += q_aero * w
            axial_j[i, r] += thrust * hub[2] * dt_s
        force_world = _rotate(rows, force)
        for c in range(3):
            qfrc[index_force[i, c]] = drag_n[i, c] + force_world[c]
            qfrc[index_qvel[i, 3 + c]] = torque[c]
        electrical_j[i] += power_in * dt_s
        shaft_j[i] += power_shaft * dt_s
        electrical_w[i] = power_in
        flight_j[i] += power_in * dt_s * in_flight[i]
        peak_power_w[i] = max(peak_power_w[i], power_in)
