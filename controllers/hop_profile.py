"""The governor's reference for a straight hop from rest, stepped alone (no drone, no
physics): the hop profile the calibrated surrogate (:mod:`maup_mj.surrogate`) is built on, from
the same :func:`~maup_mj.controllers.governor.governor_step` the MuJoCo backend flies, not a
second trapezoid formula.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from maup_mj import numba_cache
from maup_mj.numba_cache import KERNEL_OPTIONS, drop_stale_cache

from . import governor as _governor_module
from .governor import DEFAULT_GENTLE_DISTANCE_M, GovernorState, ReferenceGovernor, governor_step

drop_stale_cache(__file__, [numba_cache.__file__, _governor_module.__file__])
_jit = njit(**KERNEL_OPTIONS)


@_jit
def _fly_profile(
    state: GovernorState,
    step_s: float,
    through_speed_factor: float,
    speed_out: np.ndarray,
    accel_out: np.ndarray,
) -> None:
    """Step every reference of ``state`` with no preview; record along-x speed and acceleration.

    ``speed_out[k, i]`` is drone i's speed at the middle of step k [m/s] (exact for the
    constant-acceleration step) and ``accel_out[k, i]`` the step's acceleration [m/s^2].
    """
    n = state.position_m.shape[0]
    for k in range(speed_out.shape[0]):
        t_s = k * step_s
        for i in range(n):
            v0 = state.velocity_mps[i, 0]
            governor_step(state, i, t_s, step_s, 0.0, through_speed_factor)
            accel = (state.velocity_mps[i, 0] - v0) / step_s
            speed_out[k, i] = v0 + 0.5 * step_s * accel
            accel_out[k, i] = accel


def rest_to_rest_profile(
    distance_m: np.ndarray,
    cruise_speed_mps: float,
    max_accel_mps2: float,
    duration_s: float,
    step_s: float,
    gentle_distance_m: float = DEFAULT_GENTLE_DISTANCE_M,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``stop``-mode reference of a straight hop from rest for every distance.

    The same governor the MuJoCo backend flies (no acceleration preview, which changes only
    what the controller is handed), started at rest at the origin towards (d, 0, 0) at t = 0.

    Args:
        distance_m: Hop distances d >= 0, (D,) [m].
        cruise_speed_mps: Cruise speed V > 0 [m/s].
        max_accel_mps2: Acceleration bound a_max > 0 [m/s^2].
        duration_s: Time to fly, a positive multiple of ``step_s`` [s].
        step_s: Governor step [s] (the backend uses its control period).
        gentle_distance_m: As in :func:`set_waypoints` [m].

    Returns:
        (speed at the middle of each step, (S, D) [m/s]; acceleration of each step, (S, D)
        [m/s^2]; arrival time of each hop, (D,) [s], inf when it does not arrive within
        ``duration_s``).

    Raises:
        ValueError: On a negative or non-finite distance, or bad times.
    """
    d = np.ascontiguousarray(distance_m, dtype=np.float64).reshape(-1)
    if d.size == 0 or not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ValueError("distance_m must be a non-empty array of finite distances >= 0 m")
    steps = round(duration_s / step_s)
    if step_s <= 0.0 or steps < 1 or abs(steps * step_s - duration_s) > 1e-9 * duration_s:
        raise ValueError(
            f"duration_s = {duration_s!r} must be a positive multiple of step_s = {step_s!r}"
        )
    governor = ReferenceGovernor(d.size, "stop", 0.0, gentle_distance_m=gentle_distance_m)
    governor.hold(np.zeros((d.size, 3)), 0.0)
    goal = np.zeros((d.size, 3))
    goal[:, 0] = d
    governor.set_waypoints(goal, 0.0, duration_s, cruise_speed_mps, max_accel_mps2)
    speed = np.empty((steps, d.size))
    accel = np.empty((steps, d.size))
    _fly_profile(governor.state, float(step_s), governor.through_speed_factor, speed, accel)
    return speed, accel, governor.state.arrival_s.copy()
