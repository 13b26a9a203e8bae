"""What the command line tells its user: progress bars only where they can be drawn, help
texts that state every default in plain text, and one-line errors for bad inputs."""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from maup_mj.train.arguments import add_dataclass_arguments

from maup_mj.bench import distributed as bench_distributed
from maup_mj.bench.peer import check_interpreter
from maup_mj.cli import build_parser, main, plain_text
from maup_mj.cli_common import progress_from_args
from maup_mj.evaluation import evaluate
from maup_mj.params import MAX_UAVS, MAUPConfig, ScenarioParams
from maup_mj.progress import progress_by_default, show_progress
from maup_mj.registry import load_policy

ROOT = Path(__file__).resolve().parents[1]

PROGRESS_COMMANDS = {
    "eval": [],
    "render": [],
    "demo": [],
    "validate-energy": [],
    "train": [],
    "prune": ["--checkpoint", "x.pt"],
}
"""Commands that draw progress bars, with the options they need to parse."""


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    for action in build_parser()._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("maup-mj has no subcommands")


def _option_help(command: str, flag: str) -> str:
    parser = _subparsers()[command]
    (action,) = [a for a in parser._actions if flag in a.option_strings]
    return parser._get_formatter()._expand_help(action)


# --------------------------------------------------------------------- progress bars
def test_progress_bars_show_by_default_only_on_a_terminal_outside_ci() -> None:
    assert progress_by_default(_Stream(tty=True), {}) is True
    assert progress_by_default(_Stream(tty=False), {}) is False  # redirected to a file
    assert progress_by_default(_Stream(tty=True), {"CI": "true"}) is False
    assert progress_by_default(_Stream(tty=True), {"CI": "1"}) is False
    for unset in ("", "0", "false", "No"):
        assert progress_by_default(_Stream(tty=True), {"CI": unset}) is True
    closed = io.StringIO()
    closed.close()  # isatty() raises ValueError
    assert progress_by_default(closed, {}) is False


def test_the_default_reads_stderr_and_the_environment_and_a_choice_wins(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sys, "stderr", _Stream(tty=True))
    monkeypatch.delenv("CI", raising=False)
    assert show_progress() is True and show_progress(None) is True
    monkeypatch.setenv("CI", "true")
    assert show_progress(None) is False
    assert show_progress(True) is True  # --progress wins over CI
    monkeypatch.delenv("CI")
    assert show_progress(False) is False  # --no-progress wins over the terminal


def test_an_evaluation_draws_its_bar_by_the_rule(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    config = MAUPConfig().with_scenario(n_slots=2)
    monkeypatch.setenv("CI", "true")
    evaluate(load_policy("hover", config), config, progress=None)
    assert capsys.readouterr().err == ""  # no bar frames in a CI log
    evaluate(load_policy("hover", config), config, progress=True)
    assert "eval hover" in capsys.readouterr().err


@pytest.mark.parametrize("command", sorted(PROGRESS_COMMANDS))
def test_every_command_with_progress_bars_takes_progress_and_no_progress(command: str) -> None:
    parser = build_parser()
    needed = PROGRESS_COMMANDS[command]
    assert parser.parse_args([command, *needed]).progress is None  # the automatic rule
    assert parser.parse_args([command, *needed, "--progress"]).progress is True
    assert parser.parse_args([command, *needed, "--no-progress"]).progress is False
    help_text = _option_help(command, "--progress")
    assert "terminal" in help_text and "CI" in help_text


def test_eval_json_hides_the_bars_unless_asked_for(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "stderr", _Stream(tty=True))
    monkeypatch.delenv("CI", raising=False)
    assert progress_from_args(argparse.Namespace(progress=None), quiet=True) is False
    assert progress_from_args(argparse.Namespace(progress=True), quiet=True) is True
    assert progress_from_args(argparse.Namespace(progress=None)) is True


# --------------------------------------------------------------------- help texts
@pytest.mark.parametrize(
    ("command", "flag", "expected"),
    [
        ("eval", "--seed", "(default 0)"),
        ("render", "--seed", "(default 0)"),
        ("demo", "--seed", "(default 0)"),
        ("eval", "--energy-model", "(default kinematic)"),
        ("demo", "--params", "(default paper)"),
        ("physics-report", "--speeds", "(default: 10 15 20)"),
        ("physics-report", "--episodes", "at least 2"),
        ("prune", "--checkpoint", "(required)"),
        ("bench", "--seconds", "evaluation video"),
        ("eval", "--uavs", f"1 to {MAX_UAVS:,}"),
    ],
)
def test_help_states_defaults_and_limits(command: str, flag: str, expected: str) -> None:
    assert expected in _option_help(command, flag)


def test_help_states_no_default_twice_and_none_for_a_required_option() -> None:
    assert _option_help("train", "--threads").count("default") == 1
    assert "(default: )" not in _option_help("prune", "--checkpoint")
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["prune"])
    assert exit_info.value.code == 2


def test_dataclass_options_state_the_default_once() -> None:
    @dataclass
    class Options:
        path: str = ""
        """input file"""
        jobs: int | None = None
        """workers (default: one per core)"""
        size: int = 3
        """block size"""

    parser = argparse.ArgumentParser()
    add_dataclass_arguments(parser, Options, required=("path",))
    helps = {a.dest: parser._get_formatter()._expand_help(a) for a in parser._actions[1:]}
    assert helps == {
        "path": "input file (required)",
        "jobs": "workers (default: one per core)",
        "size": "block size (default: 3)",
    }


def test_no_help_text_shows_docstring_markup() -> None:
    for name, parser in _subparsers().items():
        text = parser.format_help()
        assert "``" not in text and ":func:`" not in text, name
    assert plain_text("``maup-mj prune``: see :func:`~maup_mj.x.evaluate`") == (
        "maup-mj prune: see evaluate"
    )
    assert plain_text(":class:`maup_mj.params.MAUPConfig`") == "maup_mj.params.MAUPConfig"


def test_demo_help_names_every_baseline_it_flies() -> None:
    text = _subparsers()["demo"].format_help()
    assert "physics-oracle" in " ".join(text.split())


def test_example_descriptions_are_whole_sentences() -> None:
    pytest.importorskip("torchrl")
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "torchrl_mappo.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "(the torchrl multi-agent PPO recipe)." in " ".join(result.stdout.split())


# --------------------------------------------------------------------- one-line errors
def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    return err.splitlines()[-1]


def test_a_missing_bench_sweep_is_refused_before_anything_runs(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("a benchmark ran")

    monkeypatch.setattr(bench_distributed, "_child", never)
    monkeypatch.setattr("maup_mj.bench.command._resolve", never)
    missing = str(tmp_path / "nosuch.toml")
    for target in ("distributed", "all"):
        assert main(["bench", target, "--sweep", missing]) == 2
        assert _error_line(capsys) == f"maup-mj bench: error: sweep file {missing!r} does not exist"


def test_bench_peer_refuses_a_file_that_is_not_python(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("not an interpreter\n")
    script = tmp_path / "script"
    script.write_text("#!/bin/sh\nexit 0\n")
    script.chmod(0o755)
    for path in (text, script, tmp_path):
        assert main(["bench", "peer", "--peer-python", str(path)]) == 2
        assert "is not a Python interpreter" in _error_line(capsys)
    assert check_interpreter(sys.executable) == Path(sys.executable).absolute()


@pytest.mark.parametrize("command", ["size", "eval"])
def test_too_many_uavs_are_refused_naming_the_limit(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([command, "--uavs", "100000"]) == 2
    assert f"limit of {MAX_UAVS:,} UAVs" in _error_line(capsys)


def test_the_uav_limit_leaves_room_for_every_swarm_the_project_flies() -> None:
    assert ScenarioParams(n_uavs=MAX_UAVS).n_uavs == MAX_UAVS
    assert MAX_UAVS >= 20  # tests/test_mujoco_backend.py flies 20
    with pytest.raises(ValueError, match=f"limit of {MAX_UAVS:,}"):
        MAUPConfig().with_scenario(n_uavs=MAX_UAVS + 1)


def test_eval_says_a_folder_is_no_checkpoint(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "best.pt").write_bytes(b"")
    assert main(["eval", "--policy", str(tmp_path)]) == 2
    line = _error_line(capsys)
    assert "is a folder, not a checkpoint file" in line and "best.pt" in line
