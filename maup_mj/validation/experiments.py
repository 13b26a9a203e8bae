"""The energy-validation experiments E1-E5 (docs/physics.md) on the MuJoCo stack.

Each experiment returns rows (one dict per case or slot, keys with units, ready for CSV) and
never asserts what it should find: the report states what was measured.

* E1 hover: one drone holds position; measured shaft power vs P0 + Pi, and the hover figure
  of merit against ideal momentum theory.
* E2 steady level flight: drones at speeds 0-30 m/s, each on a straight leg of consecutive
  ``through``-mode slots of :class:`~maup_mj.mujoco_backend.MujocoBackend` (waypoints V tau
  apart, traced every control period by :class:`~maup_mj.validation.flight.TraceRecorder`);
  mean power after the transient vs eq. 4, tilt and thrust vs the trim values.
* E3 the paper's slots: rest-to-rest hops of d every 4 s slot through
  :meth:`MujocoBackend.fly_slot`, alternating direction so a drone shuttles between two
  waypoints; per-slot energy vs eq. 5, its decomposition, hop completion and eq. 4 fed the
  measured speed profile.
* E4 continuous flight through waypoints d apart on a straight line, without stopping (from
  the E2 traces): energy per leg vs P(V) d / V, and flying each slot's hop at d / tau.
* E5 sensitivity of E3 to motor lag, controller gains, wind and the rotor speed mode.

The experiments live in :mod:`~maup_mj.validation.hover` (E1),
:mod:`~maup_mj.validation.level_flight` (E2, E4) and :mod:`~maup_mj.validation.hops` (E3, E5);
their settings in :mod:`~maup_mj.validation.settings`. :func:`run_experiments` runs them all.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from maup_mj.validation.flight import FlightTrace
from maup_mj.validation.hops import run_hop_trace, run_paper_slots, run_sensitivity, summarise_cases
from maup_mj.validation.hover import HoverResult, run_hover
from maup_mj.validation.level_flight import LevelFlightResult, run_level_flight
from maup_mj.validation.rows import Row
from maup_mj.validation.settings import ValidationSettings


@dataclass
class ValidationData:
    """Everything one validation run measured (input to the surrogate fit and the report)."""

    settings: ValidationSettings
    hover: HoverResult
    level: LevelFlightResult
    slot_rows: list[Row]
    case_rows: list[Row]
    sensitivity_rows: list[Row]
    sensitivity_cases: list[Row]
    hop_trace: FlightTrace
    hop_trace_distances_m: tuple[float, ...]
    timings_s: dict[str, float] = field(default_factory=dict)


def run_experiments(
    settings: ValidationSettings,
    progress: bool = False,
    clock: Callable[[], float] | None = None,
) -> ValidationData:
    """Run E1-E5 and return the measurements."""
    clock = clock or time.perf_counter
    timings: dict[str, float] = {}
    started = clock()
    hover = run_hover(settings)
    timings["E1"] = clock() - started
    started = clock()
    level = run_level_flight(
        settings, float(hover.summary["measured_power_w"]), settings.hop_speeds_mps
    )
    timings["E2+E4"] = clock() - started
    started = clock()
    slot_rows = run_paper_slots(settings, progress)
    trace_distances = (10.0, 40.0)
    hop_trace = run_hop_trace(
        settings, settings.sensitivity_speed_mps, settings.sensitivity_accel_mps2, trace_distances
    )
    timings["E3"] = clock() - started
    started = clock()
    sensitivity_rows = run_sensitivity(settings, progress)
    timings["E5"] = clock() - started
    return ValidationData(
        settings=settings,
        hover=hover,
        level=level,
        slot_rows=slot_rows,
        case_rows=summarise_cases(slot_rows),
        sensitivity_rows=sensitivity_rows,
        sensitivity_cases=summarise_cases(sensitivity_rows),
        hop_trace=hop_trace,
        hop_trace_distances_m=trace_distances,
        timings_s=timings,
    )
