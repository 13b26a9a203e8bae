"""One slot of :class:`~maup_mj.mujoco_backend.MujocoBackend`: stepping and bookkeeping.

* :func:`run_segment` runs the compiled slot loop (:func:`maup_mj.compiled.fused_slot_kernel`)
  over every physics chunk for a range of physics steps, on several threads when given a pool
  (:mod:`maup_mj.segment_schedule`);
* :class:`SlotAccounts` holds the loop's per-drone accumulators and turns them into energies;
* :func:`waypoint_outcome` and :func:`slot_result` assemble the :class:`~maup_mj.backend.SlotResult`
  with the diagnostics of :data:`EXTRA_KEYS`.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from maup_mj import compiled as kernels
from maup_mj.backend import SlotResult
from maup_mj.fused_state import SlotTotals
from maup_mj.mj_step_call import profiling_timer_off
from maup_mj.mujoco_chunks import FusedChunk
from maup_mj.numba_cache import compile_notice
from maup_mj.params import PHYSICS
from maup_mj.rotor_power import RotorPowerBuffers
from maup_mj.segment_schedule import piece_bounds, pieces_for, run_pieces

EXTRA_KEYS: tuple[str, ...] = (
    "energy_induced_j",
    "energy_profile_j",
    "energy_axial_j",
    "energy_unclamped_j",
    "energy_shaft_j",
    "energy_electrical_j",
    "energy_drag_j",
    "mean_power_w",
    "peak_power_w",
    "peak_tilt_deg",
    "saturation_time_s",
    "tracking_error_m",
    "max_tracking_error_m",
    "waypoint_reached",
    "residual_distance_m",
    "arrival_time_s",
    "reference_speed_jump_mps",
    "vortex_ring_time_s",
)
"""Keys of :attr:`SlotResult.extras` of the MuJoCo backend, each (B, M). ``vortex_ring_time_s``
is the momentum models' flag (:class:`maup_mj.momentum_rotor.VortexRingBoundary`); it stays 0
with the bemt rotor, whose induced-velocity law covers the vortex-ring band itself."""


@dataclass(frozen=True)
class SlotEnergy:
    """Energy each drone has spent since the start of the current slot, one array per term [J].

    Read between slots, it is the last slot's; read from an observer during
    :meth:`MujocoBackend.fly_slot`, the part of the slot flown so far (the accumulators are
    zeroed at every slot start).

    Attributes:
        energy_j: What the slot is charged: electrical (battery) energy with the bemt rotor,
            shaft energy with the momentum models (which have no motor).
        shaft_j: Shaft energy (equal to ``energy_j`` for the momentum models).
        induced_j: Induced energy of the momentum models (0 with bemt, which does not split
            its power).
        profile_j: Blade profile energy of the momentum models (0 with bemt).
        axial_j: Axial energy, thrust x hub velocity along the rotor axis.
    """

    energy_j: np.ndarray
    shaft_j: np.ndarray
    induced_j: np.ndarray
    profile_j: np.ndarray
    axial_j: np.ndarray


def segment_ends(total: int, observer_steps: int, physics_steps: int) -> list[int]:
    """Last physics step (exclusive) of each segment of a slot of ``total`` physics steps.

    A segment ends at every observer time (``observer_steps`` apart, counted from the reset;
    ``physics_steps`` have been taken since) and at the slot end; 0 means no observer.
    """
    stops: list[int] = []
    if observer_steps:
        first = observer_steps - physics_steps % observer_steps
        stops = list(range(first, total + 1, observer_steps))
    return stops if stops and stops[-1] == total else [*stops, total]


def run_segment(
    chunks: Sequence[FusedChunk],
    kernel_constants: tuple[int, bool, float],
    steps: tuple[int, int, bool],
    timing: tuple,
    workers: tuple[ThreadPoolExecutor | None, int] = (None, 1),
) -> list[int]:
    """Run physics steps [begin, end) of the slot loop in every chunk; their status codes.

    MuJoCo's stage timer is off meanwhile (:func:`~maup_mj.mj_step_call.profiling_timer_off`).
    With several threads and more chunks than threads, each chunk's range is cut into
    pieces that the threads share (:func:`~maup_mj.segment_schedule.pieces_for`); the
    results are the same however they are shared.

    Args:
        chunks: The chunks' kernel arguments.
        kernel_constants: (address of MuJoCo's ``mj_step``, bemt rotor?, physics timestep [s]).
        steps: (begin, end, finish): the step range and whether the slot ends here.
        timing: The clock and air arguments of the kernel.
        workers: (pool, threads): the calling thread and ``threads - 1`` threads of the pool
            step the chunks in parallel; (None, 1): one after another.
    """
    mj_step_address, bemt, timestep_s = kernel_constants
    begin, end, finish = steps
    pool, threads = workers

    def run(chunk_index: int, piece_begin: int, piece_end: int, piece_finish: bool) -> int:
        chunk = chunks[chunk_index]
        return kernels.fused_slot_kernel(
            mj_step_address,
            chunk.model_address,
            chunk.data_address,
            piece_begin,
            piece_end,
            piece_finish,
            *timing,
            chunk.index,
            chunk.mj_arrays,
            chunk.controller,
            chunk.power,
            chunk.rotor,
            bemt,
            timestep_s,
            chunk.held,
            chunk.arrival_s,
            chunk.totals,
            chunk.status,
        )

    parallel = pool is not None and threads > 1
    bounds = piece_bounds(begin, end, pieces_for(len(chunks), threads if parallel else 1))
    with profiling_timer_off(), compile_notice(kernels.fused_slot_kernel, "the MuJoCo slot loop"):
        return run_pieces(run, len(chunks), bounds, finish, pool if parallel else None, threads)


@dataclass(frozen=True)
class SlotAccounts:
    """The slot loop's per-drone accumulators (the fused chunks hold views of their rows).

    Attributes:
        totals: Energies, peaks and times of the slot (:class:`~maup_mj.fused_state.SlotTotals`).
        electrical_j: (N,) battery energy of the bemt rotors [J].
        shaft_j: (N,) shaft energy of the bemt rotors [J].
        momentum: The momentum rotor power buffers (energy and vortex-ring time).
        bemt: Whether the bemt rotor flies (else a momentum model).
        sample_dt_s: Duration credited to each rotor power sample [s].
        control_period_s: Controller period [s].
    """

    totals: SlotTotals
    electrical_j: np.ndarray
    shaft_j: np.ndarray
    momentum: RotorPowerBuffers
    bemt: bool
    sample_dt_s: float
    control_period_s: float

    @classmethod
    def allocate(
        cls,
        momentum: RotorPowerBuffers,
        bemt: bool,
        sample_dt_s: float,
        control_period_s: float,
    ) -> SlotAccounts:
        """Zeroed accumulators for the vehicles of ``momentum``."""
        n, rotors = momentum.induced_w.shape
        totals = SlotTotals(
            *(np.zeros(n) for _ in range(7)), *(np.zeros((n, rotors)) for _ in range(3))
        )
        return cls(totals, np.zeros(n), np.zeros(n), momentum, bemt, sample_dt_s, control_period_s)

    def zero(self) -> None:
        """Zero every accumulator (at a slot start)."""
        self.momentum.reset_energy()
        self.electrical_j.fill(0.0)
        self.shaft_j.fill(0.0)
        for field in self.totals:
            field.fill(0.0)

    def energy_so_far(self) -> SlotEnergy:
        """The accumulators as energies, (N,) each [J] (copies)."""
        totals = self.totals
        dt = self.sample_dt_s
        if self.bemt:
            energy = self.electrical_j.copy()
            shaft = self.shaft_j.copy()
            axial = totals.axial.sum(axis=1)  # accumulated in J
        else:
            energy = self.momentum.energy_j.copy()
            shaft = energy.copy()
            axial = totals.axial.sum(axis=1) * dt
        return SlotEnergy(
            energy_j=energy,
            shaft_j=shaft,
            induced_j=totals.induced.sum(axis=1) * dt,
            profile_j=totals.profile.sum(axis=1) * dt,
            axial_j=axial,
        )

    def terms(self) -> dict[str, np.ndarray]:
        """The finished slot's energy terms [J], peaks, times [s] and tracking [m], (N,) each."""
        totals = self.totals
        if self.bemt:
            flight = totals.flight.copy()  # accumulated in J
        else:
            flight = totals.flight * self.sample_dt_s
        spent = self.energy_so_far()
        hover = np.maximum(spent.energy_j - flight, 0.0)
        return {
            "flight": spent.energy_j - hover,
            "hover": hover,
            "induced": spent.induced_j,
            "profile": spent.profile_j,
            "axial": spent.axial_j,
            "shaft": spent.shaft_j,
            "drag": totals.drag_j.copy(),
            "peak_power": totals.peak_power_w.copy(),
            "peak_tilt": totals.peak_tilt_rad.copy(),
            "saturation": totals.saturated_periods * self.control_period_s,
            "vortex": self.momentum.vortex_ring_time_s.copy(),
            "max_tracking": totals.max_tracking_m.copy(),
            "speed_jump": totals.speed_jump_mps.copy(),
        }


def waypoint_outcome(
    end_position: np.ndarray,
    goal: np.ndarray,
    reference_position: np.ndarray,
    arrival_s: np.ndarray,
    slot: tuple[float, float],
    through: bool,
) -> dict[str, np.ndarray]:
    """Tracking error and residual distance [m], waypoint reached (1/0), flight time [s].

    Args:
        end_position: (N, 3) drone positions at the slot end [m].
        goal: (N, 3) waypoints [m].
        reference_position: (N, 3) reference positions at the slot end [m].
        arrival_s: (N,) time the reference reaches its waypoint [s].
        slot: (start time t0 [s], duration tau [s]).
        through: ``through`` waypoint mode (no arrival needed to count as reached).
    """
    t0, tau = slot
    tracking = np.linalg.norm(end_position - goal, axis=1)
    t_end = t0 + tau
    arrived = arrival_s <= t_end + 1e-9
    reached = tracking <= PHYSICS.waypoint_tolerance_m
    if not through:
        reached = arrived & reached
    return {
        "tracking_error_m": tracking,
        "waypoint_reached": reached.astype(np.float64),
        "residual_distance_m": np.linalg.norm(reference_position - goal, axis=1),
        "arrival_time_s": np.clip(np.where(arrived, arrival_s, t_end) - t0, 0.0, tau),
    }


def slot_result(
    terms: dict[str, np.ndarray],
    outcome: dict[str, np.ndarray],
    end_state: tuple[np.ndarray, np.ndarray],
    mask: np.ndarray,
    tau: float,
    bemt: bool,
) -> SlotResult:
    """The slot's result from :meth:`SlotAccounts.terms`, :func:`waypoint_outcome`, the end
    positions and velocities ((B, M, 3) [m], [m/s]) and the (B, M) activity ``mask``."""
    position, velocity = end_state
    bm = mask.shape
    on = mask.astype(np.float64).ravel()
    flight_time = outcome["arrival_time_s"]
    extras = _extras(terms, outcome, tau, bemt)
    return SlotResult(
        position_m=position,
        velocity_mps=velocity,
        energy_flight_j=(terms["flight"] * on).reshape(bm),
        energy_hover_j=(terms["hover"] * on).reshape(bm),
        flight_time_s=(flight_time * on).reshape(bm),
        hover_time_s=((tau - flight_time) * on).reshape(bm),
        extras={key: (value * on).reshape(bm) for key, value in extras.items()},
    )


def _extras(
    terms: dict[str, np.ndarray], outcome: dict[str, np.ndarray], tau: float, bemt: bool
) -> dict[str, np.ndarray]:
    """The :data:`EXTRA_KEYS` diagnostics, (N,) each."""
    energy = terms["flight"] + terms["hover"]
    return {
        "energy_induced_j": terms["induced"],
        "energy_profile_j": terms["profile"],
        "energy_axial_j": terms["axial"],
        "energy_unclamped_j": terms["induced"] + terms["profile"] + terms["axial"],
        "energy_shaft_j": terms["shaft"],
        # Only the bemt rotor has a motor; the momentum models report 0 here.
        "energy_electrical_j": energy if bemt else np.zeros_like(energy),
        "energy_drag_j": terms["drag"],
        "mean_power_w": energy / tau,
        "peak_power_w": terms["peak_power"],
        "peak_tilt_deg": np.degrees(terms["peak_tilt"]),
        "saturation_time_s": terms["saturation"],
        "tracking_error_m": outcome["tracking_error_m"],
        "max_tracking_error_m": terms["max_tracking"],
        "waypoint_reached": outcome["waypoint_reached"],
        "residual_distance_m": outcome["residual_distance_m"],
        "arrival_time_s": outcome["arrival_time_s"],
        "reference_speed_jump_mps": terms["speed_jump"],
        "vortex_ring_time_s": terms["vortex"],
    }
