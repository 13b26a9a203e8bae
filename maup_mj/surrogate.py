"""A calibrated slot-energy model for the kinematic backend, fitted to the MuJoCo stack.

The paper's slot energy (eq. 5) charges P(V) d / V + P(0) (tau - d / V): the UAV reaches speed
V instantly and stops instantly. The MuJoCo stack flies each hop rest to rest along a
trapezoidal speed profile (acceleration limit a_max), and accelerating and braking need more
thrust than cruising, which costs induced power. The energy validation (``maup-mj
validate-energy``, experiment E3) measures the difference.

This module's model keeps the physics and calibrates what the quasi-steady view leaves out
(attitude and motor lag, tracking error, the controller's acceleration bound):

1. Planned profile: the backend's own stop-mode waypoint governor
   (:func:`maup_mj.controllers.hop_profile.rest_to_rest_profile`: the trapezoid of d at cruise
   speed V, gentler for short hops) with an *effective* acceleration bound a_eff (fitted; the
   controller's lag and bounds make the flown profile softer or harder than the reference's
   a_max), cut at the slot end if the hop takes longer.
2. Quasi-steady power along it: a point mass needs the thrust vector
   F = m a_along + 0.5 rho S_FP v^2 (along track) + m g (up); each of the n rotors carries
   |F| / n with its disc normal along F, so the hub sees V_perp = v F_along / |F| and
   V_par = v m g / |F|; the per-rotor momentum-theory model of :mod:`maup_mj.momentum_rotor`
   gives the shaft power (in steady level flight this is eq. 4 to within 0.6 %, in hover
   P0 + Pi to 1e-5: consistency checks, true by construction, since that model is built
   from eq. 4's own P0, kappa and A). Summed over the governor's control-period steps (midpoint rule) it gives
   E_qs(d, V, a_eff, tau).
3. Calibration: E = P(0) tau + c_hop [d > 0] + c_scale (E_qs - P(0) tau), with c_hop [J],
   c_scale [-] and a_eff fitted to the measured per-slot energies by least squares on the
   relative error (:func:`maup_mj.surrogate_fit.fit_calibration`).

The vehicle (mass, gravity, rotor count) is read from ``assets/quadrotor.xml``; the power
set from :mod:`maup_mj.params`. Coefficients live in small JSON files under
``maup_mj/data/`` written by ``maup-mj validate-energy`` (one per power set and rotor speed
mode) together with their provenance; :func:`load_calibrated` reads them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from maup_mj import atomic
from maup_mj.controllers.hop_profile import rest_to_rest_profile
from maup_mj.momentum_rotor import ROTOR_SPEED_MODES, RotorPowerModel
from maup_mj.params import CONTROL_HZ, MAX_ACCEL_MPS2, POWER_SETS, PowerParams, power_params

DATA_DIR = Path(__file__).resolve().parent / "data"
"""Folder of the packaged calibration files."""

FORMAT_VERSION = 1
"""Version of the calibration JSON layout."""

ENERGY_MODELS = ("kinematic", "paper", "calibrated")
"""Names accepted by :func:`energy_model_backend_kwargs` ("paper" is an alias of eq. 5)."""

DEFAULT_MAX_ACCEL_MPS2 = MAX_ACCEL_MPS2
"""a_max of the MuJoCo backend's default reference [m/s^2]: the calibration loaded by default."""

PROFILE_STEP_S = 1.0 / CONTROL_HZ
"""Step of the hop profile [s]: the governor steps the backend's reference at this period."""
_TABLE_STEP_M = 0.05


@dataclass(frozen=True)
class VehicleMass:
    """The vehicle numbers the quasi-steady power needs (read from the MJCF).

    Attributes:
        mass_kg: Vehicle mass m [kg].
        gravity_mps2: Magnitude of gravity g [m/s^2].
        n_rotors: Number of rotors n.
    """

    mass_kg: float
    gravity_mps2: float
    n_rotors: int

    @property
    def weight_n(self) -> float:
        """m g [N]."""
        return self.mass_kg * self.gravity_mps2


@lru_cache(maxsize=1)
def mjcf_vehicle() -> VehicleMass:
    """Mass, gravity and rotor count of ``assets/quadrotor.xml`` (compiled once)."""
    # deferred: imports mujoco
    from maup_mj.vehicle import load_quadrotor_model, read_vehicle

    vehicle = read_vehicle(load_quadrotor_model())
    return VehicleMass(vehicle.mass_kg, vehicle.gravity_mps2, vehicle.n_rotors)


def quasi_steady_power_w(
    speed_mps: np.ndarray,
    accel_mps2: np.ndarray,
    power: PowerParams,
    rotor_speed_mode: str = "constant",
    vehicle: VehicleMass | None = None,
) -> np.ndarray:
    """Shaft power of a point-mass quadrotor in level flight at speed v and along-track
    acceleration a (see the module docstring, step 2).

    Args:
        speed_mps: Ground speed v >= 0 (still air), any shape [m/s].
        accel_mps2: Along-track acceleration (negative: braking), broadcastable [m/s^2].
        power: Power set.
        rotor_speed_mode: "constant" or "fixed-pitch".
        vehicle: Mass, gravity and rotor count (default: the MJCF's).

    Returns:
        Shaft power [W], the broadcast shape of the inputs.
    """
    vehicle = vehicle or mjcf_vehicle()
    v, a = np.broadcast_arrays(
        np.asarray(speed_mps, dtype=np.float64), np.asarray(accel_mps2, dtype=np.float64)
    )
    drag = 0.5 * power.air_density_kgpm3 * power.flat_plate_area_m2 * v * v
    along = vehicle.mass_kg * a + drag
    up = vehicle.weight_n
    thrust = np.hypot(along, up)
    model = _rotor_model(power, rotor_speed_mode, vehicle)
    n = vehicle.n_rotors
    rotor_thrust = (thrust / n)[..., None]
    terms = model.evaluate(
        np.broadcast_to(rotor_thrust, (*thrust.shape, n)),
        np.broadcast_to((v * along / thrust)[..., None], (*thrust.shape, n)),
        np.broadcast_to((v * up / thrust)[..., None], (*thrust.shape, n)),
        check_inputs=False,
    )
    return terms.shaft_w


@lru_cache(maxsize=16)
def _rotor_model(
    power: PowerParams, rotor_speed_mode: str, vehicle: VehicleMass
) -> RotorPowerModel:
    return RotorPowerModel.from_params(
        power,
        hover_thrust_n=vehicle.weight_n / vehicle.n_rotors,
        n_rotors=vehicle.n_rotors,
        rotor_speed_mode=rotor_speed_mode,
        newton_steps=12,
    )


def quasi_steady_slot_energy_j(
    distance_m: np.ndarray,
    speed_mps: float,
    slot_s: float,
    accel_mps2: float,
    power: PowerParams,
    rotor_speed_mode: str = "constant",
    vehicle: VehicleMass | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Quasi-steady energy of one slot: a rest-to-rest hop of d, then hover (step 1-2).

    The hop flies the backend's stop-mode governor (cruise V, acceleration bound
    ``accel_mps2``), cut at the slot end when it takes longer than the slot. ``slot_s`` must
    be a multiple of :data:`PROFILE_STEP_S`, as on the MuJoCo backend.

    Args:
        distance_m: Hop distances d >= 0, any shape [m].
        speed_mps: Cruise speed V > 0 [m/s].
        slot_s: Slot duration tau > 0 [s].
        accel_mps2: Acceleration of the profile > 0 [m/s^2].
        power: Power set.
        rotor_speed_mode: "constant" or "fixed-pitch".
        vehicle: Mass, gravity and rotor count (default: the MJCF's).

    Returns:
        (energy until the hop ends [J], hover energy for the rest of the slot [J]), each
        with the shape of ``distance_m``.
    """
    vehicle = vehicle or mjcf_vehicle()
    d = np.asarray(distance_m, dtype=np.float64)
    speed, accel, arrival = _hop_profile(d, speed_mps, accel_mps2, slot_s)
    total = PROFILE_STEP_S * quasi_steady_power_w(
        speed, accel, power, rotor_speed_mode, vehicle
    ).sum(axis=0)
    hover_power = float(quasi_steady_power_w(0.0, 0.0, power, rotor_speed_mode, vehicle))
    hover = hover_power * np.maximum(slot_s - arrival, 0.0)
    flight = np.where(arrival > 0.0, total - hover, 0.0)  # d = 0: exactly no flight energy
    return flight.reshape(d.shape), hover.reshape(d.shape)


def _hop_profile(
    distance_m: np.ndarray, speed_mps: float, accel_mps2: float, slot_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The backend's stop-mode reference of each hop over one slot, :data:`PROFILE_STEP_S`
    steps: (mid-step speeds (S, D) [m/s], accelerations (S, D) [m/s^2], arrivals (D,) [s])."""
    d = distance_m.reshape(-1) if distance_m.ndim else distance_m.reshape(1)
    return rest_to_rest_profile(d, speed_mps, accel_mps2, slot_s, PROFILE_STEP_S)


@dataclass(frozen=True)
class CalibratedSlotEnergy:
    """Calibrated slot energy (see the module docstring), a drop-in ``slot_energy`` model of
    :class:`~maup_mj.kinematic.KinematicBackend`.

    Attributes:
        power_set: Power set the coefficients were fitted for ("paper" or "zeng").
        rotor_speed_mode: Rotor speed mode of the MuJoCo runs ("constant" or "fixed-pitch").
        max_accel_mps2: a_max of the MuJoCo reference the fit describes [m/s^2].
        effective_accel_mps2: a_eff of the quasi-steady profile [m/s^2].
        hop_offset_j: c_hop, energy added to every slot with d > 0 [J].
        excess_scale: c_scale, factor on the quasi-steady energy above hovering [-].
        slot_s: Slot duration of the fitted runs [s].
        fit_speeds_mps: Cruise speeds of the fitted cases [m/s].
        fit_distances_m: Hop distances of the fitted cases [m].
        heldout_speeds_mps: Speeds held out of the fit [m/s].
        fit_mape_pct: Mean absolute percentage error on the fitted hop cases (d > 0) [%].
        heldout_mape_pct: Same on the held-out hop cases [%].
        kinematic_heldout_mape_pct: Eq. 5's error on the held-out hop cases [%].
        provenance: Where the data came from (command, CSV, date, grid, controller).
    """

    power_set: str
    rotor_speed_mode: str
    max_accel_mps2: float
    effective_accel_mps2: float
    hop_offset_j: float
    excess_scale: float
    slot_s: float = 4.0
    fit_speeds_mps: tuple[float, ...] = ()
    fit_distances_m: tuple[float, ...] = ()
    heldout_speeds_mps: tuple[float, ...] = ()
    fit_mape_pct: float = float("nan")
    heldout_mape_pct: float = float("nan")
    kinematic_heldout_mape_pct: float = float("nan")
    provenance: dict[str, Any] = field(default_factory=dict, compare=False)
    _tables: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.power_set not in POWER_SETS:
            raise ValueError(f"power_set {self.power_set!r} is not one of {sorted(POWER_SETS)}")
        if self.rotor_speed_mode not in ROTOR_SPEED_MODES:
            raise ValueError(
                f"rotor_speed_mode {self.rotor_speed_mode!r} is not one of {ROTOR_SPEED_MODES}"
            )
        for name in ("max_accel_mps2", "effective_accel_mps2", "slot_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"CalibratedSlotEnergy.{name} must be > 0, got {value!r}")
        for name in ("hop_offset_j", "excess_scale"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"CalibratedSlotEnergy.{name} must be finite")

    def energy_j(
        self, distance_m: np.ndarray | float, speed_mps: float, slot_s: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Slot energy split into (flight, hover) [J] for hops of ``distance_m`` (any shape).

        Computed directly (no table); :meth:`__call__` interpolates a cached table instead.
        """
        d = _check_distances(distance_m)
        _check_speed_and_slot(speed_mps, slot_s)
        power = power_params(self.power_set)
        flight_qs, hover_qs = quasi_steady_slot_energy_j(
            d, speed_mps, slot_s, self.effective_accel_mps2, power, self.rotor_speed_mode
        )
        hover_power = float(quasi_steady_power_w(0.0, 0.0, power, self.rotor_speed_mode))
        hover_total = hover_power * slot_s
        total = (
            hover_total
            + self.hop_offset_j * (d > 0.0)
            + self.excess_scale * (flight_qs + hover_qs - hover_total)
        )
        _, _, arrival = _hop_profile(d, speed_mps, self.effective_accel_mps2, slot_s)
        hover = hover_power * np.maximum(slot_s - arrival.reshape(d.shape), 0.0)
        return total - hover, hover

    def __call__(
        self, distance_m: np.ndarray, speed_mps: float, slot_s: float, power: PowerParams
    ) -> tuple[np.ndarray, np.ndarray]:
        """The ``slot_energy`` signature of :class:`~maup_mj.kinematic.KinematicBackend`.

        Args:
            distance_m: Distances flown in the slot d >= 0, any shape [m].
            speed_mps: Flight speed V [m/s].
            slot_s: Slot duration tau [s].
            power: Power set of the scenario; must be the one the coefficients were fitted
                for.

        Returns:
            (flight energy, hover energy) [J], each with the shape of ``distance_m``.

        Raises:
            ValueError: On a different power set, negative distances or a bad speed/slot.
        """
        if power != power_params(self.power_set):
            raise ValueError(
                f"this calibration was fitted for the {self.power_set!r} power set, got "
                f"PowerParams(name={power.name!r}); load the calibration of that set"
            )
        d = _check_distances(distance_m)
        _check_speed_and_slot(speed_mps, slot_s)
        grid, flight, hover = self._table(
            float(speed_mps), float(slot_s), float(d.max(initial=0.0))
        )
        return np.interp(d, grid, flight), np.interp(d, grid, hover)

    def _table(
        self, speed_mps: float, slot_s: float, longest_m: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = (speed_mps, slot_s)
        table = self._tables.get(key)
        if table is None or table[0][-1] < longest_m:
            top = max(40.0, 10.0 * math.ceil(longest_m / 10.0))
            grid = np.linspace(0.0, top, round(top / _TABLE_STEP_M) + 1)
            flight, hover = self.energy_j(grid, speed_mps, slot_s)
            table = (grid, flight, hover)
            self._tables[key] = table
        return table

    def to_json_dict(self) -> dict[str, Any]:
        """The fields as plain JSON values (tuples become lists)."""
        values = asdict(self)
        values.pop("_tables")
        # Strict JSON has no NaN: an undefined score (no held-out cases) is stored as null.
        return {
            key: None if isinstance(value, float) and math.isnan(value) else value
            for key, value in values.items()
        }

    @classmethod
    def from_json_dict(cls, values: dict[str, Any]) -> CalibratedSlotEnergy:
        """Inverse of :meth:`to_json_dict`.

        Raises:
            ValueError: On missing or unknown fields.
        """
        names = {f for f in cls.__dataclass_fields__ if not f.startswith("_")}
        unknown = sorted(set(values) - names)
        required = {
            "power_set",
            "rotor_speed_mode",
            "max_accel_mps2",
            "effective_accel_mps2",
            "hop_offset_j",
            "excess_scale",
        }
        missing = sorted(required - set(values))
        if unknown or missing:
            raise ValueError(
                f"malformed calibration entry: unknown fields {unknown}, missing fields {missing}"
            )
        kwargs = dict(values)
        for name in ("fit_mape_pct", "heldout_mape_pct", "kinematic_heldout_mape_pct"):
            if name in kwargs and kwargs[name] is None:
                kwargs[name] = float("nan")
        for name in ("fit_speeds_mps", "fit_distances_m", "heldout_speeds_mps"):
            if name in kwargs:
                kwargs[name] = tuple(float(x) for x in kwargs[name])
        return cls(**kwargs)


def _check_distances(distance_m: np.ndarray | float) -> np.ndarray:
    d = np.asarray(distance_m, dtype=np.float64)
    if not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ValueError(f"distance_m must be finite and >= 0 m, got {distance_m!r}")
    return d


def _check_speed_and_slot(speed_mps: float, slot_s: float) -> None:
    for name, value, unit in (("speed_mps", speed_mps, "m/s"), ("slot_s", slot_s, "s")):
        if not (
            isinstance(value, int | float | np.floating) and math.isfinite(value) and value > 0
        ):
            raise ValueError(f"{name} must be a finite number > 0 {unit}, got {value!r}")


# ------------------------------------------------------------------------------- files, API


def calibration_path(power_set: str, rotor_speed_mode: str = "constant") -> Path:
    """Packaged calibration file of a power set and rotor speed mode."""
    if power_set not in POWER_SETS:
        raise ValueError(f"power_set {power_set!r} is not one of {sorted(POWER_SETS)}")
    if rotor_speed_mode not in ROTOR_SPEED_MODES:
        raise ValueError(f"rotor_speed_mode {rotor_speed_mode!r} is not one of {ROTOR_SPEED_MODES}")
    suffix = "" if rotor_speed_mode == "constant" else f"_{rotor_speed_mode}"
    return DATA_DIR / f"calibrated_energy_{power_set}{suffix}.json"


def write_calibrations(path: Path, fits: Sequence[CalibratedSlotEnergy]) -> None:
    """Write fits (one per a_max, same set and mode) to a calibration JSON file."""
    if not fits:
        raise ValueError("no fits to write")
    sets = {(f.power_set, f.rotor_speed_mode) for f in fits}
    if len(sets) != 1:
        raise ValueError(
            f"fits of one file must share power set and rotor mode, got {sorted(sets)}"
        )
    power_set, mode = sets.pop()
    vehicle = mjcf_vehicle()
    document = {
        "format": FORMAT_VERSION,
        "power_set": power_set,
        "rotor_speed_mode": mode,
        "vehicle_mass_kg": vehicle.mass_kg,
        "gravity_mps2": vehicle.gravity_mps2,
        "fits": [fit.to_json_dict() for fit in fits],
    }
    atomic.write_text(path, json.dumps(document, indent=2, allow_nan=False) + "\n")


def read_calibrations(path: Path) -> list[CalibratedSlotEnergy]:
    """Read every fit of a calibration file.

    Raises:
        ValueError: If the file is missing or malformed, or was fitted for a vehicle whose
            mass or gravity differ from ``assets/quadrotor.xml`` (rerun validate-energy).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(
            f"no calibration file {str(path)!r}; run `maup-mj validate-energy` to create it"
        )
    try:
        document = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"calibration file {str(path)!r} is not valid JSON: {error}") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT_VERSION:
        raise ValueError(
            f"calibration file {str(path)!r} has format {document.get('format') if isinstance(document, dict) else None!r}, expected {FORMAT_VERSION}"
        )
    vehicle = mjcf_vehicle()
    for name, value in (
        ("vehicle_mass_kg", vehicle.mass_kg),
        ("gravity_mps2", vehicle.gravity_mps2),
    ):
        stored = document.get(name)
        if not isinstance(stored, int | float) or not math.isclose(stored, value, rel_tol=1e-9):
            raise ValueError(
                f"calibration file {str(path)!r} was fitted with {name} = {stored!r}, but the "
                f"vehicle model has {value!r}; rerun `maup-mj validate-energy --overwrite`"
            )
    fits = document.get("fits")
    if not isinstance(fits, list) or not fits:
        raise ValueError(f"calibration file {str(path)!r} holds no fits")
    return [CalibratedSlotEnergy.from_json_dict(entry) for entry in fits]


def load_calibrated(
    power_set: str,
    max_accel_mps2: float = DEFAULT_MAX_ACCEL_MPS2,
    rotor_speed_mode: str = "constant",
) -> CalibratedSlotEnergy:
    """The packaged calibration of a power set (the fit for one a_max and rotor speed mode).

    Args:
        power_set: "paper" or "zeng".
        max_accel_mps2: a_max of the MuJoCo reference the fit describes [m/s^2].
        rotor_speed_mode: "constant" or "fixed-pitch".

    Raises:
        ValueError: On an unknown set or mode, a missing or stale file, or no fit for
            ``max_accel_mps2``.
    """
    fits = read_calibrations(calibration_path(power_set, rotor_speed_mode))
    for fit in fits:
        if math.isclose(fit.max_accel_mps2, max_accel_mps2):
            return fit
    raise ValueError(
        f"no calibration for a_max = {max_accel_mps2!r} m/s^2 in the {power_set!r} "
        f"({rotor_speed_mode}) file; available: {[f.max_accel_mps2 for f in fits]}"
    )


def energy_model_backend_kwargs(name: str, power_set: str) -> dict[str, Any]:
    """Keyword arguments of :class:`~maup_mj.kinematic.KinematicBackend` for an energy model.

    Args:
        name: "kinematic" or "paper" (eq. 5, no keyword needed) or "calibrated" (the
            packaged fit of :func:`load_calibrated` for ``power_set``).
        power_set: "paper" or "zeng".

    Raises:
        ValueError: On an unknown model name (or what :func:`load_calibrated` raises).
    """
    if name in ("kinematic", "paper"):
        return {}
    if name == "calibrated":
        return {"slot_energy": load_calibrated(power_set)}
    raise ValueError(f"unknown energy model {name!r}; expected one of {list(ENERGY_MODELS)}")
