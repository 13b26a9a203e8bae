"""Experiment sweeps on this machine or on a Ray cluster (``maup-mj sweep``).

Public API (imported lazily, so that ``import maup_mj.distributed`` stays light):

* :func:`make_trial` (``kinds``): a checked :class:`Trial` from a kind and a dict of options.
* :func:`run_trials` (``executors``): run trials with the ``local`` or ``ray`` executor,
  skip finished ones, retry failures; returns :class:`TrialResult` objects.
* :func:`load_sweep` (``sweep``): a sweep file expanded into trials.
* :func:`write_results_csv`, :func:`plot_sweep` (``report``): gather results.
* :func:`register_trial_kind`, :class:`TrialKind` (``kinds``): add a kind of trial.
* :func:`add_sweep_command` (``sweep``): the ``maup-mj sweep`` subcommand;
  :func:`add_executor_arguments`: its --executor / --address / --max-concurrent / --retries.

Ray is optional (``pip install -e ".[distributed]"``) and imported only by the ray
executor.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Trial": "trial",
    "TrialResult": "trial",
    "TrialOutcome": "trial",
    "execute_trial": "trial",
    "TrialKind": "kinds",
    "TRIAL_KINDS": "kinds",
    "make_trial": "kinds",
    "register_trial_kind": "kinds",
    "EXECUTORS": "executors",
    "MissingExtraError": "executors",
    "run_trials": "executors",
    "find_finished": "executors",
    "Sweep": "sweep",
    "load_sweep": "sweep",
    "add_sweep_command": "sweep",
    "add_executor_arguments": "sweep",
    "write_results_csv": "report",
    "plot_sweep": "report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'maup_mj.distributed' has no attribute {name!r}")
    return getattr(importlib.import_module(f"maup_mj.distributed.{_EXPORTS[name]}"), name)
