"""From trial results to the rows of every table of ``maup-mj reproduce``.

Training curves (``train.csv``, ``eval.csv`` of each training trial) become mean and
standard deviation over seeds (:func:`convergence_tables`); evaluation trials become one
row per setting and policy of Figs. 6-8 (:func:`evaluation_table`); Table II comes from the
width runs (:func:`table2_rows`) and the headline numbers from Fig. 8
(:func:`summary_rows`). Energies are in J.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maup_mj.params import MAUPConfig
from maup_mj.reporting import read_csv_rows
from maup_mj.reproduce.budgets import BASE_SCENARIO, PAPER_STABLE_EPISODES, Budget
from maup_mj.reproduce.plan import BASELINE_POLICIES, FIGURE_AXES, TRAINED, Plan
from maup_mj.task import BatchedMAUPEnv

STABLE_TOLERANCE = 0.005
"""Table II: a run is stable from the first in-training evaluation after which every
evaluation stays within this distance of the final evaluation's ratio to the bound (0.5 % of
the bound) with no UAV leaving the area."""
HEADLINE_SPEEDS = (10.0, 15.0, 20.0)
"""Speeds [m/s] of the headline table (README, summary.csv)."""
CURVE_COLUMNS = ("return", "ratio", "slots_flown", "out_of_area")
"""Columns of ``train.csv`` summarised by the training curves."""
EVAL_CURVE_COLUMNS = ("ratio", "out_of_area", "slots_flown")
"""Columns of ``eval.csv`` summarised by the in-training evaluation curves."""
SUMMARY_COLUMNS = (
    "trained_policies",
    "episodes",
    "energy_j",
    "bound_j",
    "ratio",
    "ratio_per_slot",
    "out_of_area",
    "over_kinematic_backend",
)
"""Columns of ``summary.csv`` copied from the Fig. 8 rows."""
POLICY_ORDER = {name: index for index, name in enumerate((*TRAINED, *BASELINE_POLICIES))}
"""Row order of the policies within one setting of Figs. 6-8."""

Rows = list[dict[str, Any]]


# --------------------------------------------------------------------- curves
def episodes_to_stable(
    evaluations: Sequence[dict[str, float]], tolerance: float = STABLE_TOLERANCE
) -> float:
    """Training episodes until the deterministic evaluations settle (Table II).

    Args:
        evaluations: eval.csv rows (``episode``, ``ratio``, ``out_of_area``) in order.
        tolerance: Largest distance to the final evaluation's ratio that counts as settled.

    Returns:
        The episode of the first evaluation from which every later one has no UAV leaving
        the area and a ratio within ``tolerance`` of the final one; NaN if there are no
        evaluations or the final one still has UAVs leaving.
    """
    if not evaluations or evaluations[-1]["out_of_area"] > 0:
        return math.nan
    final = evaluations[-1]["ratio"]
    stable = evaluations[-1]["episode"]
    for row in reversed(evaluations):
        if row["out_of_area"] > 0 or abs(row["ratio"] - final) > tolerance:
            break
        stable = row["episode"]
    return stable


def curve_statistics(
    runs: Sequence[Sequence[dict[str, float]]], columns: Sequence[str]
) -> list[dict[str, float]]:
    """Mean and standard deviation over runs of ``columns`` at every common episode.

    Args:
        runs: One list of CSV rows (with an ``episode`` column) per seed.
        columns: Columns to summarise.

    Returns:
        Rows with ``episode``, ``n`` (runs that reached it) and ``<column>_mean`` /
        ``<column>_std`` (population std; 0 for one run).
    """
    by_episode: dict[float, list[dict[str, float]]] = {}
    for rows in runs:
        for row in rows:
            by_episode.setdefault(row["episode"], []).append(row)
    table = []
    for episode in sorted(by_episode):
        rows = by_episode[episode]
        entry: dict[str, float] = {"episode": int(episode), "n": len(rows)}
        for column in columns:
            values = np.array([row.get(column, math.nan) for row in rows], dtype=float)
            entry[f"{column}_mean"] = float(np.mean(values))
            entry[f"{column}_std"] = float(np.std(values))
        table.append(entry)
    return table


def _ok_results(
    plan: Plan, results: Mapping[str, Any], figures: Iterable[str]
) -> Iterable[tuple[Any, Any]]:
    """(role, result) of every successful trial of ``plan`` serving one of ``figures``."""
    wanted = set(figures)
    for key, roles in plan.roles.items():
        result = results.get(key)
        if result is None or not result.ok:
            continue
        for role in roles:
            if role.figure in wanted:
                yield role, result


def _curve_rows(runs: Mapping[str, list[list[dict[str, float]]]], columns: Sequence[str]) -> Rows:
    """Curve statistics of every setting, the setting first in each row."""
    return [
        {"setting": label, **row}
        for label, setting_runs in runs.items()
        for row in curve_statistics(setting_runs, columns)
    ]


def convergence_tables(
    plan: Plan,
    results: dict[str, Any],
    figures: Iterable[str],
    columns: Sequence[str] = CURVE_COLUMNS,
) -> tuple[Rows, Rows]:
    """Training-curve and evaluation-curve statistics per setting of the given figures."""
    train_runs: dict[str, list[list[dict[str, float]]]] = {}
    eval_runs: dict[str, list[list[dict[str, float]]]] = {}
    for role, result in _ok_results(plan, results, figures):
        folder = Path(result.folder)
        label = str(role.setting)
        train_runs.setdefault(label, []).append(read_csv_rows(folder / "train.csv"))
        eval_runs.setdefault(label, []).append(read_csv_rows(folder / "eval.csv"))
    return _curve_rows(train_runs, columns), _curve_rows(eval_runs, EVAL_CURVE_COLUMNS)


# --------------------------------------------------------------------- Figs. 6-8
def _evaluation_groups(
    plan: Plan, results: Mapping[str, Any], figure: str, backend: str
) -> dict[tuple[Any, str], list[Any]]:
    """Results of ``figure`` on ``backend`` by (setting, policy), in table order."""
    groups: dict[tuple[Any, str], list[Any]] = {}
    for key, roles in plan.roles.items():
        result = results.get(key)
        for role in roles:
            if role.figure == figure and role.backend == backend and result is not None:
                groups.setdefault((role.setting, role.policy), []).append(result)
    ordered = sorted(groups, key=lambda group: (group[0], POLICY_ORDER.get(group[1], 99)))
    return {group: groups[group] for group in ordered}


def _kinematic_energies(
    plan: Plan, results: dict[str, Any], figure: str
) -> dict[tuple[Any, str], float]:
    """Energy per episode [J] of every (setting, policy) of ``figure`` on the kinematic backend."""
    option, _ = FIGURE_AXES[figure]
    return {
        (row[option], row["policy"]): row["energy_j"]
        for row in evaluation_table(plan, results, figure, "kinematic")
        if row["status"] == "ok"
    }


def _mean(metrics: Sequence[Mapping[str, Any]], name: str, default: float | None = None) -> float:
    """Mean over trials of one metric (``default`` where a trial lacks it)."""
    values = [m[name] if default is None else m.get(name, default) for m in metrics]
    return float(np.mean(values))


def _evaluation_row(
    policy: str, ok: Sequence[Any], backend: str, reference: float | None
) -> dict[str, Any]:
    """Pooled metrics of the successful trials ``ok`` of one setting and policy.

    ``reference`` is the same policies' energy on the kinematic backend [J] (None on that
    backend itself).
    """
    metrics = [result.metrics for result in ok]
    per_episode = np.concatenate([m["per_episode_energy_j"] for m in metrics])
    energy = _mean(metrics, "energy_j")
    eq5 = _mean(metrics, "kinematic_energy_j")
    ratios = np.array([m["ratio"] for m in metrics])
    return {
        "status": "ok",
        "backend": backend,
        "trained_policies": len(ok) if policy in TRAINED else 0,
        "episodes": int(sum(m["episodes"] for m in metrics)),
        "energy_j": energy,
        "energy_std_j": float(np.std(per_episode)),
        "bound_j": float(metrics[0]["bound_j"]),
        "ratio": float(ratios.mean()),
        "ratio_std_seeds": float(ratios.std()),
        "ratio_per_slot": _mean(metrics, "ratio_per_slot"),
        "out_of_area": int(sum(m["out_of_area"] for m in metrics)),
        "slots_flown": _mean(metrics, "slots_flown"),
        # MuJoCo only: the energy over the physics bound (maup_mj/physics_bound.py).
        "physics_ratio": _mean(metrics, "physics_ratio", math.nan),
        "eq5_energy_j": eq5,
        "over_eq5": energy / eq5,
        "kinematic_backend_energy_j": energy if reference is None else reference,
        "over_kinematic_backend": 1.0 if reference is None else energy / reference,
        "trial_ids": " ".join(result.trial_id for result in ok),
    }


def evaluation_table(plan: Plan, results: dict[str, Any], figure: str, backend: str) -> Rows:
    """Rows of one of Figs. 6-8 on one backend: per setting and policy, seeds pooled.

    Columns: the swept value, policy, trained_policies (seeds), episodes (in all), energy_j
    (mean per episode, all UAVs) [J], energy_std_j (over episodes) [J], bound_j [J], ratio,
    ratio_std_seeds, ratio_per_slot, out_of_area (count over all episodes), slots_flown
    (mean per UAV), eq5_energy_j (eq. 5 applied to the distances commanded on this backend)
    [J], over_eq5 (energy_j / eq5_energy_j), kinematic_backend_energy_j (the same policies
    on the kinematic backend) [J], over_kinematic_backend, trial_ids.
    """
    option, _ = FIGURE_AXES[figure]
    kinematic = {} if backend == "kinematic" else _kinematic_energies(plan, results, figure)
    rows = []
    for (setting, policy), group in _evaluation_groups(plan, results, figure, backend).items():
        ok = [result for result in group if result.ok]
        row: dict[str, Any] = {option: setting, "policy": policy}
        if not ok:
            rows.append({**row, "status": "failed"})
            continue
        reference = None if backend == "kinematic" else kinematic.get((setting, policy), math.nan)
        rows.append({**row, **_evaluation_row(policy, ok, backend, reference)})
    return rows


def base_ratios(stage2: Plan, results: dict[str, Any]) -> dict[str, float]:
    """Random's ratio in the base setting per backend (reference line of Figs. 3 / 4)."""
    ratios: dict[str, float] = {}
    base = ("fig8", BASE_SCENARIO.speed_mps, "random")
    for key, roles in stage2.roles.items():
        for role in roles:
            if (role.figure, role.setting, role.policy) == base:
                if results.get(key) is not None and results[key].ok:
                    ratios[role.backend] = float(results[key].metrics["ratio"])
    return ratios


# --------------------------------------------------------------------- Table II
def _model_sizes() -> dict[str, Any]:
    """:func:`maup_mj.train.size.size_table` of one UAV's actor at M = 2 (kinematic)."""
    # deferred: imports torch
    from maup_mj.train.size import size_table

    env = BatchedMAUPEnv(MAUPConfig(), n_worlds=1, backend="kinematic")
    sizes = size_table(env.obs_dim, env.state_dim, env.action_dim, env.n_uavs)
    env.close()
    return sizes


def _width_results(plan: Plan, results: Mapping[str, Any], figure: str) -> dict[int, list[Any]]:
    """Successful results of ``figure``'s runs by hidden width."""
    by_width: dict[int, list[Any]] = {}
    for role, result in _ok_results(plan, results, [figure]):
        by_width.setdefault(int(role.setting), []).append(result)
    return by_width


def _stability_columns(runs: Sequence[Any]) -> dict[str, Any]:
    """Episodes to stable per seed ("nan": not stable), their mean and the stable seeds."""
    stable = [
        episodes_to_stable(read_csv_rows(Path(result.folder) / "eval.csv")) for result in runs
    ]
    return {
        "episodes_to_stable": " ".join(
            "nan" if math.isnan(value) else str(int(value)) for value in stable
        ),
        "episodes_to_stable_mean": float(np.mean(stable)) if stable else math.nan,
        "seeds_stable": int(sum(not math.isnan(value) for value in stable)),
    }


def _final_columns(runs: Sequence[Any]) -> dict[str, Any]:
    """Final evaluation of the runs: mean ratios and UAVs out of the area in all."""
    if not runs:
        return {"final_ratio": math.nan, "final_ratio_per_slot": math.nan, "final_out_of_area": ""}
    metrics = [result.metrics for result in runs]
    return {
        "final_ratio": _mean(metrics, "ratio"),
        "final_ratio_per_slot": _mean(metrics, "ratio_per_slot"),
        "final_out_of_area": int(sum(m["out_of_area"] for m in metrics)),
    }


def _size_columns(report: Mapping[str, Any], sizes: Mapping[str, Any]) -> dict[str, Any]:
    """Model size of one width, its closest measure and the paper's numbers."""
    from maup_mj.train.size import PAPER_SIZE_RATIOS

    width = int(report["hidden"])
    best = sizes["best_candidate"]
    return {
        "actor_parameters": int(report["parameters"]),
        "actor_bytes_float32": int(report["bytes_float32"]),
        "parameters_ratio": float(report["parameters_ratio"]),
        "closest_measure": best,
        "closest_measure_ratio": float(sizes["candidates"][best]["ratios"][width]),
        "paper_episodes_to_stable": PAPER_STABLE_EPISODES[width],
        "paper_size_ratio": PAPER_SIZE_RATIOS[width],
    }


def table2_rows(
    plan: Plan, results: dict[str, Any], budget: Budget, figure: str = "table2"
) -> Rows:
    """Table II: episodes to a stable evaluation and model size per hidden width, from the
    runs of ``figure`` ("table2": kinematic; "physics-table2": MuJoCo).

    Model sizes are of one UAV's actor at M = 2 on the kinematic backend
    (:func:`maup_mj.train.size.size_table`), for every width of the paper, trained or not.
    """
    sizes = _model_sizes()
    by_width = _width_results(plan, results, figure)
    physics_episodes = budget.physics_episodes if figure.startswith("physics") else None
    rows = []
    for report in sizes["widths"]:
        width = int(report["hidden"])
        runs = by_width.get(width, [])
        trained = width in budget.widths
        episodes = physics_episodes or budget.episodes_for_width(width)
        rows.append(
            {
                "hidden": width,
                "trained": trained,
                "seeds": len(runs),
                "train_episodes": episodes if trained else "",
                **_stability_columns(runs),
                **_final_columns(runs),
                **_size_columns(report, sizes),
            }
        )
    return rows


# --------------------------------------------------------------------- headline
def summary_rows(tables: dict[str, Any], backends: Sequence[str]) -> Rows:
    """Headline numbers: every policy's ratios at the headline speeds, per backend."""
    rows = []
    for backend in backends:
        for row in tables.get(f"fig8_{backend}", []):
            if row.get("status") != "ok" or row["speed"] not in HEADLINE_SPEEDS:
                continue
            rows.append(
                {
                    "backend": backend,
                    "speed": row["speed"],
                    "policy": row["policy"],
                    **{name: row[name] for name in SUMMARY_COLUMNS},
                    "physics_ratio": row.get("physics_ratio", math.nan),
                    "source": f"fig8_speed_{backend}.csv",
                }
            )
    return rows
