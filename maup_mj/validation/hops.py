"""E3 the paper's slots and E5 their sensitivity.

E3: rest-to-rest hops of d every 4 s slot through :meth:`MujocoBackend.fly_slot`, alternating
direction so a drone shuttles between two waypoints; per-slot energy vs eq. 5, its
decomposition, hop completion and eq. 4 fed the measured speed profile. E5: the E3 case at one
speed under the variants of :func:`~maup_mj.validation.settings.sensitivity_variants`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from maup_mj.backend import SlotResult
from maup_mj.energy import eq4_terms_w, propulsion_power_w, slot_energy_j
from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.progress import show_progress
from maup_mj.validation.flight import FlightTrace, TraceRecorder
from maup_mj.validation.ladder import fly_offsets
from maup_mj.validation.rows import Row
from maup_mj.validation.settings import (
    BASELINE,
    ValidationSettings,
    Variant,
    leg_backend,
    sensitivity_variants,
)

OBSERVER_PERIOD_S = 0.02
"""Sampling period of the measured speed profile in E3 [s] (10 physics steps)."""


def _progress(iterable: Iterable, total: int, desc: str, enabled: bool | None) -> Iterable:
    """``iterable`` under a progress bar (``enabled`` None: :func:`show_progress`'s rule)."""
    disable = not show_progress(enabled)
    return tqdm(iterable, total=total, desc=desc, unit="case", disable=disable, leave=False)


def run_hop_trace(
    settings: ValidationSettings, speed_mps: float, accel_mps2: float, distances_m: Sequence[float]
) -> FlightTrace:
    """Power trace of one rest-to-rest slot per distance (the same flight as an E3 case's
    first slot: ``stop`` mode from hover), one world per distance."""
    offsets = np.zeros((len(distances_m), 2))
    offsets[:, 0] = distances_m
    backend = leg_backend(settings, speed_mps, accel_mps2, "stop", len(distances_m))
    recorder = TraceRecorder(backend)
    fly_offsets(backend, [offsets], recorder.fly_slot)
    return recorder.trace()


def fly_hop_slots(
    settings: ValidationSettings,
    speed_mps: float,
    accel_mps2: float,
    distances_m: Sequence[float],
    slots: int,
    variant: Variant = BASELINE,
) -> list[Row]:
    """Fly ``warmup_slots + slots`` slots of rest-to-rest hops, one world per distance.

    World b shuttles between x0 and x0 + d_b: the waypoint of each slot is the other end,
    so every slot commands a hop of d_b (the backend plans it from where its reference is,
    the previous waypoint once that was reached).

    Returns:
        One row per (distance, measured slot).
    """
    distances = np.asarray(distances_m, dtype=np.float64)
    n = distances.size
    backend = _hop_backend(settings, speed_mps, accel_mps2, n, variant)
    home = np.zeros((n, 1, 2))
    home[:, 0, 1] = 10.0 * np.arange(n)
    backend.reset(home)
    recorder = _SpeedProfileRecorder(backend, settings)
    kinematic = _kinematic_split_j(settings, speed_mps, distances)
    active = np.ones((n, 1), dtype=bool)
    rows: list[Row] = []
    for slot in range(settings.warmup_slots + slots):
        target = home.copy()
        if slot % 2 == 0:
            target[:, 0, 0] += distances
        measured = recorder.fly_slot(target, active)
        if slot >= settings.warmup_slots:
            group = (variant.name, speed_mps, accel_mps2, slot - settings.warmup_slots)
            rows.extend(_slot_rows(settings, group, distances, kinematic, measured))
    backend.close()
    return rows


def _hop_backend(
    settings: ValidationSettings,
    speed_mps: float,
    accel_mps2: float,
    n_worlds: int,
    variant: Variant,
) -> MujocoBackend:
    """The backend of one group of E3 / E5 cases: ``n_worlds`` worlds with ``variant``'s physics."""
    backend = MujocoBackend(
        settings.config(speed_mps),
        n_worlds,
        control_hz=settings.control_hz,
        max_accel_mps2=accel_mps2,
        rotor_speed_mode=variant.rotor_speed_mode or settings.rotor_speed_mode,
        gains=variant.gains,
        wind_mps=variant.wind_mps,
    )
    if variant.motor_time_constant_s is not None:
        for model in backend.models:
            model.actuator_dynprm[:, 0] = variant.motor_time_constant_s
    return backend


def _kinematic_split_j(
    settings: ValidationSettings, speed_mps: float, distances: np.ndarray
) -> dict[str, np.ndarray]:
    """Eq. 5's slot energy per world and its split into eq. 4's terms, (B,) each [J].

    Hovering (the rest of the slot after d / V) counts as blade profile and induced power.
    """
    power = settings.power
    tau = settings.slot_s
    flight_kin, hover_kin = slot_energy_j(distances, speed_mps, tau, power)
    blade_k, induced_k, parasite_k = (
        term * np.minimum(distances / speed_mps, tau) for term in eq4_terms_w(speed_mps, power)
    )
    hover_share = tau - np.minimum(distances / speed_mps, tau)
    return {
        "kinematic_j": flight_kin + hover_kin,
        "kinematic_profile_j": blade_k + power.blade_profile_power_w * hover_share,
        "kinematic_induced_j": induced_k + power.induced_power_w * hover_share,
        "kinematic_parasite_j": parasite_k,
    }


@dataclass(frozen=True)
class _MeasuredSlot:
    """One flown slot with what the slot result lacks.

    Attributes:
        result: The backend's slot result.
        eq4_on_profile_j: Eq. 4 integrated over the measured horizontal speed, (B,) [J].
        flown_m: Straight-line distance between the slot's start and end positions, (B,) [m].
    """

    result: SlotResult
    eq4_on_profile_j: np.ndarray
    flown_m: np.ndarray


class _SpeedProfileRecorder:
    """Flies a backend's slots, sampling the horizontal speed every :data:`OBSERVER_PERIOD_S`.

    Each slot's speed profile starts with the last sample of the slot before (zero at the
    first slot: the backend starts from hover).
    """

    def __init__(self, backend: MujocoBackend, settings: ValidationSettings) -> None:
        self.backend = backend
        self.power = settings.power
        self._samples: list[np.ndarray] = []
        self._times: list[float] = []
        self._previous_speed = np.zeros(backend.n_worlds)
        self._previous_position = backend.positions_m()[:, 0, :2]

    def _observe(self, t_s: float) -> None:
        velocity = self.backend.velocities_mps()[:, 0, :2]
        self._samples.append(np.hypot(velocity[:, 0], velocity[:, 1]))
        self._times.append(t_s)

    def fly_slot(self, target_xy_m: np.ndarray, active: np.ndarray) -> _MeasuredSlot:
        """:meth:`MujocoBackend.fly_slot` with the slot's speed profile measured."""
        first_sample = len(self._samples)
        t0 = self.backend.time_s
        result = self.backend.fly_slot(
            target_xy_m, active, observer=self._observe, observer_period_s=OBSERVER_PERIOD_S
        )
        speed_profile = np.vstack([self._previous_speed, *self._samples[first_sample:]])
        times = np.array([t0, *self._times[first_sample:]])
        eq4_on_profile = np.trapezoid(propulsion_power_w(speed_profile, self.power), times, axis=0)
        self._previous_speed = speed_profile[-1]
        position = result.position_m[:, 0, :2]
        flown = np.linalg.norm(position - self._previous_position, axis=1)
        self._previous_position = position
        return _MeasuredSlot(result, eq4_on_profile, flown)


def _slot_rows(
    settings: ValidationSettings,
    group: tuple[str, float, float, int],
    distances: np.ndarray,
    kinematic: dict[str, np.ndarray],
    measured: _MeasuredSlot,
) -> list[Row]:
    """One row per world of a measured slot; ``group`` is (variant, V, a_max, slot index)."""
    variant, speed_mps, accel_mps2, slot = group
    result = measured.result
    extras = result.extras
    energy = result.energy_j[:, 0]
    rows: list[Row] = []
    for b in range(distances.size):
        rows.append(
            {
                "variant": variant,
                "speed_mps": float(speed_mps),
                "max_accel_mps2": float(accel_mps2),
                "distance_m": float(distances[b]),
                "slot": slot,
                "energy_j": float(energy[b]),
                "kinematic_j": float(kinematic["kinematic_j"][b]),
                "flight_energy_j": float(result.energy_flight_j[b, 0]),
                "hover_energy_j": float(result.energy_hover_j[b, 0]),
                "profile_j": float(extras["energy_profile_j"][b, 0]),
                "induced_j": float(extras["energy_induced_j"][b, 0]),
                "axial_j": float(extras["energy_axial_j"][b, 0]),
                "unclamped_j": float(extras["energy_unclamped_j"][b, 0]),
                "drag_work_j": float(extras["energy_drag_j"][b, 0]),
                "kinematic_profile_j": float(kinematic["kinematic_profile_j"][b]),
                "kinematic_induced_j": float(kinematic["kinematic_induced_j"][b]),
                "kinematic_parasite_j": float(kinematic["kinematic_parasite_j"][b]),
                "eq4_on_measured_profile_j": float(measured.eq4_on_profile_j[b]),
                "reference_flight_time_s": float(result.flight_time_s[b, 0]),
                "kinematic_flight_time_s": float(min(distances[b] / speed_mps, settings.slot_s)),
                "distance_flown_m": float(measured.flown_m[b]),
                "waypoint_reached": int(extras["waypoint_reached"][b, 0] > 0.5),
                "tracking_error_m": float(extras["tracking_error_m"][b, 0]),
                "peak_tilt_deg": float(extras["peak_tilt_deg"][b, 0]),
                "peak_power_w": float(extras["peak_power_w"][b, 0]),
                "saturation_time_s": float(extras["saturation_time_s"][b, 0]),
                "vortex_ring_time_s": float(extras["vortex_ring_time_s"][b, 0]),
            }
        )
    return rows


def summarise_cases(slot_rows: list[Row]) -> list[Row]:
    """Aggregate per-slot rows into one row per (variant, V, a_max, d).

    Ratio = mean physical / kinematic energy; bias = mean(physical - kinematic) [J];
    MAPE = mean over slots of |kinematic - physical| / physical [%].
    """
    keys = ("variant", "speed_mps", "max_accel_mps2", "distance_m")
    groups: dict[tuple, list[Row]] = {}
    for row in slot_rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    cases: list[Row] = []
    for key, rows in groups.items():

        def column(name: str, rows: list[Row] = rows) -> np.ndarray:
            return np.array([r[name] for r in rows], dtype=np.float64)

        energy = column("energy_j")
        kinematic = column("kinematic_j")
        eq4_profile = column("eq4_on_measured_profile_j")
        case: Row = dict(zip(keys, key, strict=True))
        case.update(
            {
                "slots": len(rows),
                "energy_j": float(energy.mean()),
                "energy_std_j": float(energy.std()),
                "kinematic_j": float(kinematic.mean()),
                "ratio": float(energy.mean() / kinematic.mean()),
                "bias_j": float((energy - kinematic).mean()),
                "mape_pct": float(100.0 * np.mean(np.abs(kinematic - energy) / energy)),
                "eq4_on_measured_profile_j": float(eq4_profile.mean()),
                "eq4_profile_ratio": float(energy.mean() / eq4_profile.mean()),
                "completed_fraction": float(column("waypoint_reached").mean()),
                "tracking_error_m": float(column("tracking_error_m").mean()),
                "distance_flown_m": float(column("distance_flown_m").mean()),
                "reference_flight_time_s": float(column("reference_flight_time_s").mean()),
                "kinematic_flight_time_s": float(column("kinematic_flight_time_s").mean()),
                "peak_tilt_deg": float(column("peak_tilt_deg").max()),
                "peak_power_w": float(column("peak_power_w").max()),
                "saturation_time_s": float(column("saturation_time_s").mean()),
                "vortex_ring_time_s": float(column("vortex_ring_time_s").mean()),
                "clamp_loss_j": float((energy - column("unclamped_j")).mean()),
            }
        )
        for name in (
            "flight_energy_j",
            "hover_energy_j",
            "profile_j",
            "induced_j",
            "axial_j",
            "unclamped_j",
            "drag_work_j",
            "kinematic_profile_j",
            "kinematic_induced_j",
            "kinematic_parasite_j",
        ):
            case[name] = float(column(name).mean())
        cases.append(case)
    return cases


def run_paper_slots(settings: ValidationSettings, progress: bool = False) -> list[Row]:
    """E3: every (V, a_max) group with one world per hop distance; per-slot rows."""
    groups = [(v, a) for a in settings.hop_accels_mps2 for v in settings.hop_speeds_mps]
    rows: list[Row] = []
    for v, a in _progress(groups, len(groups), "E3 slots", progress):
        rows.extend(fly_hop_slots(settings, v, a, settings.hop_distances_m, settings.slots))
    return rows


def run_sensitivity(settings: ValidationSettings, progress: bool = False) -> list[Row]:
    """E5: the E3 case at (sensitivity speed, a_max) under each variant; per-slot rows."""
    if settings.sensitivity_slots < 1:
        return []
    variants = sensitivity_variants(settings.rotor_speed_mode)
    if settings.sensitivity_names is not None:
        known = {v.name for v in variants}
        unknown = sorted(set(settings.sensitivity_names) - known)
        if unknown:
            raise ValueError(
                f"unknown sensitivity variant(s) {unknown}; expected some of {sorted(known)}"
            )
        variants = tuple(v for v in variants if v.name in settings.sensitivity_names)
    rows: list[Row] = []
    for variant in _progress(variants, len(variants), "E5 variants", progress):
        rows.extend(
            fly_hop_slots(
                settings,
                settings.sensitivity_speed_mps,
                variant.max_accel_mps2 or settings.sensitivity_accel_mps2,
                settings.sensitivity_distances_m,
                settings.sensitivity_slots,
                variant,
            )
        )
    return rows
