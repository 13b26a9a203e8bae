"""Shape and index checks of the fused slot loop's arguments
(:func:`maup_mj.compiled.fused_slot_kernel`), run once per kernel call: numba does not
bounds-check indexing, so a wrong shape would read or write outside an array.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from maup_mj import fused_state, numba_cache
from maup_mj.controllers import cascade
from maup_mj.controllers.cascade import check_governed_control
from maup_mj.controllers.cascade import not_shape as _not_shape
from maup_mj.fused_state import N_ROTORS as _N_ROTORS
from maup_mj.fused_state import ControlRows, DroneIndex, MjArrays, PeriodState, SlotTotals
from maup_mj.numba_cache import INLINED_OPTIONS, drop_stale_cache

drop_stale_cache(__file__, [numba_cache.__file__, fused_state.__file__, cascade.__file__])
_jit_inline = njit(**INLINED_OPTIONS)


@_jit_inline
def _check_indices(index: np.ndarray, rows: int, size: int) -> None:
    if index.shape[0] != rows:
        raise ValueError("every DroneIndex field must have one row per drone")
    for value in index.flat:
        if value < 0 or value >= size:
            raise ValueError("a DroneIndex field holds an index outside its MjData array")


# Inlined into the fused loop: one flat list of shape checks (each a branch to its error).
@_jit_inline
def check_slot_arrays(  # noqa: C901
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
    sample = held.rotor_sample
    if (
        sample.shape[0] != fused_state.ROTOR_SAMPLE_FIELDS
        or sample.shape[1] != n
        or sample.shape[2] != _N_ROTORS
    ):
        raise ValueError("PeriodState.rotor_sample must have shape (10, n, 4)")
    if _not_shape(held.preview, n, fused_state.PREVIEW_FIELDS):
        raise ValueError("PeriodState.preview must have shape (n, 12)")
    if _not_shape(held.body_rows, n, 9):
        raise ValueError("PeriodState.body_rows must have shape (n, 9)")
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
