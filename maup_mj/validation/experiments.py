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
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from tqdm.auto import tqdm

from maup_mj.controllers.gains import ControllerGains, PositionGains, VelocityGains
from maup_mj.energy import propulsion_power_w, slot_energy_j
from maup_mj.momentum_rotor import (
    ROTOR_SPEED_MODES,
    RotorPowerModel,
    level_flight_power_w,
    level_flight_trim,
)
from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.params import MAUPConfig, PowerParams, power_params
from maup_mj.validation.flight import FlightTrace, TraceRecorder
from maup_mj.validation.ladder import flight_backend, fly_offsets, level_flight_offsets

Row = dict[str, float | int | str]

OBSERVER_PERIOD_S = 0.02
"""Sampling period of the measured speed profile in E3 [s] (10 physics steps)."""

MATRICE_100_HOVER_RATIO = 2.0
"""Electrical hover power of a DJI Matrice 100 over ideal momentum-theory hover power [-]
(the real-world anchor in docs/paper-model.md)."""


@dataclass(frozen=True)
class Variant:
    """One physics setting of the slot experiments (E3 baseline or an E5 variation).

    Attributes:
        name: Short label used in tables and CSVs.
        description: What differs from the baseline, in words.
        motor_time_constant_s: Motor lag written into the compiled model [s]; None keeps
            the MJCF value.
        gains: Controller gains; None uses the defaults.
        wind_mps: Uniform wind (x, y, z) [m/s]; hops run along x.
        rotor_speed_mode: "constant" or "fixed-pitch"; None uses the run's mode.
        max_accel_mps2: a_max of the reference [m/s^2]; None uses the experiment's.
    """

    name: str
    description: str
    motor_time_constant_s: float | None = None
    gains: ControllerGains | None = None
    wind_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotor_speed_mode: str | None = None
    max_accel_mps2: float | None = None


BASELINE = Variant("baseline", "default controller, MJCF motor lag, still air")


def sensitivity_variants(rotor_speed_mode: str) -> tuple[Variant, ...]:
    """The E5 variations around the baseline (the opposite rotor speed mode included)."""
    default = ControllerGains()
    soft = replace(
        default,
        position=PositionGains(kp_per_s=0.7, kp_z_per_s=1.0),
        velocity=replace(default.velocity, kp_xy_per_s=1.8, ki_xy_per_s2=0.3),
    )
    stiff = replace(
        default,
        position=PositionGains(kp_per_s=1.5, kp_z_per_s=2.0),
        velocity=VelocityGains(kp_xy_per_s=3.5, ki_xy_per_s2=0.6, kp_z_per_s=5.0),
    )
    other_mode = "fixed-pitch" if rotor_speed_mode == "constant" else "constant"
    return (
        BASELINE,
        Variant("lag-0.02", "motor time constant 0.02 s", motor_time_constant_s=0.02),
        Variant("lag-0.08", "motor time constant 0.08 s", motor_time_constant_s=0.08),
        Variant("gains-soft", "position K 0.7 /s, velocity K 1.8 /s, I 0.3 /s^2", gains=soft),
        Variant("gains-stiff", "position K 1.5 /s, velocity K 3.5 /s, I 0.6 /s^2", gains=stiff),
        Variant("wind-2.5-along", "2.5 m/s wind along the hop axis", wind_mps=(2.5, 0.0, 0.0)),
        Variant("wind-5-along", "5 m/s wind along the hop axis", wind_mps=(5.0, 0.0, 0.0)),
        Variant("wind-5-cross", "5 m/s wind across the hop axis", wind_mps=(0.0, 5.0, 0.0)),
        Variant(
            f"rotor-{other_mode}",
            f"rotor speed mode {other_mode}",
            rotor_speed_mode=other_mode,
        ),
        Variant(
            "amax-15",
            f"a_max 15 m/s^2, default controller (accel bound {default.max_accel_xy_mps2:g} m/s^2)",
            max_accel_mps2=15.0,
        ),
        Variant(
            "amax-15-bound-18",
            "a_max 15 m/s^2, controller accel bound 18 m/s^2",
            gains=replace(default, max_accel_xy_mps2=18.0),
            max_accel_mps2=15.0,
        ),
    )


@dataclass(frozen=True)
class ValidationSettings:
    """Grid and durations of one validation run.

    Attributes:
        power_set: Power parameter set ("paper" or "zeng").
        rotor_speed_mode: "constant" or "fixed-pitch".
        quick: Whether this is the reduced pipeline check (``--quick``).
        hover_s: E1 duration [s].
        level_speeds_mps: E2 speeds [m/s].
        level_accel_mps2: E2 acceleration to cruise [m/s^2].
        level_settle_s: E2 time after reaching cruise before the measurement window [s]
            (the tracking transient of the ``through``-mode leg lasts about two slots).
        level_window_s: E2 measurement window [s]; the legs fly whole slots up to its end.
        hop_distances_m: E3 hop distances d [m].
        hop_speeds_mps: E3 cruise speeds V [m/s].
        hop_accels_mps2: E3 acceleration limits a_max [m/s^2].
        slots: E3 slots measured per case [-].
        warmup_slots: E3 slots flown before the measured ones [-].
        leg_distances_m: E4 waypoint spacings [m].
        sensitivity_slots: E5 slots measured per case [-] (0 skips E5).
        sensitivity_distances_m: E5 hop distances [m].
        sensitivity_speed_mps: E5 cruise speed [m/s].
        sensitivity_accel_mps2: E5 acceleration limit [m/s^2].
        sensitivity_names: E5 variants to run (names of :func:`sensitivity_variants`).
        holdout_speeds_mps: E3 speeds left out of the surrogate fit and used to test it.
        slot_s: Slot duration tau [s].
        control_hz: Controller rate [Hz].
    """

    power_set: str = "paper"
    rotor_speed_mode: str = "constant"
    quick: bool = False
    hover_s: float = 20.0
    level_speeds_mps: tuple[float, ...] = tuple(2.5 * k for k in range(13))
    level_accel_mps2: float = 5.0
    level_settle_s: float = 6.0
    level_window_s: float = 12.0
    hop_distances_m: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0)
    hop_speeds_mps: tuple[float, ...] = (10.0, 15.0, 20.0, 25.0, 30.0)
    hop_accels_mps2: tuple[float, ...] = (10.0, 15.0)
    slots: int = 20
    warmup_slots: int = 1
    leg_distances_m: tuple[float, ...] = (10.0, 20.0, 30.0, 40.0)
    sensitivity_slots: int = 10
    sensitivity_distances_m: tuple[float, ...] = (0.0, 10.0, 40.0)
    sensitivity_speed_mps: float = 20.0
    sensitivity_accel_mps2: float = 10.0
    sensitivity_names: tuple[str, ...] | None = None
    holdout_speeds_mps: tuple[float, ...] = (15.0, 25.0)
    slot_s: float = 4.0
    control_hz: float = 250.0

    def __post_init__(self) -> None:
        power_params(self.power_set)  # raises ValueError naming the valid sets
        if self.rotor_speed_mode not in ROTOR_SPEED_MODES:
            raise ValueError(
                f"rotor_speed_mode {self.rotor_speed_mode!r} is not one of {ROTOR_SPEED_MODES}"
            )
        if self.hover_s < 1 or self.hover_s != round(self.hover_s):
            raise ValueError(f"hover_s = {self.hover_s!r} must be a whole number of seconds >= 1")
        for name in ("slots", "warmup_slots", "sensitivity_slots"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} = {value!r} must be an int >= 0")
        if self.slots < 1:
            raise ValueError(f"slots = {self.slots!r} must be >= 1")
        if not self.level_speeds_mps or min(self.level_speeds_mps) < 0:
            raise ValueError(
                f"level_speeds_mps = {self.level_speeds_mps!r} must be speeds >= 0 m/s"
            )
        if not self.hop_distances_m or min(self.hop_distances_m) < 0:
            raise ValueError(f"hop_distances_m = {self.hop_distances_m!r} must be distances >= 0 m")
        for name in ("hop_speeds_mps", "hop_accels_mps2"):
            values = getattr(self, name)
            if not values or min(values) <= 0:
                raise ValueError(f"{name} = {values!r} must be non-empty and > 0")

    @classmethod
    def quick_check(
        cls, power_set: str = "paper", rotor_speed_mode: str = "constant"
    ) -> ValidationSettings:
        """The reduced grid of ``--quick`` (a pipeline check of a few minutes at most)."""
        return cls(
            power_set=power_set,
            rotor_speed_mode=rotor_speed_mode,
            quick=True,
            hover_s=5.0,
            level_speeds_mps=(0.0, 15.0, 30.0),
            level_accel_mps2=10.0,
            level_settle_s=6.0,
            level_window_s=3.0,
            hop_distances_m=(0.0, 10.0, 40.0),
            hop_speeds_mps=(10.0, 20.0, 30.0),
            hop_accels_mps2=(10.0,),
            slots=3,
            warmup_slots=1,
            leg_distances_m=(10.0, 40.0),
            sensitivity_slots=2,
            sensitivity_distances_m=(40.0,),
            sensitivity_names=("baseline", "wind-5-along"),
            holdout_speeds_mps=(20.0,),
        )

    @property
    def power(self) -> PowerParams:
        """The power parameter set."""
        return power_params(self.power_set)

    def config(self, speed_mps: float = 20.0) -> MAUPConfig:
        """Single-UAV problem instance at cruise speed ``speed_mps`` [m/s]."""
        return MAUPConfig(power=self.power).with_scenario(
            n_uavs=1, speed_mps=speed_mps, slot_s=self.slot_s
        )


def _progress(iterable: Iterable, total: int, desc: str, enabled: bool) -> Iterable:
    return tqdm(iterable, total=total, desc=desc, unit="case", disable=not enabled, leave=False)


# ----------------------------------------------------------------------------------------- E1


@dataclass(frozen=True)
class HoverResult:
    """E1: hover power and the hover figure of merit.

    Attributes:
        rows: Per-second power samples (one row per 1 s slot).
        summary: Means, model values, errors and the figure of merit.
    """

    rows: list[Row]
    summary: Row


def ideal_hover_power_w(weight_n: float, air_density_kgpm3: float, disc_area_m2: float) -> float:
    """Ideal momentum-theory hover power W^1.5 / sqrt(2 rho A) [W]."""
    return weight_n**1.5 / math.sqrt(2.0 * air_density_kgpm3 * disc_area_m2)


def run_hover(settings: ValidationSettings) -> HoverResult:
    """E1: hold position for ``hover_s`` seconds in 1 s slots; compare with P0 + Pi."""
    config = MAUPConfig(power=settings.power).with_scenario(n_uavs=1, slot_s=1.0)
    backend = MujocoBackend(
        config, 1, control_hz=settings.control_hz, rotor_speed_mode=settings.rotor_speed_mode
    )
    start = np.zeros((1, 1, 2))
    backend.reset(start)
    power = settings.power
    rows: list[Row] = []
    for k in range(round(settings.hover_s)):
        result = backend.fly_slot(start, np.ones((1, 1), dtype=bool))
        rows.append(
            {
                "t_end_s": float(k + 1),
                "power_w": float(result.energy_j[0, 0]),
                "profile_w": float(result.extras["energy_profile_j"][0, 0]),
                "induced_w": float(result.extras["energy_induced_j"][0, 0]),
                "axial_w": float(result.extras["energy_axial_j"][0, 0]),
                "position_error_m": float(result.extras["tracking_error_m"][0, 0]),
            }
        )
    measured = float(np.mean([row["power_w"] for row in rows]))
    vehicle = backend.vehicle
    ideal = ideal_hover_power_w(
        vehicle.weight_n, power.air_density_kgpm3, vehicle.rotor_disc_area_m2
    )
    other = {name: power_params(name) for name in ("paper", "zeng")}
    summary: Row = {
        "duration_s": settings.hover_s,
        "measured_power_w": measured,
        "model_power_w": power.hover_power_w,
        "error_pct": 100.0 * (measured / power.hover_power_w - 1.0),
        "profile_w": float(np.mean([row["profile_w"] for row in rows])),
        "induced_w": float(np.mean([row["induced_w"] for row in rows])),
        "axial_w": float(np.mean([row["axial_w"] for row in rows])),
        "p0_w": power.blade_profile_power_w,
        "pi_w": power.induced_power_w,
        "weight_n": vehicle.weight_n,
        "disc_area_m2": vehicle.rotor_disc_area_m2,
        "ideal_power_w": ideal,
        "measured_over_ideal": measured / ideal,
        "figure_of_merit": ideal / measured,
        "paper_set_over_ideal": other["paper"].hover_power_w / ideal,
        "zeng_set_over_ideal": other["zeng"].hover_power_w / ideal,
        "matrice_100_over_ideal": MATRICE_100_HOVER_RATIO,
        "max_position_error_m": float(max(row["position_error_m"] for row in rows)),
    }
    return HoverResult(rows=rows, summary=summary)


# ------------------------------------------------------------------------------------ E2 / E4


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
    power = settings.power
    speeds = np.asarray(settings.level_speeds_mps, dtype=np.float64)
    accel = settings.level_accel_mps2
    ramp_s = float(speeds.max()) / accel
    window = (
        ramp_s + settings.level_settle_s,
        ramp_s + settings.level_settle_s + settings.level_window_s,
    )
    slots = math.ceil(window[1] / settings.slot_s - 1e-9)
    traces = []
    for v in speeds:
        backend = _leg_backend(settings, float(v), accel, "through")
        recorder = TraceRecorder(backend)
        fly_offsets(
            backend,
            level_flight_offsets(float(v), settings.slot_s, accel, slots),
            recorder.fly_slot,
        )
        traces.append(recorder.trace())
    trace = FlightTrace.side_by_side(traces)
    vehicle = backend.vehicle

    inside = trace.window(*window)
    horizontal_speed = np.hypot(trace.velocity_mps[..., 0], trace.velocity_mps[..., 1])
    trim = level_flight_trim(speeds, power, vehicle.weight_n, vehicle.n_rotors)
    # A cold, fully converged solve (the flight's own model takes one warm-started step).
    trim_model = RotorPowerModel.from_params(
        power,
        hover_thrust_n=vehicle.hover_thrust_n,
        n_rotors=vehicle.n_rotors,
        rotor_speed_mode=settings.rotor_speed_mode,
        newton_steps=20,
    )
    trim_power = level_flight_power_w(speeds, trim_model, power, vehicle.weight_n)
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


def _leg_backend(
    settings: ValidationSettings,
    speed_mps: float,
    accel_mps2: float,
    waypoint_mode: str,
    n_worlds: int = 1,
) -> MujocoBackend:
    """A backend for straight legs at V with the run's power set, rotor and control rate."""
    return flight_backend(
        speed_mps,
        waypoint_mode,
        n_worlds,
        config=settings.config(max(speed_mps, 1.0)),
        control_hz=settings.control_hz,
        max_accel_mps2=accel_mps2,
        rotor_speed_mode=settings.rotor_speed_mode,
    )


def eq4_terms_w(speed_mps: np.ndarray, power: PowerParams) -> tuple[np.ndarray, ...]:
    """The three terms of eq. 4 (blade profile, induced, parasite) [W]."""
    v = np.asarray(speed_mps, dtype=np.float64)
    v2 = v * v
    v0_2 = power.mean_induced_velocity_mps**2
    blade = power.blade_profile_power_w * (1.0 + 3.0 * v2 / power.tip_speed_mps**2)
    induced = power.induced_power_w * np.sqrt(
        np.sqrt(1.0 + v2 * v2 / (4.0 * v0_2 * v0_2)) - v2 / (2.0 * v0_2)
    )
    parasite = 0.5 * power.air_density_kgpm3 * power.flat_plate_area_m2 * v2 * v
    return blade, induced, parasite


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


# ------------------------------------------------------------------------------------ E3 / E5


def run_hop_trace(
    settings: ValidationSettings, speed_mps: float, accel_mps2: float, distances_m: Sequence[float]
) -> FlightTrace:
    """Power trace of one rest-to-rest slot per distance (the same flight as an E3 case's
    first slot: ``stop`` mode from hover), one world per distance."""
    offsets = np.zeros((len(distances_m), 2))
    offsets[:, 0] = distances_m
    backend = _leg_backend(settings, speed_mps, accel_mps2, "stop", len(distances_m))
    recorder = TraceRecorder(backend)
    fly_offsets(backend, [offsets], recorder.fly_slot)
    return recorder.trace()


@dataclass(frozen=True)
class SlotRun:
    """Per-slot measurements of one group of cases (one backend, one V and a_max).

    Attributes:
        rows: One row per (case, slot), measured slots only.
    """

    rows: list[Row]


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
    power = settings.power
    mode = variant.rotor_speed_mode or settings.rotor_speed_mode
    distances = np.asarray(distances_m, dtype=np.float64)
    n = distances.size
    config = settings.config(speed_mps)
    backend = MujocoBackend(
        config,
        n,
        control_hz=settings.control_hz,
        max_accel_mps2=accel_mps2,
        rotor_speed_mode=mode,
        gains=variant.gains,
        wind_mps=variant.wind_mps,
    )
    if variant.motor_time_constant_s is not None:
        for model in backend.models:
            model.actuator_dynprm[:, 0] = variant.motor_time_constant_s
    home = np.zeros((n, 1, 2))
    home[:, 0, 1] = 10.0 * np.arange(n)
    backend.reset(home)
    samples: list[np.ndarray] = []
    sample_times: list[float] = []

    def observe(t_s: float) -> None:
        velocity = backend.velocities_mps()[:, 0, :2]
        samples.append(np.hypot(velocity[:, 0], velocity[:, 1]))
        sample_times.append(t_s)

    tau = settings.slot_s
    active = np.ones((n, 1), dtype=bool)
    flight_kin, hover_kin = slot_energy_j(distances, speed_mps, tau, power)
    kinematic = flight_kin + hover_kin
    blade_k, induced_k, parasite_k = (
        term * np.minimum(distances / speed_mps, tau) for term in eq4_terms_w(speed_mps, power)
    )
    hover_share = tau - np.minimum(distances / speed_mps, tau)
    kin_profile = blade_k + power.blade_profile_power_w * hover_share
    kin_induced = induced_k + power.induced_power_w * hover_share
    rows: list[Row] = []
    previous_speed = np.zeros(n)
    previous_position = backend.positions_m()[:, 0, :2]
    for slot in range(settings.warmup_slots + slots):
        target = home.copy()
        if slot % 2 == 0:
            target[:, 0, 0] += distances
        first_sample = len(samples)
        t0 = backend.time_s
        result = backend.fly_slot(
            target, active, observer=observe, observer_period_s=OBSERVER_PERIOD_S
        )
        speed_profile = np.vstack([previous_speed, *samples[first_sample:]])
        times = np.array([t0, *sample_times[first_sample:]])
        eq4_on_profile = np.trapezoid(propulsion_power_w(speed_profile, power), times, axis=0)
        previous_speed = speed_profile[-1]
        position = result.position_m[:, 0, :2]
        flown = np.linalg.norm(position - previous_position, axis=1)
        previous_position = position
        if slot < settings.warmup_slots:
            continue
        extras = result.extras
        energy = result.energy_j[:, 0]
        for b in range(n):
            rows.append(
                {
                    "variant": variant.name,
                    "speed_mps": float(speed_mps),
                    "max_accel_mps2": float(accel_mps2),
                    "distance_m": float(distances[b]),
                    "slot": slot - settings.warmup_slots,
                    "energy_j": float(energy[b]),
                    "kinematic_j": float(kinematic[b]),
                    "flight_energy_j": float(result.energy_flight_j[b, 0]),
                    "hover_energy_j": float(result.energy_hover_j[b, 0]),
                    "profile_j": float(extras["energy_profile_j"][b, 0]),
                    "induced_j": float(extras["energy_induced_j"][b, 0]),
                    "axial_j": float(extras["energy_axial_j"][b, 0]),
                    "unclamped_j": float(extras["energy_unclamped_j"][b, 0]),
                    "drag_work_j": float(extras["energy_drag_j"][b, 0]),
                    "kinematic_profile_j": float(kin_profile[b]),
                    "kinematic_induced_j": float(kin_induced[b]),
                    "kinematic_parasite_j": float(parasite_k[b]),
                    "eq4_on_measured_profile_j": float(eq4_on_profile[b]),
                    "reference_flight_time_s": float(result.flight_time_s[b, 0]),
                    "kinematic_flight_time_s": float(min(distances[b] / speed_mps, tau)),
                    "distance_flown_m": float(flown[b]),
                    "waypoint_reached": int(extras["waypoint_reached"][b, 0] > 0.5),
                    "tracking_error_m": float(extras["tracking_error_m"][b, 0]),
                    "peak_tilt_deg": float(extras["peak_tilt_deg"][b, 0]),
                    "peak_power_w": float(extras["peak_power_w"][b, 0]),
                    "saturation_time_s": float(extras["saturation_time_s"][b, 0]),
                    "vortex_ring_time_s": float(extras["vortex_ring_time_s"][b, 0]),
                }
            )
    backend.close()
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
    import time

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
