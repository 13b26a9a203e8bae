"""Waypoint reference that continues from its current state: a bounded-acceleration governor.

Each drone's reference is a virtual point mass (position, velocity) that is steered towards
the current waypoint with an acceleration of norm at most ``a_max``. A new waypoint changes
only the goal, never the reference's position or velocity, so the reference velocity is
continuous across slot boundaries by construction (the backend measures the jump anyway).

Two waypoint modes:

* ``stop`` (the paper's "fly, then hover"): speed up towards the cruise speed V, cruise, and
  brake onto the waypoint. Braking starts when the along-track speed reaches the braking
  curve ``sqrt(2 a_max d)`` (d: distance to go) and then uses the constant deceleration
  ``v^2 / (2 d)`` that stops exactly on the waypoint (this deceleration is invariant under
  exact constant-acceleration steps, so the discrete reference lands on the goal). From
  rest, a straight hop reproduces the trapezoid profile: arrival after
  ``d / V + V / a_max`` (or ``2 sqrt(d / a_max)`` when V is not reached). Velocity across the
  goal direction (after a turn) is removed with the acceleration left over.
* ``through``: arrive at the waypoint at the slot end and carry on from that state. The
  speed aimed for is the one that arrives on time, ``d / (t_end - t)``, bounded by
  ``through_speed_factor x V`` (catching up a hop that a turn or the start from rest delayed);
  once the waypoint is passed the reference coasts at constant velocity until the next
  waypoint, so consecutive slots join without braking.

A hop that cannot be finished in its slot keeps flying in the next one from where it is; the
backend reports it as not reached, with the residual distance.

Short hops from rest are gentle: below :data:`DEFAULT_GENTLE_DISTANCE_M` the acceleration
limit of the hop scales with its length, so a hop of d < d_gentle takes 2 sqrt(d_gentle /
a_max) whatever d (a triangle profile peaking at sqrt(a_max d_gentle) d / d_gentle). Without
this a 1 cm correction would be flown with the full a_max for a few milliseconds: a tilt kick
that costs as much as a metre hop. Hops from a moving reference keep the full a_max (braking
may need it).

Acceleration preview: the acceleration handed to the controller is the governor's
acceleration ``lead_s`` ahead, obtained by flying a copy of the governor forward in
:data:`PREVIEW_SUBSTEPS` steps (position and velocity are not shifted). This cancels most of
the attitude and motor lag at the corners of the speed profile.

Every function here is compiled with numba and also runs as plain Python through ``.py_func``
(or ``NUMBA_DISABLE_JIT=1``): the fused MuJoCo slot loop and any Python caller use this one
implementation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from maup_mj import numba_cache
from maup_mj.numba_cache import INLINED_OPTIONS, KERNEL_OPTIONS, drop_stale_cache
from maup_mj.params import DEFAULT_WAYPOINT_MODE, WAYPOINT_MODES

drop_stale_cache(__file__, [numba_cache.__file__])
# Loop kernels and the per-drone functions they inline (see numba_cache.INLINED_OPTIONS).
_jit = njit(**KERNEL_OPTIONS)
_jit_inline = njit(**INLINED_OPTIONS)

DEFAULT_ACCELERATION_LEAD_S = 0.15
"""Default acceleration preview [s]: a tuning choice of the order of the lag from commanded
to achieved acceleration of the default cascade (attitude loop plus motor response)."""

DEFAULT_THROUGH_SPEED_FACTOR = 1.5
"""In ``through`` mode the reference may fly up to this multiple of the cruise speed V to
arrive at the waypoint at the slot end after a delay [-]."""

DEFAULT_GENTLE_DISTANCE_M = 10.0
"""A hop started from (near) rest that is shorter than this uses a proportionally lower
acceleration limit, a_max d / d_gentle [m]: every such hop then takes the same
2 sqrt(d_gentle / a_max) (2 s with the defaults) instead of a maximum-acceleration kick, so a
centimetre correction costs centimetre energy (see the module docstring)."""

GENTLE_START_SPEED_MPS = 0.5
"""Reference speed below which a new waypoint counts as a start from rest [m/s]."""

PREVIEW_SUBSTEPS = 3
"""Steps of the forward copy that gives the acceleration preview."""

_ARRIVED_TOLERANCE_M = 1e-6


class GovernorState(NamedTuple):
    """Per-drone governor state, arrays over N drones (numba takes the tuple as is).

    Attributes:
        position_m: Reference position, (N, 3) [m].
        velocity_mps: Reference velocity, (N, 3) [m/s].
        goal_m: Current waypoint, (N, 3) [m].
        cruise_speed_mps: Cruise speed V, (N,) [m/s] (> 0).
        max_accel_mps2: Acceleration bound a_max, (N,) [m/s^2] (> 0).
        through: 1.0 for ``through`` mode, 0.0 for ``stop``, (N,).
        slot_end_s: Absolute time the waypoint is due in ``through`` mode, (N,) [s].
        arrival_s: Absolute time the reference reached the waypoint, (N,) [s]; inf until then.
        speed_limit_mps: Horizontal speed bound handed to the controller, (N,) [m/s].
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    goal_m: np.ndarray
    cruise_speed_mps: np.ndarray
    max_accel_mps2: np.ndarray
    through: np.ndarray
    slot_end_s: np.ndarray
    arrival_s: np.ndarray
    speed_limit_mps: np.ndarray


def new_governor_state(n_drones: int) -> GovernorState:
    """A state of ``n_drones`` references at rest at the origin (arrived at t = 0)."""
    if isinstance(n_drones, bool) or not isinstance(n_drones, int | np.integer) or n_drones < 1:
        raise ValueError(f"n_drones must be an int >= 1, got {n_drones!r}")
    n = int(n_drones)
    return GovernorState(
        position_m=np.zeros((n, 3)),
        velocity_mps=np.zeros((n, 3)),
        goal_m=np.zeros((n, 3)),
        cruise_speed_mps=np.ones(n),
        max_accel_mps2=np.ones(n),
        through=np.zeros(n),
        slot_end_s=np.zeros(n),
        arrival_s=np.zeros(n),
        speed_limit_mps=np.full(n, np.inf),
    )


def governor_rows(state: GovernorState, rows: slice) -> GovernorState:
    """Views of the rows ``rows`` of every array of ``state`` (writes go through)."""
    return GovernorState(*(array[rows] for array in state))


@_jit_inline
def _clip_norm(x: float, y: float, z: float, limit: float) -> tuple:
    norm = math.sqrt(x * x + y * y + z * z)
    if norm > limit:
        scale = limit / norm
        return (x * scale, y * scale, z * scale), True
    return (x, y, z), False


@_jit_inline
def _steer(speed: float, u: tuple, velocity: tuple, step_s: float, max_accel: float) -> tuple:
    """Acceleration (norm <= max_accel) taking ``velocity`` to ``speed`` along ``u`` in one step."""
    a, _ = _clip_norm(
        (speed * u[0] - velocity[0]) / step_s,
        (speed * u[1] - velocity[1]) / step_s,
        (speed * u[2] - velocity[2]) / step_s,
        max_accel,
    )
    return a


@_jit_inline
def governor_acceleration(
    position: tuple,
    velocity: tuple,
    goal: tuple,
    cruise_speed: float,
    max_accel: float,
    through: bool,
    time_left_s: float,
    step_s: float,
    through_speed_factor: float,
) -> tuple:
    """The governor's acceleration for one step of ``step_s`` [s] (the steering law).

    Args:
        position, velocity, goal: 3-tuples [m], [m/s], [m].
        cruise_speed: V [m/s]. max_accel: a_max [m/s^2].
        through: ``through`` mode (else ``stop``).
        time_left_s: Time until the waypoint is due (``through`` mode) [s].
        step_s: Step the acceleration is held for [s] (> 0).
        through_speed_factor: Bound on the ``through`` speed as a multiple of V.

    Returns:
        (acceleration 3-tuple [m/s^2], time to stop on the goal [s] or -1 when not braking
        onto it).
    """
    ex, ey, ez = goal[0] - position[0], goal[1] - position[1], goal[2] - position[2]
    d = math.sqrt(ex * ex + ey * ey + ez * ez)
    vx, vy, vz = velocity
    if d < _ARRIVED_TOLERANCE_M:
        # On the goal: stop (through mode only gets here between waypoints).
        return _steer(0.0, (0.0, 0.0, 0.0), velocity, step_s, max_accel), -1.0
    ux, uy, uz = ex / d, ey / d, ez / d
    if through:
        if time_left_s <= 1e-9:
            return (0.0, 0.0, 0.0), -1.0  # due: carry on at the current velocity
        speed = min(through_speed_factor * cruise_speed, d / time_left_s)
        return _steer(speed, (ux, uy, uz), velocity, step_s, max_accel), -1.0
    along = vx * ux + vy * uy + vz * uz
    if along > 0.0 and along * along >= 2.0 * max_accel * d * (1.0 - 1e-6):
        # On the braking curve: the constant deceleration that stops on the goal.
        brake = along * along / (2.0 * d)
        lx, ly, lz = vx - along * ux, vy - along * uy, vz - along * uz
        room = math.sqrt(max(max_accel * max_accel - brake * brake, 0.0))
        lateral, _ = _clip_norm(-lx / step_s, -ly / step_s, -lz / step_s, room)
        a = (
            -brake * ux + lateral[0],
            -brake * uy + lateral[1],
            -brake * uz + lateral[2],
        )
        return a, along / brake
    # Aim at the braking curve where the step will end, so the step does not overshoot it.
    ahead = max(d - max(along, 0.0) * step_s, 0.0)
    speed = min(cruise_speed, math.sqrt(2.0 * max_accel * ahead))
    return _steer(speed, (ux, uy, uz), velocity, step_s, max_accel), -1.0


@_jit_inline
def _advance(
    position: tuple,
    velocity: tuple,
    accel: tuple,
    step_s: float,
) -> tuple:
    """Exact constant-acceleration step: (position, velocity) after ``step_s`` [s]."""
    half = 0.5 * step_s * step_s
    p = (
        position[0] + velocity[0] * step_s + accel[0] * half,
        position[1] + velocity[1] * step_s + accel[1] * half,
        position[2] + velocity[2] * step_s + accel[2] * half,
    )
    v = (
        velocity[0] + accel[0] * step_s,
        velocity[1] + accel[1] * step_s,
        velocity[2] + accel[2] * step_s,
    )
    return p, v


@_jit_inline
def _row(a: np.ndarray, i: int) -> tuple:
    return (a[i, 0], a[i, 1], a[i, 2])


@_jit_inline
def _stops_within(
    position: tuple, velocity: tuple, goal: tuple, max_accel: float, step_s: float
) -> bool:
    """True when the reference is within one braking step of the goal and nearly at rest."""
    ex, ey, ez = goal[0] - position[0], goal[1] - position[1], goal[2] - position[2]
    d = math.sqrt(ex * ex + ey * ey + ez * ez)
    speed = math.sqrt(velocity[0] ** 2 + velocity[1] ** 2 + velocity[2] ** 2)
    return speed <= 1.01 * max_accel * step_s and d <= speed * step_s + 1e-9


@_jit_inline
def _steering(
    state: GovernorState,
    i: int,
    position: tuple,
    velocity: tuple,
    t_s: float,
    step_s: float,
    through_speed_factor: float,
) -> tuple:
    """:func:`governor_acceleration` at ``position``, ``velocity`` and ``t_s`` with drone
    ``i``'s goal, speeds, mode and slot end."""
    return governor_acceleration(
        position, velocity, _row(state.goal_m, i), state.cruise_speed_mps[i],
        state.max_accel_mps2[i], state.through[i] != 0.0, state.slot_end_s[i] - t_s, step_s,
        through_speed_factor,
    )  # fmt: skip


@_jit_inline
def governor_start(
    state: GovernorState, i: int, t_s: float, step_s: float, through_speed_factor: float
) -> tuple:
    """(acceleration over the step [m/s^2], time to stop on the goal [s] or -1) of drone ``i``
    at ``t_s``: zero once arrived (stopped on the goal, or coasting past it)."""
    if state.arrival_s[i] <= t_s:
        return (0.0, 0.0, 0.0), -1.0
    position, velocity = _row(state.position_m, i), _row(state.velocity_mps, i)
    return _steering(state, i, position, velocity, t_s, step_s, through_speed_factor)


@_jit_inline
def preview_substep(
    state: GovernorState, i: int, p: tuple, v: tuple, t_s: float, sub_s: float, factor: float
) -> tuple:
    """One substep of drone ``i``'s acceleration preview (a copy of the reference flown ahead):
    (position, velocity, time, False) after ``sub_s``, or the copy unchanged with True where
    it stops on its goal within the substep."""
    a, stops = _steering(state, i, p, v, t_s, sub_s, factor)
    if stops >= 0.0 and stops <= sub_s:
        return p, v, t_s, True
    p, v = _advance(p, v, a, sub_s)
    return p, v, t_s + sub_s, False


@_jit_inline
def preview_result(
    state: GovernorState,
    i: int,
    p: tuple,
    v: tuple,
    t_s: float,
    stopped: bool,
    sub_s: float,
    factor: float,
) -> tuple:
    """The previewed acceleration [m/s^2] where the copy ended: zero if it stopped on the goal
    in ``stop`` mode."""
    if stopped and state.through[i] == 0.0:
        return (0.0, 0.0, 0.0)
    a, _ = _steering(state, i, p, v, t_s, sub_s, factor)
    # The coarse copy can end a hair from the goal, where v^2 / (2 d) is ill-conditioned.
    preview, _ = _clip_norm(a[0], a[1], a[2], state.max_accel_mps2[i])
    return preview


@_jit_inline
def advance_governor(
    state: GovernorState, i: int, t_s: float, step_s: float, accel: tuple, stop_in: float
) -> None:
    """Advance drone ``i``'s reference from ``t_s`` over ``step_s`` by :func:`governor_start`'s
    ``accel`` and ``stop_in``, recording its arrival time."""
    position, velocity = _row(state.position_m, i), _row(state.velocity_mps, i)
    goal = _row(state.goal_m, i)
    through = state.through[i] != 0.0
    arrived = state.arrival_s[i] <= t_s
    if arrived and not through:
        new_p, new_v = goal, (0.0, 0.0, 0.0)
    elif stop_in >= 0.0 and stop_in <= step_s + 1e-6:
        new_p, new_v = goal, (0.0, 0.0, 0.0)  # lands on the goal within this step
        state.arrival_s[i] = t_s + stop_in
    elif not through and _stops_within(position, velocity, goal, state.max_accel_mps2[i], step_s):
        # Following the braking curve by the steering law rather than on it exactly.
        new_p, new_v = goal, (0.0, 0.0, 0.0)
        state.arrival_s[i] = t_s + step_s
    else:
        new_p, new_v = _advance(position, velocity, accel, step_s)
        if through and not arrived:
            # Passed the waypoint within the step: arrival time by the along-track speed.
            ex, ey, ez = goal[0] - position[0], goal[1] - position[1], goal[2] - position[2]
            d = math.sqrt(ex * ex + ey * ey + ez * ez)
            nx, ny, nz = goal[0] - new_p[0], goal[1] - new_p[1], goal[2] - new_p[2]
            passed = nx * ex + ny * ey + nz * ez <= 0.0
            if d < _ARRIVED_TOLERANCE_M or passed:
                speed = math.sqrt(new_v[0] ** 2 + new_v[1] ** 2 + new_v[2] ** 2)
                state.arrival_s[i] = t_s + min(d / max(speed, 1e-12), step_s)
    for k in range(3):
        state.position_m[i, k] = new_p[k]
        state.velocity_mps[i, k] = new_v[k]


# The hot path's governor (per drone, per control period), inlined into the loop kernels; the
# fused slot loop runs the same pieces as passes over its drones (compiled._governor_passes).
@_jit_inline
def governor_step(
    state: GovernorState,
    i: int,
    t_s: float,
    step_s: float,
    lead_s: float,
    through_speed_factor: float,
) -> tuple:
    """Reference of drone ``i`` at ``t_s`` [s], then advance its state to ``t_s + step_s``.

    Returns:
        (position 3-tuple [m], velocity [m/s], previewed acceleration [m/s^2], speed limit
        [m/s]) at ``t_s``; the previewed acceleration is the governor's acceleration
        ``lead_s`` later (see the module docstring).
    """
    position, velocity = _row(state.position_m, i), _row(state.velocity_mps, i)
    accel, stop_in = governor_start(state, i, t_s, step_s, through_speed_factor)
    preview = accel
    if lead_s > 0.0 and not state.arrival_s[i] <= t_s:
        # Acceleration preview: fly a copy forward by the lead.
        sub = lead_s / PREVIEW_SUBSTEPS
        p, v, t, stopped = position, velocity, t_s, False
        for _ in range(PREVIEW_SUBSTEPS):
            p, v, t, stopped = preview_substep(state, i, p, v, t, sub, through_speed_factor)
            if stopped:
                break
        preview = preview_result(state, i, p, v, t, stopped, sub, through_speed_factor)
    advance_governor(state, i, t_s, step_s, accel, stop_in)
    return position, velocity, preview, state.speed_limit_mps[i]


@_jit
def set_waypoints(
    state: GovernorState,
    goal: np.ndarray,
    mask: np.ndarray,
    t0_s: float,
    slot_s: float,
    cruise_speed_mps: float,
    max_accel_mps2: float,
    through: bool,
    through_speed_factor: float,
    gentle_distance_m: float,
) -> None:
    """Give the masked drones new waypoints ``goal`` (N, 3) [m] at ``t0_s`` [s].

    Unmasked drones hold: their goal becomes their reference position and they stop there
    (``stop`` mode). The reference position and velocity are never changed here. A masked
    drone starting from (near) rest towards a goal closer than ``gentle_distance_m`` [m] gets
    the acceleration limit ``max_accel_mps2 d / gentle_distance_m`` (0 disables this).
    """
    n = state.position_m.shape[0]
    for i in range(n):
        state.slot_end_s[i] = t0_s + slot_s
        state.cruise_speed_mps[i] = cruise_speed_mps
        state.max_accel_mps2[i] = max_accel_mps2
        if mask[i] and gentle_distance_m > 0.0:
            d = 0.0
            speed = 0.0
            for k in range(3):
                d += (goal[i, k] - state.position_m[i, k]) ** 2
                speed += state.velocity_mps[i, k] ** 2
            d = math.sqrt(d)
            if math.sqrt(speed) < GENTLE_START_SPEED_MPS and d < gentle_distance_m:
                state.max_accel_mps2[i] = max_accel_mps2 * max(d / gentle_distance_m, 1e-6)
        if mask[i]:
            for k in range(3):
                state.goal_m[i, k] = goal[i, k]
            state.through[i] = 1.0 if through else 0.0
            state.speed_limit_mps[i] = cruise_speed_mps * (through_speed_factor if through else 1.0)
        else:
            for k in range(3):
                state.goal_m[i, k] = state.position_m[i, k]
            state.through[i] = 0.0
            state.speed_limit_mps[i] = math.inf
        d = 0.0
        speed = 0.0
        for k in range(3):
            d += (state.goal_m[i, k] - state.position_m[i, k]) ** 2
            speed += state.velocity_mps[i, k] ** 2
        if d < _ARRIVED_TOLERANCE_M**2 and speed < 1e-18:
            state.arrival_s[i] = t0_s  # already there, at rest
        else:
            state.arrival_s[i] = math.inf


def hold_at(state: GovernorState, position_m: np.ndarray, t_s: float) -> None:
    """Put every reference at rest on ``position_m`` (N, 3) [m], arrived at ``t_s`` [s]."""
    position = np.asarray(position_m, dtype=np.float64)
    if position.shape != state.position_m.shape or not np.all(np.isfinite(position)):
        raise ValueError(
            f"position_m must be finite with shape {state.position_m.shape}, got {position.shape}"
        )
    state.position_m[:] = position
    state.goal_m[:] = position
    state.velocity_mps[:] = 0.0
    state.through[:] = 0.0
    state.arrival_s[:] = t_s
    state.slot_end_s[:] = t_s
    state.speed_limit_mps[:] = np.inf


class ReferenceGovernor:
    """Convenience wrapper of :class:`GovernorState` for N drones (planning, sampling).

    Args:
        n_drones: Number of drones N (>= 1).
        mode: ``"stop"`` or ``"through"`` (see the module docstring).
        acceleration_lead_s: Acceleration preview [s] (>= 0).
        through_speed_factor: Bound on the ``through`` speed as a multiple of V (>= 1).
        gentle_distance_m: Hops from rest shorter than this get a proportionally lower
            acceleration limit [m] (>= 0; 0 disables).
    """

    def __init__(
        self,
        n_drones: int,
        mode: str = DEFAULT_WAYPOINT_MODE,
        acceleration_lead_s: float = DEFAULT_ACCELERATION_LEAD_S,
        through_speed_factor: float = DEFAULT_THROUGH_SPEED_FACTOR,
        gentle_distance_m: float = DEFAULT_GENTLE_DISTANCE_M,
    ) -> None:
        if mode not in WAYPOINT_MODES:
            raise ValueError(f"waypoint mode {mode!r} is not one of {WAYPOINT_MODES}")
        if not (math.isfinite(acceleration_lead_s) and acceleration_lead_s >= 0.0):
            raise ValueError(
                f"acceleration_lead_s must be a finite number >= 0 s, got {acceleration_lead_s!r}"
            )
        if not (math.isfinite(through_speed_factor) and through_speed_factor >= 1.0):
            raise ValueError(
                f"through_speed_factor must be a finite number >= 1, got {through_speed_factor!r}"
            )
        if not (math.isfinite(gentle_distance_m) and gentle_distance_m >= 0.0):
            raise ValueError(
                f"gentle_distance_m must be a finite number >= 0 m, got {gentle_distance_m!r}"
            )
        self.gentle_distance_m = float(gentle_distance_m)
        self.state = new_governor_state(n_drones)
        self.mode = mode
        self.acceleration_lead_s = float(acceleration_lead_s)
        self.through_speed_factor = float(through_speed_factor)

    @property
    def n_drones(self) -> int:
        """Number of drones N."""
        return int(self.state.position_m.shape[0])

    def hold(self, position_m: np.ndarray, t_s: float) -> None:
        """Every reference at rest on ``position_m`` (N, 3) [m] from ``t_s`` [s]."""
        hold_at(self.state, position_m, t_s)

    def set_waypoints(
        self,
        goal_m: np.ndarray,
        t0_s: float,
        slot_s: float,
        cruise_speed_mps: float,
        max_accel_mps2: float,
        mask: np.ndarray | None = None,
    ) -> None:
        """New waypoints (N, 3) [m] for the masked drones at ``t0_s`` (see :func:`set_waypoints`).

        Raises:
            ValueError: On a wrong shape, a non-finite goal or non-positive V, a_max, slot.
        """
        n = self.n_drones
        goal = np.ascontiguousarray(goal_m, dtype=np.float64)
        if goal.shape != (n, 3) or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal_m must be finite with shape ({n}, 3), got {goal.shape}")
        for name, value in (
            ("slot_s", slot_s),
            ("cruise_speed_mps", cruise_speed_mps),
            ("max_accel_mps2", max_accel_mps2),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        active = np.ones(n, dtype=np.bool_) if mask is None else np.asarray(mask, dtype=np.bool_)
        if active.shape != (n,):
            raise ValueError(f"mask must have shape ({n},), got {active.shape}")
        set_waypoints(
            self.state,
            goal,
            active,
            float(t0_s),
            float(slot_s),
            float(cruise_speed_mps),
            float(max_accel_mps2),
            self.mode == "through",
            self.through_speed_factor,
            self.gentle_distance_m,
        )

    def step(self, t_s: float, step_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """References at ``t_s`` (positions, velocities, previewed accelerations, (N, 3)),
        then advance every state by ``step_s`` [s]."""
        n = self.n_drones
        out = np.empty((3, n, 3))
        for i in range(n):
            p, v, a, _ = governor_step(
                self.state, i, t_s, step_s, self.acceleration_lead_s, self.through_speed_factor
            )
            out[0, i], out[1, i], out[2, i] = p, v, a
        return out[0], out[1], out[2]
