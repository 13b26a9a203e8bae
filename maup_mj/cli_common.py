"""Command-line options shared by every ``maup-mj`` subcommand that builds a scenario."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import typing
from collections.abc import Callable, Mapping
from typing import Any

from maup_mj.finite import check_result
from maup_mj.options import ScenarioOptions, option_info
from maup_mj.params import (
    DEFAULT_ROTOR_MODEL,
    DEFAULT_WAYPOINT_MODE,
    ROTOR_MODELS,
    WAYPOINT_MODES,
    MAUPConfig,
)
from maup_mj.progress import PROGRESS_HELP, show_progress


def add_scenario_arguments(parser: argparse.ArgumentParser, *, slots: int | None = None) -> None:
    """Add the scenario options (--uavs, --speed, --slots, ...) to ``parser``, one flag per
    field of :class:`~maup_mj.options.ScenarioOptions` (``slots`` replaces the default T)."""
    group = parser.add_argument_group("scenario")
    add_option_arguments(group, ScenarioOptions, defaults={"slots": slots} if slots else {})


def add_option_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    options_class: type,
    *,
    defaults: Mapping[str, Any] | None = None,
) -> None:
    """Add ``--field-name`` for every field of ``options_class`` that has an
    :class:`~maup_mj.options.OptionInfo`: its help, its choices (or else its type: int or
    float; str takes the text as given) and its default (unless ``defaults`` names another).

    Raises:
        TypeError: for a field of another type without choices.
    """
    hints = typing.get_type_hints(options_class)
    defaults = defaults or {}
    for item in dataclasses.fields(options_class):
        info = option_info(item)
        if info is None:
            continue
        flag = "--" + item.name.replace("_", "-")
        default = defaults.get(item.name, item.default)
        if info.choices is not None:
            parser.add_argument(flag, choices=list(info.choices), default=default, help=info.help)
        else:
            convert = _argument_type(hints[item.name], f"{options_class.__name__}.{item.name}")
            parser.add_argument(flag, type=convert, default=default, help=info.help)


def _argument_type(annotation: Any, name: str) -> Callable[[str], Any] | None:
    """argparse ``type`` of a field annotated ``annotation`` (None: the text as given)."""
    if annotation in (int, float):
        return annotation
    if annotation is str:
        return None
    raise TypeError(f"option field {name} has unsupported type {annotation!r}")


def config_from_args(args: argparse.Namespace, *, policy: str | None = None) -> MAUPConfig:
    """Build a validated :class:`MAUPConfig` from the scenario options of a command line."""
    return ScenarioOptions.from_values(vars(args)).to_config(policy=policy)


def _integer_at_least(text: str, minimum: int) -> int:
    """argparse conversion of ``text`` to an integer >= ``minimum``."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{value} must be an integer >= {minimum}")
    return value


def seed_argument(text: str) -> int:
    """argparse type of ``--seed``: an integer >= 0 (NumPy seeds cannot be negative)."""
    return _integer_at_least(text, 0)


def add_progress_argument(parser: argparse.ArgumentParser, *, extra: str = "") -> None:
    """Add ``--progress / --no-progress`` (default None: the rule of
    :func:`maup_mj.progress.show_progress`); ``extra`` is appended to the help text."""
    parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help=PROGRESS_HELP.removesuffix(")") + extra + ")",
    )


def progress_from_args(args: argparse.Namespace, *, quiet: bool = False) -> bool:
    """Whether to show progress bars: ``--progress`` or ``--no-progress`` when given, else
    the automatic rule, which ``quiet`` (e.g. ``--json``) turns off."""
    if args.progress is None and quiet:
        return False
    return show_progress(args.progress)


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout; always valid JSON.

    Raises:
        maup_mj.finite.NonFiniteError: ``obj`` holds NaN or an infinity (naming its key);
            nothing is printed.
    """
    check_result(obj, "output")
    sys.stdout.write(json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n")


def add_energy_model_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--energy-model`` (slot energy of the kinematic backend)."""
    parser.add_argument(
        "--energy-model",
        choices=["kinematic", "calibrated"],
        default="kinematic",
        help="slot energy of the kinematic backend: 'kinematic' (the paper's eq. 5) or "
        "'calibrated' (surrogate fitted to the MuJoCo stack by `maup-mj validate-energy`) "
        "(default %(default)s)",
    )


def energy_model_kwargs(args: argparse.Namespace, config: MAUPConfig) -> dict[str, Any]:
    """Backend keyword arguments for ``--energy-model`` ({} on the MuJoCo backend)."""
    if args.energy_model == "kinematic":
        return {}
    if getattr(args, "backend", "kinematic") != "kinematic":
        raise ValueError("--energy-model calibrated applies to --backend kinematic only")
    # deferred: imports numba
    from maup_mj.surrogate import energy_model_backend_kwargs

    return energy_model_backend_kwargs(args.energy_model, config.power.name)


def add_physics_arguments(parser: argparse.ArgumentParser, *, threads: bool = True) -> None:
    """Add ``--rotor-model``, ``--waypoint-mode`` and ``--threads`` (MuJoCo backend only).

    ``threads=False`` leaves ``--threads`` out, for commands whose drones all fly in one MuJoCo
    model (one physics chunk: nothing to step in parallel).
    """
    parser.add_argument(
        "--rotor-model",
        choices=list(ROTOR_MODELS),
        default=DEFAULT_ROTOR_MODEL,
        help="rotor physics of the MuJoCo backend (default %(default)s; see docs/physics.md)",
    )
    parser.add_argument(
        "--waypoint-mode",
        choices=list(WAYPOINT_MODES),
        default=DEFAULT_WAYPOINT_MODE,
        help="MuJoCo backend: 'stop' flies, then hovers on each waypoint; 'through' arrives at "
        "the waypoint at the slot end and carries on (default %(default)s)",
    )
    if not threads:
        return
    parser.add_argument(
        "--threads",
        type=positive_int,
        default=None,
        help="MuJoCo backend: threads stepping the physics chunks in parallel (default: the "
        "cores available to the process; results do not depend on it)",
    )


def physics_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """MuJoCo backend keyword arguments for the physics options ({} on the kinematic one)."""
    if getattr(args, "backend", "kinematic") != "mujoco":
        return {}
    return {
        "rotor_model": args.rotor_model,
        "waypoint_mode": args.waypoint_mode,
        "threads": getattr(args, "threads", None),
    }


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (the parser rejects anything else with a clear error)."""
    return _integer_at_least(text, 1)


def add_overwrite_argument(parser: argparse.ArgumentParser, *, target: str = "--out") -> None:
    """``--overwrite``: write over earlier output at ``target`` (refused without it)."""
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help=f"replace earlier output at {target} (without it an existing file, or a folder "
        "that holds anything, is refused)",
    )
