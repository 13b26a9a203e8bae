"""The files of an energy-validation run: CSV tables, PNG plots and the Markdown report.

Every number in the report is read from a row that is also written to a CSV in the same
folder (``summary.csv`` lists the headline numbers with the file and row they come from). The
sections of README.md are in :mod:`~maup_mj.validation.report_sections`, the figures in
:mod:`~maup_mj.validation.plots`, the derived tables in :mod:`~maup_mj.validation.tables`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from maup_mj import atomic, reporting
from maup_mj.surrogate import CalibratedSlotEnergy
from maup_mj.validation import plots
from maup_mj.validation import report_sections as sections
from maup_mj.validation.checks import Check
from maup_mj.validation.experiments import ValidationData
from maup_mj.validation.rows import Row
from maup_mj.validation.surrogate_fit import surrogate_rows, surrogate_scores
from maup_mj.validation.tables import (
    check_rows,
    headline_rows,
    sensitivity_table,
    settings_rows,
    trace_rows,
)

SLOT_COLUMNS = (
    "speed_mps", "max_accel_mps2", "distance_m", "slot", "energy_j", "kinematic_j",
    "flight_energy_j", "hover_energy_j", "profile_j", "induced_j", "axial_j", "unclamped_j",
    "drag_work_j", "eq4_on_measured_profile_j", "reference_flight_time_s", "distance_flown_m",
    "waypoint_reached", "tracking_error_m", "peak_tilt_deg", "peak_power_w",
)  # fmt: skip
"""Columns of the per-slot CSVs (``e3_slots.csv``, ``e5_slots.csv`` after ``variant``)."""


def build_markdown(
    data: ValidationData,
    fits: Sequence[CalibratedSlotEnergy],
    checks: Sequence[Check],
    scores: Sequence[Row],
    command: str,
) -> str:
    """The text of README.md: title, findings, checks, E1-E5, the surrogate and notes."""
    parts = [
        sections.title_section(data, command),
        *([sections.QUICK_NOTE] if data.settings.quick else []),
        sections.findings_section(data, fits, scores),
        sections.checks_section(checks),
        sections.hover_section(data),
        sections.level_flight_section(data),
        sections.hop_section(data),
        sections.continuous_flight_section(data),
        sections.sensitivity_section(data),
        sections.surrogate_section(fits, scores),
        sections.notes_section(data.settings.power),
    ]
    return "\n".join(parts)


def _slot_table(rows: Sequence[Row], extra: tuple[str, ...] = ()) -> list[Row]:
    return [{k: row[k] for k in (*extra, *SLOT_COLUMNS)} for row in rows]


def csv_tables(
    data: ValidationData,
    fits: Sequence[CalibratedSlotEnergy],
    checks: Sequence[Check],
    surrogate: Sequence[Row],
    scores: Sequence[Row],
) -> dict[str, Sequence[Row]]:
    """Every CSV of the report by file name (``surrogate``: the per-case surrogate rows)."""
    return {
        "e1_hover.csv": data.hover.rows,
        "e1_summary.csv": [data.hover.summary],
        "e2_level_flight.csv": data.level.level_rows,
        "e3_slots.csv": _slot_table(data.slot_rows),
        "e3_cases.csv": data.case_rows,
        "e3_trace.csv": trace_rows(data),
        "e4_continuous.csv": data.level.leg_rows,
        "e4_paced.csv": data.level.paced_rows,
        "e5_slots.csv": _slot_table(data.sensitivity_rows, ("variant",)),
        "e5_cases.csv": sensitivity_table(data),
        "surrogate_cases.csv": surrogate,
        "surrogate_scores.csv": scores,
        "checks.csv": check_rows(checks),
        "settings.csv": settings_rows(data.settings),
        "summary.csv": headline_rows(data, fits, checks, scores),
    }


def figures(data: ValidationData, surrogate: Sequence[Row]) -> dict[str, Callable[[Path], None]]:
    """What draws each PNG of the report, by file name (a plot without data writes nothing)."""
    settings = data.settings
    speed, accel = settings.sensitivity_speed_mps, settings.sensitivity_accel_mps2
    return {
        "e1_hover.png": lambda p: plots.plot_hover(data, p),
        "e2_level_flight.png": lambda p: plots.plot_level_flight(data, p),
        "e3_ratio.png": lambda p: plots.plot_slot_ratios(data, p),
        "e3_decomposition.png": lambda p: plots.plot_decomposition(data, p, speed, accel),
        "e3_trace.png": lambda p: plots.plot_hop_trace(data, p),
        "e4_continuous.png": lambda p: plots.plot_continuous(data, p, accel),
        "e5_sensitivity.png": lambda p: plots.plot_sensitivity(data, p),
        "surrogate.png": lambda p: plots.plot_surrogate(surrogate, p),
    }


def write_report(
    data: ValidationData,
    fits: Sequence[CalibratedSlotEnergy],
    checks: Sequence[Check],
    out_dir: Path,
    *,
    command: str,
) -> tuple[str, ...]:
    """Write every CSV, PNG and README.md into ``out_dir``; return the file names."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    surrogate = surrogate_rows(data, fits)
    scores = surrogate_scores(surrogate)
    tables = csv_tables(data, fits, checks, surrogate, scores)
    for name, rows in tables.items():
        reporting.write_csv(out / name, rows, list(rows[0]) if rows else None)
    written = list(tables)
    for name, plot in figures(data, surrogate).items():
        (out / name).unlink(missing_ok=True)
        plot(out / name)
        if (out / name).exists():
            written.append(name)
    atomic.write_text(out / "README.md", build_markdown(data, fits, checks, scores, command))
    written.append("README.md")
    return tuple(written)
