"""The CSV tables of the energy validation that are not experiment rows: the E3 trace, the E5
table, the checks, the settings and the headline numbers (``summary.csv``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict

import numpy as np

from maup_mj.surrogate import CalibratedSlotEnergy
from maup_mj.validation.checks import Check
from maup_mj.validation.experiments import ValidationData
from maup_mj.validation.rows import Row, first_row, matching_rows
from maup_mj.validation.settings import ValidationSettings, sensitivity_variants

TRACE_CSV_PERIOD_S = 0.02
"""Sampling period of the power-trace CSV (the plot uses every control period) [s]."""


def trace_rows(data: ValidationData) -> list[Row]:
    """The E3 power trace every :data:`TRACE_CSV_PERIOD_S`: speed, power terms, tilt and thrust
    of each traced hop distance."""
    trace = data.hop_trace
    stride = max(1, round(TRACE_CSV_PERIOD_S / trace.control_period_s))
    rows: list[Row] = []
    for k in range(stride - 1, trace.time_s.size, stride):
        row: Row = {"t_s": float(trace.time_s[k])}
        for i, d in enumerate(data.hop_trace_distances_m):
            tag = f"d{d:g}"
            row[f"{tag}_speed_mps"] = float(np.hypot(*trace.velocity_mps[k, i, :2]))
            row[f"{tag}_shaft_w"] = float(trace.shaft_w[k, i])
            row[f"{tag}_induced_w"] = float(trace.induced_w[k, i])
            row[f"{tag}_profile_w"] = float(trace.profile_w[k, i])
            row[f"{tag}_axial_w"] = float(trace.axial_w[k, i])
            row[f"{tag}_tilt_deg"] = float(np.degrees(trace.tilt_rad[k, i]))
            row[f"{tag}_thrust_n"] = float(trace.thrust_n[k, i])
        rows.append(row)
    return rows


def sensitivity_table(data: ValidationData) -> list[Row]:
    """E5 cases with the change against the baseline."""
    rows: list[Row] = []
    descriptions = {
        v.name: v.description for v in sensitivity_variants(data.settings.rotor_speed_mode)
    }
    for case in data.sensitivity_cases:
        base = first_row(data.sensitivity_cases, variant="baseline", distance_m=case["distance_m"])
        rows.append(
            {
                "variant": case["variant"],
                "description": descriptions.get(str(case["variant"]), ""),
                "distance_m": case["distance_m"],
                "speed_mps": case["speed_mps"],
                "max_accel_mps2": case["max_accel_mps2"],
                "energy_j": case["energy_j"],
                "kinematic_j": case["kinematic_j"],
                "ratio": case["ratio"],
                "change_vs_baseline_pct": (
                    100.0 * (float(case["energy_j"]) / float(base["energy_j"]) - 1.0)
                    if base
                    else float("nan")
                ),
                "completed_fraction": case["completed_fraction"],
                "tracking_error_m": case["tracking_error_m"],
                "peak_tilt_deg": case["peak_tilt_deg"],
            }
        )
    return rows


def check_rows(checks: Sequence[Check]) -> list[Row]:
    """The pipeline checks as rows of ``checks.csv`` (passed: 1 or 0)."""
    return [
        {
            "check": c.name,
            "description": c.description,
            "value": c.value,
            "limit": c.limit,
            "passed": int(c.passed),
        }
        for c in checks
    ]


def settings_rows(settings: ValidationSettings) -> list[Row]:
    """The run settings as (setting, value) rows."""

    def text(value: object) -> str:
        if isinstance(value, tuple):
            return " ".join(f"{x:g}" if isinstance(x, float) else str(x) for x in value)
        return str(value)

    return [{"setting": key, "value": text(value)} for key, value in asdict(settings).items()]


# ------------------------------------------------------------------------------ summary.csv
def headline_rows(
    data: ValidationData,
    fits: Sequence[CalibratedSlotEnergy],
    checks: Sequence[Check],
    scores: Sequence[Row],
) -> list[Row]:
    """The numbers the report's findings quote, each with the CSV and row it comes from."""
    return [
        *_hover_headlines(data.hover.summary),
        *_level_headlines(data.level.level_rows),
        *_hop_ratio_headlines(data.case_rows),
        *(
            row
            for accel in data.settings.hop_accels_mps2
            for row in _hop_error_headlines(data.case_rows, accel)
        ),
        *_leg_headlines(data.level.leg_rows),
        *_surrogate_headlines(scores),
        *(_headline(f"check_{c.name}", c.value, "%", "checks.csv") for c in checks),
    ]


def _headline(key: str, value: float, unit: str, source: str) -> Row:
    """One row of ``summary.csv``: key, value, unit and where it comes from."""
    return {"key": key, "value": float(value), "unit": unit, "source": source}


def _hover_headlines(hover: Row) -> list[Row]:
    """E1: measured and model hover power [W], error [%] and the hover ratios [-]."""
    units = {"measured_power_w": "W", "model_power_w": "W", "error_pct": "%"}
    keys = {
        "e1_measured_hover_power": "measured_power_w",
        "e1_model_hover_power": "model_power_w",
        "e1_error": "error_pct",
        "e1_measured_over_ideal": "measured_over_ideal",
        "e1_figure_of_merit": "figure_of_merit",
        "e1_paper_set_over_ideal": "paper_set_over_ideal",
        "e1_zeng_set_over_ideal": "zeng_set_over_ideal",
    }
    return [
        _headline(key, hover[column], units.get(column, "-"), "e1_summary.csv")
        for key, column in keys.items()
    ]


def _level_headlines(level: Sequence[Row]) -> list[Row]:
    """E2: the largest power, tilt and thrust errors over the speeds."""
    worst = max(level, key=lambda r: abs(float(r["error_pct"])))
    source = "e2_level_flight.csv"
    return [
        _headline(
            "e2_max_abs_error_vs_eq4",
            abs(float(worst["error_pct"])),
            "%",
            f"{source} speed_mps={worst['speed_mps']:g}",
        ),
        _headline("e2_speed_of_max_error", worst["speed_mps"], "m/s", source),
        _headline(
            "e2_max_abs_error_vs_trim_model",
            max(abs(float(r["error_vs_trim_model_pct"])) for r in level),
            "%",
            source,
        ),
        _headline(
            "e2_max_abs_tilt_error",
            max(abs(float(r["tilt_deg"]) - float(r["trim_tilt_deg"])) for r in level),
            "deg",
            source,
        ),
        _headline(
            "e2_max_abs_thrust_error",
            max(abs(float(r["thrust_error_pct"])) for r in level),
            "%",
            source,
        ),
    ]


def _hop_ratio_headlines(cases: Sequence[Row]) -> list[Row]:
    """E3: the ratio to eq. 5 of every 10 m and 40 m hop case."""
    rows = []
    for case in cases:
        if float(case["distance_m"]) in (10.0, 40.0):
            tag = f"a{case['max_accel_mps2']:g}_v{case['speed_mps']:g}_d{case['distance_m']:g}"
            source = (
                f"e3_cases.csv max_accel_mps2={case['max_accel_mps2']:g} "
                f"speed_mps={case['speed_mps']:g} distance_m={case['distance_m']:g}"
            )
            rows.append(_headline(f"e3_ratio_{tag}", case["ratio"], "-", source))
    return rows


def _hop_error_headlines(cases: Sequence[Row], accel: float) -> list[Row]:
    """E3 at one a_max [m/s^2], hops d > 0: eq. 5's MAPE and bias, eq. 4 on the measured
    profile, and the cases not completed."""
    hops = [c for c in matching_rows(cases, max_accel_mps2=accel) if float(c["distance_m"]) > 0]
    measured = np.array([c["energy_j"] for c in hops])
    kinematic = np.array([c["kinematic_j"] for c in hops])
    profile = np.array([c["eq4_on_measured_profile_j"] for c in hops])
    source = "e3_cases.csv (d > 0)"
    return [
        _headline(
            f"e3_kinematic_mape_a{accel:g}",
            100.0 * np.mean(np.abs(kinematic - measured) / measured),
            "%",
            source,
        ),
        _headline(
            f"e3_kinematic_bias_a{accel:g}", float(np.mean(measured - kinematic)), "J", source
        ),
        _headline(
            f"e3_eq4_on_measured_profile_mape_a{accel:g}",
            100.0 * np.mean(np.abs(profile - measured) / measured),
            "%",
            source,
        ),
        _headline(
            f"e3_incomplete_cases_a{accel:g}",
            sum(float(c["completed_fraction"]) < 1.0 for c in hops),
            "cases",
            "e3_cases.csv completed_fraction < 1",
        ),
    ]


def _leg_headlines(legs: Sequence[Row]) -> list[Row]:
    """E4: the smallest and largest leg and slot-equivalent ratios."""
    if not legs:
        return []
    leg = [float(r["leg_ratio"]) for r in legs]
    slot = [float(r["slot_equivalent_ratio"]) for r in legs]
    source = "e4_continuous.csv"
    return [
        _headline("e4_min_leg_ratio", min(leg), "-", source),
        _headline("e4_max_leg_ratio", max(leg), "-", source),
        _headline("e4_min_slot_ratio", min(slot), "-", source),
        _headline("e4_max_slot_ratio", max(slot), "-", source),
    ]


def _surrogate_headlines(scores: Sequence[Row]) -> list[Row]:
    """The MAPE of each model per a_max and split."""
    rows = []
    for score in scores:
        tag = f"a{score['max_accel_mps2']:g}_{score['split']}"
        source = (
            f"surrogate_scores.csv max_accel_mps2={score['max_accel_mps2']:g} "
            f"split={score['split']}"
        )
        for model in ("kinematic", "quasi_steady", "calibrated"):
            rows.append(
                _headline(f"surrogate_{model}_mape_{tag}", score[f"{model}_mape_pct"], "%", source)
            )
    return rows
