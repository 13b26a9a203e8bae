"""Gather trial results: one CSV row per trial and plots of the result against each option.

:func:`write_results_csv` writes the swept options, the result (energy [J], lower bound [J],
ratio, ...) and the cost (wall time [s], CPU time [s], peak memory [MiB]) of every trial.
:func:`plot_sweep` draws, for every numeric swept option, the energy ratio to the lower
bound against it (mean and standard deviation over seeds), and for training sweeps the
convergence curves (in-training evaluation ratio and training return against episodes),
one line per setting with the seeds averaged, as in the paper's Figs. 3-8.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maup_mj import reporting
from maup_mj.distributed.trial import TrialResult

METRIC_COLUMNS = (
    "energy_j",
    "energy_std_j",
    "bound_j",
    "ratio",
    "kinematic_energy_j",
    "out_of_area",
    "slots_flown",
    "train_episodes",
    "train_updates",
    "best_eval_ratio",
    "final_eval_ratio",
)
"""Result columns of results.csv, when any trial has them (other scalar metrics follow)."""
RESOURCE_COLUMNS = ("wall_s", "attempt_wall_s", "cpu_s", "peak_rss_mib", "pss_mib", "host")
"""Cost columns: wall time in the worker and from submit to result [s], CPU time [s], peak
resident and final proportional memory of the trial's process [MiB], host."""
MAX_SERIES = 10
"""Most lines in one plot (further settings are left out of that plot)."""


def write_results_csv(
    results: Sequence[TrialResult], path: str | Path, options: Sequence[str]
) -> Path:
    """One row per trial: id, status, the given options (and ``seed``), metrics, resources,
    error.

    The metrics of :data:`METRIC_COLUMNS` keep their names; other scalar metrics get the
    prefix ``result_`` (e.g. ``result_episodes``, the evaluation's episodes, next to the
    training option ``episodes``; ``result_seed``, the evaluation's seed).
    """
    options = [name for name in options if name != "seed"]
    if any("seed" in r.options for r in results):
        options.append("seed")
    metrics = [name for name in METRIC_COLUMNS if any(name in r.metrics for r in results)]
    extra = sorted(
        {
            name
            for r in results
            for name, value in r.metrics.items()
            if _is_scalar(value) and name not in METRIC_COLUMNS
        }
    )
    metric_columns = [(name, name) for name in metrics] + [
        (name, f"result_{name}") for name in extra
    ]
    header = [
        "trial_id",
        "kind",
        "status",
        "cached",
        "attempts",
        *options,
        *(column for _, column in metric_columns),
        *RESOURCE_COLUMNS,
        "error",
    ]
    rows = [_result_row(r, options, metric_columns) for r in results]
    return reporting.write_csv(path, rows, header, exact_floats=True)


def _result_row(
    result: TrialResult, options: Sequence[str], metric_columns: Sequence[tuple[str, str]]
) -> dict[str, Any]:
    """One row of results.csv: the trial, its options, metrics and resources, the error's
    last line."""
    error = (result.error or "").strip().splitlines()
    return {
        "trial_id": result.trial_id,
        "kind": result.kind,
        "status": result.status,
        "cached": result.cached,
        "attempts": result.attempts,
        **{name: result.options.get(name) for name in options},
        **{column: result.metrics.get(name) for name, column in metric_columns},
        **{name: result.resources.get(name) for name in RESOURCE_COLUMNS},
        "error": error[-1] if error else "",
    }


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


# --------------------------------------------------------------------- plots
def plot_sweep(
    results: Sequence[TrialResult], folder: str | Path, options: Sequence[str]
) -> list[Path]:
    """Write the sweep's plots into ``folder`` (PNG); returns their paths.

    Args:
        results: Trial results (failed ones are ignored).
        folder: Output folder.
        options: The swept options (see :func:`maup_mj.distributed.sweep.varying_options`).
    """
    ok = [r for r in results if r.ok and isinstance(r.metrics.get("ratio"), int | float)]
    if not ok:
        return []
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    settings = [name for name in options if name != "seed"]
    paths = [
        path for name in settings if (path := _plot_against(ok, name, settings, folder)) is not None
    ]
    convergence = _plot_convergence([r for r in ok if r.kind == "train"], settings, folder)
    return paths + ([convergence] if convergence is not None else [])


def _numeric(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _group_key(result: TrialResult, names: Iterable[str]) -> tuple[str, ...]:
    return (result.kind, *(json.dumps(result.options.get(name)) for name in names))


def _labels(keys: Sequence[tuple[str, ...]], names: Sequence[str]) -> list[str]:
    """Legend text per series: only the settings that differ between the series."""
    columns = ["kind", *names]
    differing = [i for i in range(len(columns)) if len({key[i] for key in keys}) > 1]
    return [
        ", ".join(f"{columns[i]}={json.loads(key[i]) if i else key[i]}" for i in differing) or "all"
        for key in keys
    ]


def _plot_against(
    results: Sequence[TrialResult], name: str, settings: Sequence[str], folder: Path
) -> Path | None:
    """Ratio to the lower bound against option ``name``; one line per other setting."""
    points = [r for r in results if _numeric(r.options.get(name))]
    others = [other for other in settings if other != name]
    series: dict[tuple[str, ...], dict[float, list[float]]] = {}
    left: dict[tuple[str, ...], dict[float, int]] = {}
    for r in points:
        key, x = _group_key(r, others), float(r.options[name])
        series.setdefault(key, {}).setdefault(x, []).append(float(r.metrics["ratio"]))
        counts = left.setdefault(key, {})
        counts[x] = counts.get(x, 0) + int(r.metrics.get("out_of_area") or 0)
    series = {key: by_x for key, by_x in series.items() if len(by_x) >= 2}
    if not series:
        return None
    keys = list(series)[:MAX_SERIES]
    figure, axes = reporting.new_figure()
    marked = False
    for key, label in zip(keys, _labels(keys, others), strict=True):
        xs = sorted(series[key])
        mean = [float(np.mean(series[key][x])) for x in xs]
        std = [float(np.std(series[key][x])) for x in xs]
        axes.errorbar(xs, mean, yerr=std, marker="o", capsize=3, label=label)
        # A UAV that leaves the area stops spending energy: its ratio is not comparable.
        out = [(x, m) for x, m in zip(xs, mean, strict=True) if left[key][x] > 0]
        if out:
            axes.scatter(
                *zip(*out, strict=True),
                marker="x",
                s=80,
                color="red",
                zorder=3,
                label=None if marked else "UAVs left the area",
            )
            marked = True
    if all(x > 0 for by_x in series.values() for x in by_x) and _spans_decades(series):
        axes.set_xscale("log")
    axes.axhline(1.0, color="grey", linewidth=0.8, linestyle="--")
    axes.set_xlabel(name)
    axes.set_ylabel("energy / lower bound (mean ± std over seeds)")
    axes.set_title(f"energy ratio against {name}")
    axes.legend(fontsize="small")
    return reporting.save_figure(figure, folder / f"ratio_vs_{_slug(name)}.png")


def _spans_decades(series: dict[tuple[str, ...], dict[float, list[float]]]) -> bool:
    xs = [x for by_x in series.values() for x in by_x]
    return max(xs) / min(xs) >= 20.0


def _plot_convergence(
    results: Sequence[TrialResult], settings: Sequence[str], folder: Path
) -> Path | None:
    """In-training evaluation ratio and training return against episodes, seeds averaged."""
    groups: dict[tuple[str, ...], list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = {}
    for r in results:
        evaluation = reporting.read_csv_columns(Path(r.folder) / "eval.csv", ("episode", "ratio"))
        training = reporting.read_csv_columns(Path(r.folder) / "train.csv", ("episode", "return"))
        if evaluation is None or training is None:
            continue
        groups.setdefault(_group_key(r, settings), []).append((*evaluation, *training))
    if not groups or max(len(runs[0][0]) for runs in groups.values()) < 2:
        return None
    keys = list(groups)[:MAX_SERIES]
    figure, (top, bottom) = reporting.new_figure(rows=2)
    for key, label in zip(keys, _labels(keys, settings), strict=True):
        runs = groups[key]
        length = min(len(run[0]) for run in runs)
        top.plot(
            runs[0][0][:length], np.mean([run[1][:length] for run in runs], axis=0), label=label
        )
        length = min(len(run[2]) for run in runs)
        returns = np.mean([run[3][:length] for run in runs], axis=0)
        bottom.plot(runs[0][2][:length], _moving_average(returns, 10), label=label)
    top.set_ylabel("evaluation energy / bound")
    top.set_title("convergence (mean over seeds)")
    top.legend(fontsize="small")
    bottom.set_xlabel("training episodes (per world)")
    bottom.set_ylabel("training return (moving average)")
    return reporting.save_figure(figure, folder / "convergence.png")


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` points (same length as ``values``)."""
    cumulative = np.cumsum(np.insert(values, 0, 0.0))
    counts = np.minimum(np.arange(1, len(values) + 1), window)
    ends = np.arange(1, len(values) + 1)
    return (cumulative[ends] - cumulative[ends - counts]) / counts


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", name)
