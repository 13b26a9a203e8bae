"""Energy validation of the MuJoCo stack against the paper's kinematic model.

``maup-mj validate-energy`` (:func:`add_validate_energy_command`) runs the experiments of
docs/physics.md (:mod:`maup_mj.validation.experiments`), fits the calibrated slot-energy
surrogate (:mod:`maup_mj.surrogate`) and writes the report (:mod:`maup_mj.validation.report`).

Modules, from the flights up:

* ``flight`` (per-control-period traces), ``ladder`` (the rungs on every rotor model) and
  ``rotor_checks`` (the BEMT against measured data and dynbem);
* ``settings``, ``hover`` (E1), ``level_flight`` (E2, E4), ``hops`` (E3, E5) and
  ``experiments`` (runs them all); ``rows`` picks rows of their tables;
* ``checks`` (the pipeline checks) and ``surrogate_fit`` (the calibrated surrogate);
* ``tables``, ``plots``, ``findings``, ``report_sections`` and ``report`` (the CSVs, PNGs and
  README.md), ``ladder_report`` (LADDER.md and its files);
* ``pipeline`` (one ``validate-energy`` run) and ``command`` (the subcommand).
"""

from maup_mj.validation.command import add_validate_energy_command, run_validate_energy

__all__ = ["add_validate_energy_command", "run_validate_energy"]
