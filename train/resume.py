"""Resuming a training run (``maup-mj train --resume``): which arguments a resumed run
takes, restoring the learner, random generators and counters from ``checkpoints/last.pt``,
and the replay file (``checkpoints/replay.npz``, with ``--save-replay``) that makes the
continuation bit-exact.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from maup_mj.train.buffer import ReplayBuffer
from maup_mj.train.checkpoint import load_checkpoint
from maup_mj.train.maddpg import MADDPG
from maup_mj.train.train_args import Args

from maup_mj.atomic import atomic_path

_REPLAY_FIELDS = (
    "obs",
    "next_obs",
    "state",
    "next_state",
    "actions",
    "rewards",
    "terminated",
    "truncated",
    "active",
)
"""Arrays of a :class:`ReplayBuffer` that the replay file stores."""
RESUME_OVERRIDES = (
    "out",
    "episodes",
    "resume",
    "overwrite",
    "progress",
    "tensorboard",
    "save_replay",
    "threads",
)
"""Args a resumed run may take from the command line; all others come from the checkpoint
(giving one of those with another value than the stored one is an error)."""


def resumed_args(args: Args, stored: dict[str, Any], explicit: set[str]) -> Args:
    """The arguments of a resumed run: the stored ones, with the :data:`RESUME_OVERRIDES`
    given in ``explicit`` taken from ``args``.

    Raises:
        ValueError: an option in ``explicit`` outside the overrides differs from its stored
            value (naming the option, both values and the fix).
    """
    known = {f.name for f in fields(Args)}
    stored = {k: v for k, v in stored.items() if k in known}
    for name in sorted(explicit & known):
        if name in RESUME_OVERRIDES or name not in stored:
            continue
        if getattr(args, name) != stored[name]:
            flag = "--" + name.replace("_", "-")
            raise ValueError(
                f"--resume: {flag} {getattr(args, name)!r} differs from this run's stored "
                f"{stored[name]!r}; a resumed run keeps its options: drop {flag}, or start a "
                "new run (--overwrite or another --out)"
            )
    # --overwrite started the stored run and has no meaning for the resumed one; whether
    # bars are drawn depends on where this command runs, not on where the run started.
    taken = {"out", "resume", "overwrite", "progress"} | (explicit & set(RESUME_OVERRIDES))
    return replace(Args(**stored), **{k: getattr(args, k) for k in taken})


def explicit_fields(args: Args) -> set[str]:
    """Fields of ``args`` that differ from the :class:`Args` defaults (what an API caller
    chose; the command line passes the options actually given instead)."""
    defaults = Args()
    return {f.name for f in fields(Args) if getattr(args, f.name) != getattr(defaults, f.name)}


@dataclass(frozen=True)
class ResumePoint:
    """Where a run continues: a new one at round 0, a resumed one where it stopped.

    Attributes:
        rounds: Training rounds already completed.
        best: The best evaluation so far (None: none yet).
        run_id: Identifier of the run (kept across resumptions).
        wall_s: Training time already spent [s].
    """

    rounds: int
    best: dict[str, Any] | None
    run_id: str
    wall_s: float


def replay_path(last_path: Path) -> Path:
    """The replay file written beside the checkpoint ``last_path``."""
    return last_path.with_name("replay.npz")


def load_resumable(last_path: Path) -> dict[str, Any]:
    """The checkpoint ``last_path`` of the run to resume.

    Raises:
        ValueError: it does not exist, or lacks the learner, counters or generator states.
    """
    if not last_path.is_file():
        raise ValueError(
            f"--resume: no checkpoint {str(last_path)!r} to resume from; drop --resume "
            "to start a new run"
        )
    resumed = load_checkpoint(last_path)
    if "learner" not in resumed or "progress" not in resumed or "rng" not in resumed:
        raise ValueError(f"{last_path} is not a resumable training checkpoint")
    return resumed


def restore(
    resumed: dict[str, Any],
    args: Args,
    learner: MADDPG,
    rng: np.random.Generator,
    buffer: ReplayBuffer,
    last_path: Path,
    *,
    run_id: str,
) -> ResumePoint:
    """Load the learner, the NumPy and torch generator states and (with ``--save-replay``)
    the replay of ``resumed`` (the checkpoint at ``last_path``); ``run_id`` stands in for a
    checkpoint written before runs had ids.

    Raises:
        ValueError: ``args.episodes`` is below the episodes already trained, or the replay
            is missing, unreadable or of another round.
    """
    progress = resumed["progress"]
    done = int(progress["episodes"])
    rounds = int(progress["rounds"])
    if args.n_rounds < rounds:
        raise ValueError(
            f"--episodes {args.episodes} is fewer than the {done} episodes this run has "
            "already trained; give a larger --episodes (or none: the stored target "
            f"{resumed['args'].get('episodes')})"
        )
    learner.load_state_dict(resumed["learner"])
    rng.bit_generator.state = resumed["rng"]["numpy"]
    torch.set_rng_state(resumed["rng"]["torch"])
    if args.save_replay:
        _restore_replay(last_path, buffer, progress.get("replay_round_id"))
    return ResumePoint(
        rounds=rounds,
        best=progress.get("best"),
        run_id=progress.get("run_id", run_id),
        wall_s=float(progress.get("wall_s", 0.0)),
    )


def _restore_replay(last_path: Path, buffer: ReplayBuffer, round_id: str | None) -> None:
    """Fill ``buffer`` from the replay beside ``last_path``; a run saved without one
    (``round_id`` None) starts with an empty buffer.

    Raises:
        ValueError: the checkpoint was saved with a replay that is now missing.
    """
    path = replay_path(last_path)
    if path.is_file():
        load_replay(path, buffer, round_id)
    elif round_id is not None:
        raise ValueError(
            f"--resume: {str(path)!r} is missing but {str(last_path)!r} was "
            "saved with it; restore it, or resume with --no-save-replay (continues, "
            "but not bit-exactly)"
        )


def save_replay(path: Path, buffer: ReplayBuffer, round_id: str) -> None:
    """Write the filled part of ``buffer`` to ``path`` (atomically), tagged ``round_id``
    (``<run id>/<rounds>``, the same as the checkpoint written with it)."""
    n = len(buffer)
    arrays = {name: getattr(buffer, name)[:n] for name in _REPLAY_FIELDS}
    with atomic_path(path) as temporary:
        np.savez(temporary, position=buffer.position, round_id=np.array(round_id), **arrays)


def _round_of(round_id: str) -> str:
    """The round count of a ``<run id>/<rounds>`` replay id."""
    return round_id.rsplit("/", 1)[-1]


def load_replay(path: Path, buffer: ReplayBuffer, round_id: str | None) -> None:
    """Fill ``buffer`` from ``path``, checking it was written with the checkpoint whose
    ``progress["replay_round_id"]`` is ``round_id`` (None: a checkpoint from before ids).

    Raises:
        ValueError: unreadable or malformed file, or a replay of another round.
    """
    fix = "delete it and resume with --no-save-replay (continues, but not bit-exactly)"
    try:
        with np.load(path, allow_pickle=False) as data:
            stored_id = str(data["round_id"]) if "round_id" in data.files else None
            if round_id is not None and stored_id != round_id:
                raise ValueError(
                    f"replay {str(path)!r} belongs to round "
                    f"{_round_of(stored_id) if stored_id else '(unknown)'}, checkpoint "
                    f"last.pt to round {_round_of(round_id)}: they were not written together; "
                    f"{fix}"
                )
            n = data["obs"].shape[0]
            if n > buffer.capacity:
                raise ValueError(
                    f"{path} holds {n} transitions, more than buffer_size = {buffer.capacity}"
                )
            for name in _REPLAY_FIELDS:
                getattr(buffer, name)[:n] = data[name]
            buffer.size = n
            buffer.position = int(data["position"])
    except ValueError:
        raise
    except Exception as error:  # zipfile, pickle and shape errors of a damaged file
        raise ValueError(
            f"replay {str(path)!r} is not a readable replay file "
            f"({type(error).__name__}: {error}); {fix}"
        ) from None
