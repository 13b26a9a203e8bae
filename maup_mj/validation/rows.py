"""The rows of the energy-validation tables and how to pick rows by their column values.

A row is one dict per case, slot or sample, keys with units, ready for CSV.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Row = dict[str, float | int | str]


def matching_rows(rows: Sequence[Row], **match: float | str) -> list[Row]:
    """The rows whose columns equal ``match`` (numbers compared with :func:`math.isclose`)."""
    return [
        row
        for row in rows
        if all(
            math.isclose(float(row[k]), float(v)) if isinstance(v, int | float) else row[k] == v
            for k, v in match.items()
        )
    ]


def first_row(rows: Sequence[Row], **match: float | str) -> Row | None:
    """The first of :func:`matching_rows`, or None if no row matches."""
    found = matching_rows(rows, **match)
    return found[0] if found else None
