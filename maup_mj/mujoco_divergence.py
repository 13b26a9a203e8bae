"""Divergence checks of :class:`~maup_mj.mujoco_backend.MujocoBackend`.

The compiled slot loop stops a chunk at the first control period whose state is non-finite or
whose largest tilt exceeds 90 deg and reports it in the chunk's status; MuJoCo's warning
counters are checked at every slot's start and end. Either becomes a
:class:`SimulationDivergedError` naming the slot, the time and the drone or model.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from maup_mj.fused_state import SLOT_OK, SLOT_TILTED
from maup_mj.mujoco_chunks import FusedChunk, PhysicsChunk
from maup_mj.swarm_model import drone_prefix


class SimulationDivergedError(RuntimeError):
    """The physics produced a non-finite state, a MuJoCo warning or a drone tilted past 90 deg."""


def diverged_drone_error(
    t: float, t0: float, index: int, reason: str, n_worlds: int, n_uavs: int
) -> SimulationDivergedError:
    """The error for drone ``index`` (a global row) at time ``t`` of the slot started at ``t0``."""
    b, i = divmod(index, n_uavs)
    name = drone_prefix(b, i, n_worlds)
    return SimulationDivergedError(
        f"simulation diverged at t = {t:.3f} s (slot started at {t0:.3f} s): world {b}, "
        f"drone {i} ({name!r}) {reason}"
    )


def first_failure(
    chunks: Sequence[FusedChunk], codes: Sequence[int]
) -> tuple[int, int, str] | None:
    """(control period, drone row, reason) of the failure the slot meets first, or None.

    When chunks fail, it is the earliest control period, a non-finite state before a tilt,
    then the lowest drone index (the largest tilt among tilted drones).
    """
    failures = []
    for chunk, code in zip(chunks, codes, strict=True):
        if code != SLOT_OK:
            row, step, tilt = chunk.status
            tilted = code == SLOT_TILTED
            index = chunk.drones.start + int(row)
            failures.append((int(step), tilted, -tilt if tilted else 0.0, index))
    if not failures:
        return None
    step, tilted, _, index = min(failures)
    reason = "tilted past 90 deg" if tilted else "has a non-finite position or velocity"
    return step, index, reason


def check_warnings(chunks: Sequence[PhysicsChunk], t: float, t0: float, n_uavs: int) -> None:
    """Raise if a MuJoCo warning counter of a chunk grew since the last check.

    With MuJoCo's automatic reset disabled an unstable state stays non-finite, so the
    per-control-period finiteness check catches divergence without this slower check.

    Raises:
        SimulationDivergedError: Naming the warnings and the chunk's first world.
    """
    for index, chunk in enumerate(chunks):
        numbers = np.array(chunk.warnings.number)
        count = int(numbers.sum())
        if count != chunk.warning_count:
            chunk.warning_count = count
            kinds = [mujoco.mjtWarning(i).name for i in np.flatnonzero(numbers)]
            first = chunk.drones.start // n_uavs
            raise SimulationDivergedError(
                f"simulation diverged at t = {t:.3f} s (slot started at {t0:.3f} s): MuJoCo "
                f"warning(s) {kinds} (counts {numbers[numbers > 0].tolist()}) in physics "
                f"model {index} (worlds {first}..)"
            )
