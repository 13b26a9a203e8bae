"""E2 steady level flight and E4 continuous flight through waypoints.

E2: drones at speeds 0-30 m/s, each on a straight leg of consecutive ``through``-mode slots of
:class:`~maup_mj.mujoco_backend.MujocoBackend` (waypoints V tau apart, traced every control
period by :class:`~maup_mj.validation.flight.TraceRecorder`); mean power after the transient vs
eq. 4, tilt and thrust vs the trim values. E4 (from the E2 traces): energy per leg between
waypoints d apart flown without stopping vs P(V) d / V, and each slot's hop flown at d / tau.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from maup_mj.energy import eq4_terms_w, propulsion_power_w, slot_energy_j
from maup_mj.momentum_rotor import RotorPowerModel, level_flight_power_w, level_flight_trim
from maup_mj.validation.flight import FlightTrace, TraceRecorder
from maup_mj.validation.ladder import fly_offsets, level_flight_offsets
from maup_mj.validation.rows import Row
from maup_mj.validation.settings import ValidationSettings, leg_backend
from maup_mj.vehicle import VehicleProperties


@dataclass(frozen=True)
class LevelFlightResult:
    """E2 and E4: steady level flight and continuous flight through waypoints.

    Attributes:
        level_rows: E2, one row per speed.
        leg_rows: E4, one row per (V, d): energy per leg of d flown at V without stopping.
        paced_rows: E4, one row per d: each slot's hop flown at d / tau without stopping.
        trace: The flight trace (for the plots).
        speeds_mps: Speed of each drone of the trace [m/s].
        window_s: Measurement window (start, end) [s].
    """

    level_rows: list[Row]
    leg_rows: list[Row]
    paced_rows: list[Row]
    trace: FlightTrace
    speeds_mps: tuple[float, ...]
    window_s: tuple[float, float]


def run_level_flight(
    settings: ValidationSettings,
    hover_power_w: float,
    hop_speeds_mps: Sequence[float],
) -> LevelFlightResult:
    """E2 (and the E4 legs): every speed on its own straight leg along x, on one time base.

    Each speed is a backend of its own flying consecutive ``through``-mode slots from rest
    (:func:`~maup_mj.validation.ladder.level_flight_offsets` at the E2 acceleration), long
    enough to cover the measurement window.

    Args:
        settings: Run settings.
        hover_power_w: Measured hover power (E1) [W], for the slot-equivalent energies.
        hop_speeds_mps: E3 speeds whose continuous-flight legs E4 reports [m/s].
    """
    speeds = np.asarray(settings.level_speeds_mps, dtype=np.float64)
    ramp_s = float(speeds.max()) / settings.level_accel_mps2
    window = (
        ramp_s + settings.level_settle_s,
        ramp_s + settings.level_settle_s + settings.level_window_s,
    )
    slots = math.ceil(window[1] / settings.slot_s - 1e-9)
    trace, vehicle = _fly_level_legs(settings, speeds, slots)
    level_rows = _level_rows(settings, trace, speeds, window, vehicle)
    leg_rows = _continuous_legs(settings, trace, speeds, window, hover_power_w, hop_speeds_mps)
    paced_rows = _paced_slots(settings, trace, speeds, window)
    return LevelFlightResult(
        level_rows=level_rows,
        leg_rows=leg_rows,
        paced_rows=paced_rows,
        trace=trace,
        speeds_mps=tuple(float(v) for v in speeds),
        window_s=window,
    )


def _fly_level_legs(
    settings: ValidationSettings, speeds: np.ndarray, slots: int
) -> tuple[FlightTrace, VehicleProperties]:
    """Trace ``slots`` level-flight slots from rest at every speed, side by side, and the
    vehicle they flew."""
    accel = settings.level_accel_mps2
    traces = []
    for v in speeds:
        backend = leg_backend(settings, float(v), accel, "through")
        recorder = TraceRecorder(backend)
        fly_offsets(
            backend,
            level_flight_offsets(float(v), settings.slot_s, accel, slots),
            recorder.fly_slot,
        )
        traces.append(recorder.trace())
    return FlightTrace.side_by_side(traces), backend.vehicle


def _level_rows(
    settings: ValidationSettings,
    trace: FlightTrace,
    speeds: np.ndarray,
    window: tuple[float, float],
    vehicle: VehicleProperties,
) -> list[Row]:
    """E2: one row per speed, the means over the measurement ``window`` [s] against eq. 4 and
    the trim values."""
    power = settings.power
    inside = trace.window(*window)
    horizontal_speed = np.hypot(trace.velocity_mps[..., 0], trace.velocity_mps[..., 1])
    trim = level_flight_trim(speeds, power, vehicle.weight_n, vehicle.n_rotors)
    trim_power = _trim_model_power_w(settings, speeds, vehicle)
    eq4 = propulsion_power_w(speeds, power)
    measured_speed = horizontal_speed[inside].mean(axis=0)
    eq4_at_measured = propulsion_power_w(measured_speed, power)
    blade, induced_eq4, parasite = eq4_terms_w(speeds, power)
    level_rows: list[Row] = []
    for i, v in enumerate(speeds):
        mean_power = float(trace.power_w[inside, i].mean())
        level_rows.append(
            {
                "speed_mps": float(v),
                "measured_speed_mps": float(measured_speed[i]),
                "measured_power_w": mean_power,
                "power_std_w": float(trace.power_w[inside, i].std()),
                "eq4_power_w": float(eq4[i]),
                "error_pct": 100.0 * (mean_power / eq4[i] - 1.0),
                "eq4_at_measured_speed_w": float(eq4_at_measured[i]),
                "error_at_measured_speed_pct": 100.0 * (mean_power / eq4_at_measured[i] - 1.0),
                "rotor_model_trim_power_w": float(trim_power[i]),
                "error_vs_trim_model_pct": 100.0 * (mean_power / trim_power[i] - 1.0),
                "profile_w": float(trace.profile_w[inside, i].mean()),
                "induced_w": float(trace.induced_w[inside, i].mean()),
                "axial_w": float(trace.axial_w[inside, i].mean()),
                "eq4_blade_w": float(blade[i]),
                "eq4_induced_w": float(induced_eq4[i]),
                "eq4_parasite_w": float(parasite[i]),
                "tilt_deg": float(np.degrees(trace.tilt_rad[inside, i].mean())),
                "trim_tilt_deg": float(np.degrees(trim.tilt_rad[i])),
                "thrust_n": float(trace.thrust_n[inside, i].mean()),
                "trim_thrust_n": float(trim.thrust_n[i]),
                "thrust_error_pct": 100.0
                * (trace.thrust_n[inside, i].mean() / trim.thrust_n[i] - 1.0),
            }
        )
    return level_rows


def _trim_model_power_w(
    settings: ValidationSettings, speeds: np.ndarray, vehicle: VehicleProperties
) -> np.ndarray:
    """The per-rotor power model's level-flight power at trim at every speed [W].

    A cold, fully converged solve (the flight's own model takes one warm-started step).
    """
    power = settings.power
    trim_model = RotorPowerModel.from_params(
        power,
        hover_thrust_n=vehicle.hover_thrust_n,
        n_rotors=vehicle.n_rotors,
        rotor_speed_mode=settings.rotor_speed_mode,
        newton_steps=20,
    )
    return level_flight_power_w(speeds, trim_model, power, vehicle.weight_n)


def _continuous_legs(
    settings: ValidationSettings,
    trace: FlightTrace,
    speeds: np.ndarray,
    window: tuple[float, float],
    hover_power_w: float,
    hop_speeds_mps: Sequence[float],
) -> list[Row]:
    """E4: energy of each leg between waypoints d apart, crossed without stopping."""
    power = settings.power
    tau = settings.slot_s
    axis = np.zeros((speeds.size, 3))
    axis[:, 0] = 1.0
    rows: list[Row] = []
    for v in hop_speeds_mps:
        matches = np.flatnonzero(np.isclose(speeds, v))
        if matches.size == 0:
            continue
        i = int(matches[0])
        # Waypoints every d metres along the leg, from where the drone is at the window start.
        x_start = float(np.interp(window[0], trace.time_s, trace.position_m[:, i, 0]))
        x_end = float(np.interp(window[1], trace.time_s, trace.position_m[:, i, 0]))
        for d in settings.leg_distances_m:
            count = int((x_end - x_start) // d)
            if count < 1:
                continue
            along = x_start + d * np.arange(count + 1)
            along_all = np.zeros((count + 1, speeds.size))
            along_all[:, i] = along
            times = trace.crossing_time_s(along_all, axis)[:, i]
            energies = np.array([trace.energy_j(times[k], times[k + 1])[i] for k in range(count)])
            durations = np.diff(times)
            closed_form = float(propulsion_power_w(v, power)) * d / v
            flight_kin, hover_kin = slot_energy_j(d, v, tau, power)
            kinematic_slot = float(flight_kin + hover_kin)
            slot_equivalent = energies.mean() + hover_power_w * max(tau - d / v, 0.0)
            rows.append(
                {
                    "speed_mps": float(v),
                    "distance_m": float(d),
                    "legs": count,
                    "leg_time_s": float(durations.mean()),
                    "closed_form_time_s": d / v,
                    "leg_energy_j": float(energies.mean()),
                    "leg_energy_std_j": float(energies.std()),
                    "closed_form_leg_energy_j": closed_form,
                    "leg_ratio": float(energies.mean() / closed_form),
                    "slot_equivalent_j": float(slot_equivalent),
                    "kinematic_slot_j": kinematic_slot,
                    "slot_equivalent_ratio": float(slot_equivalent / kinematic_slot),
                }
            )
    return rows


def _paced_slots(
    settings: ValidationSettings,
    trace: FlightTrace,
    speeds: np.ndarray,
    window: tuple[float, float],
) -> list[Row]:
    """E4 variant: each slot's hop d flown at d / tau, i.e. continuous cruise at that speed."""
    power = settings.power
    tau = settings.slot_s
    inside = trace.window(*window)
    rows: list[Row] = []
    for d in settings.hop_distances_m:
        pace = d / tau
        matches = np.flatnonzero(np.isclose(speeds, pace))
        if d <= 0.0 or matches.size == 0:
            continue
        i = int(matches[0])
        measured = float(trace.power_w[inside, i].mean()) * tau
        row: Row = {
            "distance_m": float(d),
            "pace_speed_mps": float(pace),
            "measured_slot_j": measured,
            "closed_form_slot_j": float(propulsion_power_w(pace, power)) * tau,
        }
        for v in settings.hop_speeds_mps:
            flight, hover = slot_energy_j(d, v, tau, power)
            row[f"kinematic_at_{v:g}_mps_j"] = float(flight + hover)
        rows.append(row)
    return rows
