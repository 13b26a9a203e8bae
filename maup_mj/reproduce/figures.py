"""The CSV tables and PNG figures of ``maup-mj reproduce`` (Figs. 3-8, Table II, summary).

:func:`write_figures` writes every file of the report folder except the README, trials and
timing files; the ``plot_*`` functions draw one figure each through
:func:`maup_mj.reporting.new_figure` (no pyplot state). Energies are plotted in kJ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maup_mj.reporting import new_figure, save_figure, write_csv
from maup_mj.reproduce.aggregate import (
    base_ratios,
    convergence_tables,
    evaluation_table,
    summary_rows,
    table2_rows,
)
from maup_mj.reproduce.budgets import Budget
from maup_mj.reproduce.plan import FIGURE_AXES, Plan

RATIO_FLOOR = 0.98
"""Lower limit of the evaluation-ratio axis of the convergence plots."""
POLICY_STYLE = {
    "maup": ("C0", "o", "MAUP"),
    "ddpg": ("C1", "s", "DDPG"),
    "random": ("C2", "^", "Random"),
    "hover": ("C4", "v", "Hover"),
    "oracle": ("C7", "D", "Oracle"),
}
"""Colour, marker and legend label of every policy."""

Rows = Sequence[dict[str, Any]]


# --------------------------------------------------------------------- plots
def _series(rows: Rows) -> list[tuple[str, Rows]]:
    """Rows grouped by ``setting``, in first-seen order."""
    return [
        (setting, [row for row in rows if row["setting"] == setting])
        for setting in dict.fromkeys(row["setting"] for row in rows)
    ]


def _column(rows: Rows, name: str) -> np.ndarray:
    """One column of ``rows`` as a float array."""
    return np.array([row[name] for row in rows], dtype=float)


def _plot_curves(axis: Any, rows: Rows, column: str, ylabel: str) -> None:
    """Mean +- std of ``column`` against the training episode, one line per setting.

    On the ratio panel a red x marks the evaluations in which UAVs left the area.
    """
    for index, (setting, series) in enumerate(_series(rows)):
        x = _column(series, "episode")
        mean = _column(series, f"{column}_mean")
        std = _column(series, f"{column}_std")
        n = max(int(row["n"]) for row in series)
        axis.plot(x, mean, color=f"C{index}", label=f"{setting} (n={n})")
        axis.fill_between(x, mean - std, mean + std, color=f"C{index}", alpha=0.2)
        if column == "ratio":
            left_area = _column(series, "out_of_area_mean") > 0
            axis.scatter(x[left_area], mean[left_area], marker="x", color="red", zorder=3)
    axis.set_xlabel("training episode")
    axis.set_ylabel(ylabel)
    axis.grid(alpha=0.3)


def _draw_ratio_references(axis: Any, eval_rows: Rows, references: Mapping[str, float]) -> None:
    """The bound, the policies' reference ratios and the ratio axis range."""
    axis.axhline(1.0, color="black", linestyle="--", linewidth=1, label="lower bound")
    # Evaluations where UAVs left fall far below 1 and would flatten the interesting range.
    kept = [row["ratio_mean"] for row in eval_rows if row["out_of_area_mean"] == 0]
    shown = {name: value for name, value in references.items() if not math.isnan(value)}
    top = max([*kept, *shown.values(), 1.0])
    axis.set_ylim(RATIO_FLOOR, top + 0.1 * (top - RATIO_FLOOR))
    axis.set_title(f"evaluations below {RATIO_FLOOR} (UAVs left) are off the axis", fontsize=8)
    for name, value in shown.items():
        axis.axhline(value, color=POLICY_STYLE[name][0], linestyle=":", label=name)
    axis.legend(fontsize=7)


def plot_convergence(
    path: Path,
    train_rows: Rows,
    eval_rows: Rows,
    title: str,
    references: dict[str, float] | None = None,
) -> Path:
    """Training return and in-training evaluation ratio (mean +- std over seeds).

    Args:
        path: PNG to write.
        train_rows, eval_rows: :func:`~maup_mj.reproduce.aggregate.convergence_tables` rows;
            without training rows only the evaluation panel is shown.
        title: Figure title.
        references: Policy name -> ratio drawn as a dotted line (NaN: not drawn).
    """
    figure, (left, right) = new_figure(1, 2, size_in=(10, 3.6))
    _plot_curves(left, train_rows, "return", "training return (sum over UAVs)")
    _plot_curves(right, eval_rows, "ratio", "evaluation energy / lower bound")
    _draw_ratio_references(right, eval_rows, references or {})
    if train_rows:
        left.legend(fontsize=7)
    else:
        left.set_visible(False)
    figure.suptitle(title + "  (red x: UAVs left the area in that evaluation)", fontsize=9)
    return save_figure(figure, path)


def plot_duration(path: Path, train_rows: Rows, title: str) -> Path:
    """Fig. 5: slots flown before leaving the area (mean per UAV) during training."""
    figure, axis = new_figure(size_in=(6, 3.6))
    for index, (setting, series) in enumerate(_series(train_rows)):
        x = _column(series, "episode")
        mean = _column(series, "slots_flown_mean")
        std = _column(series, "slots_flown_std")
        axis.plot(x, mean, color=f"C{index}", label=setting)
        axis.fill_between(x, mean - std, mean + std, color=f"C{index}", alpha=0.2)
    axis.set_xlabel("training episode")
    axis.set_ylabel("episode duration [slots flown per UAV]")
    axis.set_title(title, fontsize=9)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7)
    return save_figure(figure, path)


def _plot_policy(axes: Sequence[Any], series: Rows, option: str, policy: str) -> None:
    """One policy's energy [kJ], ratios and (on physics) energy over the kinematic energy."""
    color, marker, label = POLICY_STYLE[policy]
    x = _column(series, option)
    left = np.array([row["out_of_area"] > 0 for row in series])
    axes[0].plot(x, _column(series, "energy_j") / 1e3, color=color, marker=marker, label=label)
    for column, style, what in (("ratio", "-", "total"), ("ratio_per_slot", ":", "per slot")):
        values = _column(series, column)
        axes[1].plot(
            x, values, color=color, marker=marker, linestyle=style, label=f"{label} {what}"
        )
        axes[1].scatter(x[left], values[left], marker="x", color="red", s=60, zorder=3)
    if len(axes) > 2:
        for column, style, what in (
            ("over_kinematic_backend", "-", "vs kinematic backend"),
            ("over_eq5", ":", "vs eq. 5 on its moves"),
        ):
            values = _column(series, column)
            axes[2].plot(
                x, values, color=color, marker=marker, linestyle=style, label=f"{label} {what}"
            )


def plot_energy(path: Path, rows: Rows, option: str, xlabel: str, title: str) -> Path:
    """Figs. 6-8: energy and ratios against the swept option, one line per policy.

    A third panel (physics energy over the kinematic energy and over eq. 5 on the moves
    flown) is added when a row comes from the MuJoCo backend.
    """
    rows = [row for row in rows if row.get("status") == "ok"]
    physics = any(row["backend"] != "kinematic" for row in rows)
    panels = 3 if physics else 2
    figure, axes = new_figure(1, panels, size_in=(4.6 * panels, 3.6))
    settings = sorted({row[option] for row in rows})
    bounds = [next(r["bound_j"] for r in rows if r[option] == s) / 1e3 for s in settings]
    axes[0].plot(settings, bounds, color="black", linestyle="--", label="lower bound")
    for policy in POLICY_STYLE:
        series = [row for row in rows if row["policy"] == policy]
        if series:
            _plot_policy(axes, series, option, policy)
    axes[0].set_ylabel("energy per episode, all UAVs [kJ]")
    axes[1].set_ylabel("energy / lower bound")
    axes[1].axhline(1.0, color="black", linestyle="--", linewidth=1)
    if physics:
        axes[2].set_ylabel("physics energy / kinematic energy")
        axes[2].axhline(1.0, color="black", linestyle="--", linewidth=1)
    for axis in axes:
        axis.set_xlabel(xlabel)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=6)
    figure.suptitle(
        title + "  (solid: total / bound, dotted: per slot flown; red x: UAVs left the area)",
        fontsize=9,
    )
    return save_figure(figure, path)


def plot_widths(path: Path, eval_rows: Rows, title: str) -> Path:
    """Table II companion: evaluation ratio against training episodes per width."""
    return plot_convergence(path, [], eval_rows, title)


# --------------------------------------------------------------------- the report files
def _write_convergence(
    out: Path, backend: str, plan: Plan, results: dict[str, Any], reference: float
) -> dict[str, Any]:
    """Figs. 3-5 of one backend's trainings; returns the Fig. 3 / 4 evaluation rows.

    Args:
        reference: Random's ratio in the base setting, drawn on Figs. 3 / 4 (NaN: none).
    """
    physics = backend != "kinematic"
    prefix = "physics-" if physics else ""
    what = "training on MuJoCo" if physics else "training on the kinematic model"
    tables: dict[str, Any] = {}
    for name, swept in (("fig3", "learning rate"), ("fig4", "soft-update rate")):
        train_rows, eval_rows = convergence_tables(plan, results, [prefix + name])
        tables[f"{name}_{backend}"] = eval_rows
        write_csv(out / f"{name}_{backend}_train.csv", train_rows)
        write_csv(out / f"{name}_{backend}_eval.csv", eval_rows)
        plot_convergence(
            out / f"{name}_{backend}.png",
            train_rows,
            eval_rows,
            f"Fig. {name[-1]}: MAUP convergence vs {swept} ({what})",
            references={"random": reference},
        )
    train_rows, _ = convergence_tables(plan, results, [prefix + "fig3", prefix + "ddpg"])
    write_csv(out / f"fig5_{backend}.csv", train_rows)
    plot_duration(
        out / f"fig5_{backend}.png",
        train_rows,
        f"Fig. 5: episode duration during {what} (MAUP and DDPG)",
    )
    return tables


def _has_physics_trainings(plan: Plan) -> bool:
    """Whether ``plan`` holds trainings on MuJoCo."""
    return any(role.figure.startswith("physics") for roles in plan.roles.values() for role in roles)


def _write_sweeps(
    out: Path, backends: Sequence[str], stage2: Plan, results: dict[str, Any]
) -> dict[str, Any]:
    """Figs. 6-8 on every backend; returns their rows by ``<figure>_<backend>``."""
    tables: dict[str, Any] = {}
    for figure, (option, xlabel) in FIGURE_AXES.items():
        for backend in backends:
            rows = evaluation_table(stage2, results, figure, backend)
            tables[f"{figure}_{backend}"] = rows
            write_csv(out / f"{figure}_{option}_{backend}.csv", rows)
            plot_energy(
                out / f"{figure}_{option}_{backend}.png",
                rows,
                option,
                xlabel,
                f"Fig. {figure[-1]}: energy vs {xlabel} ({backend} backend)",
            )
    return tables


def _write_widths(
    out: Path, budget: Budget, plan: Plan, results: dict[str, Any], physics: bool
) -> list[dict[str, Any]] | None:
    """Table II of the kinematic (or MuJoCo) trainings; None if no MuJoCo width ran."""
    figure = "physics-table2" if physics else "table2"
    suffix = "_mujoco" if physics else ""
    table2 = table2_rows(plan, results, budget, figure)
    if physics and not any(row["seeds"] for row in table2):
        return None
    write_csv(out / f"table2_widths{suffix}.csv", table2)
    _, width_eval = convergence_tables(plan, results, [figure])
    write_csv(out / f"table2_widths{suffix}_eval.csv", width_eval)
    plot_widths(
        out / f"table2_widths{suffix}.png",
        [{**row, "setting": f"H={row['setting']}"} for row in width_eval],
        f"Table II: evaluation during training per hidden width (lr {budget.width_lr:g}, "
        f"{'MuJoCo' if physics else 'kinematic'})",
    )
    return table2


def write_figures(
    out: Path,
    budget: Budget,
    backends: Sequence[str],
    stage1: Plan,
    stage2: Plan,
    results: dict[str, Any],
) -> dict[str, Any]:
    """Write every CSV and PNG; returns the tables the README summarises.

    Tables: ``fig3_<backend>`` / ``fig4_<backend>`` (evaluation curves), ``fig6_<backend>``
    ... ``fig8_<backend>``, ``table2`` (and ``table2_mujoco`` when widths ran on MuJoCo)
    and ``summary``.
    """
    tables: dict[str, Any] = {}
    references = base_ratios(stage2, results)
    for backend in backends:
        plan = stage1 if backend == "kinematic" else stage2
        if backend == "kinematic" or _has_physics_trainings(plan):
            reference = references.get(backend, math.nan)
            tables.update(_write_convergence(out, backend, plan, results, reference))
    tables.update(_write_sweeps(out, backends, stage2, results))
    for backend in dict.fromkeys(("kinematic", *backends)):  # kinematic: always trained
        physics = backend == "mujoco"
        table2 = _write_widths(out, budget, stage2 if physics else stage1, results, physics)
        if table2 is not None:
            tables["table2_mujoco" if physics else "table2"] = table2
    summary = summary_rows(tables, backends)
    tables["summary"] = summary
    write_csv(out / "summary.csv", summary)
    return tables
