"""Sweeps: sweep-file checking, trial keys, the local and Ray executors, resume and retries.

The executor tests run the tiny example sweep (examples/sweeps/tiny.toml: a 2 x 2 grid of
learning rate x soft-update rate with budgets of a few episodes of 10 slots) once on the
local process pool and once on a local Ray instance, and require identical results.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import os
import sys
from dataclasses import asdict
from pathlib import Path

import pytest
from helpers import assert_drawn_figure
from maup_mj.train.checkpoint import load_checkpoint

from maup_mj.distributed.executors import MissingExtraError, import_ray, run_trials
from maup_mj.distributed.kinds import TrainTrialOptions, coerce_value, make_trial
from maup_mj.distributed.report import write_results_csv
from maup_mj.distributed.sweep import add_sweep_command, load_sweep
from maup_mj.distributed.trial import execute_trial

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "examples" / "sweeps" / "tiny.toml"
PAPER = ROOT / "examples" / "sweeps" / "paper.toml"
HAVE_RAY = importlib.util.find_spec("ray") is not None
HAVE_YAML = importlib.util.find_spec("yaml") is not None

# Scenario of the eval trials below: a few short episodes.
SMALL_EVAL = {"episodes": 2, "slots": 5}


def _sweep_command(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="maup-mj")
    add_sweep_command(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(["sweep", *argv])


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tiny_local(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    """The tiny sweep on the local executor (two processes at a time)."""
    out = tmp_path_factory.mktemp("tiny-local")
    sweep = load_sweep(TINY)
    results = run_trials(sweep.trials, "local", max_concurrent=2, out_dir=out, log=lambda _: None)
    return out, results


# --------------------------------------------------------------------- sweep files
def test_tiny_example_expands_to_a_2x2_grid() -> None:
    sweep = load_sweep(TINY)
    assert sweep.name == "tiny"
    assert len(sweep.trials) == 4
    assert sweep.varying == ("lr", "tau")
    pairs = {(trial.options["lr"], trial.options["tau"]) for trial in sweep.trials}
    assert pairs == {(1e-4, 0.01), (1e-4, 0.1), (5e-4, 0.01), (5e-4, 0.1)}
    assert len({trial.trial_id for trial in sweep.trials}) == 4
    assert all(trial.options["episodes"] == 8 for trial in sweep.trials)


def test_paper_example_is_valid() -> None:
    sweep = load_sweep(PAPER)
    kinds = {trial.kind for trial in sweep.trials}
    assert kinds == {"train", "eval"}
    assert len(sweep.trials) > 100


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seeds = [1]\n[grid]\nlearning_rate = [1e-4]\n", "unknown train option 'learning_rate'"),
        ("seeds = [1]\n[train]\nbatchsize = 32\n", "unknown train option 'batchsize'"),
        ("seeds = [1]\nseed = 3\n", "unknown key 'seed'"),
        ("gird = {lr = [1e-4]}\n", "unknown key 'gird'"),
        ("[grid]\nlr = 1e-4\n", "'lr' must be a non-empty list"),
        ("[grid]\nlr = []\n", "'lr' must be a non-empty list"),
        ("[grid]\nlr = ['fast']\n", "option 'lr' = 'fast' must be of type float"),
        ("[grid]\nhidden = [0]\n", "hidden = 0 must be an integer >= 1"),
        ("[train]\nout = 'x'\n", "option 'out' cannot be set"),
        ("[train]\nseed = 3\n", "give seeds in the list 'seeds'"),
        ("kind = 'fit'\n", "unknown trial kind 'fit'"),
        ("[eval]\npolicyy = 'hover'\n", "[eval]: unknown eval option 'policyy'"),
        ("seeds = 1\n", "seeds = 1 must be a non-empty list of integers"),
        ("[[grid]]\nkind = 'eval'\npolicy = ['hover', 'nobody']\n", "policy = 'nobody'"),
        (
            "[[grid]]\n[[grid]]\nkind = 'eval'\nspeeds = [10.0]\n",
            "grid 2: unknown eval option 'speeds'",
        ),
        ("seeds = [1\n", "TOML syntax error"),
    ],
)
def test_malformed_sweep_file_names_the_bad_key(tmp_path: Path, text: str, message: str) -> None:
    path = _write(tmp_path / "bad.toml", text)
    with pytest.raises(ValueError, match=r"bad\.toml") as info:
        load_sweep(path)
    assert message in str(info.value)


def test_unknown_option_error_lists_the_valid_ones(tmp_path: Path) -> None:
    path = _write(tmp_path / "bad.toml", "[grid]\nlearning_rate = [1e-4]\n")
    with pytest.raises(ValueError, match="valid options: ") as info:
        load_sweep(path)
    for name in ("lr", "tau", "hidden", "final_episodes"):
        assert name in str(info.value)
    assert "'out'" not in str(info.value)


def test_malformed_sweep_fails_before_anything_runs(tmp_path: Path) -> None:
    # The last grid point is bad: no trial may start, no output folder may appear.
    path = _write(tmp_path / "late.toml", "[[grid]]\nkind = 'eval'\nspeed = [10.0, -5.0]\n")
    out = tmp_path / "out"
    args = _sweep_command([str(path), "--out", str(out)])
    with pytest.raises(ValueError, match="speed"):
        args.func(args)
    assert not out.exists()


@pytest.mark.skipif(
    not HAVE_YAML, reason="PyYAML is not installed (it comes with the distributed extra)"
)
def test_yaml_sweep_gives_the_same_trials_as_toml(tmp_path: Path) -> None:
    import tomllib
    import yaml

    data = tomllib.loads(TINY.read_text())
    path = _write(tmp_path / "tiny.yaml", yaml.safe_dump(data))
    assert [t.key for t in load_sweep(path).trials] == [t.key for t in load_sweep(TINY).trials]


def test_yaml_without_pyyaml_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "yaml", None)  # makes `import yaml` fail
    with pytest.raises(ValueError, match="YAML needs PyYAML: pip install pyyaml"):
        load_sweep(_write(tmp_path / "sweep.yaml", "seeds: [1]\n"))


def test_unknown_suffix_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown format '\.json'"):
        load_sweep(_write(tmp_path / "sweep.json", "{}"))


# --------------------------------------------------------------------- trials
@pytest.mark.parametrize(
    ("value", "annotation", "expected"),
    [
        ("1e-4", float, 1e-4),  # PyYAML reads 1e-4 as a string
        (3, float, 3.0),
        (2.0, int, 2),
        (" -12 ", int, -12),
        (True, bool, True),
        ("fast", str, "fast"),
        ("none", str, "none"),
        ("None", int | None, None),
        (None, float | None, None),
        (4, int | None, 4),
    ],
)
def test_sweep_values_are_converted_to_the_option_type(
    value: object, annotation: object, expected: object
) -> None:
    converted = coerce_value(value, annotation, "x")
    assert converted == expected and type(converted) is type(expected)


@pytest.mark.parametrize(
    ("value", "annotation", "message"),
    [
        (True, int, r"'x' = True must be of type int$"),
        (2.5, int, r"must be of type int$"),
        ("abc", float, r"must be of type float$"),
        (1, bool, r"must be of type bool$"),
        (3, str | None, r"must be of type str or none$"),
        (None, int, r"'x' must not be None"),
        ([1], list, r"unsupported type"),
        (1, int | str, r"unsupported type"),
    ],
)
def test_bad_sweep_values_name_the_option_and_the_type(
    value: object, annotation: object, message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        coerce_value(value, annotation, "x")


def test_a_train_trial_reserves_its_physics_threads_and_caps_the_default() -> None:
    from maup_mj.distributed.trial import thread_environment
    from maup_mj.mujoco_arguments import PHYSICS_THREADS_VARIABLE

    assert make_trial("train", {"backend": "mujoco"}).num_cpus == 1
    assert make_trial("train", {"backend": "mujoco", "threads": 2}).num_cpus == 2
    # Trials side by side: each one's default physics threads are capped to its cores.
    assert thread_environment(1)[PHYSICS_THREADS_VARIABLE] == "1"


def test_a_trial_caps_its_physics_threads_over_what_its_process_inherited(monkeypatch) -> None:
    """A local trial's process forks from a fork server holding the first trial's caps."""
    from maup_mj.distributed.trial import THREAD_VARIABLES
    from maup_mj.mujoco_arguments import PHYSICS_THREADS_VARIABLE, default_threads

    for name in THREAD_VARIABLES:
        monkeypatch.setenv(name, "7")  # left over from an earlier, wider trial
    trial = make_trial("eval", {"policy": "random", "seed": 4, **SMALL_EVAL})
    assert trial.num_cpus == 1
    assert execute_trial(trial).status == "ok"
    assert os.environ[PHYSICS_THREADS_VARIABLE] == "1"
    assert default_threads() == 1


def test_trial_key_depends_only_on_non_default_options() -> None:
    base = make_trial("train", {"lr": 5e-4, "seed": 2})
    assert make_trial("train", {"seed": 2, "lr": 0.0005}).key == base.key
    # An option given at its default value is the same run; hyphens equal underscores.
    defaults = TrainTrialOptions()
    same = make_trial("train", {"lr": 5e-4, "seed": 2, "batch-size": defaults.batch_size})
    assert same.key == base.key
    assert make_trial("train", {"lr": 5e-4, "seed": 3}).key != base.key
    assert make_trial("train", {"lr": 1e-3, "seed": 2}).key != base.key
    assert base.trial_id == f"train-lr0.0005-s2-{base.key}"
    managed = ("out", "resume", "progress")  # set per trial by the runner, not options
    expected = {k: v for k, v in asdict(defaults).items() if k not in managed}
    assert base.options == {**expected, "lr": 5e-4, "seed": 2}


def test_grid_values_override_fixed_options_in_either_spelling(tmp_path: Path) -> None:
    text = "[train]\nbatch-size = 64\nhidden = 32\n[grid]\nbatch_size = [16, 32]\n"
    sweep = load_sweep(_write(tmp_path / "override.toml", text))
    assert [t.options["batch_size"] for t in sweep.trials] == [16, 32]
    assert all(t.options["hidden"] == 32 for t in sweep.trials)


def test_grids_asking_for_the_same_run_share_one_trial(tmp_path: Path) -> None:
    text = "seeds = [1]\n[[grid]]\nlr = [1e-4, 5e-4]\n[[grid]]\ntau = [0.01, 0.1]\n"
    sweep = load_sweep(_write(tmp_path / "union.toml", text))
    # lr = 1e-4 and tau = 0.01 are the defaults: both grids contain the default run.
    assert len(sweep.trials) == 3


def test_execute_trial_equals_a_direct_evaluation(monkeypatch) -> None:
    from maup_mj.distributed.kinds import EvalOptions
    from maup_mj.distributed.runners import eval_config
    from maup_mj.distributed.trial import THREAD_VARIABLES
    from maup_mj.evaluation import evaluate
    from maup_mj.registry import load_policy

    for name in THREAD_VARIABLES:  # the trial caps them in this process; undone afterwards
        monkeypatch.setenv(name, "1")
    trial = make_trial("eval", {"policy": "random", "seed": 4, **SMALL_EVAL})
    outcome = execute_trial(trial)
    assert outcome.status == "ok", outcome.error
    options = EvalOptions(policy="random", seed=4, **SMALL_EVAL)
    config = eval_config(asdict(options))
    expected = evaluate(load_policy("random", config), config, "kinematic", 2, 4)
    assert outcome.metrics == expected
    assert outcome.resources["cpu_s"] > 0.0
    assert outcome.resources["peak_rss_mib"] > 0.0


# --------------------------------------------------------------------- executors
def test_tiny_sweep_on_the_local_executor(tiny_local: tuple[Path, list]) -> None:
    out, results = tiny_local
    assert [r.status for r in results] == ["ok"] * 4, [r.error for r in results]
    for r in results:
        folder = out / r.trial_id
        assert (folder / "result.json").is_file()
        # The trial's own options trained this checkpoint, for all 8 episodes (2 rounds).
        checkpoint = load_checkpoint(folder / "checkpoints" / "last.pt")
        assert {k: checkpoint["args"][k] for k in ("lr", "tau")} == {
            k: r.options[k] for k in ("lr", "tau")
        }
        assert checkpoint["progress"]["episodes"] == 8
        with (folder / "train.csv").open() as handle:
            assert [row["episode"] for row in csv.DictReader(handle)] == ["4", "8"]
        assert r.metrics["episodes"] == 4
        assert r.metrics["train_episodes"] == 8
        assert r.metrics["bound_j"] > 0.0
        assert r.resources["torch_threads"] == 1
        assert r.attempts == 1 and not r.cached
    # The grid's options reach the training: the four trials learn different policies.
    assert len({r.metrics["energy_j"] for r in results}) == 4
    stored = json.loads((out / results[0].trial_id / "result.json").read_text())
    assert stored["metrics"]["ratio"] == results[0].metrics["ratio"]


def test_rerun_skips_finished_trials(tiny_local: tuple[Path, list]) -> None:
    out, results = tiny_local
    lines: list[str] = []
    again = run_trials(load_sweep(TINY).trials, "local", out_dir=out, log=lines.append)
    assert all(r.cached and r.attempts == 1 for r in again)
    assert [r.metrics for r in again] == [r.metrics for r in results]
    assert lines == [f"4 of 4 trials already finished in {out}: skipped"]


def test_results_csv_has_one_row_per_trial(tiny_local: tuple[Path, list], tmp_path: Path) -> None:
    _, results = tiny_local
    path = write_results_csv(results, tmp_path / "results.csv", ("lr", "tau"))
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [row["trial_id"] for row in rows] == [r.trial_id for r in results]
    assert {(float(row["lr"]), float(row["tau"])) for row in rows} == {
        (1e-4, 0.01),
        (1e-4, 0.1),
        (5e-4, 0.01),
        (5e-4, 0.1),
    }
    for row, r in zip(rows, results, strict=True):
        assert float(row["ratio"]) == r.metrics["ratio"]
        assert float(row["peak_rss_mib"]) > 0.0


@pytest.mark.skipif(not HAVE_RAY, reason='Ray is not installed: pip install -e ".[distributed]"')
def test_tiny_sweep_on_ray_matches_the_local_executor(
    tiny_local: tuple[Path, list], tmp_path: Path
) -> None:
    import ray

    _, local = tiny_local
    assert not ray.is_initialized()
    # run_trials starts a local Ray instance with 2 CPUs (ray.init(num_cpus=2,
    # include_dashboard=False)) and shuts it down afterwards.
    results = run_trials(
        load_sweep(TINY).trials, "ray", max_concurrent=2, out_dir=tmp_path, log=lambda _: None
    )
    assert not ray.is_initialized()
    assert [r.status for r in results] == ["ok"] * 4, [r.error for r in results]
    assert [r.trial_id for r in results] == [r.trial_id for r in local]
    assert [r.metrics for r in results] == [r.metrics for r in local]
    assert all((tmp_path / r.trial_id / "checkpoints" / "last.pt").is_file() for r in results)


def test_ray_executor_without_ray_tells_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail
    with pytest.raises(MissingExtraError, match=r"pip install -e \"\.\[distributed\]\""):
        import_ray()
    trial = make_trial("eval", {"seed": 0, **SMALL_EVAL})
    with pytest.raises(MissingExtraError, match="distributed"):
        run_trials([trial], "ray", out_dir="unused-never-created")
    assert not Path("unused-never-created").exists()


def test_bad_executor_arguments_are_rejected(tmp_path: Path) -> None:
    trial = make_trial("eval", {"seed": 0, **SMALL_EVAL})
    with pytest.raises(ValueError, match="executor = 'dask'"):
        run_trials([trial], "dask", out_dir=tmp_path)
    with pytest.raises(ValueError, match="max_concurrent = 0"):
        run_trials([trial], "local", max_concurrent=0, out_dir=tmp_path)
    with pytest.raises(ValueError, match="only used by the ray executor"):
        run_trials([trial], "local", address="auto", out_dir=tmp_path)
    with pytest.raises(ValueError, match="are the same run"):
        run_trials([trial, trial], "local", out_dir=tmp_path)


def test_failed_trial_is_retried_once_then_reported(tmp_path: Path) -> None:
    broken = _write(tmp_path / "broken.pt", "not a checkpoint")
    sweep = _write(
        tmp_path / "mixed.toml",
        f"""
kind = "eval"
seeds = [0]
[eval]
episodes = 2
slots = 5
[grid]
policy = ["hover", "{broken}"]
""",
    )
    out = tmp_path / "out"
    args = _sweep_command([str(sweep), "--out", str(out), "--max-concurrent", "2", "--no-plots"])
    assert args.func(args) == 1  # a failed trial makes the exit status non-zero
    with (out / "results.csv").open() as handle:
        rows = {row["policy"]: row for row in csv.DictReader(handle)}
    assert rows["hover"]["status"] == "ok"
    failed = rows[str(broken)]
    assert failed["status"] == "failed"
    assert failed["attempts"] == "2"  # the first attempt and one retry
    assert failed["error"]
    folder = next(out.glob("eval-policybroken-*"))
    assert (folder / "failure.json").is_file() and not (folder / "result.json").exists()
    # A re-run skips the finished trial and tries the failed one again.
    lines: list[str] = []
    again = run_trials(load_sweep(sweep).trials, "local", out_dir=out, retries=0, log=lines.append)
    assert [r.cached for r in again] == [True, False]
    assert lines[0] == f"1 of 2 trials already finished in {out}: skipped"


def test_trial_scenario_options_reach_the_config() -> None:
    """Every scenario option of a trial lands in the MAUPConfig the trial evaluates."""
    from maup_mj.distributed.runners import eval_config

    options = {"uavs": 3, "speed": 15.0, "slots": 12, "slot_seconds": 2.0, "area": 800.0,
               "max_distance": 30.0, "altitude": 60.0, "boundary": None, "params": "zeng",
               "policy": "random"}  # fmt: skip
    config = eval_config(options)
    scenario = config.scenario
    assert (scenario.n_uavs, scenario.speed_mps, scenario.n_slots) == (3, 15.0, 12)
    assert (scenario.slot_s, scenario.area_side_m, scenario.max_distance_m) == (2.0, 800.0, 30.0)
    assert scenario.altitude_m == 60.0 and config.power.name == "zeng"
    assert scenario.boundary == "hover"  # the random policy's rule when none is given


def test_sweep_plots_are_written(tiny_local: tuple[Path, list], tmp_path: Path) -> None:
    from maup_mj.distributed.report import plot_sweep

    _, results = tiny_local
    paths = plot_sweep(results, tmp_path / "plots", ("lr", "tau", "seed"))
    assert sorted(path.name for path in paths) == [
        "convergence.png",
        "ratio_vs_lr.png",
        "ratio_vs_tau.png",
    ]
    sizes_in = {"convergence.png": (6.4, 8.4)}  # two panels; the others have one (6.4 x 4.2)
    for path in paths:
        assert_drawn_figure(path, sizes_in.get(path.name, (6.4, 4.2)))
