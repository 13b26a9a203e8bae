"""Physical and scenario parameters: the one source of truth (SI units throughout).

Everything the energy models, the environments and the physics stack need that is *not* a
property of the MuJoCo vehicle model lives here, in frozen, validated dataclasses. Vehicle
properties (mass, inertia, rotor geometry, thrust limits, motor lag) live in
``assets/quadrotor.xml`` and are read from the compiled model by
:mod:`maup_mj.vehicle`; tests check that both sources agree.

Two named power-parameter sets are shipped (see docs/paper-model.md):

* ``"paper"`` -- Table I of the MAUP paper as published (P0 = 158.76 W). Default; use it to
  reproduce the paper's figures.
* ``"zeng"`` -- P0 recomputed with the rotor disc area included (79.86 W), consistent with the
  rotor geometry of Zeng, Xu & Zhang (2019), the source of eq. 4.
"""

from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Literal, get_args

STANDARD_GRAVITY = 9.80665
"""Standard acceleration of gravity g_n [m/s^2], exact by definition (3rd CGPM, 1901; ISO
80000-3). Used only to derive the nominal vehicle mass from the 20 N weight of Table I;
simulations take gravity from the compiled MuJoCo model, whose ``<option gravity>`` states
the same value (tied by tests/test_assets.py)."""
SPEED_OF_LIGHT_MPS = 299_792_458.0
"""Speed of light in vacuum c [m/s], exact by the SI definition of the metre (17th CGPM, 1983)."""
SEA_LEVEL_AIR_DENSITY_KGPM3 = 1.225
"""Air density rho [kg/m^3] of the ICAO standard atmosphere at sea level (ICAO Doc 7488,
Manual of the ICAO Standard Atmosphere); Table I of the paper uses the same value. The
power sets' default and the density the bemt rotor table is solved at."""

ROTOR_MODELS: tuple[str, ...] = ("bemt", "momentum-fixed-pitch", "momentum-constant-speed")
"""Rotor models of the MuJoCo backend (docs/physics.md): ``bemt``, the vehicle's fixed-pitch
propeller by blade-element momentum theory on a brushless motor and ESC (forces from the
inflow each hub sees, electrical power); and the two momentum-theory reference modes, thrust
from the actuators with power from eq. 4's terms, rotor speed held at its hover value (eq. 4's
assumption) or following thrust as on a fixed-pitch propeller."""

DEFAULT_ROTOR_MODEL = "bemt"
"""Rotor model of the MuJoCo backend unless one is given."""

WAYPOINT_MODES: tuple[str, ...] = ("stop", "through")
"""How the MuJoCo backend's waypoint governor flies a slot's hop (see
:mod:`maup_mj.controllers.governor`): ``stop`` on the waypoint (the paper's "fly, then hover")
or fly ``through`` it at cruise speed and continue from that state."""

DEFAULT_WAYPOINT_MODE = "stop"
"""Waypoint mode of the MuJoCo backend unless one is given."""

BoundaryRule = Literal["terminate", "hover"]
BOUNDARY_RULES: tuple[str, ...] = get_args(BoundaryRule)
"""Values of :attr:`ScenarioParams.boundary` (and of ``--boundary``)."""


def _check_range(
    owner: str,
    name: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
) -> None:
    """Raise ValueError naming ``owner.name``, its value and the valid range."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be a finite number, got {value!r}")
    bad_low = low is not None and (value <= low if low_open else value < low)
    bad_high = high is not None and value > high
    if bad_low or bad_high:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        bracket = "(" if low_open else "["
        raise ValueError(
            f"{owner}.{name} = {value!r} is outside the valid range {bracket}{lo}, {hi}]"
        )


POWER_UPPER_BOUNDS: dict[str, float] = {
    "blade_profile_power_w": 1e8,
    "induced_power_w": 1e8,
    "mean_induced_velocity_mps": 100.0,
    "fuselage_drag_ratio": 10.0,
    "air_density_kgpm3": 2.0,
    "rotor_disc_area_m2": 1e3,
    "tip_speed_mps": 343.0,
    "weight_n": 1e6,
}
"""Upper bounds of :class:`PowerParams` fields, with their reasons (orders of magnitude that
no rotorcraft reaches, not model inputs; the helicopter figures are the Mil Mi-26's commonly
quoted specifications, rounded): powers 100 MW (the
largest helicopter, the Mi-26, installs about 17 MW); induced velocity 100 m/s (about 17 m/s
at that helicopter's disc loading); fuselage drag ratio d0 10 (Table I and Zeng 2019 use 0.6);
air density 2 kg/m^3 (1.225 at sea level, about 1.66 in air at -60 degC); disc area
1,000 m^2 (Mi-26: 804 m^2); tip speed 343 m/s (the speed of sound at 20 degC: rotor tips
stay subsonic); weight 1 MN (Mi-26 maximum take-off: 0.55 MN). They keep eq. 4 and the slot
energies finite for every accepted input."""

MAX_SLOT_S = 600.0
"""Longest slot tau [s]: 10 minutes, an input bound rather than a model input (of the order of
half the endurance of a small multirotor, so a slot beyond it is not a slot of this
problem), and the MuJoCo backend flies a
slot in one compiled call that SIGINT cannot interrupt (with 1e6 s it ran over 10 minutes)."""
MAX_AREA_SIDE_M = 100_000.0
"""Largest area side S [m]: 100 km, where the default link of :class:`CommParams` (2.4 GHz,
0.1 W, free space) is received 20 dB below the noise, and single-precision positions (as
rendered) are resolved only to about 1 cm."""
MAX_UAVS = 1_000
"""Most UAVs M per world [-]: 50 times the largest swarm the project flies (20, in the
tests). Observations, the critics' inputs and the kinematic backend's pairwise terms grow
as M^2 (an evaluation of M = 4,000 needs about 1.3 GB, M = 100,000 runs out of memory)."""
MAX_ALTITUDE_M = 10_000.0
"""Highest flight altitude H [m]: the air density is a sea-level constant in eq. 4, which
is off by a factor of three at 10 km."""


@dataclass(frozen=True)
class PowerParams:
    """Rotary-wing propulsion power parameters of eq. 4 (Table I of the paper).

    Attributes:
        name: Name of the parameter set ("paper", "zeng" or a custom label).
        blade_profile_power_w: P0, blade profile power in hover [W].
        induced_power_w: Pi, induced power in hover [W].
        mean_induced_velocity_mps: v0, mean rotor induced velocity in hover [m/s].
        fuselage_drag_ratio: d0, fuselage drag ratio [-].
        rotor_solidity: s, rotor solidity [-].
        air_density_kgpm3: rho, air density [kg/m^3].
        rotor_disc_area_m2: A, total rotor disc area of all rotors [m^2].
        tip_speed_mps: U_tip, rotor blade tip speed in hover [m/s].
        induced_power_factor: kappa = 1 + k, incremental correction factor to induced power
            [-]; 1.1 makes the per-rotor model reproduce Pi in hover.
        weight_n: Vehicle weight W the set was derived for [N] (Table I implies 20 N).
    """

    name: str = "paper"
    blade_profile_power_w: float = 158.76
    induced_power_w: float = 88.63
    mean_induced_velocity_mps: float = 4.03
    fuselage_drag_ratio: float = 0.6
    rotor_solidity: float = 0.05
    air_density_kgpm3: float = SEA_LEVEL_AIR_DENSITY_KGPM3
    rotor_disc_area_m2: float = 0.503
    tip_speed_mps: float = 120.0
    induced_power_factor: float = 1.1
    weight_n: float = 20.0

    def __post_init__(self) -> None:
        owner = "PowerParams"
        for name in (
            "blade_profile_power_w",
            "induced_power_w",
            "mean_induced_velocity_mps",
            "air_density_kgpm3",
            "rotor_disc_area_m2",
            "tip_speed_mps",
            "weight_n",
        ):
            _check_range(owner, name, getattr(self, name), 0.0, None, low_open=True)
        _check_range(owner, "fuselage_drag_ratio", self.fuselage_drag_ratio, 0.0, None)
        # Upper bounds: any rotorcraft lies far inside them, and energies stay finite.
        for name, high in POWER_UPPER_BOUNDS.items():
            open_low = name != "fuselage_drag_ratio"
            _check_range(owner, name, getattr(self, name), 0.0, high, low_open=open_low)
        _check_range(owner, "rotor_solidity", self.rotor_solidity, 0.0, 1.0, low_open=True)
        _check_range(owner, "induced_power_factor", self.induced_power_factor, 1.0, 2.0)

    @property
    def hover_power_w(self) -> float:
        """P(0) = P0 + Pi [W]."""
        return self.blade_profile_power_w + self.induced_power_w

    @property
    def flat_plate_area_m2(self) -> float:
        """Fuselage equivalent flat-plate area S_FP = d0 s A [m^2]."""
        return self.fuselage_drag_ratio * self.rotor_solidity * self.rotor_disc_area_m2

    @property
    def vehicle_mass_kg(self) -> float:
        """Nominal vehicle mass W / g0 [kg]."""
        return self.weight_n / STANDARD_GRAVITY


PAPER_POWER = PowerParams()
ZENG_POWER = PowerParams(name="zeng", blade_profile_power_w=79.86)
POWER_SETS: dict[str, PowerParams] = {power.name: power for power in (PAPER_POWER, ZENG_POWER)}
"""The shipped power-parameter sets by name."""


FITTED_POWER_FILE = Path(__file__).resolve().parent / "data" / "power_fitted.json"
"""Eq. 4 fitted to the bemt vehicle's level flights, written by
``maup-mj validate-energy --fit-params`` (the file records how it was made)."""

FITTED_POWER_SET = "fitted"
"""Name of the power set read from :data:`FITTED_POWER_FILE`."""

POWER_SET_NAMES: tuple[str, ...] = (*POWER_SETS, FITTED_POWER_SET)
"""Names accepted by :func:`power_params` (and by ``--params``)."""


def load_fitted_power(path: Path = FITTED_POWER_FILE) -> PowerParams:
    """The ``fitted`` parameter set (eq. 4 fitted to the bemt vehicle's level flights).

    Raises:
        ValueError: If the file is missing or malformed (it names the command that makes it).
    """
    try:
        stored = json.loads(Path(path).read_text())
        return PowerParams(**stored["params"])
    except (OSError, KeyError, TypeError, json.JSONDecodeError) as error:
        raise ValueError(
            f"the 'fitted' power set needs {path} ({error}); make it with "
            "`maup-mj validate-energy --fit-params` (--overwrite to replace a damaged one)"
        ) from None


def power_params(name: str) -> PowerParams:
    """Return a named power-parameter set ("paper", "zeng" or "fitted").

    Raises:
        ValueError: if ``name`` is not a known set (or the fitted file is missing).
    """
    if name == FITTED_POWER_SET:
        return load_fitted_power()
    try:
        return POWER_SETS[name]
    except KeyError:
        raise ValueError(
            f"unknown power parameter set {name!r}; expected one of {list(POWER_SET_NAMES)}"
        ) from None


@dataclass(frozen=True)
class PhysicsParams:
    """Settings of the MuJoCo backend's slot loop, read from here by every module.

    Attributes:
        control_hz: Rate of the controller and waypoint governor [Hz] (a 4 ms control
            period: two 2 ms physics steps of ``assets/quadrotor.xml``).
        max_accel_mps2: Acceleration bound a_max of the waypoint governor [m/s^2] (about 1 g:
            the tilt the cascade allows with thrust to spare; docs/physics.md).
        waypoint_tolerance_m: A waypoint counts as reached when the drone ends the slot
            within this distance [m].
        induced_newton_steps: Newton steps per power sample of the momentum rotor models,
            warm-started from the previous sample's induced velocity. The hub inflow changes
            little in one control period, so one quadratically converging step tracks the
            root: over a 40 m hop the slot energy differs from 8 steps by 3e-6 relative
            (tests/test_mujoco_backend.py checks it against a cold 50-step solve).
    """

    control_hz: float = 250.0
    max_accel_mps2: float = 10.0
    waypoint_tolerance_m: float = 0.5
    induced_newton_steps: int = 1

    def __post_init__(self) -> None:
        owner = "PhysicsParams"
        for name in ("control_hz", "max_accel_mps2", "waypoint_tolerance_m"):
            _check_range(owner, name, getattr(self, name), 0.0, None, low_open=True)
        steps = self.induced_newton_steps
        if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= 50:
            raise ValueError(
                f"PhysicsParams.induced_newton_steps must be an int in [1, 50], got {steps!r}"
            )


PHYSICS = PhysicsParams()
"""The MuJoCo backend's slot-loop settings."""
CONTROL_HZ = PHYSICS.control_hz
""":attr:`PhysicsParams.control_hz` of :data:`PHYSICS` [Hz]."""
MAX_ACCEL_MPS2 = PHYSICS.max_accel_mps2
""":attr:`PhysicsParams.max_accel_mps2` of :data:`PHYSICS` [m/s^2]."""


@dataclass(frozen=True)
class CommParams:
    """Line-of-sight air-to-ground link of eqs. 1-3. The paper gives no values; the defaults
    are design choices for a 2.4 GHz telemetry/video link: the 2.4 GHz ISM band; 0.1 W
    (20 dBm), the EIRP limit of wideband transmitters in that band in Europe (ETSI EN 300 328)
    with a unity antenna gain; 1 MHz of bandwidth; a noise power of -100 dBm, i.e. the thermal
    noise kTB of 1 MHz at 290 K (-114 dBm) plus 14 dB of receiver noise figure and margin.

    Attributes:
        carrier_frequency_hz: Carrier frequency f [Hz]; wavelength lambda = c / f.
        tx_power_w: UAV transmit power P_t [W].
        antenna_gain: Combined transmit/receive antenna gain G [-] (linear).
        bandwidth_hz: Channel bandwidth b [Hz].
        noise_power_dbm: Receiver noise power [dBm].
    """

    carrier_frequency_hz: float = 2.4e9
    tx_power_w: float = 0.1
    antenna_gain: float = 1.0
    bandwidth_hz: float = 1.0e6
    noise_power_dbm: float = -100.0

    def __post_init__(self) -> None:
        owner = "CommParams"
        for name in ("carrier_frequency_hz", "tx_power_w", "antenna_gain", "bandwidth_hz"):
            _check_range(owner, name, getattr(self, name), 0.0, None, low_open=True)
        _check_range(owner, "noise_power_dbm", self.noise_power_dbm, -250.0, 100.0)

    @property
    def wavelength_m(self) -> float:
        """Carrier wavelength lambda = c / f [m]."""
        return SPEED_OF_LIGHT_MPS / self.carrier_frequency_hz

    @property
    def noise_power_w(self) -> float:
        """Receiver noise power [W]."""
        return 10.0 ** (self.noise_power_dbm / 10.0) * 1e-3


@dataclass(frozen=True)
class ScenarioParams:
    """The monitoring scenario of the paper (Sec. III and V).

    Attributes:
        area_side_m: Side S of the square monitored area [m]; the area is [0, S] x [0, S].
        n_uavs: Number of UAVs M [-], at most :data:`MAX_UAVS`.
        altitude_m: Fixed flight altitude H [m].
        n_slots: Episode length T in slots [-].
        slot_s: Slot duration tau [s].
        max_distance_m: Maximum flight distance per slot d_max [m].
        speed_mps: Flight speed V [m/s].
        base_station_xy_m: Ground base-station position [m]; ``None`` puts it at the area
            centre.
        out_of_area_penalty: P1 of eq. 13, reward for leaving the area (negative, in the
            scaled reward units of :class:`RewardParams`).
        boundary: "terminate" (the paper's training rule: penalty P1 and that UAV's episode
            ends) or "hover" (the paper's Random-baseline rule: a move that would leave the
            area is replaced by hovering).
        start_margin_m: Initial positions are drawn uniformly in
            [margin, S - margin]^2 [m].
    """

    area_side_m: float = 400.0
    n_uavs: int = 2
    altitude_m: float = 50.0
    n_slots: int = 200
    slot_s: float = 4.0
    max_distance_m: float = 40.0
    speed_mps: float = 20.0
    base_station_xy_m: tuple[float, float] | None = None
    out_of_area_penalty: float = -10.0
    boundary: BoundaryRule = "terminate"
    start_margin_m: float = 40.0

    def __post_init__(self) -> None:
        owner = "ScenarioParams"
        _check_range(owner, "area_side_m", self.area_side_m, 0.0, MAX_AREA_SIDE_M, low_open=True)
        for name in ("n_uavs", "n_slots"):  # NumPy integers (np.int64(3)) become int
            value = getattr(self, name)
            if isinstance(value, numbers.Integral) and not isinstance(value, bool | int):
                object.__setattr__(self, name, int(value))
        if not isinstance(self.n_uavs, int) or isinstance(self.n_uavs, bool) or self.n_uavs < 1:
            raise ValueError(f"{owner}.n_uavs = {self.n_uavs!r} must be an integer >= 1")
        if self.n_uavs > MAX_UAVS:
            raise ValueError(
                f"{owner}.n_uavs = {self.n_uavs!r} exceeds the limit of {MAX_UAVS:,} UAVs per "
                "world (memory grows as the square of the number of UAVs)"
            )
        if not isinstance(self.n_slots, int) or isinstance(self.n_slots, bool) or self.n_slots < 1:
            raise ValueError(f"{owner}.n_slots = {self.n_slots!r} must be an integer >= 1")
        _check_range(owner, "altitude_m", self.altitude_m, 0.0, MAX_ALTITUDE_M, low_open=True)
        _check_range(owner, "slot_s", self.slot_s, 0.0, MAX_SLOT_S, low_open=True)
        _check_range(owner, "max_distance_m", self.max_distance_m, 0.0, self.area_side_m)
        _check_range(owner, "speed_mps", self.speed_mps, 0.0, 100.0, low_open=True)
        _check_range(owner, "out_of_area_penalty", self.out_of_area_penalty, None, 0.0)
        _check_range(owner, "start_margin_m", self.start_margin_m, 0.0, self.area_side_m / 2)
        if self.boundary not in BOUNDARY_RULES:
            expected = " or ".join(repr(rule) for rule in BOUNDARY_RULES)
            raise ValueError(f"{owner}.boundary = {self.boundary!r}; expected {expected}")
        if self.base_station_xy_m is not None:
            if len(self.base_station_xy_m) != 2:
                raise ValueError(
                    f"{owner}.base_station_xy_m = {self.base_station_xy_m!r} must be (x, y) in m"
                )
            for coordinate in self.base_station_xy_m:
                _check_range(owner, "base_station_xy_m", float(coordinate), 0.0, self.area_side_m)

    @property
    def base_station(self) -> tuple[float, float]:
        """Base-station ground position (x, y) [m]."""
        if self.base_station_xy_m is None:
            return (self.area_side_m / 2.0, self.area_side_m / 2.0)
        return (float(self.base_station_xy_m[0]), float(self.base_station_xy_m[1]))

    @property
    def episode_s(self) -> float:
        """Episode duration T tau [s]."""
        return self.n_slots * self.slot_s


@dataclass(frozen=True)
class RewardParams:
    """Scaling of eq. 13's reward r = 1 / E_j(t).

    The scaled energy reward is ``reference_energy_j / E_j(t)``: a positive constant times
    1/E, so the ordering of rewards is exactly the paper's. ``reference_energy_j = None``
    uses eq. 4's hover slot energy P(0) tau of the scenario's power set, so that a UAV
    hovering on the kinematic backend earns 1.0 per slot (on MuJoCo a hover earns
    P(0) tau over the measured hover energy: about 1.66 on the default bemt vehicle);
    ``1.0`` gives the paper's unscaled 1/E.

    Attributes:
        reference_energy_j: Energy that maps to a reward of 1.0 [J], or None (hover slot).
    """

    reference_energy_j: float | None = None

    def __post_init__(self) -> None:
        if self.reference_energy_j is not None:
            _check_range(
                "RewardParams",
                "reference_energy_j",
                self.reference_energy_j,
                0.0,
                None,
                low_open=True,
            )


CONFIG_PARTS: dict[str, type] = {
    "scenario": ScenarioParams,
    "power": PowerParams,
    "comm": CommParams,
    "reward": RewardParams,
}
"""The fields of :class:`MAUPConfig` and the class each must be."""


@dataclass(frozen=True)
class MAUPConfig:
    """Everything that defines one MAUP problem instance."""

    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    power: PowerParams = PAPER_POWER
    comm: CommParams = field(default_factory=CommParams)
    reward: RewardParams = field(default_factory=RewardParams)

    def __post_init__(self) -> None:
        for name, expected in CONFIG_PARTS.items():
            value = getattr(self, name)
            if not isinstance(value, expected):
                raise TypeError(
                    f"MAUPConfig.{name} must be a {expected.__name__}, got "
                    f"{type(value).__name__} {value!r} (e.g. {name}={expected.__name__}(...))"
                )

    def with_scenario(self, **changes: object) -> MAUPConfig:
        """Return a copy with scenario fields replaced (validated)."""
        valid = {f.name for f in fields(ScenarioParams)}
        unknown = sorted(set(changes) - valid)
        if unknown:
            raise ValueError(
                f"unknown scenario field(s) {unknown}; expected some of {sorted(valid)}"
            )
        return replace(self, scenario=replace(self.scenario, **changes))

    def fuselage_drag_coefficient_kgpm(self, rotor_model: str) -> float:
        """0.5 rho S_FP of the simulated drone's fuselage drag F = -c |v| v [kg/m].

        The momentum rotor models fly eq. 4's vehicle, so their drag is the power set's (eq.
        4's parasite term is this drag's power). The blade-element vehicle ("bemt") is one
        airframe whatever power set the energy model is given: its drag is Table I's
        S_FP = d0 s A (:data:`PAPER_POWER`). The ``fitted`` set's d0 is a parameter of eq. 4's
        fit to that vehicle's flights, not a drag; flying with it would change the vehicle.
        """
        source = PAPER_POWER if rotor_model == "bemt" else self.power
        return 0.5 * source.air_density_kgpm3 * source.flat_plate_area_m2
