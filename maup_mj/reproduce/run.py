"""Running ``maup-mj reproduce``: both stages of trials, then the report.

:func:`reproduce` runs the stages through :func:`maup_mj.distributed.run_trials` (a re-run
reuses the finished trials of the work folder) and writes the report folder;
:func:`run_reproduce` wraps it for the command line, turning SIGTERM and Ctrl-C into exit
status 130 with the finished trials kept. Times are in s.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from maup_mj.distributed import run_trials, write_results_csv
from maup_mj.interrupt import EXIT_INTERRUPTED, install_terminate_handler
from maup_mj.reporting import write_csv
from maup_mj.reproduce.budgets import Budget
from maup_mj.reproduce.figures import write_figures
from maup_mj.reproduce.plan import Plan, evaluation_plan, training_plan
from maup_mj.reproduce.readme import write_readme

TRIAL_COLUMNS = (
    "algo",
    "backend",
    "policy",
    "lr",
    "tau",
    "hidden",
    "uavs",
    "slots",
    "speed",
    "episodes",
    "init_from",
    "seed",
)
"""Trial options written as columns of ``trials.csv``."""


def _cpu_seconds(results: Iterable[Any]) -> float:
    """CPU time of the trials' last attempts [s]."""
    return float(sum(result.resources.get("cpu_s", 0.0) or 0.0 for result in results))


def _run_stage(
    name: str,
    plan: Plan,
    args: argparse.Namespace,
    work: Path,
    log: Callable[[str], None],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the trials of ``plan``; returns the results by key and the stage's timing row."""
    trials = list(plan.trials.values())
    log(f"reproduce: stage {name}: {len(trials)} trials (work folder {work})")
    started = time.perf_counter()
    outcome = run_trials(
        trials,
        executor=args.executor,
        max_concurrent=args.max_concurrent,
        address=args.address,
        out_dir=work,
        retries=args.retries,
        skip_finished=not args.rerun,
    )
    wall = time.perf_counter() - started
    results = {result.key: result for result in outcome}
    timing = {
        "stage": name,
        "trials": len(trials),
        "run": sum(not result.cached for result in outcome),
        "failed": sum(not result.ok for result in outcome),
        "wall_s": wall,
        "cpu_s": _cpu_seconds(result for result in outcome if not result.cached),
        "cpu_s_all": _cpu_seconds(outcome),
    }
    return results, timing


def _timing_rows(
    stages: Sequence[dict[str, Any]], report_s: float, total_s: float
) -> list[dict[str, Any]]:
    """Rows of ``timing.csv``: the stages, the report and the total.

    ``cpu_s`` counts the trials run now, ``cpu_s_all`` the reused ones too.
    """
    report = {
        "stage": "3 (report)",
        "trials": 0,
        "run": 0,
        "failed": 0,
        "wall_s": report_s,
        "cpu_s": math.nan,
    }
    total: dict[str, Any] = {"stage": "total", "wall_s": total_s}
    for name in ("trials", "run", "failed", "cpu_s"):
        total[name] = sum(stage[name] for stage in stages)
    total["cpu_s_all"] = sum(stage["cpu_s_all"] for stage in stages)
    return [*stages, report, {name: total[name] for name in (*report, "cpu_s_all")}]


def append_history(path: Path, command: str, total: dict[str, Any]) -> list[dict[str, str]]:
    """Append this invocation (UTC time, command, trials run, wall and CPU time) to the
    history file, so the wall time of the run that computed the trials survives re-runs
    that only reuse them; returns all rows."""
    rows: list[dict[str, str]] = []
    if path.is_file():
        with path.open(newline="") as handle:  # text cells: the command line is kept
            rows = list(csv.DictReader(handle))
    rows.append(
        {
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": command,
            "trials": str(total["trials"]),
            "run": str(total["run"]),
            "failed": str(total["failed"]),
            "wall_s": f"{total['wall_s']:.1f}",
            "cpu_s": f"{total['cpu_s']:.1f}",
        }
    )
    write_csv(path, rows)
    return rows


def reproduce(
    budget: Budget,
    backends: Sequence[str],
    out: Path,
    work: Path,
    args: argparse.Namespace,
    command: str,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run both stages and write the report into ``out``; returns the tables and timing.

    Args:
        budget: The budget preset.
        backends: Backends whose figures are written.
        out: Report folder (CSV, PNG, README.md).
        work: Folder of the trial folders (checkpoints, logs; reused on re-runs).
        args: Executor options (executor, address, max_concurrent, retries, rerun).
        command: The command line, recorded in the README.
        log: Progress lines (default: standard error).

    Returns:
        ``tables`` (:func:`~maup_mj.reproduce.figures.write_figures`), ``timing`` (the rows
        of ``timing.csv``) and ``failed`` (trials that failed).
    """
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    started = time.perf_counter()
    stage1 = training_plan(budget)
    results1, timing1 = _run_stage("1 (kinematic training)", stage1, args, work, log)
    stage2 = evaluation_plan(budget, stage1, results1, backends)
    results2, timing2 = _run_stage("2 (physics trainings and evaluations)", stage2, args, work, log)
    results = {**results1, **results2}
    out.mkdir(parents=True, exist_ok=True)
    report_started = time.perf_counter()
    tables = write_figures(out, budget, backends, stage1, stage2, results)
    write_results_csv(list(results.values()), out / "trials.csv", TRIAL_COLUMNS)
    now = time.perf_counter()
    timing = _timing_rows([timing1, timing2], now - report_started, now - started)
    write_csv(out / "timing.csv", timing)
    history = append_history(out / "timing_history.csv", command, timing[-1])
    write_readme(out, budget, command, tables, timing, backends, history)
    log(f"reproduce: report in {out} ({timing[-1]['wall_s']:.0f} s)")
    return {"tables": tables, "timing": timing, "failed": timing[-1]["failed"]}


def run_reproduce(
    budget: Budget,
    backends: Sequence[str],
    out: Path,
    work: Path,
    args: argparse.Namespace,
    command: str,
) -> int:
    """:func:`reproduce` for the command line; returns the exit status.

    SIGTERM stops the run like Ctrl-C; the finished trials stay in ``work`` and the same
    command resumes. Exit status: 0, 1 (a trial failed) or 130 (interrupted).
    """
    install_terminate_handler()
    try:
        outcome = reproduce(budget, backends, out, work, args, command)
    except KeyboardInterrupt:
        print(
            f"interrupted: finished trials are kept in {work}; run the same command to resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    print(f"report: {out / 'README.md'}")
    return 1 if outcome["failed"] else 0
