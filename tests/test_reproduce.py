"""``maup-mj reproduce``: the plan, the aggregation helpers, and one --quick run end to end."""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import pytest
from helpers import assert_drawn_figure

from maup_mj.reproduce.aggregate import curve_statistics, episodes_to_stable
from maup_mj.reproduce.budgets import BUDGETS, Budget, get_budget, selected_backends
from maup_mj.reproduce.cli import add_reproduce_command
from maup_mj.reproduce.plan import physics_trainings, training_plan

FIGURE_FILES = (
    "fig3_{b}.png",
    "fig3_{b}_train.csv",
    "fig3_{b}_eval.csv",
    "fig4_{b}.png",
    "fig4_{b}_train.csv",
    "fig4_{b}_eval.csv",
    "fig5_{b}.png",
    "fig5_{b}.csv",
    "fig6_uavs_{b}.csv",
    "fig6_uavs_{b}.png",
    "fig7_slots_{b}.csv",
    "fig7_slots_{b}.png",
    "fig8_speed_{b}.csv",
    "fig8_speed_{b}.png",
)
REPORT_FILES = (
    "README.md",
    "summary.csv",
    "table2_widths.csv",
    "table2_widths.png",
    "table2_widths_mujoco.csv",
    "table2_widths_mujoco.png",
    "timing.csv",
    "timing_history.csv",
    "trials.csv",
)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="maup-mj")
    add_reproduce_command(parser.add_subparsers(dest="command"))
    return parser


def _run(argv: list[str]) -> int:
    args = _parser().parse_args(["reproduce", *argv])
    return args.func(args)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    root = tmp_path_factory.mktemp("reproduce")
    argv = ["--quick", "--backend", "both", "--out", str(root / "paper"), "--work", str(root / "work"),
            "--max-concurrent", "2"]  # fmt: skip
    assert _run(argv) == 0
    return root / "paper", argv


# --------------------------------------------------------------------- end to end
def test_quick_run_writes_every_figure_for_both_backends(quick_report):
    out, _ = quick_report
    expected = list(REPORT_FILES) + [
        name.format(b=backend) for backend in ("kinematic", "mujoco") for name in FIGURE_FILES
    ]
    missing = [name for name in expected if not (out / name).is_file()]
    assert not missing
    for path in out.glob("*.png"):
        assert_drawn_figure(path)
    assert all(row["status"] == "ok" for row in _rows(out / "trials.csv"))


def test_quick_run_has_every_policy_in_every_setting(quick_report):
    out, _ = quick_report
    budget = get_budget("quick")
    for name, option, values in (
        ("fig6_uavs", "uavs", budget.uav_counts),
        ("fig7_slots", "slots", budget.slot_counts),
        ("fig8_speed", "speed", budget.speeds),
    ):
        for backend in ("kinematic", "mujoco"):
            rows = _rows(out / f"{name}_{backend}.csv")
            seen = {(float(row[option]), row["policy"]) for row in rows if row["status"] == "ok"}
            want = {
                (float(v), p) for v in values for p in ("maup", "ddpg", "random", "hover", "oracle")
            }
            assert seen == want, (name, backend)


def test_kinematic_oracle_meets_the_bound_and_physics_shares_it(quick_report):
    out, _ = quick_report
    for name in ("fig6_uavs", "fig7_slots", "fig8_speed"):
        kinematic = _rows(out / f"{name}_kinematic.csv")
        physics = _rows(out / f"{name}_mujoco.csv")
        option = {"fig6_uavs": "uavs", "fig7_slots": "slots", "fig8_speed": "speed"}[name]
        for row in kinematic:
            if row["policy"] == "oracle":
                assert float(row["ratio"]) == pytest.approx(1.0, abs=1e-9)
                assert int(row["out_of_area"]) == 0
        bounds = {(row[option], row["policy"]): row["bound_j"] for row in kinematic}
        hover_ratios = []
        for row in physics:
            assert row["bound_j"] == bounds[(row[option], row["policy"])]
            if row["policy"] == "hover":
                hover_ratios.append(float(row["over_kinematic_backend"]))
        # Hovering in place costs the same on physics whatever the setting: one ratio (the
        # bemt vehicle's hover power over eq. 4's P(0)).
        assert hover_ratios and max(hover_ratios) == pytest.approx(min(hover_ratios), rel=1e-3)


def test_summary_numbers_trace_to_their_csv(quick_report):
    out, _ = quick_report
    summary = _rows(out / "summary.csv")
    assert {row["backend"] for row in summary} == {"kinematic", "mujoco"}
    for row in summary:
        source = {
            (r["speed"], r["policy"]): r for r in _rows(out / row["source"]) if r["status"] == "ok"
        }
        match = source[(row["speed"], row["policy"])]
        for column in ("ratio", "ratio_per_slot", "out_of_area", "energy_j", "bound_j"):
            assert row[column] == match[column]
    readme = (out / "README.md").read_text()
    for row in summary:
        assert f"| {row['backend']} | {float(row['speed']):g} | {row['policy']} | " in readme


def test_readme_records_the_command_and_budget(quick_report):
    out, _ = quick_report
    readme = (out / "README.md").read_text()
    assert f"maup-mj reproduce --quick --backend both --out {out}" in readme
    assert "Budget `quick`" in readme
    table2 = _rows(out / "table2_widths.csv")
    assert [int(row["hidden"]) for row in table2] == [128, 64, 32, 16]
    assert [float(row["paper_size_ratio"]) for row in table2] == [11.89, 3.79, 1.63, 1.0]
    assert [row["trained"] for row in table2] == ["True", "False", "False", "True"]


def test_rerun_resumes_from_the_finished_trials(quick_report):
    out, argv = quick_report
    with pytest.raises(FileExistsError, match="--overwrite"):
        _run(argv)  # the report of the first run is kept without --overwrite
    assert _run([*argv, "--overwrite"]) == 0
    timing = {row["stage"]: row for row in _rows(out / "timing.csv")}
    assert int(timing["total"]["trials"]) > 0
    assert int(timing["total"]["run"]) == 0
    history = _rows(out / "timing_history.csv")
    assert [int(row["run"]) for row in history] == [int(history[0]["trials"]), 0]


# --------------------------------------------------------------------- units
def test_episodes_to_stable():
    rows = [
        {"episode": 32.0, "ratio": 0.9, "out_of_area": 3.0},
        {"episode": 64.0, "ratio": 1.02, "out_of_area": 0.0},
        {"episode": 96.0, "ratio": 1.003, "out_of_area": 0.0},
        {"episode": 128.0, "ratio": 1.001, "out_of_area": 0.0},
    ]
    assert episodes_to_stable(rows) == 96.0
    assert episodes_to_stable(rows, tolerance=0.05) == 64.0
    assert math.isnan(episodes_to_stable(rows[:1]))  # still leaving at the end
    assert math.isnan(episodes_to_stable([]))


def test_curve_statistics_mean_and_spread_over_seeds():
    runs = [
        [{"episode": 16.0, "ratio": 1.0}, {"episode": 32.0, "ratio": 2.0}],
        [{"episode": 16.0, "ratio": 3.0}],
    ]
    table = curve_statistics(runs, ["ratio"])
    assert table[0] == {"episode": 16, "n": 2, "ratio_mean": 2.0, "ratio_std": 1.0}
    assert table[1] == {"episode": 32, "n": 1, "ratio_mean": 2.0, "ratio_std": 0.0}


def test_shared_settings_are_one_training_trial():
    plan = training_plan(get_budget("default"))
    budget = get_budget("default")
    # base setting (lr 1e-4, tau 0.01, M = 2, V = 20) of each seed serves Figs. 3, 4, 6, 8
    base = [roles for roles in plan.roles.values() if {r.figure for r in roles} >= {"fig3", "fig4"}]
    assert len(base) == len(budget.seeds)
    assert all({r.figure for r in roles} >= {"fig6", "fig8"} for roles in base)
    assert len(plan.trials) == len({trial.trial_id for trial in plan.trials.values()})


def test_physics_figures_train_on_mujoco_from_scratch():
    """Figs. 3-5 and Table II on MuJoCo are trainings on physics, not kinematic fine-tunes."""
    budget = get_budget("default")
    runs = physics_trainings(budget)
    assert all(o["backend"] == "mujoco" and not o.get("init_from") for _, o in runs)
    assert all(o["episodes"] == budget.physics_episodes for _, o in runs)
    figures = {role.figure for role, _ in runs}
    assert figures == {"physics-fig3", "physics-fig4", "physics-ddpg", "physics-table2"}
    lrs = {o["lr"] for role, o in runs if role.figure == "physics-fig3"}
    assert lrs == set(budget.physics_learning_rates) and lrs <= set(budget.learning_rates)
    widths = {o["hidden"] for role, o in runs if role.figure == "physics-table2"}
    assert widths == set(budget.widths)


def test_budget_and_backend_errors():
    with pytest.raises(ValueError, match="unknown budget 'huge'"):
        get_budget("huge")
    with pytest.raises(ValueError, match="backend = 'gpu'"):
        selected_backends("gpu")
    with pytest.raises(ValueError, match="slot_counts"):
        Budget(name="bad", description="", episodes=8, seeds=(1,), sweep_seeds=(1,), slots=7)
    assert selected_backends("both") == ("kinematic", "mujoco")
    assert set(BUDGETS) == {"quick", "default", "paper"}
    assert BUDGETS["paper"].episodes_for_width(16) == 20000


def test_every_option_has_help():
    parser = _parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    command = subparsers.choices["reproduce"]
    for action in command._actions:
        if action.option_strings and action.dest != "help":
            assert action.help, action.option_strings
