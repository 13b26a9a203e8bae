"""Benchmark of the sweep executors: ``python -m maup_mj.distributed.bench``.

Measures, each in a fresh Python process as a user's ``maup-mj sweep`` would run:

* the wall time of a sweep (default: the tiny example, 4 trials) with the local and the
  Ray executor, alternating, ``--repeats`` times each; the time counted is that of
  :func:`~maup_mj.distributed.executors.run_trials` (fork server or Ray start and shutdown
  included, Python start-up and the sweep file's imports excluded);
* Ray's start-up: ``ray.init`` of a local instance, the first round trip of a trivial task,
  and ``ray.shutdown``;
* per trial: CPU time [s], peak resident memory [MiB] and proportional set size [MiB].

Timings depend on the machine's load; CPU times much less so.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TINY = Path(__file__).resolve().parents[2] / "examples" / "sweeps" / "tiny.toml"


def _sweep_once(executor: str, sweep_file: str, max_concurrent: int) -> dict[str, Any]:
    from maup_mj.distributed.executors import run_trials
    from maup_mj.distributed.sweep import load_sweep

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
    command = [sys.executable, "-m", "maup_mj.distributed.bench", "--child", *arguments]
    finished = subprocess.run(command, capture_output=True, text=True, check=False)
    if finished.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{finished.stderr[-2000:]}")
    return json.loads(finished.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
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

    runs: dict[str, list[dict[str, Any]]] = {"local": [], "ray": []}
    for _ in range(args.repeats):
        for executor in runs:
            runs[executor].append(_child([executor]))
    startup = [_child(["ray-startup"]) for _ in range(args.repeats)]

    print(f"sweep {args.sweep}, {args.max_concurrent} trials at once, {args.repeats} runs each")
    for executor, measured in runs.items():
        walls = [run["wall_s"] for run in measured]
        trials = [trial for run in measured for trial in run["trials"]]
        print(
            f"{executor:>5}: sweep wall {statistics.median(walls):6.2f} s (runs: "
            + ", ".join(f"{w:.2f}" for w in walls)
            + f"); per trial: cpu {statistics.median(t['cpu_s'] for t in trials):.2f} s, "
            f"in-worker wall {statistics.median(t['wall_s'] for t in trials):.2f} s, "
            f"submit-to-result {statistics.median(t['attempt_wall_s'] for t in trials):.2f} s, "
            f"peak RSS {max(t['peak_rss_mib'] for t in trials):.0f} MiB, "
            f"PSS {max(t['pss_mib'] or 0.0 for t in trials):.0f} MiB"
        )
    same = all(run["metrics"] == runs["local"][0]["metrics"] for rs in runs.values() for run in rs)
    print(f"identical results across executors and runs: {same}")
    for name in ("init_s", "first_task_s", "shutdown_s"):
        values = [s[name] for s in startup]
        print(
            f"  ray {name:<13} {statistics.median(values):6.2f} s (runs: "
            + ", ".join(f"{v:.2f}" for v in values)
            + ")"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
