"""``maup-mj bench distributed``: the sweep executors (printed figures, never asserted).

Measures, each in a fresh Python process as a user's ``maup-mj sweep`` would run:

* the wall time of a sweep (default: the tiny example, 4 trials) with the local and the
  Ray executor, alternating, ``repeats`` times each; the time counted is that of
  :func:`~maup_mj.distributed.executors.run_trials` (fork server or Ray start and shutdown
  included, Python start-up and the sweep file's imports excluded);
* Ray's start-up: ``ray.init`` of a local instance, the first round trip of a trivial task,
  and ``ray.shutdown``;
* per trial: CPU time [s], peak resident memory [MiB] and proportional set size [MiB].

Without Ray installed (the ``distributed`` extra) only the local executor is measured.
Timings depend on the machine's load; CPU times much less so. The child processes run
``python -m maup_mj.bench.distributed --child ...``; the same command without ``--child``
runs the whole benchmark.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from maup_mj.distributed.executors import run_trials
from maup_mj.distributed.sweep import load_sweep

TINY = Path(__file__).resolve().parents[2] / "examples" / "sweeps" / "tiny.toml"
"""The default sweep: the tiny example."""

RAY_STARTUP_KEYS = ("init_s", "first_task_s", "shutdown_s")
"""Phases of Ray's start-up that are timed [s]."""


def available_executors() -> tuple[str, ...]:
    """The executors this installation can run: local, and ray where Ray is installed."""
    return ("local", "ray") if importlib.util.find_spec("ray") is not None else ("local",)


def check_options(*, sweep: str | Path, repeats: int, max_concurrent: int) -> None:
    """Check the options of :func:`bench_distributed` before anything runs.

    Raises:
        ValueError: ``repeats`` or ``max_concurrent`` below 1, or a sweep file that is
            missing or invalid (:func:`~maup_mj.distributed.sweep.load_sweep`'s message).
    """
    if not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats = {repeats!r} must be an integer >= 1")
    if not isinstance(max_concurrent, int) or max_concurrent < 1:
        raise ValueError(f"max_concurrent = {max_concurrent!r} must be an integer >= 1")
    load_sweep(sweep)


def bench_distributed(
    seconds: float | None = None,
    *,
    sweep: str | Path = TINY,
    repeats: int = 2,
    max_concurrent: int = 2,
    executors: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Time a sweep on each executor and Ray's start-up, each run in a fresh process.

    Args:
        seconds: Not used: the sweep sets the work (taken so that every ``maup-mj bench``
            target is called alike).
        sweep: Sweep file to run.
        repeats: Runs per executor, and of Ray's start-up [-].
        max_concurrent: Trials at once, and Ray's CPUs [-].
        executors: Executors to compare; default :func:`available_executors`.

    Returns:
        ``{"sweep", "max_concurrent", "repeats", "runs": {executor: [run, ...]},
        "ray_startup": [{init_s, first_task_s, shutdown_s}, ...]}`` (times in s); a run holds
        its ``wall_s``, ``ok`` (trials that succeeded), per-trial ``trials`` resources and
        ``metrics`` (the trials' energies [J]).
    """
    check_options(sweep=sweep, repeats=repeats, max_concurrent=max_concurrent)
    options = ["--sweep", str(sweep), "--max-concurrent", str(max_concurrent)]
    runs: dict[str, list[dict[str, Any]]] = {
        name: [] for name in executors or available_executors()
    }
    for _ in range(repeats):
        for executor in runs:
            runs[executor].append(_child([*options, "--child", executor]))
    startup = []
    if "ray" in runs:
        startup = [_child([*options, "--child", "ray-startup"]) for _ in range(repeats)]
    return {
        "sweep": str(sweep),
        "max_concurrent": max_concurrent,
        "repeats": repeats,
        "runs": runs,
        "ray_startup": startup,
    }


def print_distributed(figures: dict[str, Any]) -> None:
    """Print the figures of :func:`bench_distributed`."""
    runs = figures["runs"]
    print(
        f"sweep {figures['sweep']}, {figures['max_concurrent']} trials at once, "
        f"{figures['repeats']} runs each"
    )
    for executor, measured in runs.items():
        print(_executor_line(executor, measured))
    if "ray" not in runs:
        installed = "ray" in available_executors()
        reason = "" if installed else ' (Ray is not installed: pip install -e ".[distributed]")'
        print(f"  ray: not measured{reason}")
    reference = next(iter(runs.values()))[0]["metrics"]
    same = all(run["metrics"] == reference for measured in runs.values() for run in measured)
    print(f"identical results across executors and runs: {same}")
    for name in RAY_STARTUP_KEYS:
        values = [startup[name] for startup in figures["ray_startup"]]
        if not values:
            continue
        print(
            f"  ray {name:<13} {statistics.median(values):6.2f} s (runs: "
            + ", ".join(f"{v:.2f}" for v in values)
            + ")"
        )


def _executor_line(executor: str, measured: list[dict[str, Any]]) -> str:
    """One executor's sweep wall times and per-trial medians and peaks."""
    walls = [run["wall_s"] for run in measured]
    trials = [trial for run in measured for trial in run["trials"]]
    return (
        f"{executor:>5}: sweep wall {statistics.median(walls):6.2f} s (runs: "
        + ", ".join(f"{w:.2f}" for w in walls)
        + f"); per trial: cpu {statistics.median(t['cpu_s'] for t in trials):.2f} s, "
        f"in-worker wall {statistics.median(t['wall_s'] for t in trials):.2f} s, "
        f"submit-to-result {statistics.median(t['attempt_wall_s'] for t in trials):.2f} s, "
        f"peak RSS {max(t['peak_rss_mib'] for t in trials):.0f} MiB, "
        f"PSS {max(t['pss_mib'] or 0.0 for t in trials):.0f} MiB"
    )


def _sweep_once(executor: str, sweep_file: str, max_concurrent: int) -> dict[str, Any]:
    sweep = load_sweep(sweep_file)
    with tempfile.TemporaryDirectory(prefix="maup-mj-bench-") as out:
        started = time.perf_counter()
        results = run_trials(
            sweep.trials, executor, max_concurrent=max_concurrent, out_dir=out, log=lambda _: None
        )
        wall = time.perf_counter() - started
    return {
        "executor": executor,
        "wall_s": wall,
        "ok": sum(r.ok for r in results),
        "trials": [r.resources for r in results],
        "metrics": [r.metrics.get("energy_j") for r in results],
    }


def _ray_startup(num_cpus: int) -> dict[str, float]:
    import ray

    started = time.perf_counter()
    ray.init(num_cpus=num_cpus, include_dashboard=False)
    initialised = time.perf_counter()
    ray.get(ray.remote(num_cpus=1)(lambda: 0).remote())
    first_task = time.perf_counter()
    ray.shutdown()
    return {
        "init_s": initialised - started,
        "first_task_s": first_task - initialised,
        "shutdown_s": time.perf_counter() - first_task,
    }


def _child(arguments: list[str]) -> dict[str, Any]:
    """Run ``python -m maup_mj.bench.distributed ARGUMENTS`` and read its JSON line."""
    command = [sys.executable, "-m", "maup_mj.bench.distributed", *arguments]
    finished = subprocess.run(command, capture_output=True, text=True, check=False)
    if finished.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{finished.stderr[-2000:]}")
    return json.loads(finished.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """``python -m maup_mj.bench.distributed``: the benchmark, or one measurement of it."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--sweep", default=str(TINY), help="sweep file (default: the tiny example)")
    parser.add_argument("--repeats", type=int, default=2, help="runs per executor (default 2)")
    parser.add_argument(
        "--max-concurrent", type=int, default=2, help="trials at once / Ray CPUs (default 2)"
    )
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        if args.child[0] == "ray-startup":
            print(json.dumps(_ray_startup(args.max_concurrent)))
        else:
            print(json.dumps(_sweep_once(args.child[0], args.sweep, args.max_concurrent)))
        return 0
    figures = bench_distributed(
        sweep=args.sweep, repeats=args.repeats, max_concurrent=args.max_concurrent
    )
    print_distributed(figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
