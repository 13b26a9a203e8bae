"""The pipeline checks of ``validate-energy``: E1 hover and E2 level flight against eq. 4."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from maup_mj.validation.rows import Row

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
