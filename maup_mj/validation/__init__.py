"""Energy validation of the MuJoCo stack against the paper's kinematic model (issue 6).

``maup-mj validate-energy`` (:func:`add_validate_energy_command`) runs the experiments of
docs/physics.md (:mod:`maup_mj.validation.experiments`), fits the calibrated slot-energy
surrogate (:mod:`maup_mj.surrogate`) and writes the report (:mod:`maup_mj.validation.report`).
"""

from maup_mj.validation.command import add_validate_energy_command, run_validate_energy

__all__ = ["add_validate_energy_command", "run_validate_energy"]
