"""The calibrated slot-energy surrogate fitted to E3 and scored against eq. 5 and the
uncalibrated quasi-steady model (energies in J, errors in %)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from maup_mj.energy import slot_energy_j
from maup_mj.surrogate import CalibratedSlotEnergy, quasi_steady_slot_energy_j
from maup_mj.surrogate_fit import FitCase, fit_calibration, mape_pct
from maup_mj.validation.experiments import ValidationData
from maup_mj.validation.rows import Row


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
