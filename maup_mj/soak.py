"""Soak benchmark: many training episodes and physics slots in one process, RSS sampled.

``python -m maup_mj.soak`` runs

1. ``--train-episodes`` kinematic training episodes (one :func:`maup_mj.train.trainer.train`
   run: short episodes, a Tiny MAUP actor, a replay buffer small enough to fill within the
   first tenth of the run, so a later rise of the resident set is a leak, not the buffer),
2. ``--mujoco-slots`` MuJoCo slots (episodes of ``--mujoco-episode-slots`` slots with a reset
   between them, random actions),

sampling the resident set size (``VmRSS`` of ``/proc/self/status``) every
``--sample-seconds`` in a background thread, and prints one JSON object: per phase the RSS
at its start, after its first tenth (warm-up: buffers filled, kernels compiled), at its
end, and the growth from the warm-up point to the end [MiB].
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from maup_mj.cli_common import print_json
from maup_mj.params import MAUPConfig, ScenarioParams
from maup_mj.task import BatchedMAUPEnv

MIB = 1024.0 * 1024.0


def rss_mib() -> float:
    """Resident set size of this process [MiB] (Linux ``/proc``)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return float(line.split()[1]) * 1024.0 / MIB
    raise OSError("VmRSS not found in /proc/self/status (the soak benchmark needs Linux)")


@contextmanager
def sampled(period_s: float) -> Iterator[list[tuple[float, float]]]:
    """Collect (time [s], RSS [MiB]) every ``period_s`` while the block runs."""
    samples: list[tuple[float, float]] = []
    stop = threading.Event()
    started = time.perf_counter()

    def sample() -> None:
        while True:
            samples.append((time.perf_counter() - started, rss_mib()))
            if stop.wait(period_s):
                return

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    try:
        yield samples
    finally:
        stop.set()
        thread.join()
        samples.append((time.perf_counter() - started, rss_mib()))


def summarise(samples: list[tuple[float, float]], units: int, unit: str) -> dict[str, Any]:
    """RSS at start, after the first tenth of the wall time, at the end, and the growth."""
    end_s = samples[-1][0]
    warm = next(rss for t, rss in samples if t >= 0.1 * end_s)
    return {
        unit: units,
        "wall_s": round(end_s, 1),
        "samples": len(samples),
        "rss_start_mib": round(samples[0][1], 1),
        "rss_warm_mib": round(warm, 1),
        "rss_end_mib": round(samples[-1][1], 1),
        "rss_peak_mib": round(max(rss for _, rss in samples), 1),
        "growth_after_warmup_mib": round(samples[-1][1] - warm, 1),
    }


def soak_training(episodes: int, period_s: float) -> dict[str, Any]:
    """``episodes`` kinematic training episodes in one run (module docstring)."""
    # deferred: imports torch, numba
    from maup_mj.train.trainer import Args, train

    with tempfile.TemporaryDirectory(prefix="maup-mj-soak-") as folder:
        args = Args(
            out=str(Path(folder) / "run"),
            episodes=episodes,
            slots=10,
            worlds=16,
            hidden=16,
            buffer_size=max(episodes, 160),  # full after a tenth of the run
            batch_size=64,
            warmup_episodes=32,
            eval_every=max(episodes // 5, 1),
            eval_episodes=16,
            checkpoint_every=max(episodes // 5, 1),
            progress=False,
            tensorboard=False,
        )
        with sampled(period_s) as samples:
            train(args)
    return summarise(samples, episodes, "episodes")


def soak_mujoco(
    slots: int, episode_slots: int, period_s: float, rotor_model: str | None = None
) -> dict[str, Any]:
    """``slots`` MuJoCo slots in episodes of ``episode_slots``, random actions, on the
    backend's default rotor model or ``rotor_model``."""
    config = MAUPConfig(scenario=ScenarioParams(n_slots=episode_slots, boundary="hover"))
    kwargs = {} if rotor_model is None else {"rotor_model": rotor_model}
    env = BatchedMAUPEnv(config, n_worlds=1, backend="mujoco", backend_kwargs=kwargs)
    rng = np.random.default_rng(0)
    flown = 0
    with sampled(period_s) as samples:
        episode = 0
        while flown < slots:
            env.reset(seed=episode)
            episode += 1
            while not env.done and flown < slots:
                env.step(rng.uniform(-1.0, 1.0, size=(1, env.n_uavs, env.action_dim)))
                flown += 1
    summary = summarise(samples, flown, "slots")
    summary["rotor_model"] = env.backend.rotor_model
    env.close()
    return summary


def main(argv: list[str] | None = None, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Command line of ``python -m maup_mj.soak``; prints and returns the JSON summary."""
    parser = argparse.ArgumentParser(prog="python -m maup_mj.soak", description=__doc__)
    parser.add_argument("--train-episodes", type=int, default=10_000)
    parser.add_argument("--mujoco-slots", type=int, default=1_000)
    parser.add_argument("--mujoco-episode-slots", type=int, default=100)
    parser.add_argument("--sample-seconds", type=float, default=0.5)
    parser.add_argument(
        "--rotor-model", default=None, help="MuJoCo rotor model (default: the backend's)"
    )
    args = parser.parse_args(argv)
    result: dict[str, Any] = {"rss_before_mib": round(rss_mib(), 1)}
    if args.train_episodes > 0:
        result["kinematic_training"] = soak_training(args.train_episodes, args.sample_seconds)
    if args.mujoco_slots > 0:
        result["mujoco_slots"] = soak_mujoco(
            args.mujoco_slots, args.mujoco_episode_slots, args.sample_seconds, args.rotor_model
        )
    print_json(result)
    return result


if __name__ == "__main__":
    main()
