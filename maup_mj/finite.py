"""No NaN or infinity leaves a command: checks of the task's per-step outputs and of result
dicts, each failing with an error that names where the value appeared.

Physics backends are left alone: the task (:class:`maup_mj.task.BatchedMAUPEnv`) checks
energy, reward and observations of every step, and :func:`maup_mj.evaluation.evaluate`
checks its summary, so a non-finite value is caught in the layer that knows the step,
world and UAV.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

HINT = (
    "the inputs overflow or the simulation diverged; use smaller values (slot length, "
    "speeds, power parameters, wind) or report it if the inputs are ordinary"
)
"""The fix printed with every non-finite error."""


class NonFiniteError(ValueError):
    """A NaN or infinity appeared in an output (the message says where)."""


def check_step(
    step: int,
    arrays: Mapping[str, np.ndarray],
) -> None:
    """Raise if any of ``arrays`` (name -> (B, M, ...) array) holds NaN or inf.

    Args:
        step: 1-based step (slot) number since reset.
        arrays: Per-world, per-UAV arrays (energy_j, reward, observation, ...).

    Raises:
        NonFiniteError: naming the quantity, its value, the step, the world and the UAV.
    """
    for name, values in arrays.items():
        values = np.asarray(values, dtype=float)
        bad = ~np.isfinite(values)
        if not bad.any():
            continue
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f"world {index[0]}" + (f", UAV {index[1]}" if len(index) > 1 else "")
        raise NonFiniteError(
            f"non-finite {name} = {float(values[index])!r} at step {step}, {where}: {HINT}"
        )


def check_result(result: Any, what: str = "result") -> None:
    """Raise if a JSON-ready dict / list holds a non-finite float (names its key path).

    Raises:
        NonFiniteError: e.g. ``non-finite energy_j = inf in the evaluation result``.
    """
    path = _first_non_finite(result, "")
    if path is not None:
        key, value = path
        raise NonFiniteError(f"non-finite {key} = {value!r} in the {what}: {HINT}")


def _first_non_finite(value: Any, key: str) -> tuple[str, float] | None:
    if isinstance(value, float | np.floating):
        return None if math.isfinite(value) else (key or "value", float(value))
    if isinstance(value, Mapping):
        for name, item in value.items():
            found = _first_non_finite(item, f"{key}.{name}" if key else str(name))
            if found is not None:
                return found
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            found = _first_non_finite(item, f"{key}[{i}]")
            if found is not None:
                return found
    return None
