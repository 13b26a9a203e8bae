"""The energy-validation ladder: every experiment on every rotor model, through the one slot loop.

Each rung flies the MuJoCo backend (:class:`~maup_mj.mujoco_backend.MujocoBackend`, the fused
slot loop) and compares the measured slot energy with the paper's kinematic prediction (eq. 5
with eq. 4's P(V)), for each rotor model of :data:`maup_mj.params.ROTOR_MODELS`:

* hover (one slot);
* steady level flight from 0 to 30 m/s (``through`` waypoints on a straight line, one slot of
  V tau per slot, power averaged over the last slots);
* rest-to-rest hops d = 10-40 m at V = 10, 15, 20 m/s (``stop`` mode, from hover);
* 90 and 180 degree direction changes between consecutive 40 m slots, in both waypoint modes;
* random slots (uniform direction and distance, ``stop`` mode).

The kinematic prediction uses eq. 4 with the paper's Table I for the momentum models (for which
hover and level flight agree by construction: they use eq. 4's own P0, kappa and A) and with
the ``fitted`` parameter set for the blade-element rotor (eq. 4 fitted to that rotor's own
level flights, :func:`fit_power_params`), so that its hop and turn ratios measure eq. 5's
transient error and not eq. 4's steady-state error, which the level-flight rung shows. Energy is
the electrical energy for the bemt rotor (shaft energy is reported beside it) and the shaft
energy of the momentum models, which have no motor.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from maup_mj.bemt import hover_point
from maup_mj.energy import propulsion_power_w, slot_energy_j
from maup_mj.params import (
    DEFAULT_ROTOR_MODEL,
    PAPER_POWER,
    ROTOR_MODELS,
    WAYPOINT_MODES,
    MAUPConfig,
    PowerParams,
)
from maup_mj.propeller import load_propeller
from maup_mj.propulsion import Propulsion
from maup_mj.validation.rotor_checks import KIND_CODE, dynbem_check, measured_coefficient_check

if TYPE_CHECKING:
    from maup_mj.backend import SlotResult
    from maup_mj.mujoco_backend import MujocoBackend

LEVEL_SPEEDS_QUICK_MPS = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
LEVEL_SPEEDS_FULL_MPS = tuple(np.arange(0.0, 30.01, 2.5).tolist())
HOP_SPEEDS_MPS = (10.0, 15.0, 20.0)
HOP_DISTANCES_QUICK_M = (40.0,)
HOP_DISTANCES_FULL_M = (10.0, 20.0, 30.0, 40.0)
TURN_ANGLES_DEG = (90.0, 180.0)
LEVEL_FLIGHT_SLOTS = 5
"""Slots per level flight; the power is averaged over the last :data:`LEVEL_AVERAGE_SLOTS`."""
LEVEL_AVERAGE_SLOTS = 2
START_XY_M = (100.0, 200.0)
"""Where every leg starts (x, y) [m]."""
LEG_AREA_SIDE_M = 5000.0
"""Area side of the leg scenarios [m]: holds a 30 m/s leg of 2.5 min from :data:`START_XY_M`."""


@dataclass(frozen=True)
class LadderSettings:
    """What the ladder flies.

    Attributes:
        rotor_models: Rotor models to fly.
        level_speeds_mps: Speeds of the level-flight rung [m/s].
        hop_distances_m: Hop distances [m] (at each of :data:`HOP_SPEEDS_MPS`).
        turn_speed_mps: Speed of the direction-change rung [m/s].
        random_slots: Random slots per model (0 skips the rung).
        seed: Seed of the random slots.
    """

    rotor_models: tuple[str, ...] = ROTOR_MODELS
    level_speeds_mps: tuple[float, ...] = LEVEL_SPEEDS_FULL_MPS
    hop_distances_m: tuple[float, ...] = HOP_DISTANCES_FULL_M
    turn_speed_mps: float = 15.0
    random_slots: int = 20
    seed: int = 0

    @classmethod
    def quick(cls) -> LadderSettings:
        """The reduced ladder of ``validate-energy --quick``."""
        return cls(
            level_speeds_mps=LEVEL_SPEEDS_QUICK_MPS,
            hop_distances_m=HOP_DISTANCES_QUICK_M,
            random_slots=6,
        )


def flight_backend(
    speed_mps: float,
    waypoint_mode: str,
    n_worlds: int = 1,
    *,
    config: MAUPConfig | None = None,
    **options: Any,
) -> MujocoBackend:
    """A backend of ``n_worlds`` one-UAV worlds for straight legs flown from :data:`START_XY_M`.

    Args:
        speed_mps: Cruise speed V [m/s] (the scenario gets max(V, 1 m/s): V = 0 is hover).
        waypoint_mode: ``"stop"`` or ``"through"``.
        n_worlds: Number of worlds B.
        config: Problem instance to start from (default :class:`MAUPConfig`); its scenario
            gets one UAV, the speed, an area of :data:`LEG_AREA_SIDE_M` and a per-slot distance
            of at least V tau, so that a leg of level-flight slots fits.
        **options: Further :class:`MujocoBackend` arguments (rotor model, control rate, a_max,
            gains, wind).
    """
    # deferred: imports mujoco
    from maup_mj.mujoco_backend import MujocoBackend

    base = MAUPConfig() if config is None else config
    speed = max(speed_mps, 1.0)
    scenario = base.scenario
    leg = base.with_scenario(
        n_uavs=1,
        speed_mps=speed,
        area_side_m=max(scenario.area_side_m, LEG_AREA_SIDE_M),
        max_distance_m=max(scenario.max_distance_m, speed * scenario.slot_s),
    )
    return MujocoBackend(leg, n_worlds, waypoint_mode=waypoint_mode, **options)


def fly_offsets(
    backend: MujocoBackend,
    offsets_xy_m: Iterable[np.ndarray],
    fly_slot: Callable[[np.ndarray, np.ndarray], SlotResult] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Fly one slot per offset (B, 2) [m] from where each drone is; per-slot records (B,)
    (energy, shaft energy, distance flown [m], waypoint reached, tracking error, tilt).

    The backend is reset to :data:`START_XY_M` first and closed at the end.

    Args:
        backend: The backend (see :func:`flight_backend`).
        offsets_xy_m: Waypoint offset of every world, one (B, 2) array per slot [m].
        fly_slot: What flies a slot, ``(target_xy_m, active) -> SlotResult`` (default
            ``backend.fly_slot``; e.g. a :class:`~maup_mj.validation.flight.TraceRecorder`'s).
    """
    fly_slot = backend.fly_slot if fly_slot is None else fly_slot
    position = backend.reset(np.tile(np.array(START_XY_M), (backend.n_worlds, 1, 1)))
    records = []
    for offset in offsets_xy_m:
        target = position[..., :2] + np.asarray(offset, dtype=np.float64)[:, None, :]
        result = fly_slot(target, np.ones((backend.n_worlds, 1), dtype=bool))
        flown = result.position_m[:, 0, :2] - position[:, 0, :2]
        records.append(
            {
                "energy_j": result.energy_j[:, 0],
                "flown_m": np.hypot(flown[:, 0], flown[:, 1]),
                "shaft_j": result.extras["energy_shaft_j"][:, 0],
                "reached": result.extras["waypoint_reached"][:, 0],
                "max_tracking_m": result.extras["max_tracking_error_m"][:, 0],
                "peak_tilt_deg": result.extras["peak_tilt_deg"][:, 0],
            }
        )
        position = result.position_m
    backend.close()
    return records


def level_flight_offsets(
    speed_mps: float, slot_s: float, max_accel_mps2: float, slots: int
) -> list[np.ndarray]:
    """Waypoint offsets (1, 2) [m] along x of ``slots`` slots of level flight at V from rest.

    Slot k's waypoint is where a reference that speeds up from rest at a_max to V and then
    cruises is at the end of slot k, so the ``through``-mode reference keeps that schedule and
    flies V tau per slot once it is at V (no catch-up above V).
    """
    ramp_s = speed_mps / max_accel_mps2

    def along_m(t_s: float) -> float:
        if t_s <= ramp_s:
            return 0.5 * max_accel_mps2 * t_s * t_s
        return speed_mps * t_s - 0.5 * speed_mps * ramp_s

    ends = [along_m(k * slot_s) for k in range(slots + 1)]
    return [np.array([[b - a, 0.0]]) for a, b in itertools.pairwise(ends)]


def level_flight_power_w(rotor_model: str, speeds_mps: Iterable[float]) -> list[dict[str, float]]:
    """Steady level-flight power of ``rotor_model`` at each speed [W] (one row per speed)."""
    rows = []
    for speed in speeds_mps:
        backend = flight_backend(speed, "through", rotor_model=rotor_model)
        tau = backend.config.scenario.slot_s
        offsets = level_flight_offsets(speed, tau, backend.max_accel_mps2, LEVEL_FLIGHT_SLOTS)
        records = fly_offsets(backend, offsets)
        last = records[-LEVEL_AVERAGE_SLOTS:]
        rows.append(
            {
                "speed_mps": float(speed),
                "power_w": float(np.mean([r["energy_j"][0] for r in last]) / tau),
                "shaft_power_w": float(np.mean([r["shaft_j"][0] for r in last]) / tau),
                "peak_tilt_deg": float(max(r["peak_tilt_deg"][0] for r in last)),
                # What the vehicle really flew: below the commanded V where the velocity
                # loop cannot hold it (docs/physics.md, "Known limits").
                "flown_speed_mps": float(np.mean([r["flown_m"][0] for r in last]) / tau),
            }
        )
    return rows


def fit_power_params(level_rows: list[dict[str, float]], tip_speed_mps: float) -> PowerParams:
    """Eq. 4's P0, Pi, v0 and d0 fitted to measured level-flight powers (least squares).

    Each power is paired with the speed the vehicle really flew (``flown_speed_mps``), which
    falls short of the commanded one in fast flight with the bemt rotor (docs/physics.md,
    "Known limits"). s, A and rho stay the paper's (so d0 is comparable with Table I's 0.6),
    U_tip is the vehicle's hover tip speed, the weight 20 N.

    Args:
        level_rows: Rows of :func:`level_flight_power_w` (``flown_speed_mps``, ``power_w``).
        tip_speed_mps: Hover blade tip speed of the rotor [m/s].
    """
    from scipy.optimize import least_squares

    speeds = np.array([row["flown_speed_mps"] for row in level_rows])
    powers = np.array([row["power_w"] for row in level_rows])
    base = replace(PAPER_POWER, name="fitted", tip_speed_mps=float(tip_speed_mps))

    def model(x: np.ndarray) -> PowerParams:
        return replace(
            base,
            blade_profile_power_w=float(x[0]),
            induced_power_w=float(x[1]),
            mean_induced_velocity_mps=float(x[2]),
            fuselage_drag_ratio=float(x[3]),
        )

    def residual(x: np.ndarray) -> np.ndarray:
        params = model(x)
        return np.array([propulsion_power_w(v, params) for v in speeds]) - powers

    hover = float(powers[np.argmin(speeds)])
    start = np.array([0.6 * hover, 0.4 * hover, 4.0, 0.6])
    fit = least_squares(
        residual, start, bounds=([1.0, 1.0, 0.5, 0.0], [2000.0, 2000.0, 30.0, 50.0])
    )
    return model(fit.x)


def _eq5(distance_m: float, speed_mps: float, slot_s: float, power: PowerParams) -> float:
    flight, hover = slot_energy_j(np.array(distance_m), speed_mps, slot_s, power)
    return float(flight + hover)


def _kinematic_params(rotor_model: str, fitted: PowerParams | None) -> PowerParams:
    return fitted if rotor_model == "bemt" and fitted is not None else PAPER_POWER


def hop_ratios(
    rotor_model: str, distances_m: Iterable[float], power: PowerParams
) -> list[dict[str, float]]:
    """Rest-to-rest hops at :data:`HOP_SPEEDS_MPS`: measured over eq. 5 energy (one row each)."""
    rows = []
    distances = list(distances_m)
    for speed in HOP_SPEEDS_MPS:
        backend = flight_backend(speed, "stop", len(distances), rotor_model=rotor_model)
        offsets = np.array([[d, 0.0] for d in distances])
        (record,) = fly_offsets(backend, [offsets])
        tau = backend.config.scenario.slot_s
        for k, d in enumerate(distances):
            predicted = _eq5(d, speed, tau, power)
            rows.append(
                {
                    "speed_mps": speed,
                    "distance_m": d,
                    "energy_j": float(record["energy_j"][k]),
                    "shaft_j": float(record["shaft_j"][k]),
                    "kinematic_j": predicted,
                    "ratio": float(record["energy_j"][k]) / predicted,
                    "reached": float(record["reached"][k]),
                    "max_tracking_m": float(record["max_tracking_m"][k]),
                }
            )
    return rows


def turn_ratios(rotor_model: str, speed_mps: float, power: PowerParams) -> list[dict[str, Any]]:
    """Two 40 m slots with a 90 or 180 degree turn between them, both waypoint modes.

    The ratio is the second slot's energy over its eq. 5 energy.
    """
    rows = []
    for mode in WAYPOINT_MODES:
        angles = [math.radians(a) for a in TURN_ANGLES_DEG]
        backend = flight_backend(speed_mps, mode, len(angles), rotor_model=rotor_model)
        first = np.array([[40.0, 0.0]] * len(angles))
        second = np.array([[40.0 * math.cos(a), 40.0 * math.sin(a)] for a in angles])
        _, record = fly_offsets(backend, [first, second])
        predicted = _eq5(40.0, speed_mps, backend.config.scenario.slot_s, power)
        for k, angle in enumerate(TURN_ANGLES_DEG):
            rows.append(
                {
                    "waypoint_mode": mode,
                    "turn_deg": angle,
                    "speed_mps": speed_mps,
                    "energy_j": float(record["energy_j"][k]),
                    "kinematic_j": predicted,
                    "ratio": float(record["energy_j"][k]) / predicted,
                    "reached": float(record["reached"][k]),
                }
            )
    return rows


def random_slot_ratio(
    rotor_model: str, speed_mps: float, slots: int, seed: int, power: PowerParams
) -> dict[str, float]:
    """Random slots (direction uniform, distance uniform in [0, 40] m): total over eq. 5."""
    rng = np.random.default_rng(seed)
    backend = flight_backend(speed_mps, "stop", rotor_model=rotor_model)
    angles = rng.uniform(0.0, 2.0 * math.pi, slots)
    distances = rng.uniform(0.0, 40.0, slots)
    offsets = [
        np.array([[d * math.cos(a), d * math.sin(a)]])
        for a, d in zip(angles, distances, strict=True)
    ]
    records = fly_offsets(backend, offsets)
    tau = backend.config.scenario.slot_s
    measured = float(sum(r["energy_j"][0] for r in records))
    predicted = float(sum(_eq5(d, speed_mps, tau, power) for d in distances))
    return {
        "slots": slots,
        "energy_j": measured,
        "kinematic_j": predicted,
        "ratio": measured / predicted,
    }


def _level_error_pct(rows: list[dict[str, float]], power: PowerParams) -> float:
    """Largest error of eq. 4 against the measured level-flight powers, at the flown speeds
    [%]."""
    errors = [
        abs(row["power_w"] / propulsion_power_w(row["flown_speed_mps"], power) - 1.0) * 100.0
        for row in rows
    ]
    return float(max(errors))


def run_ladder(settings: LadderSettings, *, independent: bool = True) -> dict[str, Any]:
    """Fly the ladder; the ``validate-energy --json`` object plus per-rung tables.

    Args:
        settings: What to fly.
        independent: Also run the independent checks of the rotor model.
    """
    models: dict[str, Any] = {}
    tables: dict[str, Any] = {}
    fitted: PowerParams | None = None
    if "bemt" in settings.rotor_models:
        level = level_flight_power_w("bemt", settings.level_speeds_mps)
        fitted = fit_power_params(level, _vehicle_propulsion().hover_tip_speed_mps)
        tables["level_bemt"] = level
    for name in settings.rotor_models:
        power = _kinematic_params(name, fitted)
        level = tables.get(f"level_{name}") or level_flight_power_w(name, settings.level_speeds_mps)
        tables[f"level_{name}"] = level
        hops = hop_ratios(name, settings.hop_distances_m, power)
        turns = turn_ratios(name, settings.turn_speed_mps, power)
        hover = level[0] if level[0]["speed_mps"] == 0.0 else None
        entry: dict[str, Any] = {
            "kinematic_params": power.name,
            "hover_power_w": None if hover is None else hover["power_w"],
            "hover_shaft_power_w": None if hover is None else hover["shaft_power_w"],
            "hop_ratio": {
                f"v{int(row['speed_mps'])}_d{int(row['distance_m'])}": row["ratio"] for row in hops
            },
            "level_flight_max_error_pct": _level_error_pct(level, power),
            "turn_ratio": {
                f"{row['waypoint_mode']}_{int(row['turn_deg'])}deg": row["ratio"] for row in turns
            },
        }
        if name == "bemt":
            entry["hop_ratio_paper_params"] = {
                f"v{int(row['speed_mps'])}_d{int(row['distance_m'])}": row["energy_j"]
                / _eq5(row["distance_m"], row["speed_mps"], 4.0, PAPER_POWER)
                for row in hops
            }
            entry["level_flight_max_error_pct_paper_params"] = _level_error_pct(level, PAPER_POWER)
        if settings.random_slots:
            entry["random_slots"] = random_slot_ratio(
                name, settings.turn_speed_mps, settings.random_slots, settings.seed, power
            )
        models[name] = entry
        tables[f"hops_{name}"] = hops
        tables[f"turns_{name}"] = turns
    result: dict[str, Any] = {
        "default_rotor_model": DEFAULT_ROTOR_MODEL,
        "rotor_models": models,
        "independent_checks": independent_checks() if independent else [],
        "consistency_checks": consistency_checks(models),
        "fitted_params": None if fitted is None else asdict(fitted),
    }
    return {"summary": result, "tables": tables}


def _vehicle():
    from maup_mj.vehicle import load_quadrotor_model, read_vehicle

    return read_vehicle(load_quadrotor_model())


def _vehicle_propulsion():
    """The bemt propulsion unit of the MJCF vehicle (hover thrust m g / n from the model)."""
    return Propulsion.default(PAPER_POWER.air_density_kgpm3, _vehicle().hover_thrust_n)


def consistency_checks(models: dict[str, Any]) -> list[dict[str, Any]]:
    """Agreements that hold by construction (labelled so): momentum hover = P0 + Pi, and the
    bemt rotor's hover shaft power = the propeller's hover point solved by the BEMT itself."""
    checks = []
    if "bemt" in models and models["bemt"]["hover_shaft_power_w"] is not None:
        propulsion = _vehicle_propulsion()
        point = hover_point(load_propeller(), propulsion.hover_thrust_n)
        expected = _vehicle().n_rotors * point.power_w
        checks.append(
            {
                "name": "bemt hover shaft power = n x the BEMT hover point (direct solve)",
                "kind": "consistency check (true by construction, up to the table's "
                "interpolation and the controller's residual motion)",
                "error_pct": abs(models["bemt"]["hover_shaft_power_w"] / expected - 1.0) * 100.0,
            }
        )
    for name in ("momentum-constant-speed",):
        if name in models and models[name]["hover_power_w"] is not None:
            measured = models[name]["hover_power_w"]
            checks.append(
                {
                    "name": f"{name} hover power = P0 + Pi (paper set)",
                    "kind": "consistency check (true by construction)",
                    "error_pct": abs(measured / PAPER_POWER.hover_power_w - 1.0) * 100.0,
                }
            )
    return checks


def independent_checks() -> list[dict[str, Any]]:
    """The rotor model against measured data and against an independent code.

    The dynbem comparison runs when the optional ``dynbem`` package is installed (the
    ``validation`` extra); otherwise it is listed with ``max_error_pct`` None and a note.
    """
    checks, _ = measured_coefficient_check()
    try:
        import dynbem  # noqa: F401
    except ImportError:
        checks = [
            *checks,
            {
                "name": "BEMT vs dynbem",
                "source": "dynbem (PyPI), not installed: pip install -e '.[validation]'",
                "quantity": "thrust and torque",
                "max_error_pct": None,
                "tolerance_pct": 5.0,
                "kind": KIND_CODE,
            },
        ]
    else:
        extra, _ = dynbem_check()
        checks = [*checks, *extra]
    # A spread reported without a tolerance (inside the vortex-ring band) has tolerance None.
    return [
        {
            **check,
            "tolerance_pct": (
                check["tolerance_pct"]
                if check["tolerance_pct"] is not None and math.isfinite(check["tolerance_pct"])
                else None
            ),
        }
        for check in checks
    ]


def fitted_params_record(settings: LadderSettings, command: str) -> dict[str, Any]:
    """The ``fitted`` set from the bemt level flights, with provenance (for the data file)."""
    level = level_flight_power_w("bemt", settings.level_speeds_mps)
    propulsion = _vehicle_propulsion()
    fitted = fit_power_params(level, propulsion.hover_tip_speed_mps)
    return {
        "params": asdict(fitted),
        "provenance": {
            "command": command,
            "method": "least squares of eq. 4 over P0, Pi, v0, d0 against the electrical power "
            "of steady level flights of the bemt vehicle (through waypoints, last "
            f"{LEVEL_AVERAGE_SLOTS} of {LEVEL_FLIGHT_SLOTS} slots); s, A, rho from Table I, "
            "U_tip = the propeller's hover tip speed",
            "propulsion": propulsion.describe(),
            "level_flights": level,
            "max_error_pct": _level_error_pct(level, fitted),
        },
    }
