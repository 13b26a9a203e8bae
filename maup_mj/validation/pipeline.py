"""``maup-mj validate-energy``: run E1-E5, fit the surrogate, write CSVs, plots and the report."""

from __future__ import annotations

import datetime as dt
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco

from maup_mj.surrogate import CalibratedSlotEnergy, write_calibrations
from maup_mj.validation.checks import Check, pipeline_checks
from maup_mj.validation.experiments import ValidationData, ValidationSettings, run_experiments
from maup_mj.validation.report import write_report
from maup_mj.validation.surrogate_fit import fit_surrogates


@dataclass(frozen=True)
class ValidationOutcome:
    """What a validation run produced.

    Attributes:
        data: The measurements.
        fits: Calibrated surrogates, one per a_max of E3.
        checks: Pipeline checks.
        files: Written files, relative to the output folder.
        calibration_file: Where the packaged coefficients were written (None: not written).
        wall_s: Wall-clock time of the run [s].
    """

    data: ValidationData
    fits: tuple[CalibratedSlotEnergy, ...]
    checks: tuple[Check, ...]
    files: tuple[str, ...]
    calibration_file: Path | None
    wall_s: float

    @property
    def passed(self) -> bool:
        """Whether every check passed."""
        return all(check.passed for check in self.checks)


def _git_commit() -> str:
    try:
        result = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=False,
            timeout=10,
            cwd=Path(__file__).resolve().parent,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return result.stdout.strip() or "unknown"


def run_validation(
    settings: ValidationSettings,
    out_dir: Path,
    *,
    calibration_out: Path | None = None,
    progress: bool = False,
    command: str = "maup-mj validate-energy",
) -> ValidationOutcome:
    """Run the experiments, fit the surrogate and write everything under ``out_dir``.

    Args:
        settings: Grid and durations.
        out_dir: Output folder for the report (README.md), CSVs, PNGs and the fitted
            coefficients (``calibrated_energy.json``).
        calibration_out: Also write the coefficients here (the packaged file), or None.
        progress: Show progress bars.
        command: The command line, recorded in the report and the provenance.
    """
    started = time.perf_counter()
    data = run_experiments(settings, progress=progress)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    provenance = {
        "command": command,
        "created_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "git_commit": _git_commit(),
        "mujoco_version": mujoco.__version__,
        "source_csv": (out_dir / "e3_cases.csv").as_posix(),
        "experiment": "E3: rest-to-rest hops every slot, default controller at "
        f"{settings.control_hz:g} Hz, {settings.slots} slots per case after "
        f"{settings.warmup_slots} warm-up slot(s)",
        "quick": settings.quick,
    }
    fits = fit_surrogates(data, provenance)
    checks = pipeline_checks(data.hover.summary, data.level.level_rows, settings.rotor_speed_mode)
    files = write_report(data, fits, checks, out_dir, command=command)
    write_calibrations(out_dir / "calibrated_energy.json", fits)
    files = (*files, "calibrated_energy.json")
    if calibration_out is not None:
        write_calibrations(Path(calibration_out), fits)
    return ValidationOutcome(
        data=data,
        fits=fits,
        checks=checks,
        files=files,
        calibration_file=calibration_out,
        wall_s=time.perf_counter() - started,
    )
