"""Trial kinds: which options a trial takes, how they are checked, and what runs it.

A kind couples a frozen dataclass of options (field docstrings as documentation, defaults
as the source of truth) with the import path of the function that runs one trial. Two kinds
are built in:

* ``train``: one ``maup-mj train`` run (options: the fields of
  :class:`maup_mj.train.trainer.Args`) followed by a deterministic evaluation of its
  checkpoint (options ``final_*``).
* ``eval``: one evaluation of a named baseline or a checkpoint in a scenario (options of
  :class:`EvalOptions`), so sweeps work without training.

Other commands (``validate-energy``, ``reproduce``) add kinds with
:func:`register_trial_kind`. :func:`make_trial` checks a dict of options against its kind
(every bad key or value raises ValueError naming it and what is valid) and gives the trial a
stable key: a hash of the options that differ from their defaults, so a trial keeps its key
when a new option with a default is added, and two grids that ask for the same run share it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from maup_mj.distributed.runners import eval_config
from maup_mj.distributed.trial import Trial
from maup_mj.options import ScenarioOptions
from maup_mj.params import BOUNDARY_RULES, POWER_SETS
from maup_mj.registry import policy_names
from maup_mj.task import BACKEND_NAMES
from maup_mj.train.trainer import Args, make_config

KEY_FORMAT = 1
"""Version of the canonical form hashed into trial keys (bump to invalidate old results)."""


@dataclass(frozen=True)
class TrialKind:
    """A kind of trial.

    Attributes:
        name: Name used in sweep files and trial ids.
        options_class: Frozen dataclass of the options; constructing it validates them.
        runner: Import path ``"package.module:function"`` of ``runner(options: dict,
            work_dir: Path) -> dict`` (JSON-compatible metrics), run in the worker.
        reserved: Option names a sweep may not set, with the reason.
        check: Extra validation of a constructed options object (raises ValueError).
        input_files: Option name -> local file the trial reads (shipped to the worker).
        num_cpus: CPU cores a trial with these options uses.
        description: One line for ``maup-mj sweep --help``.
    """

    name: str
    options_class: type
    runner: str
    reserved: Mapping[str, str] = field(default_factory=dict)
    check: Callable[[Any], None] | None = None
    input_files: Callable[[Any], dict[str, Path]] | None = None
    num_cpus: Callable[[Any], int] | None = None
    description: str = ""

    def option_names(self) -> list[str]:
        """The options a trial of this kind accepts (sorted)."""
        return sorted(
            f.name for f in dataclasses.fields(self.options_class) if f.name not in self.reserved
        )


TRIAL_KINDS: dict[str, TrialKind] = {}
"""Registered trial kinds by name."""


def register_trial_kind(kind: TrialKind) -> None:
    """Add (or replace) a trial kind, e.g. ``validate-energy`` or a reproduction step.

    Raises:
        ValueError: if the name cannot be part of a folder name or the options class is not
            a dataclass.
    """
    if not re.fullmatch(r"[a-z][a-z0-9_-]*", kind.name):
        raise ValueError(f"trial kind name {kind.name!r} must match [a-z][a-z0-9_-]*")
    if not dataclasses.is_dataclass(kind.options_class):
        raise ValueError(f"options_class of kind {kind.name!r} must be a dataclass")
    TRIAL_KINDS[kind.name] = kind


def get_kind(name: str) -> TrialKind:
    """The registered kind ``name``.

    Raises:
        ValueError: naming the unknown kind and the registered ones.
    """
    if name not in TRIAL_KINDS:
        raise ValueError(f"unknown trial kind {name!r}; expected one of {sorted(TRIAL_KINDS)}")
    return TRIAL_KINDS[name]


# --------------------------------------------------------------------- option checking
def coerce_value(value: Any, annotation: Any, name: str) -> Any:
    """``value`` converted to the field type ``annotation`` (int, float, str, bool, X | None).

    Integers are accepted for floats, and numeric strings for numbers (PyYAML reads
    ``1e-4`` as a string). The string "none" means None for optional fields.

    Raises:
        ValueError: naming the option, the value and the expected type.
    """
    options = typing.get_args(annotation) if _is_union(annotation) else (annotation,)
    optional = type(None) in options
    base = [option for option in options if option is not type(None)]
    if value is None or (optional and isinstance(value, str) and value.lower() == "none"):
        if optional:
            return None
        raise ValueError(f"option {name!r} must not be None")
    if len(base) != 1 or base[0] not in _CONVERTERS:
        raise ValueError(f"option {name!r} has an unsupported type {annotation!r}")
    expected = base[0]
    converted = _CONVERTERS[expected](value)
    if converted is _MISMATCH:
        type_name = expected.__name__ + (" or none" if optional else "")
        raise ValueError(f"option {name!r} = {value!r} must be of type {type_name}")
    return converted


_MISMATCH = object()
"""What a converter of :data:`_CONVERTERS` returns for a value it does not accept."""


def _to_bool(value: Any) -> Any:
    return value if isinstance(value, bool) else _MISMATCH


def _to_int(value: Any) -> Any:
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, str) and re.fullmatch(r"[+-]?\d+", value.strip()):
        return int(value)
    return _MISMATCH


def _to_float(value: Any) -> Any:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    return _MISMATCH


def _to_str(value: Any) -> Any:
    return value if isinstance(value, str) else _MISMATCH


_CONVERTERS: dict[type, Callable[[Any], Any]] = {
    bool: _to_bool,
    int: _to_int,
    float: _to_float,
    str: _to_str,
}
"""Option field type -> converter of a sweep value to it (or :data:`_MISMATCH`)."""


def _is_union(annotation: Any) -> bool:
    return isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union


def build_options(kind: TrialKind, options: Mapping[str, Any], where: str = "trial") -> Any:
    """Validated options object of ``kind`` (an instance of its ``options_class``).

    Option names may use '-' or '_'.

    Raises:
        ValueError: naming an unknown or reserved option (and the valid ones) or a bad value,
            prefixed by ``where``.
    """
    hints = typing.get_type_hints(kind.options_class)
    valid = set(kind.option_names())
    values: dict[str, Any] = {}
    for raw_name, value in options.items():
        name = str(raw_name).replace("-", "_")
        if name in values:
            raise ValueError(f"{where}: option {raw_name!r} is given twice")
        if name in kind.reserved:
            raise ValueError(f"{where}: option {raw_name!r} cannot be set: {kind.reserved[name]}")
        if name not in valid:
            raise ValueError(
                f"{where}: unknown {kind.name} option {raw_name!r}; valid options: "
                + ", ".join(sorted(valid))
            )
        try:
            values[name] = coerce_value(value, hints[name], name)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
    try:
        built = kind.options_class(**values)
        if kind.check is not None:
            kind.check(built)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    return built


def make_trial(
    kind_name: str,
    options: Mapping[str, Any],
    *,
    label_keys: tuple[str, ...] | None = None,
    where: str = "trial",
) -> Trial:
    """A checked, runnable :class:`Trial` of kind ``kind_name`` with the given options.

    Args:
        kind_name: "train", "eval" or a registered kind.
        options: Option name -> value; missing options take their defaults.
        label_keys: Options named in the readable part of the trial id (default: every
            given option); ``seed``, if named, goes last.
        where: Prefix of error messages (e.g. the sweep file and grid).

    Raises:
        ValueError: an unknown kind, unknown or reserved option, bad value or missing file.
    """
    kind = get_kind(kind_name)
    built = build_options(kind, options, where)
    resolved = {name: value for name, value in asdict(built).items() if name not in kind.reserved}
    defaults = asdict(kind.options_class())
    canonical = {name: value for name, value in resolved.items() if value != defaults.get(name)}
    inputs: list[tuple[str, str, bytes]] = []
    files = kind.input_files(built) if kind.input_files is not None else {}
    for option, path in sorted(files.items()):
        if not path.is_file():
            raise ValueError(f"{where}: option {option!r}: no file {str(path)!r}")
        contents = path.read_bytes()
        inputs.append((option, path.name, contents))
        canonical[option] = "sha256:" + hashlib.sha256(contents).hexdigest()
    payload = json.dumps(
        {"format": KEY_FORMAT, "kind": kind.name, "options": canonical}, sort_keys=True
    )
    key = hashlib.sha256(payload.encode()).hexdigest()[:10]
    names = [str(k).replace("-", "_") for k in options] if label_keys is None else label_keys
    label = trial_label({name: resolved[name] for name in names if name in resolved})
    trial_id = "-".join(part for part in (kind.name, label, key) if part)
    return Trial(
        trial_id=trial_id,
        key=key,
        kind=kind.name,
        options=resolved,
        runner=kind.runner,
        inputs=tuple(inputs),
        num_cpus=kind.num_cpus(built) if kind.num_cpus is not None else 1,
        label=label,
    )


def trial_label(values: Mapping[str, Any], max_length: int = 64) -> str:
    """Readable folder-name part for option values, e.g. ``lr0.0005-tau0.01-s1``."""
    parts = [f"{name}{_short(value)}" for name, value in values.items() if name != "seed"] + (
        [f"s{values['seed']}"] if "seed" in values else []
    )
    label = re.sub(r"[^A-Za-z0-9._+-]", "_", "-".join(parts))
    return label[:max_length].rstrip("-_")


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return Path(value).stem if ("/" in value or value.endswith(".pt")) else value
    return str(value)


def _alternatives(names: Iterable[str], *, none: bool = False) -> str:
    """``names`` quoted as a list of alternatives: "'a', 'b' or 'c'" (then "or none")."""
    items = [repr(name) for name in names] + (["none"] if none else [])
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


# --------------------------------------------------------------------- built-in kind: train
@dataclass(frozen=True)
class TrainTrialOptions(Args):
    """Options of a ``train`` trial: every ``maup-mj train`` argument, then the evaluation of
    the trained policy that gives the trial's result."""

    final_episodes: int = 100
    """episodes of the evaluation of the trained policy after training"""
    final_seed: int = 1_000_000
    """start-position seed of that evaluation; the same for every trial (common random
    numbers), so trials differ only by their training"""
    final_checkpoint: str = "best"
    """checkpoint evaluated: 'best' (best in-training evaluation) or 'last'"""
    final_backend: str | None = None
    """backend of that evaluation ('kinematic' or 'mujoco'); None: the training backend"""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.final_episodes < 1:
            raise ValueError(f"final_episodes = {self.final_episodes!r} must be >= 1")
        if self.final_checkpoint not in ("best", "last"):
            raise ValueError(
                f"final_checkpoint = {self.final_checkpoint!r}; expected 'best' or 'last'"
            )
        if self.final_backend not in (None, *BACKEND_NAMES):
            raise ValueError(
                f"final_backend = {self.final_backend!r}; expected "
                f"{_alternatives(BACKEND_NAMES, none=True)}"
            )


def _check_train(options: TrainTrialOptions) -> None:
    make_config(options)  # the scenario must be valid before anything runs


def _train_inputs(options: TrainTrialOptions) -> dict[str, Path]:
    return {} if options.init_from is None else {"init_from": Path(options.init_from)}


# --------------------------------------------------------------------- built-in kind: eval
@dataclass(frozen=True)
class EvalOptions(ScenarioOptions):
    """Options of an ``eval`` trial: ``maup-mj eval`` of one policy in one scenario."""

    policy: str = "hover"
    """baseline name ('hover', 'random', 'oracle'), shipped policy name or checkpoint path"""
    backend: str = "kinematic"
    """slot dynamics: 'kinematic' (eq. 5) or 'mujoco' (physics)"""
    episodes: int = 100
    """episodes to evaluate"""
    seed: int = 0
    """seed of start positions and policy noise"""

    def __post_init__(self) -> None:
        if self.backend not in BACKEND_NAMES:
            raise ValueError(f"backend = {self.backend!r}; expected {_alternatives(BACKEND_NAMES)}")
        if self.episodes < 1:
            raise ValueError(f"episodes = {self.episodes!r} must be >= 1")
        if self.boundary not in (None, *BOUNDARY_RULES):
            raise ValueError(
                f"boundary = {self.boundary!r}; expected {_alternatives(BOUNDARY_RULES, none=True)}"
            )
        if self.params not in POWER_SETS:
            raise ValueError(f"params = {self.params!r}; expected {_alternatives(POWER_SETS)}")


def _eval_config(options: EvalOptions) -> Any:
    return eval_config(asdict(options))


def _is_policy_name(spec: str) -> bool:
    return spec in policy_names()


def _check_eval(options: EvalOptions) -> None:
    _eval_config(options)
    if not _is_policy_name(options.policy) and not Path(options.policy).is_file():
        raise ValueError(
            f"policy = {options.policy!r}; expected one of {policy_names()} or a checkpoint file"
        )


def _eval_inputs(options: EvalOptions) -> dict[str, Path]:
    return {} if _is_policy_name(options.policy) else {"policy": Path(options.policy)}


_MANAGED = "each trial writes its own folder (runs/<sweep>/<trial_id>/)"
register_trial_kind(
    TrialKind(
        name="train",
        options_class=TrainTrialOptions,
        runner="maup_mj.distributed.runners:run_train_trial",
        reserved={
            "out": _MANAGED,
            "resume": "finished trials are skipped on re-runs; unfinished ones start again",
            "progress": "trials run without progress bars",
        },
        check=_check_train,
        input_files=_train_inputs,
        num_cpus=lambda options: max(options.torch_threads, options.threads or 1),
        description="maup-mj train, then evaluation of its checkpoint (options: train's + final_*)",
    )
)
register_trial_kind(
    TrialKind(
        name="eval",
        options_class=EvalOptions,
        runner="maup_mj.distributed.runners:run_eval_trial",
        check=_check_eval,
        input_files=_eval_inputs,
        description="maup-mj eval of a baseline or checkpoint in one scenario",
    )
)
