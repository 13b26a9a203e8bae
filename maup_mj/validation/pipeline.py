"""``maup-mj validate-energy``: run E1-E5, fit the surrogate, write CSVs, plots and the report."""

from __future__ import annotations

import datetime as dt
import math
import subprocess
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np

from maup_mj.energy import slot_energy_j
from maup_mj.surrogate import (
    CalibratedSlotEnergy,
    quasi_steady_slot_energy_j,
    write_calibrations,
)
from maup_mj.surrogate_fit import FitCase, fit_calibration, mape_pct
from maup_mj.validation.experiments import Row, ValidationData, ValidationSettings, run_experiments

E1_LIMIT_PCT = 0.5
"""Pipeline check: |E1 hover power error| below this [%]."""

E2_LIMIT_PCT = 1.0
"""Pipeline check: largest |E2 level-flight power error| below this [%]."""


@dataclass(frozen=True)
class Check:
    """One pipeline check.

    Attributes:
        name: Identifier.
        description: What is compared.
        value: Measured value.
        limit: Largest allowed value.
        passed: value <= limit.
    """

    name: str
    description: str
    value: float
    limit: float
    passed: bool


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


def pipeline_checks(
    hover_summary: Row, level_rows: Sequence[Row], rotor_speed_mode: str
) -> tuple[Check, ...]:
    """E1 within 0.5 % of P0 + Pi; E2 within 1 % of eq. 4 at every speed.

    With fixed-pitch rotors eq. 4 does not hold by design (profile power grows with
    thrust), so E2 is then checked against the rotor model's own level-flight trim.

    Args:
        hover_summary: E1 summary (needs "error_pct").
        level_rows: E2 rows (need "error_pct" or "error_vs_trim_model_pct").
        rotor_speed_mode: "constant" or "fixed-pitch".
    """
    e1 = abs(float(hover_summary["error_pct"]))
    if rotor_speed_mode == "constant":
        column, reference = "error_pct", "eq. 4"
    else:
        column, reference = "error_vs_trim_model_pct", "the rotor model at trim"
    e2 = max(abs(float(row[column])) for row in level_rows)
    return (
        Check(
            "e1_hover",
            "abs(E1 hover power / (P0 + Pi) - 1) [%]",
            e1,
            E1_LIMIT_PCT,
            e1 <= E1_LIMIT_PCT,
        ),
        Check(
            "e2_level_flight",
            f"max over speeds of abs(E2 power / {reference} - 1) [%]",
            e2,
            E2_LIMIT_PCT,
            e2 <= E2_LIMIT_PCT,
        ),
    )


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


def fit_surrogates(
    data: ValidationData, provenance: dict[str, object]
) -> tuple[CalibratedSlotEnergy, ...]:
    """Fit one calibrated surrogate per a_max to the E3 case means (held-out speeds left out)."""
    settings = data.settings
    fits = []
    for accel in settings.hop_accels_mps2:
        cases = [
            FitCase(float(row["distance_m"]), float(row["speed_mps"]), float(row["energy_j"]))
            for row in data.case_rows
            if math.isclose(float(row["max_accel_mps2"]), accel)
        ]
        fits.append(
            fit_calibration(
                cases,
                power_set=settings.power_set,
                rotor_speed_mode=settings.rotor_speed_mode,
                max_accel_mps2=accel,
                slot_s=settings.slot_s,
                heldout_speeds_mps=settings.holdout_speeds_mps,
                provenance=provenance,
            )
        )
    return tuple(fits)


def surrogate_rows(data: ValidationData, fits: Sequence[CalibratedSlotEnergy]) -> list[Row]:
    """Per E3 case: measured, eq. 5, quasi-steady (uncalibrated) and calibrated energies."""
    settings = data.settings
    power = settings.power
    by_accel = {fit.max_accel_mps2: fit for fit in fits}
    rows: list[Row] = []
    for case in data.case_rows:
        accel = float(case["max_accel_mps2"])
        fit = by_accel[accel]
        d, v = float(case["distance_m"]), float(case["speed_mps"])
        measured = float(case["energy_j"])
        kinematic = float(sum(slot_energy_j(d, v, settings.slot_s, power)))
        quasi = float(
            sum(
                quasi_steady_slot_energy_j(
                    d, v, settings.slot_s, accel, power, settings.rotor_speed_mode
                )
            )
        )
        calibrated = float(sum(fit.energy_j(d, v, settings.slot_s)))
        heldout = any(math.isclose(v, s) for s in fit.heldout_speeds_mps)
        rows.append(
            {
                "max_accel_mps2": accel,
                "speed_mps": v,
                "distance_m": d,
                "split": "heldout" if heldout else "fit",
                "measured_j": measured,
                "kinematic_j": kinematic,
                "quasi_steady_j": quasi,
                "calibrated_j": calibrated,
                "kinematic_error_pct": 100.0 * (kinematic / measured - 1.0),
                "quasi_steady_error_pct": 100.0 * (quasi / measured - 1.0),
                "calibrated_error_pct": 100.0 * (calibrated / measured - 1.0),
            }
        )
    return rows


def surrogate_scores(rows: Sequence[Row]) -> list[Row]:
    """MAPE of each model per a_max and split (the hop cases d > 0 only)."""
    scores: list[Row] = []
    for accel in sorted({float(r["max_accel_mps2"]) for r in rows}):
        for split in ("fit", "heldout", "all"):
            chosen = [
                r
                for r in rows
                if float(r["max_accel_mps2"]) == accel
                and float(r["distance_m"]) > 0.0
                and (split == "all" or r["split"] == split)
            ]
            if not chosen:
                continue
            measured = np.array([r["measured_j"] for r in chosen], dtype=float)
            row: Row = {"max_accel_mps2": accel, "split": split, "cases": len(chosen)}
            for model in ("kinematic", "quasi_steady", "calibrated"):
                predicted = np.array([r[f"{model}_j"] for r in chosen], dtype=float)
                row[f"{model}_mape_pct"] = mape_pct(predicted, measured)
                row[f"{model}_max_abs_error_pct"] = float(
                    100.0 * np.max(np.abs(predicted / measured - 1.0))
                )
            scores.append(row)
    return scores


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
    from maup_mj.validation.report import write_report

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


def settings_rows(settings: ValidationSettings) -> list[Row]:
    """The run settings as (setting, value) rows."""

    def text(value: object) -> str:
        if isinstance(value, tuple):
            return " ".join(f"{x:g}" if isinstance(x, float) else str(x) for x in value)
        return str(value)

    return [{"setting": key, "value": text(value)} for key, value in asdict(settings).items()]
