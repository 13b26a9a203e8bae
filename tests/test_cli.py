"""The maup-mj command line: every subcommand and option is documented; the scenario flags and
the choice lists come from their one definition."""

import argparse
from dataclasses import dataclass, fields

import pytest

from maup_mj.cli import build_parser, main
from maup_mj.cli_common import add_option_arguments, add_scenario_arguments, config_from_args
from maup_mj.options import SCENARIO_OPTIONS, OptionInfo, ScenarioOptions, option, option_info
from maup_mj.params import (
    BOUNDARY_RULES,
    POWER_SET_NAMES,
    ROTOR_MODELS,
    WAYPOINT_MODES,
    ZENG_POWER,
    MAUPConfig,
    ScenarioParams,
)
from maup_mj.task import BACKEND_NAMES


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_every_option_of_every_subcommand_has_help():
    commands = _subcommands(build_parser())
    assert {"eval", "demo", "train", "size"} <= set(commands)
    undocumented = []
    for name, sub in commands.items():
        stack = [(name, sub)]
        while stack:
            label, parser = stack.pop()
            for action in parser._actions:
                if isinstance(action, argparse._SubParsersAction):
                    stack.extend((f"{label} {k}", v) for k, v in action.choices.items())
                elif action.option_strings and action.dest != "help" and not action.help:
                    undocumented.append(f"{label} {action.option_strings[0]}")
    assert undocumented == []


@pytest.mark.parametrize("command", ["eval", "demo", "train", "size"])
def test_help_exits_cleanly(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert "usage: maup-mj" in capsys.readouterr().out


def _scenario_parser(**kwargs) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="test")
    add_scenario_arguments(parser, **kwargs)
    return parser


def test_scenario_flags_are_the_fields_of_the_options_dataclass():
    actions = {
        a.dest: a for a in _scenario_parser()._actions if a.option_strings and a.dest != "help"
    }
    assert list(actions) == list(SCENARIO_OPTIONS)
    for item in fields(ScenarioOptions):
        action = actions[item.name]
        assert action.option_strings == ["--" + item.name.replace("_", "-")]
        assert action.default == item.default
        assert action.help == option_info(item).help


def test_scenario_flag_defaults_give_the_default_problem():
    assert config_from_args(_scenario_parser().parse_args([])) == MAUPConfig()


def test_scenario_flags_set_the_scenario_and_the_power_set():
    argv = ["--uavs", "3", "--speed", "15", "--slots", "12", "--slot-seconds", "2", "--area",
            "800", "--max-distance", "30", "--altitude", "60", "--boundary", "hover",
            "--params", "zeng"]  # fmt: skip
    config = config_from_args(_scenario_parser().parse_args(argv))
    assert config.scenario == ScenarioParams(
        n_uavs=3, speed_mps=15.0, n_slots=12, slot_s=2.0, area_side_m=800.0,
        max_distance_m=30.0, altitude_m=60.0, boundary="hover",
    )  # fmt: skip
    assert config.power is ZENG_POWER


def test_no_boundary_flag_means_hover_for_the_random_policy_only():
    args = _scenario_parser().parse_args([])
    assert config_from_args(args, policy="random").scenario.boundary == "hover"
    assert config_from_args(args, policy="oracle").scenario.boundary == "terminate"


def test_scenario_flags_reject_bad_values(capsys):
    for argv in (["--params", "nasa"], ["--boundary", "bounce"], ["--uavs", "two"]):
        with pytest.raises(SystemExit):
            _scenario_parser().parse_args(argv)
    assert "invalid" in capsys.readouterr().err


def test_slots_argument_replaces_the_default_episode_length():
    assert _scenario_parser(slots=50).parse_args([]).slots == 50
    assert _scenario_parser().parse_args([]).slots == ScenarioParams().n_slots


def test_choice_lists_come_from_their_one_definition():
    eval_parser = _subcommands(build_parser())["eval"]
    choices = {a.dest: a.choices for a in eval_parser._actions if a.choices}
    assert choices["backend"] == list(BACKEND_NAMES)
    assert choices["params"] == list(POWER_SET_NAMES)
    assert choices["boundary"] == list(BOUNDARY_RULES)
    assert choices["rotor_model"] == list(ROTOR_MODELS)
    assert choices["waypoint_mode"] == list(WAYPOINT_MODES)


def test_option_field_of_an_unsupported_type_is_refused():
    @dataclass(frozen=True)
    class Unsupported:
        gain: complex = option(1j, OptionInfo(help="a complex gain"))

    with pytest.raises(TypeError, match=r"Unsupported\.gain"):
        add_option_arguments(argparse.ArgumentParser(), Unsupported)


def test_eval_table_names_both_bounds_on_mujoco_and_fits_long_policy_names(capsys):
    assert main(["eval", "--policy", "physics-oracle", "--backend", "mujoco", "--episodes", "1",
                 "--slots", "2"]) == 0  # fmt: skip
    header, rule, row = capsys.readouterr().out.strip().splitlines()
    assert "eq. 5 bound kJ" in header and "physics ratio" in header
    assert len(rule) == len(header) and row.startswith("physics-oracle  mujoco")
    physics_ratio = float(row.split()[-2])
    assert physics_ratio == pytest.approx(1.0, abs=1e-3)  # the physics oracle is the bound


def test_eval_table_on_the_kinematic_model_has_no_physics_columns(capsys):
    assert main(["eval", "--policy", "hover", "--episodes", "1", "--slots", "2"]) == 0
    header, _, row = capsys.readouterr().out.strip().splitlines()
    assert "physics" not in header
    assert row.split()[0] == "hover"
