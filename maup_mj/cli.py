"""The ``maup-mj`` command line.

Each subcommand lives next to the code it drives and registers itself through an
``add_<name>_command(subparsers)`` function; this module only assembles them.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence

from maup_mj.cli_common import (
    add_energy_model_argument,
    add_scenario_arguments,
    config_from_args,
    energy_model_kwargs,
    print_json,
)
from maup_mj.registry import load_policy, policy_names

_COMMANDS: tuple[tuple[str, str], ...] = (
    ("maup_mj.demo", "add_demo_command"),
    ("maup_mj.train.trainer", "add_train_command"),
    ("maup_mj.train.prune", "add_prune_command"),
    ("maup_mj.train.export", "add_export_command"),
    ("maup_mj.train.size", "add_size_command"),
    ("maup_mj.video", "add_render_command"),
    ("maup_mj.validation", "add_validate_energy_command"),
    ("maup_mj.reproduce", "add_reproduce_command"),
    ("maup_mj.bench", "add_bench_command"),
    ("maup_mj.distributed.sweep", "add_sweep_command"),
)
"""Subcommands registered by the modules that implement them: (module, register function)."""


def _add_eval_command(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "eval",
        help="evaluate a baseline or trained policy and compare its energy with the lower bound",
        description="Evaluate a policy for N episodes; energy in J, ratio to the oracle lower bound.",
    )
    parser.add_argument(
        "--policy",
        default="hover",
        help=f"one of {policy_names()} or a checkpoint path (default %(default)s)",
    )
    parser.add_argument(
        "--backend",
        choices=["kinematic", "mujoco"],
        default="kinematic",
        help="slot dynamics (default %(default)s)",
    )
    parser.add_argument(
        "--episodes", type=int, default=1, help="episodes to evaluate (default %(default)s)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of start positions and policy noise"
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object instead of a table"
    )
    parser.add_argument(
        "--no-monitor",
        action="store_true",
        help="skip the traffic-monitoring metrics (vehicles_seen, road_coverage of the camera footprints)",
    )
    add_scenario_arguments(parser)
    add_energy_model_argument(parser)
    parser.set_defaults(func=_run_eval)


def _run_eval(args: argparse.Namespace) -> int:
    config = config_from_args(args, policy=args.policy)
    policy = load_policy(args.policy, config)
    backend_kwargs = energy_model_kwargs(args, config)
    from maup_mj.evaluation import evaluate, traffic_monitor

    started = time.perf_counter()
    monitor = None if args.no_monitor else traffic_monitor(config.scenario, args.seed)
    result = evaluate(
        policy, config, args.backend, args.episodes, args.seed, monitor=monitor,
        backend_kwargs=backend_kwargs, progress=not args.json,
    )  # fmt: skip
    result["wall_s"] = time.perf_counter() - started
    if args.json:
        print_json(result)
    else:
        _print_table([result])
    return 0


def _print_table(rows: Sequence[dict]) -> None:
    header = f"{'policy':<12}{'backend':<11}{'V m/s':>7}{'UAVs':>6}{'energy kJ':>12}{'bound kJ':>11}{'ratio':>9}{'left':>6}"
    print(header)
    print("-" * len(header))
    for r in rows:
        scenario = r["settings"]["scenario"]
        print(
            f"{r['policy']:<12}{r['backend']:<11}{scenario['speed_mps']:>7.1f}{scenario['n_uavs']:>6d}"
            f"{r['energy_j'] / 1e3:>12.3f}{r['bound_j'] / 1e3:>11.3f}{r['ratio']:>9.4f}{r['out_of_area']:>6d}"
        )


def build_parser() -> argparse.ArgumentParser:
    """The full ``maup-mj`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="maup-mj",
        description="Physics-grounded MuJoCo quadrotor swarm for energy-efficient UAV traffic monitoring.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_eval_command(subparsers)
    for module_name, function_name in _COMMANDS:
        module = importlib.import_module(module_name)
        getattr(module, function_name)(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``maup-mj`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as error:
        print(f"maup-mj {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
