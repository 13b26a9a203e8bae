"""Vectorised rotation helpers (MuJoCo quaternion convention: (w, x, y, z), body to world)."""

from __future__ import annotations

import numpy as np


def _quadratic_form() -> np.ndarray:
    """(16, 9) map from the products q_a q_b (a, b in w, x, y, z) to the rotation matrix."""
    w, x, y, z = range(4)
    terms: dict[tuple[int, int], list[tuple[float, int, int]]] = {
        (0, 0): [(1, w, w), (1, x, x), (-1, y, y), (-1, z, z)],
        (0, 1): [(1, x, y), (1, y, x), (-1, w, z), (-1, z, w)],
        (0, 2): [(1, x, z), (1, z, x), (1, w, y), (1, y, w)],
        (1, 0): [(1, x, y), (1, y, x), (1, w, z), (1, z, w)],
        (1, 1): [(1, w, w), (-1, x, x), (1, y, y), (-1, z, z)],
        (1, 2): [(1, y, z), (1, z, y), (-1, w, x), (-1, x, w)],
        (2, 0): [(1, x, z), (1, z, x), (-1, w, y), (-1, y, w)],
        (2, 1): [(1, y, z), (1, z, y), (1, w, x), (1, x, w)],
        (2, 2): [(1, w, w), (-1, x, x), (-1, y, y), (1, z, z)],
    }
    form = np.zeros((16, 9))
    for (i, j), entries in terms.items():
        for sign, a, b in entries:
            form[4 * a + b, 3 * i + j] += sign
    return form


_QUADRATIC_FORM = _quadratic_form()


def quaternion_to_matrix(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4); columns are the body axes in world.

    The result is divided by |q|^2, so quaternions need not be exactly unit length.
    """
    q = np.asarray(quaternion_wxyz, dtype=np.float64)
    products = (q[:, :, None] * q[:, None, :]).reshape(q.shape[0], 16)
    matrix = products @ _QUADRATIC_FORM
    matrix /= np.einsum("ni,ni->n", q, q)[:, None]
    return matrix.reshape(q.shape[0], 3, 3)


def yaw_to_quaternion(yaw_rad: np.ndarray) -> np.ndarray:
    """Level attitude quaternions (N, 4) with heading ``yaw_rad`` (N,) [rad] about world z."""
    half = 0.5 * np.asarray(yaw_rad, dtype=np.float64)
    q = np.zeros((half.shape[0], 4))
    q[:, 0] = np.cos(half)
    q[:, 3] = np.sin(half)
    return q
