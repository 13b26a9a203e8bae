"""Highway geometry and a seeded, analytic traffic model (cars and trucks).

The highway runs west-east (along world x) across the whole monitored area at
``y = center_fraction * S``. Traffic keeps right: eastbound lanes lie south of the median,
westbound lanes north of it. Lanes are numbered ``0 .. L-1``: first the eastbound lanes from
the median outwards, then the westbound lanes from the median outwards.

Vehicle positions are a closed-form function of time, so the physics loop does no per-step
traffic work; the vehicles' mocap bodies are only moved (:meth:`TrafficModel.apply`) right
before a frame is rendered. Each vehicle moves with its lane's speed plus a bounded
sinusoidal surge (speed varies by a few m/s around the lane speed) and a small lateral sway
inside its lane, and wraps around at the ends of the domain
``[-wrap_margin_m, S + wrap_margin_m]``. Initial bumper-to-bumper gaps exceed
``min_gap_m`` plus twice the surge amplitude, and all vehicles of a lane share the lane's
base speed, so vehicles of one lane never overlap (proved by the gap bound and tested).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import mujoco
import numpy as np

from maup_mj.params import ScenarioParams

DEFAULT_N_VEHICLES = 24
"""Vehicles on the highway of the videos and ``render()`` unless set otherwise."""

VEHICLE_BODY_PREFIX = "vehicle_"
"""Vehicle k's mocap body in the arena is named ``f"{VEHICLE_BODY_PREFIX}{k}"``."""


def _require_positive(owner: str, name: str, value: float, *, allow_zero: bool = False) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{owner}.{name} = {value!r} must be {bound}")


@dataclass(frozen=True)
class HighwayLayout:
    """Cross-section of a dual carriageway (US Interstate-like dimensions).

    Attributes:
        lanes_per_direction: Lanes in each direction [-].
        lane_width_m: Width of one lane [m] (3.7 m = 12 ft, FHWA Interstate standard).
        median_width_m: Width between the two inner lane edges [m] (concrete median
            with a barrier on its centre line).
        shoulder_width_m: Paved outer shoulder width [m] (3.0 m = 10 ft).
        marking_width_m: Width of lane and edge lines [m] (0.15 m = 6 in).
        dash_length_m: Length of one dash of a broken lane line [m] (3 m = 10 ft; the
            gap is the rest of the 12 m texture tile).
        center_fraction: Road centre line at ``y = center_fraction * S`` [-], in (0, 1).
    """

    lanes_per_direction: int = 2
    lane_width_m: float = 3.7
    median_width_m: float = 4.0
    shoulder_width_m: float = 3.0
    marking_width_m: float = 0.15
    dash_length_m: float = 3.0
    center_fraction: float = 0.375

    def __post_init__(self) -> None:
        owner = "HighwayLayout"
        if (
            not isinstance(self.lanes_per_direction, int)
            or isinstance(self.lanes_per_direction, bool)
            or not 1 <= self.lanes_per_direction <= 6
        ):
            raise ValueError(
                f"{owner}.lanes_per_direction = {self.lanes_per_direction!r} must be an "
                "integer in [1, 6]"
            )
        for name in ("lane_width_m", "median_width_m", "marking_width_m", "dash_length_m"):
            _require_positive(owner, name, getattr(self, name))
        _require_positive(owner, "shoulder_width_m", self.shoulder_width_m, allow_zero=True)
        if not 0.0 < self.center_fraction < 1.0:
            raise ValueError(
                f"{owner}.center_fraction = {self.center_fraction!r} must lie in (0, 1)"
            )
        if self.marking_width_m >= self.lane_width_m / 4:
            raise ValueError(
                f"{owner}.marking_width_m = {self.marking_width_m!r} must be below a quarter "
                f"of the lane width ({self.lane_width_m / 4:g} m)"
            )

    @property
    def n_lanes(self) -> int:
        """Total number of lanes L (both directions) [-]."""
        return 2 * self.lanes_per_direction

    @property
    def carriageway_width_m(self) -> float:
        """Width of the lanes of one direction [m]."""
        return self.lanes_per_direction * self.lane_width_m

    @property
    def road_width_m(self) -> float:
        """Full paved width: median, both carriageways and both shoulders [m]."""
        return self.median_width_m + 2.0 * (self.carriageway_width_m + self.shoulder_width_m)

    def center_y_m(self, area_side_m: float) -> float:
        """World y of the road centre line [m] for an area of side ``area_side_m``."""
        return self.center_fraction * area_side_m

    def lane_offsets_m(self) -> np.ndarray:
        """(L,) lateral offsets of the lane centres from the road centre line [m] (+ north)."""
        k = np.arange(self.lanes_per_direction)
        from_median = self.median_width_m / 2.0 + (k + 0.5) * self.lane_width_m
        return np.concatenate([-from_median, from_median])

    def lane_directions(self) -> np.ndarray:
        """(L,) travel direction along world x of each lane (+1 east, -1 west) [-]."""
        n = self.lanes_per_direction
        return np.concatenate([np.ones(n), -np.ones(n)])

    def outer_lanes(self) -> tuple[int, ...]:
        """Indices of the outermost (slow, truck) lane of each direction."""
        n = self.lanes_per_direction
        return (n - 1, 2 * n - 1)

    def road_band_y_m(self, area_side_m: float) -> tuple[float, float]:
        """(south, north) world y of the paved road's edges [m]."""
        center = self.center_y_m(area_side_m)
        return (center - self.road_width_m / 2.0, center + self.road_width_m / 2.0)


@dataclass(frozen=True)
class VehicleClass:
    """Box dimensions of a vehicle type [m]."""

    name: str
    length_m: float
    width_m: float
    height_m: float


CAR = VehicleClass("car", 4.6, 1.8, 1.45)
"""Mid-size passenger car."""
TRUCK = VehicleClass("truck", 16.5, 2.55, 4.0)
"""Tractor-semitrailer (about the 16.5 m EU maximum length, 2.55 m width, 4 m height)."""
VEHICLE_CLASSES = (CAR, TRUCK)

_CAR_COLOURS = np.array(
    [
        (0.92, 0.92, 0.90),  # white
        (0.70, 0.71, 0.73),  # silver
        (0.12, 0.12, 0.13),  # black
        (0.38, 0.39, 0.41),  # grey
        (0.66, 0.10, 0.09),  # red
        (0.13, 0.24, 0.52),  # blue
        (0.15, 0.33, 0.22),  # dark green
        (0.80, 0.72, 0.55),  # beige
        (0.95, 0.70, 0.10),  # yellow
    ]
)
_TRUCK_COLOURS = np.array(
    [(0.93, 0.93, 0.93), (0.75, 0.76, 0.78), (0.20, 0.35, 0.60), (0.70, 0.15, 0.12)]
)


@dataclass(frozen=True)
class TrafficParams:
    """How traffic is drawn from a seed.

    Attributes:
        speed_range_mps: (min, max) vehicle speed [m/s]; lane base speeds are drawn inside
            it with room for the surge, so every vehicle's speed stays in this range.
        truck_fraction: Share of trucks among vehicles [-]; trucks use the outer lanes.
        min_gap_m: Bumper-to-bumper gap that is never undercut within a lane [m].
        surge_amplitude_m: Amplitude of each vehicle's along-road oscillation about its
            lane's uniform motion [m] (drawn per vehicle up to this value).
        surge_period_range_s: (min, max) period of that oscillation [s].
        sway_amplitude_m: Amplitude of the lateral wander inside the lane [m].
        wrap_margin_m: Vehicles wrap around at ``x = -margin`` and ``x = S + margin`` [m],
            outside the monitored area.
    """

    speed_range_mps: tuple[float, float] = (20.0, 35.0)
    truck_fraction: float = 0.2
    min_gap_m: float = 10.0
    surge_amplitude_m: float = 4.0
    surge_period_range_s: tuple[float, float] = (20.0, 60.0)
    sway_amplitude_m: float = 0.15
    wrap_margin_m: float = 30.0

    def __post_init__(self) -> None:
        owner = "TrafficParams"
        low, high = self.speed_range_mps
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
            raise ValueError(
                f"{owner}.speed_range_mps = {self.speed_range_mps!r} must be (min, max) with "
                "0 < min <= max [m/s]"
            )
        if not 0.0 <= self.truck_fraction <= 1.0:
            raise ValueError(f"{owner}.truck_fraction = {self.truck_fraction!r} must be in [0, 1]")
        p_low, p_high = self.surge_period_range_s
        if not (math.isfinite(p_low) and math.isfinite(p_high) and 0.0 < p_low <= p_high):
            raise ValueError(
                f"{owner}.surge_period_range_s = {self.surge_period_range_s!r} must be "
                "(min, max) with 0 < min <= max [s]"
            )
        for name in ("min_gap_m", "surge_amplitude_m", "sway_amplitude_m", "wrap_margin_m"):
            _require_positive(owner, name, getattr(self, name), allow_zero=True)
        if self.max_surge_speed_mps > (high - low) / 2.0 + 1e-12:
            raise ValueError(
                f"{owner}: surge speed amplitude {self.max_surge_speed_mps:.3g} m/s (amplitude "
                f"x 2 pi / min period) exceeds half the speed range {(high - low) / 2:g} m/s"
            )

    @property
    def max_surge_speed_mps(self) -> float:
        """Largest speed deviation from the lane speed the surge can cause [m/s]."""
        return self.surge_amplitude_m * 2.0 * math.pi / self.surge_period_range_s[0]


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array)
    array.setflags(write=False)
    return array


def _draw_kinds(rng: np.random.Generator, n_vehicles: int, truck_fraction: float) -> np.ndarray:
    """(K,) vehicle class indices: ``round(truck_fraction * K)`` trucks (1) at random, cars (0)."""
    n_trucks = round(truck_fraction * n_vehicles)
    kind = np.zeros(n_vehicles, dtype=int)
    kind[rng.permutation(n_vehicles)[:n_trucks]] = 1
    return kind


def _draw_lanes(rng: np.random.Generator, kind: np.ndarray, layout: HighwayLayout) -> np.ndarray:
    """(K,) lane indices: trucks alternate between the two outer lanes (from a random one),
    cars are dealt round-robin over the lanes in a random order."""
    lane = np.empty(kind.size, dtype=int)
    outer = np.array(layout.outer_lanes())
    trucks = np.flatnonzero(kind == 1)
    cars = np.flatnonzero(kind == 0)
    lane[trucks] = outer[(np.arange(trucks.size) + rng.integers(2)) % 2]
    lane[cars] = rng.permutation(layout.n_lanes)[np.arange(cars.size) % layout.n_lanes]
    return lane


def _draw_starts(
    rng: np.random.Generator,
    lane: np.ndarray,
    kind: np.ndarray,
    n_lanes: int,
    params: TrafficParams,
    period_m: float,
) -> np.ndarray:
    """(K,) unwrapped along-lane start of each vehicle [m]: each lane's vehicles in a random
    order, bumper gaps of at least ``min_gap_m`` plus twice the surge amplitude, the spare
    length of the wrap domain split at random, the whole lane shifted at random.

    Raises:
        ValueError: if a lane's vehicles and gaps are longer than the wrap domain.
    """
    lengths = np.array([c.length_m for c in VEHICLE_CLASSES])[kind]
    gap = params.min_gap_m + 2.0 * params.surge_amplitude_m
    start = np.zeros(lane.size)
    for index in range(n_lanes):
        members = rng.permutation(np.flatnonzero(lane == index))
        if members.size == 0:
            continue
        spare = period_m - float(np.sum(lengths[members] + gap))
        if spare < 0.0:
            capacity = int(period_m // (CAR.length_m + gap)) * n_lanes
            raise ValueError(
                f"n_vehicles = {lane.size} does not fit on a {period_m:g} m wrap domain "
                f"with gaps >= {gap:g} m (lane {index} needs {-spare:.1f} m more); use at "
                f"most about {capacity} vehicles or a larger area"
            )
        gaps = gap + rng.dirichlet(np.ones(members.size)) * spare
        member_lengths = lengths[members]
        # Centre-to-centre spacing: half of this vehicle, the gap, half of the next.
        steps = member_lengths / 2.0 + gaps + np.roll(member_lengths, -1) / 2.0
        start[members] = rng.uniform(0.0, period_m) + np.concatenate([[0.0], np.cumsum(steps)[:-1]])
    return start


def _draw_lane_speeds(
    rng: np.random.Generator, lanes_per_direction: int, params: TrafficParams
) -> np.ndarray:
    """(L,) lane base speeds [m/s], inside the speed range with room for the surge."""
    speed_low, speed_high = params.speed_range_mps
    margin = params.max_surge_speed_mps
    # Inner lanes are the fast lanes: sort each direction's lane speeds descending.
    return np.concatenate(
        [
            np.sort(rng.uniform(speed_low + margin, speed_high - margin, lanes_per_direction))[::-1]
            for _ in range(2)
        ]
    )


def _draw_colours(rng: np.random.Generator, kind: np.ndarray) -> np.ndarray:
    """(K, 4) RGBA body colours from the truck and car palettes."""
    n_vehicles = kind.size
    colour = np.ones((n_vehicles, 4))
    colour[:, :3] = np.where(
        (kind == 1)[:, None],
        _TRUCK_COLOURS[rng.integers(len(_TRUCK_COLOURS), size=n_vehicles)],
        _CAR_COLOURS[rng.integers(len(_CAR_COLOURS), size=n_vehicles)],
    )
    return colour


@dataclass(frozen=True, eq=False)
class TrafficModel:
    """Seeded traffic on a :class:`HighwayLayout`; positions are analytic in time.

    Build one with :meth:`from_seed`. All per-vehicle arrays are read-only, shape (K,).

    Attributes:
        area_side_m: Side S of the monitored area [m].
        layout: Road cross-section.
        params: Traffic parameters the model was drawn with.
        lane: Lane index of each vehicle.
        kind: Index into :data:`VEHICLE_CLASSES` (0 car, 1 truck).
        start_along_m: Along-lane coordinate of the vehicle's mean position at t = 0 (the
            surge oscillates about it), in the lane's travel direction, measured from the
            upstream end of the wrap domain [m].
        lane_speed_mps: (L,) base speed of each lane [m/s].
        surge_amplitude_m: Along-road oscillation amplitude [m].
        surge_rate_radps: Angular frequency of that oscillation [rad/s].
        surge_phase_rad: Its phase [rad].
        sway_rate_radps: Angular frequency of the lateral wander [rad/s].
        sway_phase_rad: Its phase [rad].
        colour_rgba: (K, 4) body colour.
    """

    area_side_m: float
    layout: HighwayLayout
    params: TrafficParams
    lane: np.ndarray
    kind: np.ndarray
    start_along_m: np.ndarray
    lane_speed_mps: np.ndarray
    surge_amplitude_m: np.ndarray
    surge_rate_radps: np.ndarray
    surge_phase_rad: np.ndarray
    sway_rate_radps: np.ndarray
    sway_phase_rad: np.ndarray
    colour_rgba: np.ndarray
    _mocap_ids: dict[int, tuple[weakref.ref, np.ndarray]] = field(default_factory=dict, repr=False)

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_seed(
        cls,
        scenario: ScenarioParams,
        seed: int,
        n_vehicles: int = 24,
        *,
        layout: HighwayLayout | None = None,
        params: TrafficParams | None = None,
    ) -> TrafficModel:
        """Draw a traffic scene: lanes, vehicle types, spacing, speeds and colours.

        Args:
            scenario: Scenario (only the area side S is used) [m].
            seed: Seed of the random generator; the same seed gives the same traffic.
            n_vehicles: Number of vehicles K [-], ``>= 0``.
            layout: Road cross-section; default :class:`HighwayLayout()`.
            params: Traffic parameters; default :class:`TrafficParams()`.

        Raises:
            ValueError: if ``n_vehicles`` is negative or does not fit on the lanes.
        """
        layout = layout or HighwayLayout()
        params = params or TrafficParams()
        if not isinstance(n_vehicles, int) or isinstance(n_vehicles, bool) or n_vehicles < 0:
            raise ValueError(f"n_vehicles = {n_vehicles!r} must be an integer >= 0")
        rng = np.random.default_rng(seed)
        side = float(scenario.area_side_m)
        period = side + 2.0 * params.wrap_margin_m
        # The draws happen in this order; changing it changes every seed's traffic.
        kind = _draw_kinds(rng, n_vehicles, params.truck_fraction)
        lane = _draw_lanes(rng, kind, layout)
        start = _draw_starts(rng, lane, kind, layout.n_lanes, params, period)
        lane_speed = _draw_lane_speeds(rng, layout.lanes_per_direction, params)
        colour = _draw_colours(rng, kind)
        p_low, p_high = params.surge_period_range_s
        return cls(
            area_side_m=side,
            layout=layout,
            params=params,
            lane=_frozen(lane),
            kind=_frozen(kind),
            start_along_m=_frozen(np.mod(start, period)),
            lane_speed_mps=_frozen(lane_speed),
            surge_amplitude_m=_frozen(rng.uniform(0.0, params.surge_amplitude_m, n_vehicles)),
            surge_rate_radps=_frozen(2.0 * np.pi / rng.uniform(p_low, p_high, n_vehicles)),
            surge_phase_rad=_frozen(rng.uniform(0.0, 2.0 * np.pi, n_vehicles)),
            sway_rate_radps=_frozen(2.0 * np.pi / rng.uniform(8.0, 20.0, n_vehicles)),
            sway_phase_rad=_frozen(rng.uniform(0.0, 2.0 * np.pi, n_vehicles)),
            colour_rgba=_frozen(colour),
        )

    # ----------------------------------------------------------------- geometry
    @property
    def n_vehicles(self) -> int:
        """Number of vehicles K."""
        return int(self.lane.size)

    @property
    def body_names(self) -> list[str]:
        """Names of the vehicles' mocap bodies in the arena."""
        return [f"{VEHICLE_BODY_PREFIX}{k}" for k in range(self.n_vehicles)]

    @property
    def wrap_domain_m(self) -> tuple[float, float]:
        """(west, east) world x where vehicles wrap around [m]."""
        margin = self.params.wrap_margin_m
        return (-margin, self.area_side_m + margin)

    @property
    def period_m(self) -> float:
        """Length of the wrap domain [m]."""
        west, east = self.wrap_domain_m
        return east - west

    @property
    def size_m(self) -> np.ndarray:
        """(K, 3) vehicle (length, width, height) [m]."""
        table = np.array([(c.length_m, c.width_m, c.height_m) for c in VEHICLE_CLASSES])
        return table[self.kind]

    def along_m(self, t_s: float) -> np.ndarray:
        """(K,) unwrapped along-lane coordinate of each vehicle centre at ``t_s`` [m]."""
        # The surge is not offset to vanish at t = 0: that keeps the relative displacement
        # of two vehicles within A_i + A_j, the bound the initial gaps were sized for.
        surge = self.surge_amplitude_m * np.sin(self.surge_rate_radps * t_s + self.surge_phase_rad)
        return self.start_along_m + self.lane_speed_mps[self.lane] * t_s + surge

    def speeds_mps(self, t_s: float) -> np.ndarray:
        """(K,) along-road speed of each vehicle at ``t_s`` [m/s]."""
        return self.lane_speed_mps[
            self.lane
        ] + self.surge_amplitude_m * self.surge_rate_radps * np.cos(
            self.surge_rate_radps * t_s + self.surge_phase_rad
        )

    def positions(self, t_s: float) -> np.ndarray:
        """(K, 3) world position of each vehicle's ground point (centre, z = 0) at ``t_s`` [m]."""
        west, _ = self.wrap_domain_m
        direction = self.layout.lane_directions()[self.lane]
        wrapped = np.mod(self.along_m(t_s), self.period_m)
        x = np.where(direction > 0, west + wrapped, west + self.period_m - wrapped)
        sway = self.params.sway_amplitude_m * np.sin(
            self.sway_rate_radps * t_s + self.sway_phase_rad
        )
        y = (
            self.layout.center_y_m(self.area_side_m)
            + self.layout.lane_offsets_m()[self.lane]
            + sway
        )
        return np.stack([x, y, np.zeros_like(x)], axis=-1)

    def headings(self, t_s: float) -> np.ndarray:
        """(K,) yaw of each vehicle about world z at ``t_s`` [rad] (0 = east)."""
        direction = self.layout.lane_directions()[self.lane]
        lateral_rate = (
            self.params.sway_amplitude_m
            * self.sway_rate_radps
            * np.cos(self.sway_rate_radps * t_s + self.sway_phase_rad)
        )
        return np.arctan2(lateral_rate, direction * self.speeds_mps(t_s))

    def quaternions(self, t_s: float) -> np.ndarray:
        """(K, 4) orientation quaternions (w, x, y, z) at ``t_s`` [-]."""
        half = 0.5 * self.headings(t_s)
        zeros = np.zeros_like(half)
        return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)

    def bumper_gaps_m(self, t_s: float) -> np.ndarray:
        """(K,) gap from each vehicle's front bumper to the rear of the next vehicle in its
        lane at ``t_s`` [m] (``inf`` for a vehicle alone in its lane)."""
        along = self.along_m(t_s)
        half_length = self.size_m[:, 0] / 2.0
        gaps = np.full(self.n_vehicles, np.inf)
        for index in np.unique(self.lane):
            members = np.flatnonzero(self.lane == index)
            if members.size < 2:
                continue
            order = members[np.argsort(np.mod(along[members], self.period_m))]
            ahead = np.roll(order, -1)
            spacing = np.mod(along[ahead] - along[order], self.period_m)
            gaps[order] = spacing - half_length[order] - half_length[ahead]
        return gaps

    # ----------------------------------------------------------------- MuJoCo
    def mocap_ids(self, model: mujoco.MjModel) -> np.ndarray:
        """(K,) mocap indices of the vehicle bodies in ``model``.

        Raises:
            ValueError: if ``model`` lacks a vehicle body (built without this traffic).
        """
        cached = self._mocap_ids.get(id(model))
        if cached is not None and cached[0]() is model:
            return cached[1]
        ids = np.empty(self.n_vehicles, dtype=int)
        for k, name in enumerate(self.body_names):
            body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if body_id < 0 or model.body_mocapid[body_id] < 0:
                raise ValueError(
                    f"model has no mocap body {name!r}; build the arena with this traffic "
                    f"model (it has {self.n_vehicles} vehicles)"
                )
            ids[k] = model.body_mocapid[body_id]
        self._mocap_ids[id(model)] = (weakref.ref(model), ids)
        return ids

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, t_s: float) -> None:
        """Move the vehicle mocap bodies of ``data`` to their poses at ``t_s`` [s].

        Only ``mocap_pos`` / ``mocap_quat`` change; call ``mujoco.mj_kinematics`` (the
        renderer does) before drawing so geom poses follow.
        """
        if self.n_vehicles == 0:
            return
        ids = self.mocap_ids(model)
        data.mocap_pos[ids] = self.positions(t_s)
        data.mocap_quat[ids] = self.quaternions(t_s)
