"""The training rate on MuJoCo for ``maup-mj bench physics``: a short ``maup-mj train
--backend mujoco`` run, learner updates included (printed figures, never asserted by tests).
"""

from __future__ import annotations

from typing import Any

from maup_mj.params import MAUPConfig


def bench_training(
    learning_rounds: int = 2,
    *,
    worlds: int = 8,
    slots: int | None = None,
    batch_size: int | None = None,
    overlap_updates: bool = False,
) -> dict[str, Any]:
    """Rate of MAUP training on the MuJoCo backend while it learns, learner updates included.

    A ``maup-mj train --backend mujoco`` run (M = 2, 128 neurons, one update per environment
    step, the default physics threads) into a temporary folder: one warm-up round (``worlds``
    episodes of uniform random actions and no updates, what every run starts with), then
    ``learning_rounds`` rounds that act with the policy and learn. The figures are of the
    learning rounds alone, from the round wall times, environment steps and update times
    the run writes to ``train.csv``: they leave out the start-up, the warm-up, the final
    evaluation and the checkpoint writes, none of which grows with the length of a run. A
    round lasts until the last UAV of its worlds leaves the area or reaches slot T, and each
    of its environment steps flies all ``worlds`` worlds, so its env slots are
    ``worlds x steps``; ``episodes_per_hour`` converts them at T slots per episode, the
    length of a trained policy's episodes (early in training UAVs leave the area sooner and
    rounds are shorter). ``update_share`` is the part of the wall time spent sampling
    minibatches and updating (with ``overlap_updates`` in the learner's thread, beside the
    physics), and ``learner_updates_per_s`` the update rate of that time alone.

    Args:
        learning_rounds: Rounds that learn and are measured, >= 1.
        worlds: Parallel worlds B (episodes per round).
        slots: Slots per episode T (None: the scenario's 200).
        batch_size: Minibatch of the updates (None: the trainer's 256); the warm-up must
            leave at least this many transitions in the replay buffer.
        overlap_updates: ``--overlap-updates`` (the learner's updates beside the physics).

    Raises:
        ValueError: If ``learning_rounds`` < 1.
        RuntimeError: If the learning rounds made no update (the warm-up left fewer
            transitions than a minibatch).
    """
    import csv
    import tempfile

    # deferred: imports torch
    from maup_mj.train.trainer import Args, train

    if learning_rounds < 1:
        raise ValueError(f"learning_rounds must be >= 1, got {learning_rounds!r}")
    n_slots = slots if slots is not None else MAUPConfig().scenario.n_slots
    batch = {} if batch_size is None else {"batch_size": batch_size}
    with tempfile.TemporaryDirectory() as folder:
        args = Args(
            out=f"{folder}/run",
            backend="mujoco",
            worlds=worlds,
            slots=n_slots,
            episodes=worlds * (1 + learning_rounds),
            warmup_episodes=worlds,
            updates_per_step=1,
            eval_every=10**9,
            eval_episodes=1,
            checkpoint_every=10**9,
            progress=False,
            tensorboard=False,
            overlap_updates=overlap_updates,
            **batch,
        )
        train(args)
        with open(f"{folder}/run/train.csv", newline="") as log:
            rounds = list(csv.DictReader(log))
    figures = _learning_figures(rounds, worlds, n_slots)
    if figures["updates"] == 0:
        raise RuntimeError(
            f"the learning rounds made no update: the warm-up left fewer transitions than a "
            f"minibatch of {args.batch_size} (more worlds or slots, or a smaller batch_size)"
        )
    return {"overlap_updates": overlap_updates, **figures}


def _learning_figures(rounds: list[dict[str, str]], worlds: int, n_slots: int) -> dict[str, Any]:
    """The training figures of the rounds after the first (warm-up) one, from train.csv rows."""
    warmup, learning = rounds[0], rounds[1:]
    wall = float(learning[-1]["wall_s"]) - float(warmup["wall_s"])
    updates = int(learning[-1]["updates"]) - int(warmup["updates"])
    steps = sum(int(row["steps"]) for row in learning)
    update_s = sum(float(row["update_s"]) for row in learning)
    env_slots_per_s = worlds * steps / wall
    return {
        "episodes": len(learning) * worlds,
        "worlds": worlds,
        "slots_per_episode": n_slots,
        "wall_s": wall,
        "steps": steps,
        "updates": updates,
        "updates_per_s": updates / wall,
        "update_share": update_s / wall,
        "learner_updates_per_s": updates / update_s if update_s > 0.0 else 0.0,
        "env_slots_per_s": env_slots_per_s,
        "episodes_per_hour": env_slots_per_s * 3600.0 / n_slots,
    }


def print_training(training: dict[str, Any]) -> None:
    """Print the training entry of :func:`bench_physics`."""
    overlapped = " (--overlap-updates)" if training.get("overlap_updates") else ""
    print(
        f"training on MuJoCo{overlapped}, while learning: {training['episodes']} episodes "
        f"({training['worlds']} worlds) in {training['wall_s']:.1f} s: "
        f"{training['env_slots_per_s']:.1f} env slots/s, "
        f"{training['episodes_per_hour']:.0f} episodes/hour of T = "
        f"{training['slots_per_episode']} slots, "
        f"{training['updates_per_s']:.1f} updates/s; updates {100 * training['update_share']:.0f} % "
        f"of the time ({training['learner_updates_per_s']:.0f} updates/s alone)"
    )
