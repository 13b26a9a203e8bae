"""The maup-mj command line: every subcommand and option is documented."""

import argparse

import pytest

from maup_mj.cli import build_parser, main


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
