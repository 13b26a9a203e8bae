"""The action mapping shared by every backend, policy and learner.

The paper's action per UAV and slot is a direction w in [0, 2 pi] and a distance d in
[0, d_max]. A learner acting on w directly would face a discontinuity at w = 0 = 2 pi, so
the action is a point a = (a_x, a_y, a_d) of the cube [-1, 1]^3:

* direction w = atan2(a_y, a_x) (the 2-D vector (a_x, a_y) needs no particular length;
  (0, 0) maps to w = 0),
* distance  d = d_max (a_d + 1) / 2.

:func:`encode_actions` is the inverse (it returns the unit direction vector).
"""

from __future__ import annotations

import numpy as np

ACTION_DIM = 3
"""Components per UAV action: direction x, direction y, distance fraction."""

_TOLERANCE = 1e-6


def validate_actions(actions: np.ndarray, expected_shape: tuple[int, ...]) -> np.ndarray:
    """Return ``actions`` as a float64 array after checking shape, finiteness and bounds.

    Raises:
        ValueError: naming the shape, the non-finite entries or the out-of-range value.
    """
    array = np.asarray(actions, dtype=float)
    if array.shape != expected_shape:
        raise ValueError(
            f"actions have shape {array.shape}, expected {expected_shape} "
            f"(worlds, UAVs, {ACTION_DIM}) with components (dir_x, dir_y, distance) in [-1, 1]"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(
            f"actions contain NaN or inf at indices {np.argwhere(~np.isfinite(array))[:4].tolist()}"
        )
    worst = float(np.max(np.abs(array))) if array.size else 0.0
    if worst > 1.0 + _TOLERANCE:
        raise ValueError(
            f"action components must lie in [-1, 1], got a value of magnitude {worst:.6g}"
        )
    return np.clip(array, -1.0, 1.0)


def decode_actions(actions: np.ndarray, max_distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Map actions (..., 3) to (direction w in [0, 2 pi) [rad], distance d in [0, d_max] [m])."""
    direction = np.mod(np.arctan2(actions[..., 1], actions[..., 0]), 2.0 * np.pi)
    distance = max_distance_m * 0.5 * (actions[..., 2] + 1.0)
    return direction, distance


def encode_actions(
    direction_rad: np.ndarray | float, distance_m: np.ndarray | float, max_distance_m: float
) -> np.ndarray:
    """Inverse of :func:`decode_actions`: (w [rad], d [m]) -> actions (..., 3) in [-1, 1]."""
    w = np.asarray(direction_rad, dtype=float)
    d = np.asarray(distance_m, dtype=float)
    if np.any(d < 0) or np.any(d > max_distance_m * (1 + _TOLERANCE)):
        raise ValueError(f"distance_m must lie in [0, {max_distance_m}] m")
    w, d = np.broadcast_arrays(w, d)
    fraction = np.clip(2.0 * d / max_distance_m - 1.0, -1.0, 1.0)
    return np.stack([np.cos(w), np.sin(w), fraction], axis=-1)


def displacement_m(actions: np.ndarray, max_distance_m: float) -> np.ndarray:
    """Horizontal displacement d (cos w, sin w), shape (..., 2) [m], of validated actions."""
    direction, distance = decode_actions(actions, max_distance_m)
    return np.stack([distance * np.cos(direction), distance * np.sin(direction)], axis=-1)
