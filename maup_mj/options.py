"""The scenario options every command and run shares, as one dataclass (core layer).

``maup-mj train``'s arguments, the sweep trials' options and the command lines of
:mod:`maup_mj.cli_common` all build on :class:`ScenarioOptions`; :meth:`ScenarioOptions.to_config`
turns them into a validated :class:`~maup_mj.params.MAUPConfig`.

Each field carries its command-line documentation in its metadata (an :class:`OptionInfo`,
read with :func:`option_info`): the help text, the choices and the
:class:`~maup_mj.params.ScenarioParams` field it sets (whose default it takes).
:func:`maup_mj.cli_common.add_scenario_arguments` generates the ``--uavs``, ``--speed``, ...
flags from them, so a flag's name, default, type, choices and help live in one place.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from maup_mj.params import (
    BOUNDARY_RULES,
    MAX_UAVS,
    PAPER_POWER,
    POWER_SET_NAMES,
    ZENG_POWER,
    MAUPConfig,
    ScenarioParams,
    power_params,
)

_DEFAULTS = ScenarioParams()
_OPTION_INFO = "maup_mj.option"
"""Key of a field's :class:`OptionInfo` in its ``metadata``."""


@dataclass(frozen=True)
class OptionInfo:
    """Command-line documentation of one option field.

    Attributes:
        help: Help text of the ``--flag`` (argparse replaces ``%(default)s`` with the default).
        choices: The values the flag accepts, or None for any value of the field's type.
        scenario_field: The :class:`~maup_mj.params.ScenarioParams` field the option sets
            (and takes its default from), or None.
    """

    help: str
    choices: tuple[str, ...] | None = None
    scenario_field: str | None = None


def option(default: Any, info: OptionInfo) -> Any:
    """A dataclass field with default ``default`` documented by ``info``."""
    return field(default=default, metadata={_OPTION_INFO: info})


def option_info(item: dataclasses.Field) -> OptionInfo | None:
    """The :class:`OptionInfo` of a dataclass field, or None for an undocumented field."""
    return item.metadata.get(_OPTION_INFO)


def _scenario_option(scenario_field: str, help_text: str) -> Any:
    """An option that sets ``ScenarioParams.<scenario_field>``, with its default."""
    default = getattr(_DEFAULTS, scenario_field)
    return option(default, OptionInfo(help=help_text, scenario_field=scenario_field))


_BOUNDARY_HELP = (
    "leaving the area: 'terminate' (penalty P1, the UAV's episode ends; paper's training rule) "
    "or 'hover' (the move is replaced by hovering; paper's Random rule). Default: hover for "
    "the random policy, terminate otherwise"
)
_PARAMS_HELP = (
    f"power parameter set of eq. 4: 'paper' (Table I, P0 = "
    f"{PAPER_POWER.blade_profile_power_w:g} W), 'zeng' (P0 = {ZENG_POWER.blade_profile_power_w:g} "
    "W) or 'fitted' (eq. 4 fitted to the bemt vehicle's level flights by `maup-mj "
    "validate-energy --fit-params`)"
)


@dataclass(frozen=True)
class ScenarioOptions:
    """The scenario options of every command (``--uavs``, ``--speed``, ...), as dataclass
    fields: the base of ``maup-mj train``'s arguments and of the sweep trials' options.
    Defaults come from :class:`maup_mj.params.ScenarioParams`; the help texts are in each
    field's :class:`OptionInfo`."""

    uavs: int = _scenario_option(
        "n_uavs", f"number of UAVs M, 1 to {MAX_UAVS:,} (default %(default)s)"
    )
    speed: float = _scenario_option("speed_mps", "flight speed V in m/s (default %(default)s)")
    slots: int = _scenario_option("n_slots", "slots per episode T (default %(default)s)")
    slot_seconds: float = _scenario_option("slot_s", "slot duration tau in s (default %(default)s)")
    area: float = _scenario_option(
        "area_side_m", "side S of the square area in m (default %(default)s)"
    )
    max_distance: float = _scenario_option(
        "max_distance_m", "maximum distance per slot d_max in m (default %(default)s)"
    )
    altitude: float = _scenario_option("altitude_m", "flight altitude H in m (default %(default)s)")
    boundary: str | None = option(None, OptionInfo(help=_BOUNDARY_HELP, choices=BOUNDARY_RULES))
    params: str = option(PAPER_POWER.name, OptionInfo(help=_PARAMS_HELP, choices=POWER_SET_NAMES))

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> ScenarioOptions:
        """The scenario options among ``values`` (``vars(args)`` of a command line, or a
        trial's options), which must hold every one of them; other keys are ignored."""
        return cls(**{name: values[name] for name in SCENARIO_OPTIONS})

    def to_config(self, *, policy: str | None = None) -> MAUPConfig:
        """The validated problem instance of these options (``boundary`` None: hover for the
        random policy, terminate otherwise)."""
        values: dict[str, Any] = {}
        for item in fields(ScenarioOptions):
            info = option_info(item)
            if info is not None and info.scenario_field is not None:
                values[info.scenario_field] = getattr(self, item.name)
        boundary = self.boundary or ("hover" if policy == "random" else "terminate")
        scenario = ScenarioParams(**values, boundary=boundary)
        return MAUPConfig(scenario=scenario, power=power_params(self.params))


SCENARIO_OPTIONS: tuple[str, ...] = tuple(item.name for item in fields(ScenarioOptions))
"""Names of the scenario options, as :func:`maup_mj.cli_common.add_scenario_arguments` adds
them."""
