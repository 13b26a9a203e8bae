"""Settings of one energy-validation run (E1-E5) and the physics variants of E3 and E5."""

from __future__ import annotations

from dataclasses import dataclass, replace

from maup_mj.controllers.gains import ControllerGains, PositionGains, VelocityGains
from maup_mj.momentum_rotor import ROTOR_SPEED_MODES
from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.params import CONTROL_HZ, MAX_ACCEL_MPS2, MAUPConfig, PowerParams, power_params
from maup_mj.validation.ladder import flight_backend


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
    sensitivity_accel_mps2: float = MAX_ACCEL_MPS2
    sensitivity_names: tuple[str, ...] | None = None
    holdout_speeds_mps: tuple[float, ...] = (15.0, 25.0)
    slot_s: float = 4.0
    control_hz: float = CONTROL_HZ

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


def leg_backend(
    settings: ValidationSettings,
    speed_mps: float,
    accel_mps2: float,
    waypoint_mode: str,
    n_worlds: int = 1,
) -> MujocoBackend:
    """A backend for straight legs at V with the run's power set, rotor and control rate.

    Args:
        settings: Run settings (power set, rotor speed mode, control rate).
        speed_mps: Cruise speed V [m/s].
        accel_mps2: a_max of the reference [m/s^2].
        waypoint_mode: ``"stop"`` or ``"through"``.
        n_worlds: Number of worlds B.
    """
    return flight_backend(
        speed_mps,
        waypoint_mode,
        n_worlds,
        config=settings.config(max(speed_mps, 1.0)),
        control_hz=settings.control_hz,
        max_accel_mps2=accel_mps2,
        rotor_speed_mode=settings.rotor_speed_mode,
    )
