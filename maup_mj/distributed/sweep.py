"""Sweep files and ``maup-mj sweep``: a grid of trials, run locally or on Ray.

A sweep file (TOML, or YAML when PyYAML is installed) names the trials::

    name = "tiny"                 # folder runs/<name>/ (default: the file name)
    kind = "train"                # default kind of the grids: "train" or "eval"
    seeds = [1, 2]                # every grid point runs once per seed

    [train]                       # fixed options of every train trial (maup-mj train's
    episodes = 32                 # options, plus final_* for the evaluation afterwards)

    [eval]                        # fixed options of every eval trial

    [[grid]]                      # one grid: the Cartesian product of its lists
    lr = [1e-4, 5e-4]             # values override the fixed options
    tau = [0.01, 0.1]

    [[grid]]                      # more grids add their trials (a union of products)
    kind = "eval"
    policy = ["hover", "random"]
    seeds = [0]                   # a grid may have its own seeds

``[grid]`` (a single table) is one grid; no grid at all means one trial per seed. Every key
is checked before anything runs: a bad key raises ValueError naming it, where it is, and
the valid keys. Option names may be written with '-' or '_'.
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import shutil
import signal
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from maup_mj.distributed.executors import EXECUTORS, find_finished, run_trials
from maup_mj.distributed.report import plot_sweep, write_results_csv
from maup_mj.distributed.trial import Trial

SWEEP_KEYS = ("name", "description", "kind", "seeds", "grid")
"""Top-level keys of a sweep file besides the per-kind option tables."""
GRID_KEYS = ("kind", "seeds")
"""Keys of a grid table that are not options."""
SUFFIXES = {".toml": "toml", ".yaml": "yaml", ".yml": "yaml"}


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file.

    Attributes:
        name: Sweep name (default output folder runs/<name>).
        description: Free text from the file.
        trials: All trials, duplicates (the same run asked for by two grids) removed.
        varying: Options whose values differ between trials (the CSV columns and plot axes).
        source: The sweep file.
    """

    name: str
    description: str
    trials: tuple[Trial, ...]
    varying: tuple[str, ...]
    source: Path


def read_sweep_file(path: str | Path) -> dict[str, Any]:
    """Parse a TOML or YAML sweep file into a dict.

    Raises:
        ValueError: unknown suffix, missing parser, syntax error or a non-table document.
    """
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise ValueError(
            f"sweep file {str(path)!r}: unknown format {path.suffix!r}; expected one of {sorted(SUFFIXES)}"
        )
    if not path.is_file():
        raise ValueError(f"sweep file {str(path)!r} does not exist")
    text = path.read_text()
    if SUFFIXES[path.suffix.lower()] == "toml":
        toml = _toml_module()
        try:
            data = toml.loads(text)
        except toml.TOMLDecodeError as error:
            raise ValueError(f"sweep file {str(path)!r}: TOML syntax error: {error}") from None
    else:
        try:
            import yaml
        except ImportError:
            raise ValueError(
                f"sweep file {str(path)!r}: YAML needs PyYAML: pip install pyyaml "
                '(or pip install -e ".[distributed]"), or write the sweep in TOML'
            ) from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ValueError(f"sweep file {str(path)!r}: YAML syntax error: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"sweep file {str(path)!r} must hold a table (mapping) at the top level")
    return data


def _toml_module() -> Any:
    if sys.version_info >= (3, 11):
        import tomllib

        return tomllib
    try:
        import tomli
    except ImportError:
        raise ValueError("TOML sweep files need Python >= 3.11 or the package tomli") from None
    return tomli


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file and expand its grids into trials.

    Raises:
        ValueError: naming the first bad key or value and where it is.
    """
    path = Path(path)
    return parse_sweep(read_sweep_file(path), path)


def parse_sweep(data: Mapping[str, Any], source: Path) -> Sweep:
    """Expand the parsed sweep ``data`` (read from ``source``) into a :class:`Sweep`.

    Raises:
        ValueError: naming the first bad key or value and where it is.
    """
    where = f"sweep file {source.name}"
    _check_top_level_keys(data, where)
    name = _sweep_name(data, source, where)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ValueError(f"{where}: description must be a string")
    default_kind = _kind_name(data.get("kind", "train"), f"{where}: kind")
    default_seeds = _seeds(data.get("seeds", [1]), f"{where}: seeds")
    fixed = _fixed_options(data, where)
    trials: dict[str, Trial] = {}
    for index, grid in enumerate(_grid_tables(data, where), start=1):
        grid_where = f"{where}, grid {index}"
        kind_name = _kind_name(grid.get("kind", default_kind), f"{grid_where}: kind")
        seeds = _seeds(grid["seeds"], f"{grid_where}: seeds") if "seeds" in grid else default_seeds
        for trial in _grid_trials(kind_name, fixed[kind_name], grid, seeds, grid_where):
            trials.setdefault(trial.key, trial)
    ordered = tuple(trials.values())
    return Sweep(
        name=name,
        description=description,
        trials=ordered,
        varying=varying_options(ordered),
        source=source,
    )


def _check_top_level_keys(data: Mapping[str, Any], where: str) -> None:
    # deferred: imports torch, numba
    from maup_mj.distributed.kinds import TRIAL_KINDS

    valid = sorted((*SWEEP_KEYS, *TRIAL_KINDS))
    for key in data:
        if key not in valid:
            raise ValueError(
                f"{where}: unknown key {key!r}; valid top-level keys: {', '.join(valid)}"
            )


def _sweep_name(data: Mapping[str, Any], source: Path, where: str) -> str:
    name = data.get("name", source.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9._-]+", name):
        raise ValueError(
            f"{where}: name = {name!r} must be a folder name of letters, digits, '.', '_', '-'"
        )
    return name


def _fixed_options(data: Mapping[str, Any], where: str) -> dict[str, dict[str, Any]]:
    """The fixed options of each trial kind (its table, e.g. ``[train]``), checked."""
    from maup_mj.distributed.kinds import TRIAL_KINDS, build_options, get_kind

    fixed: dict[str, dict[str, Any]] = {}
    for kind_name in TRIAL_KINDS:
        table = data.get(kind_name, {})
        if not isinstance(table, dict):
            raise ValueError(f"{where}: [{kind_name}] must be a table of options")
        table = _underscored(table)
        if "seed" in table:
            raise ValueError(f"{where}: [{kind_name}] sets 'seed'; give seeds in the list 'seeds'")
        if table:  # checked even if no grid uses this kind
            build_options(get_kind(kind_name), table, f"{where}: [{kind_name}]")
        fixed[kind_name] = table
    return fixed


def _grid_tables(data: Mapping[str, Any], where: str) -> list[dict[str, Any]]:
    """The grids of the sweep: ``[grid]`` (one), ``[[grid]]`` (a list) or none (one empty)."""
    grids = data.get("grid", [{}])
    grids = [grids] if isinstance(grids, dict) else grids
    if not isinstance(grids, list) or not all(isinstance(grid, dict) for grid in grids):
        raise ValueError(f"{where}: grid must be a table ([grid]) or a list of tables ([[grid]])")
    return grids


def _grid_trials(
    kind_name: str,
    fixed: Mapping[str, Any],
    grid: Mapping[str, Any],
    seeds: Sequence[int],
    where: str,
) -> Iterator[Trial]:
    """The trials of one grid: every point of its Cartesian product, once per seed."""
    from maup_mj.distributed.kinds import make_trial

    axes = _grid_axes(grid, kind_name, where)
    label_keys = (*axes, "seed")
    for point in itertools.product(*axes.values()):
        for seed in seeds:
            options = {**fixed, **dict(zip(axes, point, strict=True)), "seed": seed}
            yield make_trial(kind_name, options, label_keys=label_keys, where=where)


def _grid_axes(grid: Mapping[str, Any], kind_name: str, where: str) -> dict[str, list[Any]]:
    """The option lists of one grid (its keys besides :data:`GRID_KEYS`), checked."""
    axes = _underscored({key: value for key, value in grid.items() if key not in GRID_KEYS})
    for key, values in axes.items():
        if key == "seed":
            raise ValueError(f"{where}: 'seed' is not a grid key; use 'seeds'")
        if not isinstance(values, list) or not values:
            raise ValueError(
                f"{where}: {key!r} must be a non-empty list of values "
                f"(a single value belongs in [{kind_name}])"
            )
    return axes


def _underscored(table: Mapping[str, Any]) -> dict[str, Any]:
    """Option names with '-' written as '_' (so that grids override fixed options)."""
    return {str(key).replace("-", "_"): value for key, value in table.items()}


def _kind_name(value: Any, where: str) -> str:
    from maup_mj.distributed.kinds import get_kind

    if not isinstance(value, str):
        raise ValueError(f"{where} = {value!r} must be a string")
    try:
        return get_kind(value).name
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def _seeds(value: Any, where: str) -> list[int]:
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(seed, int) and not isinstance(seed, bool) for seed in value)
    ):
        raise ValueError(f"{where} = {value!r} must be a non-empty list of integers")
    if len(set(value)) != len(value):
        raise ValueError(f"{where} = {value!r} lists a seed twice")
    if any(seed < 0 for seed in value):
        raise ValueError(f"{where} = {value!r}: seeds must be integers >= 0")
    return value


def varying_options(trials: Sequence[Trial]) -> tuple[str, ...]:
    """Option names that take two or more values among the trials that have them (in the
    order they first appear, ``seed`` last): the CSV columns and plot axes of a sweep."""
    values: dict[str, set[str]] = {}
    for trial in trials:
        for name, value in trial.options.items():
            values.setdefault(name, set()).add(json.dumps(value, sort_keys=True))
    varying = [name for name, seen in values.items() if len(seen) > 1]
    if "seed" in varying:
        varying.remove("seed")
        varying.append("seed")
    return tuple(varying)


# --------------------------------------------------------------------- command line
def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --executor, --address, --max-concurrent and --retries (for ``maup-mj sweep`` and
    every command that runs trials through :func:`run_trials`, e.g. ``reproduce``)."""
    parser.add_argument(
        "--executor",
        choices=list(EXECUTORS),
        default="local",
        help="'local': process pool on this machine; 'ray': Ray tasks on a local Ray instance "
        'or the cluster at --address (needs pip install -e ".[distributed]") (default %(default)s)',
    )
    parser.add_argument(
        "--address",
        default=None,
        help="address of a running Ray cluster ('auto', HOST:6379 or ray://HOST:10001); "
        "default: start a local Ray instance",
    )
    parser.add_argument(
        "--max-concurrent",
        type=int,
        default=None,
        metavar="N",
        help="most trials running at once (each uses 1 CPU core); default: all cores "
        "of this machine (local) or of the Ray cluster",
    )
    parser.add_argument(
        "--retries",
        type=int,
        default=1,
        help="extra attempts of a failed trial (default %(default)s)",
    )


def add_sweep_command(subparsers: argparse._SubParsersAction) -> None:
    """Register ``maup-mj sweep``."""
    parser = subparsers.add_parser(
        "sweep",
        help="run a grid of train / eval trials on this machine or on a Ray cluster",
        description=(
            "Run every trial of a sweep file (TOML or YAML) and gather the results into "
            "<out>/results.csv and <out>/plots/. Finished trials are skipped on re-runs; "
            "a failed trial is retried, then reported (exit status 1)."
        ),
    )
    parser.add_argument("file", type=Path, help="sweep file (.toml, .yaml or .yml)")
    add_executor_arguments(parser)
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default runs/<sweep name>)"
    )
    parser.add_argument(
        "--rerun",
        action="store_true",
        help="run finished trials again (default: skip trials whose result.json exists)",
    )
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="list the trials and whether they are done; run nothing",
    )
    parser.add_argument("--no-plots", action="store_true", help="write results.csv only")
    parser.set_defaults(func=_run_sweep)


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _run_sweep(args: argparse.Namespace) -> int:
    sweep = load_sweep(args.file)
    out = args.out or Path("runs") / sweep.name
    if args.dry_run:
        for trial in sweep.trials:
            done = out.is_dir() and find_finished(out, trial) is not None
            print(f"{'done' if done else 'to run':<7} {trial.trial_id}")
        print(f"{len(sweep.trials)} trials; output folder {out}")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(sweep.source, out / f"sweep{sweep.source.suffix.lower()}")
    # A batch scheduler stops jobs with SIGTERM: leave like Ctrl-C, stopping the trials.
    signal.signal(signal.SIGTERM, _terminate)
    print(
        f"sweep {sweep.name}: {len(sweep.trials)} trials, executor {args.executor}, out {out}",
        file=sys.stderr,
    )
    try:
        results = run_trials(
            sweep.trials,
            executor=args.executor,
            max_concurrent=args.max_concurrent,
            address=args.address,
            out_dir=out,
            retries=args.retries,
            skip_finished=not args.rerun,
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: finished trials are kept in {out}; run the same command to resume",
            file=sys.stderr,
        )
        return 130
    csv_path = write_results_csv(results, out / "results.csv", sweep.varying)
    plots = [] if args.no_plots else plot_sweep(results, out / "plots", sweep.varying)
    failed = [result for result in results if not result.ok]
    print(
        f"\n{len(results) - len(failed)} of {len(results)} trials ok "
        f"({sum(result.cached for result in results)} from earlier runs); results: {csv_path}"
    )
    for path in plots:
        print(f"plot: {path}")
    for result in failed:
        error = (result.error or "").strip().splitlines()
        print(
            f"FAILED {result.trial_id}: {error[-1] if error else 'unknown error'} "
            f"(see {Path(result.folder) / 'failure.json'})"
        )
    return 1 if failed else 0
