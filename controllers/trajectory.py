"""Straight-line reference trajectories with a trapezoidal speed profile, vectorised over drones.

Each drone flies a straight segment from ``start`` to ``goal``. Along the track the speed
follows a trapezoid: constant acceleration ``a_max`` from the start speed up to the cruise
speed ``v_max``, cruise, then constant deceleration ``a_max`` down to the end speed, reaching
the goal exactly at :attr:`WaypointReference.arrival_time_s`. When the hop is too short to
reach ``v_max`` the profile is a triangle whose peak speed is
``sqrt(a_max d + (v_start^2 + v_end^2) / 2)``.

Rest-to-rest (the default, ``start_speed = end_speed = 0``): arrival after
``d / v_max + v_max / a_max`` (trapezoid, d >= v_max^2 / a_max) or ``2 sqrt(d / a_max)``
(triangle).

Continuous flight through waypoints: plan each segment with ``end_speed_mps`` equal to the
next segment's ``start_speed_mps`` (for example both equal to the cruise speed). Before the
segment's start time the reference is the constant-velocity line through ``start`` at the start
speed; after arrival it keeps going past the goal along the same direction at the end speed
(constant velocity, zero acceleration) until the next :meth:`WaypointReference.plan`. At a corner
the reference velocity changes direction in one step; the position loop rounds the corner.

Acceleration preview: by default the sampled acceleration feedforward is the profile's value
``acceleration_lead_s`` = 0.15 s ahead (position and velocity are not shifted), which cancels
most of the attitude + motor lag at the corners of the trapezoid. In the test model a 40 m hop
(V = 20 m/s, a_max = 10 m/s^2) overshoots the goal by 2.0 m without it and by 0.13-0.17 m with
it. The preview only acts once the segment has started; planning ``t0`` at least the lead ahead
of the current time lets it act on the first corner too (max tracking error 0.98 m -> 0.19 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ReferenceSample:
    """Reference for every drone at one instant.

    Attributes:
        position_m: Reference position, (N, 3) [m].
        velocity_mps: Reference velocity, (N, 3) [m/s].
        acceleration_mps2: Reference acceleration, (N, 3) [m/s^2].
        speed_limit_mps: Optional bound for the horizontal velocity command, (N,) [m/s]
            (the segment's cruise speed); None: the controller's own bound applies.
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    speed_limit_mps: np.ndarray | None = None

    @classmethod
    def hover(cls, position_m: np.ndarray) -> ReferenceSample:
        """Hover at rest at ``position_m`` (N, 3) [m]."""
        position = np.array(position_m, dtype=np.float64)
        if position.ndim != 2 or position.shape[1] != 3:
            raise ValueError(f"position_m must have shape (N, 3), got {position.shape}")
        zeros = np.zeros_like(position)
        return cls(position_m=position, velocity_mps=zeros, acceleration_mps2=zeros.copy())


def _per_drone(value: float | np.ndarray, n: int, name: str, *, allow_zero: bool) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise ValueError(f"{name} must be a scalar or shape ({n},), got shape {array.shape}")
    bad = ~np.isfinite(array) | ((array < 0.0) if allow_zero else (array <= 0.0))
    if np.any(bad):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {array[bad].tolist()}")
    return array


DEFAULT_ACCELERATION_LEAD_S = 0.15
"""Default acceleration preview [s]: about the lag from commanded to achieved acceleration of
the default cascade with a 0.04 s motor lag (tuned in tests/test_controllers.py)."""


class WaypointReference:
    """Rest-to-rest (or cruise-to-cruise) straight-line reference for N drones.

    Args:
        n_drones: Number of drones N (>= 1).
        acceleration_lead_s: Preview time of the acceleration feedforward [s], >= 0. The
            sampled acceleration is the profile's acceleration at ``t + lead`` while position and
            velocity are taken at ``t``; this cancels most of the lag between a commanded and an
            achieved acceleration (attitude loop plus motor lag), so the vehicle does not fall
            behind at the corners of the trapezoid. 0 gives the exact profile derivative.

    All drones start holding the origin at t = 0 until :meth:`plan` or :meth:`hold` is called.
    """

    def __init__(
        self, n_drones: int, acceleration_lead_s: float = DEFAULT_ACCELERATION_LEAD_S
    ) -> None:
        if not (np.isfinite(acceleration_lead_s) and acceleration_lead_s >= 0.0):
            raise ValueError(
                f"acceleration_lead_s must be a finite number >= 0, got {acceleration_lead_s!r}"
            )
        self._lead = float(acceleration_lead_s)
        if isinstance(n_drones, bool) or not isinstance(n_drones, int | np.integer):
            raise ValueError(f"n_drones must be an int >= 1, got {n_drones!r}")
        if n_drones < 1:
            raise ValueError(f"n_drones must be >= 1, got {n_drones}")
        n = int(n_drones)
        self._n = n
        self._start = np.zeros((n, 3))
        self._direction = np.zeros((n, 3))
        self._distance = np.zeros(n)
        self._t0 = np.zeros(n)
        self._accel = np.ones(n)
        self._v_start = np.zeros(n)
        self._v_peak = np.zeros(n)
        self._v_end = np.zeros(n)
        self._speed_limit = np.zeros(n)
        # Phase end times relative to t0: accelerate until t1, cruise until t2, brake until t3.
        self._t1 = np.zeros(n)
        self._t2 = np.zeros(n)
        self._t3 = np.zeros(n)
        self._s1 = np.zeros(n)
        self._s2 = np.zeros(n)

    @property
    def n_drones(self) -> int:
        """Number of drones N."""
        return self._n

    @property
    def arrival_time_s(self) -> np.ndarray:
        """Absolute time at which each drone's reference reaches its goal, (N,) [s]."""
        return self._t0 + self._t3

    @property
    def goal_m(self) -> np.ndarray:
        """Current goal of each drone, (N, 3) [m] (a copy)."""
        return self._start + self._direction * self._distance[:, None]

    @property
    def cruise_speed_mps(self) -> np.ndarray:
        """Peak along-track speed of each planned segment, (N,) [m/s] (a copy)."""
        return self._v_peak.copy()

    def _check_points(self, value: np.ndarray, name: str) -> np.ndarray:
        array = np.asarray(value, dtype=np.float64)
        if array.shape != (self._n, 3):
            raise ValueError(f"{name} must have shape ({self._n}, 3), got {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} must be finite")
        return array

    def _check_mask(self, mask: np.ndarray | None) -> np.ndarray:
        if mask is None:
            return np.ones(self._n, dtype=bool)
        array = np.asarray(mask)
        if array.shape != (self._n,) or array.dtype != np.bool_:
            raise ValueError(
                f"mask must be a bool array of shape ({self._n},), got {array.dtype} {array.shape}"
            )
        return array

    @staticmethod
    def _check_time(t_s: float, name: str) -> float:
        value = float(t_s)
        if not np.isfinite(value):
            raise ValueError(f"{name} must be finite, got {t_s!r}")
        return value

    def plan(
        self,
        start_m: np.ndarray,
        goal_m: np.ndarray,
        t0_s: float,
        v_max_mps: float | np.ndarray,
        a_max_mps2: float | np.ndarray,
        mask: np.ndarray | None = None,
        *,
        start_speed_mps: float | np.ndarray = 0.0,
        end_speed_mps: float | np.ndarray = 0.0,
    ) -> None:
        """Plan a straight segment per drone starting at absolute time ``t0_s``.

        Args:
            start_m: Segment start points, (N, 3) [m].
            goal_m: Segment end points, (N, 3) [m].
            t0_s: Absolute start time [s].
            v_max_mps: Cruise speed, scalar or (N,) [m/s], > 0.
            a_max_mps2: Along-track acceleration limit, scalar or (N,) [m/s^2], > 0.
            mask: Optional (N,) bool; only these drones are re-planned (the others keep
                their segments; their rows of the other arguments are ignored).
            start_speed_mps: Along-track speed at ``start``, scalar or (N,) [m/s], in
                [0, v_max]. Zero (default) starts at rest.
            end_speed_mps: Along-track speed at ``goal``, scalar or (N,) [m/s], in
                [0, v_max]. Zero (default) stops at the goal.

        Raises:
            ValueError: On a wrong shape, a non-finite value, v_max or a_max <= 0, boundary
                speeds outside [0, v_max], a zero-length segment with a nonzero boundary speed,
                or a segment too short to change speed from start_speed to end_speed at a_max.
        """
        n = self._n
        start = self._check_points(start_m, "start_m")
        goal = self._check_points(goal_m, "goal_m")
        t0 = self._check_time(t0_s, "t0_s")
        v_max = _per_drone(v_max_mps, n, "v_max_mps", allow_zero=False)
        a_max = _per_drone(a_max_mps2, n, "a_max_mps2", allow_zero=False)
        v_s = _per_drone(start_speed_mps, n, "start_speed_mps", allow_zero=True)
        v_e = _per_drone(end_speed_mps, n, "end_speed_mps", allow_zero=True)
        sel = self._check_mask(mask)
        if np.any((v_s > v_max) & sel) or np.any((v_e > v_max) & sel):
            raise ValueError(
                f"start_speed_mps and end_speed_mps must be <= v_max_mps, got start "
                f"{v_s[sel].tolist()}, end {v_e[sel].tolist()}, v_max {v_max[sel].tolist()}"
            )
        delta = goal - start
        distance = np.linalg.norm(delta, axis=1)
        moving = distance > 1e-12
        if np.any(sel & ~moving & ((v_s > 0.0) | (v_e > 0.0))):
            raise ValueError("a zero-length segment must start and end at rest")
        reachable = np.abs(v_e**2 - v_s**2) <= 2.0 * a_max * distance * (1.0 + 1e-9) + 1e-12
        if np.any(sel & ~reachable):
            bad = np.flatnonzero(sel & ~reachable)
            raise ValueError(
                f"segments of drones {bad.tolist()} are too short ({distance[bad].tolist()} m) "
                f"to change speed from {v_s[bad].tolist()} to {v_e[bad].tolist()} m/s at "
                f"a_max {a_max[bad].tolist()} m/s^2"
            )
        direction = np.divide(
            delta, distance[:, None], out=np.zeros_like(delta), where=moving[:, None]
        )
        # Peak speed: cruise at v_max if there is room, else the triangle's apex.
        apex = np.sqrt(np.maximum(a_max * distance + 0.5 * (v_s**2 + v_e**2), 0.0))
        v_peak = np.maximum(np.minimum(v_max, apex), np.maximum(v_s, v_e))
        t1 = (v_peak - v_s) / a_max
        s1 = (v_peak**2 - v_s**2) / (2.0 * a_max)
        s_brake = (v_peak**2 - v_e**2) / (2.0 * a_max)
        s2 = np.maximum(distance - s_brake, s1)
        cruise_time = np.divide(s2 - s1, v_peak, out=np.zeros(n), where=v_peak > 0.0)
        t2 = t1 + cruise_time
        t3 = t2 + (v_peak - v_e) / a_max

        self._start[sel] = start[sel]
        self._direction[sel] = direction[sel]
        self._distance[sel] = distance[sel]
        self._t0[sel] = t0
        self._accel[sel] = a_max[sel]
        self._v_start[sel] = v_s[sel]
        self._v_peak[sel] = v_peak[sel]
        self._v_end[sel] = v_e[sel]
        self._speed_limit[sel] = v_max[sel]
        self._t1[sel] = t1[sel]
        self._t2[sel] = t2[sel]
        self._t3[sel] = t3[sel]
        self._s1[sel] = s1[sel]
        self._s2[sel] = s2[sel]

    def hold(self, position_m: np.ndarray, t0_s: float, mask: np.ndarray | None = None) -> None:
        """Hover reference at ``position_m`` (N, 3) [m] from ``t0_s`` [s] on (masked drones)."""
        position = self._check_points(position_m, "position_m")
        self.plan(position, position, t0_s, 1.0, 1.0, mask)
        sel = self._check_mask(mask)
        # No segment speed: the controller's own horizontal speed bound applies.
        self._speed_limit[sel] = np.inf

    def sample(self, t_s: float) -> ReferenceSample:
        """Reference of every drone at absolute time ``t_s`` [s].

        Before ``t0`` the reference is the start point (moving at the start speed, if any);
        after arrival it is the goal at rest (or moving on at the end speed).
        """
        tau = self._check_time(t_s, "t_s") - self._t0
        a = self._accel
        t_acc = np.clip(tau, 0.0, self._t1)
        t_cruise = np.clip(tau - self._t1, 0.0, self._t2 - self._t1)
        t_brake = np.clip(tau - self._t2, 0.0, self._t3 - self._t2)
        before = np.minimum(tau, 0.0)
        after = np.maximum(tau - self._t3, 0.0)
        along = (
            self._v_start * (before + t_acc)
            + 0.5 * a * t_acc**2
            + self._v_peak * (t_cruise + t_brake)
            - 0.5 * a * t_brake**2
            + self._v_end * after
        )
        speed = np.where(
            tau < self._t1,
            self._v_start + a * t_acc,
            np.where(tau < self._t2, self._v_peak, self._v_peak - a * t_brake),
        )
        speed = np.where(tau < 0.0, self._v_start, np.where(tau >= self._t3, self._v_end, speed))
        lead = tau + self._lead
        accel = np.where(
            (lead >= 0.0) & (lead < self._t1),
            a,
            np.where((lead >= self._t2) & (lead < self._t3), -a, 0.0),
        )
        d = self._direction
        return ReferenceSample(
            position_m=self._start + d * along[:, None],
            velocity_mps=d * speed[:, None],
            acceleration_mps2=d * accel[:, None],
            speed_limit_mps=self._speed_limit.copy(),
        )
