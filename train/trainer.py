"""Train MAUP (MADDPG) or the DDPG baseline on B parallel MAUP worlds: ``maup-mj train``.

:func:`train` is the whole training run, in named steps:

1. seeding (Python, NumPy, torch; one CPU thread, deterministic kernels),
2. scenario, environment of B worlds, learner, replay buffer, logs,
3. optionally resume (``--resume``, :mod:`~maup_mj.train.resume`) or initialise from another
   run (``--init-from``, :mod:`~maup_mj.train.warm_start`),
4. rounds of one synchronised episode in all B worlds (:mod:`~maup_mj.train.episodes`):
   act with annealed Gaussian noise (uniform random actions during warm-up), store every
   world's slot, one gradient update per environment step after warm-up,
5. log each round (CSV + TensorBoard, :mod:`~maup_mj.train.run_log`), evaluate
   deterministically every ``eval_every`` episodes, checkpoint.

Episodes are counted per world: one round finishes B episodes. The arguments and the source
of every default are in :mod:`~maup_mj.train.train_args`.

Rewards: the environment pays ``P(0) tau / E`` per slot (1.0 for hovering). The energy
difference between good and bad actions is a few percent, so the learner sees
``(r - reward_offset) * reward_scale``: an affine map (the optimal policy is unchanged
apart from how leaving the area weighs against the lost future slots, which stays strongly
negative), which puts per-slot differences at O(0.1 .. 1) instead of O(0.01).

What made learning reliable here (kinematic backend, paper power set, measured): a critic
learning rate ten times the actor's, a critic at least 128 wide even for Tiny MAUP actors,
a small penalty on the pre-tanh actor output (without it, a policy that first learns to
hover sits in tanh saturation and learns to fly only slowly), 16 parallel worlds and
observations in [-1, 1]. Plain MADDPG can still degrade late in a run (in one of two seeds at
V = 15 m/s a UAV per world started to leave the area after ~750 episodes); ``--td3`` did
not, and ``checkpoints/best.pt`` keeps the best evaluation of every run.
"""

from __future__ import annotations

import argparse
import json
import random
import secrets
import shlex
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from maup_mj.train.arguments import add_dataclass_arguments, dataclass_from_namespace
from maup_mj.train.buffer import ReplayBuffer
from maup_mj.train.checkpoint import load_checkpoint, make_checkpoint, save_checkpoint
from maup_mj.train.ddpg import LEARNERS
from maup_mj.train.episodes import (
    RoundAbandoned,
    eval_seed,
    evaluate_actor,
    evaluation_record,
    exploration_std,
    improves_on,
    round_seed,
    run_round,
)
from maup_mj.train.maddpg import MADDPG
from maup_mj.train.resume import (
    ResumePoint,
    explicit_fields,
    load_resumable,
    replay_path,
    restore,
    resumed_args,
    save_replay,
)
from maup_mj.train.run_log import RunLogs, round_row
from maup_mj.train.train_args import Args, make_config, make_learner
from maup_mj.train.warm_start import initialise_from

from maup_mj.atomic import ensure_folder, write_json
from maup_mj.interrupt import Interrupted, StopRequest
from maup_mj.options import SCENARIO_OPTIONS
from maup_mj.params import ROTOR_MODELS, WAYPOINT_MODES, MAUPConfig
from maup_mj.task import BACKEND_NAMES, BatchedMAUPEnv

__all__ = ["RUN_FILES", "Args", "add_train_command", "make_config", "train"]
"""What this module offers; :class:`Args` and :func:`make_config` live in
:mod:`~maup_mj.train.train_args` and are importable from here too."""

RUN_FILES = (
    "checkpoints/last.pt",
    "checkpoints/best.pt",
    "checkpoints/replay.npz",
    "train.csv",
    "eval.csv",
    "args.json",
    "summary.json",
)
"""Files of a training run in ``--out`` (an existing one is refused without --resume or
--overwrite; --overwrite deletes these and tensorboard/)."""


def crossed(every: int, before: int, after: int) -> bool:
    """Whether a multiple of ``every`` (> 0) lies in (before, after]; False for every = 0."""
    return every > 0 and after // every > before // every


def seed_everything(seed: int, torch_threads: int) -> np.random.Generator:
    """Seed Python, NumPy and torch; single-threaded deterministic torch. Returns the
    NumPy generator that drives exploration noise, warm-up actions and replay sampling."""
    random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(torch_threads)
    torch.use_deterministic_algorithms(True)
    return np.random.default_rng(seed)


def _prepare_out(out: Path, args: Args) -> None:
    """Create ``out``; refuse an existing run unless resuming or overwriting (the old run is
    deleted later, by :func:`_clear_previous_run`, once the new one has started).

    Raises:
        ValueError: ``out`` holds a run and neither --resume nor --overwrite was given.
        OSError: ``out`` cannot be created (names --out).
    """
    existing = [name for name in RUN_FILES if (out / name).exists()]
    if existing and not (args.resume or args.overwrite):
        raise ValueError(
            f"--out {str(out)!r} already holds a training run ({', '.join(existing)}); "
            "pass --resume to continue it, --overwrite to replace it, or choose another --out"
        )
    ensure_folder(out, option="--out")
    ensure_folder(out / "checkpoints", option="--out")


def _clear_previous_run(out: Path) -> None:
    """Delete the run files and tensorboard/ of the run ``--overwrite`` replaces."""
    for name in RUN_FILES:
        (out / name).unlink(missing_ok=True)
    if (out / "tensorboard").is_dir():
        shutil.rmtree(out / "tensorboard")


# --------------------------------------------------------------------- one training run
@dataclass
class _Run:
    """What a training run holds between its rounds."""

    args: Args
    out: Path
    config: MAUPConfig
    env: BatchedMAUPEnv
    learner: MADDPG
    buffer: ReplayBuffer
    rng: np.random.Generator
    logs: RunLogs
    bound_j: float
    rounds_total: int
    run_id: str
    completed: int
    """Rounds completed (a resumed run starts with the stored count)."""
    best: dict[str, Any] | None
    """Best evaluation so far (:func:`~maup_mj.train.episodes.improves_on`)."""
    wall_before: float
    """Training time of earlier sessions of this run [s]."""
    last_eval: dict[str, Any] | None = None
    started: float = field(default_factory=time.perf_counter)

    @property
    def last_path(self) -> Path:
        """``checkpoints/last.pt`` of the run."""
        return _last_path(self.out)

    @property
    def worlds(self) -> int:
        """Parallel worlds B: episodes per round."""
        return self.env.n_worlds

    def wall_s(self) -> float:
        """Training time of the run so far, earlier sessions included [s]."""
        return self.wall_before + time.perf_counter() - self.started


def _last_path(out: Path) -> Path:
    return out / "checkpoints" / "last.pt"


def _start_run(args: Args, out: Path, resumed: dict[str, Any] | None) -> _Run:
    """Seed; build the environment, learner and replay; restore them from ``resumed`` or
    initialise from ``--init-from``; write args.json and open the logs."""
    rng = seed_everything(args.seed, args.torch_threads)
    config = make_config(args)
    env = BatchedMAUPEnv(config, args.n_worlds, args.backend, args.env_kwargs)
    learner = make_learner(args, env.n_uavs, env.obs_dim, env.state_dim, env.action_dim)
    buffer = ReplayBuffer(
        args.buffer_size, env.n_uavs, env.obs_dim, env.state_dim, env.action_dim, rng
    )
    bound_j = env.lower_bound_j()
    rounds_total = args.n_rounds
    point = ResumePoint(rounds=0, best=None, run_id=secrets.token_hex(8), wall_s=0.0)
    try:
        if resumed is not None:
            point = restore(
                resumed, args, learner, rng, buffer, _last_path(out), run_id=point.run_id
            )
        elif args.init_from is not None:
            initialise_from(learner, load_checkpoint(args.init_from), env)
    except BaseException:
        env.close()
        raise
    if args.overwrite:
        # Only now: every input of the new run has been read and checked.
        _clear_previous_run(out)
    write_json(out / "args.json", asdict(args))
    logs = RunLogs.open(
        out,
        tensorboard=args.tensorboard,
        progress=args.progress,
        label=f"train {args.algo} h{args.hidden}",
        episodes=rounds_total * env.n_worlds,
        done=point.rounds * env.n_worlds,
    )
    return _Run(
        args=args,
        out=out,
        config=config,
        env=env,
        learner=learner,
        buffer=buffer,
        rng=rng,
        logs=logs,
        bound_j=bound_j,
        rounds_total=rounds_total,
        run_id=point.run_id,
        completed=point.rounds,
        best=point.best,
        wall_before=point.wall_s,
    )


def _progress_state(run: _Run, rounds: int, replay_round_id: str | None = None) -> dict[str, Any]:
    """The ``progress`` entry of a checkpoint written after ``rounds`` rounds."""
    state = {
        "rounds": rounds,
        "episodes": rounds * run.worlds,
        "updates": run.learner.n_updates,
        "wall_s": run.wall_s(),
        "best": run.best,
        "run_id": run.run_id,
    }
    if replay_round_id is not None:
        state["replay_round_id"] = replay_round_id
    return state


def _write_last(run: _Run) -> None:
    """Write ``checkpoints/last.pt`` (and, with --save-replay, the replay first: both are
    renamed into place whole, the checkpoint naming the replay's round)."""
    round_id = f"{run.run_id}/{run.completed}" if run.args.save_replay else None
    if round_id is not None:
        save_replay(replay_path(run.last_path), run.buffer, round_id)
    progress = _progress_state(run, run.completed, round_id)
    checkpoint = make_checkpoint(
        run.learner, run.config, run.env, run.args, progress=progress, rng=run.rng
    )
    save_checkpoint(run.last_path, checkpoint)


def _evaluation(run: _Run, episodes: int) -> dict[str, Any]:
    """The deterministic evaluation of the actors after ``episodes``, as logged."""
    args = run.args
    result = evaluate_actor(
        run.learner,
        run.config,
        args.backend,
        args.eval_episodes,
        eval_seed(args.seed),
        f"{args.algo}-h{args.hidden}",
        args.env_kwargs,
    )
    return evaluation_record(result, episodes)


def _evaluate(run: _Run, episodes: int, rounds: int) -> None:
    """Evaluate the actors deterministically, log it, and keep a new best in best.pt."""
    run.last_eval = _evaluation(run, episodes)
    run.logs.log_evaluation(run.last_eval)
    if not improves_on(run.last_eval, run.best):
        return
    run.best = dict(run.last_eval)
    checkpoint = make_checkpoint(
        run.learner,
        run.config,
        run.env,
        run.args,
        progress=_progress_state(run, rounds),
        extra={"evaluation": run.last_eval},
    )
    save_checkpoint(run.out / "checkpoints" / "best.pt", checkpoint)


def _train_round(run: _Run, round_index: int, should_stop: Callable[[], bool]) -> bool:
    """Play, log, evaluate and checkpoint round ``round_index``; False if it was abandoned
    for a stop request."""
    args = run.args
    episodes_before = round_index * run.worlds
    warming_up = episodes_before < args.warmup_episodes
    noise = exploration_std(args, episodes_before)
    try:
        stats = run_round(
            run.env,
            run.learner,
            run.buffer,
            run.rng,
            seed=round_seed(args.seed, round_index),
            noise_std=noise,
            random_actions=warming_up and args.init_from is None,
            learn=not warming_up,
            batch_size=args.batch_size,
            updates_per_step=args.updates_per_step,
            reward_offset=args.reward_offset,
            reward_scale=args.reward_scale,
            should_stop=should_stop,
            overlap_updates=args.overlap_updates,
        )
    except RoundAbandoned:
        return False
    episodes = episodes_before + run.worlds
    row = round_row(
        stats,
        episodes=episodes,
        round_number=round_index + 1,
        updates=run.learner.n_updates,
        wall_s=run.wall_s(),
        noise_std=noise,
        bound_j=run.bound_j,
    )
    run.logs.log_round(row, run.worlds, noise)
    final = round_index == run.rounds_total - 1
    if crossed(args.eval_every, episodes_before, episodes) or final:
        _evaluate(run, episodes, round_index + 1)
    run.completed = round_index + 1
    if crossed(args.checkpoint_every, episodes_before, episodes) or final:
        _write_last(run)
    return True


def _play_rounds(run: _Run) -> None:
    """Train the remaining rounds; on SIGINT / SIGTERM checkpoint and raise Interrupted."""
    with StopRequest() as stop:
        for round_index in range(run.completed, run.rounds_total):
            if stop.requested() or not _train_round(run, round_index, stop.requested):
                break
        if stop.requested():
            _write_last(run)
            raise Interrupted(
                stop.signal_name or "SIGINT",
                f"stopped after {run.completed * run.worlds} of "
                f"{run.rounds_total * run.worlds} episodes; checkpoint {str(run.last_path)!r} "
                f"written; resume with: maup-mj train --out {shlex.quote(str(run.out))} --resume",
            )


def _finished(resumed: dict[str, Any], args: Args) -> bool:
    """Whether the checkpoint ``resumed`` has trained every round of ``args``."""
    return int(resumed["progress"]["rounds"]) >= args.n_rounds


def _note_rounding(args: Args) -> None:
    """Say so when --episodes is not a whole number of rounds of B worlds."""
    total = args.n_rounds * args.n_worlds
    if total != args.episodes:
        print(
            f"train: --episodes {args.episodes} rounds up to {total}: {total // args.n_worlds} "
            f"round(s) of {args.n_worlds} parallel worlds (--worlds)",
            file=sys.stderr,
        )


def _summary(run: _Run) -> dict[str, Any]:
    """The run's summary (also written to summary.json)."""
    return {
        "out": str(run.out),
        "episodes": run.rounds_total * run.worlds,
        "updates": run.learner.n_updates,
        "wall_s": run.wall_s(),
        "bound_j": run.bound_j,
        "final_eval": run.last_eval,
        "best_eval": run.best,
        "checkpoint": str(run.last_path),
    }


def train(args: Args, *, explicit: set[str] | None = None) -> dict[str, Any]:
    """Run a training job (module docstring); returns a summary dict.

    Args:
        args: The run's arguments.
        explicit: With ``args.resume``, the options the user gave (the command line passes
            them); None: the fields that differ from the :class:`Args` defaults.

    Raises:
        ValueError: bad arguments, an existing run in ``out`` without ``resume`` /
            ``overwrite``, a missing or incompatible ``init_from`` / resume checkpoint, a
            replay that does not belong to the resume checkpoint.
        Interrupted: SIGINT or SIGTERM; ``checkpoints/last.pt`` was written first (the
            exception's ``detail`` says how to resume).
    """
    out = Path(args.out)
    resumed: dict[str, Any] | None = None
    if args.resume:
        resumed = load_resumable(_last_path(out))
        given = explicit_fields(args) if explicit is None else set(explicit)
        args = resumed_args(args, resumed["args"], given)
    _prepare_out(out, args)
    if resumed is not None and _finished(resumed, args) and (out / "summary.json").is_file():
        print(
            f"train: the run in {out} has trained all its episodes; nothing to do", file=sys.stderr
        )
        return json.loads((out / "summary.json").read_text())
    _note_rounding(args)
    run = _start_run(args, out, resumed)
    try:
        _play_rounds(run)
        if run.last_eval is None and run.completed == run.rounds_total:
            # A finished run whose summary was lost: its final evaluation, once more, for the
            # summary only (eval.csv and best.pt already hold it).
            run.last_eval = _evaluation(run, run.completed * run.worlds)
    finally:
        run.logs.close()
        run.env.close()
    summary = _summary(run)
    write_json(out / "summary.json", summary)
    return summary


# --------------------------------------------------------------------- command line
def add_train_command(subparsers: argparse._SubParsersAction) -> None:
    """Register ``maup-mj train``."""
    # deferred: train imports no CLI code at module level
    from maup_mj.cli_common import add_scenario_arguments

    parser = subparsers.add_parser(
        "train",
        help="train MAUP (MADDPG) or DDPG on B parallel worlds",
        description=(__doc__ or "").split("\n\n")[0],
    )
    add_dataclass_arguments(
        parser,
        Args,
        skip=SCENARIO_OPTIONS,
        choices={
            "algo": sorted(LEARNERS),
            "backend": list(BACKEND_NAMES),
            "rotor_model": list(ROTOR_MODELS),
            "waypoint_mode": list(WAYPOINT_MODES),
        },
    )
    add_scenario_arguments(parser)
    parser.set_defaults(func=_run_train)


def _run_train(namespace: argparse.Namespace) -> int:
    from maup_mj.cli_common import print_json

    explicit = getattr(namespace, "explicit_options", None)
    summary = train(dataclass_from_namespace(Args, namespace), explicit=explicit)
    print_json(summary)
    return 0
