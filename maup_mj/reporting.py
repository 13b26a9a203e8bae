"""Tables, CSV files and figures for every generated report (one home, one NaN rule).

Used by ``validate-energy`` (``maup_mj.validation``), ``reproduce``, ``physics-report``,
the sweeps (``maup_mj.distributed``) and ``prune``. The rules, the same everywhere:

- **Missing values.** ``None`` and NaN are written as an empty CSV cell and as ``n/a`` in a
  Markdown table; reading a CSV gives NaN for an empty or unparsable cell and for a
  missing column.
- **Numbers.** CSV floats keep 6 significant digits (enough for every figure the reports
  quote, small enough to diff); a table that code reads back at full precision (a sweep's
  ``results.csv``, the ladder's tables) asks for ``exact_floats`` (the shortest text that
  reads back as the same float). Markdown cells are formatted by the caller with :func:`fmt`.
- **Files.** Every file is written to a temporary name and renamed (``maup_mj.atomic``), so
  an interrupted report never leaves a half-written table or image.
- **Figures.** Built on :class:`matplotlib.figure.Figure` directly, never through
  ``pyplot``'s global state, so no backend has to be chosen and importing this module has no
  side effect; saved at :data:`FIGURE_DPI`.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from maup_mj import atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGURE_DPI = 110
"""Resolution of every saved figure [dots per inch]."""
MISSING_CELL = "n/a"
"""How a Markdown table shows a missing value (``None`` or NaN)."""

Row = Mapping[str, Any]


# ------------------------------------------------------------------------------------ values
def is_missing(value: Any) -> bool:
    """True for ``None`` and for a float (or NumPy float) NaN."""
    if value is None:
        return True
    if isinstance(value, float | np.floating):
        return math.isnan(float(value))
    return False


def csv_cell(value: Any, *, exact_floats: bool = False) -> Any:
    """One CSV cell: '' when missing, floats to 6 significant digits, lists and dicts as JSON.

    Booleans, integers and strings are written as they are; with ``exact_floats`` a float is
    written as the shortest text that reads back as the same float.
    """
    if is_missing(value):
        return ""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, float | np.floating):
        return repr(float(value)) if exact_floats else f"{float(value):.6g}"
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, str):
        return value
    if isinstance(value, np.ndarray):
        return json.dumps(value.tolist())
    return json.dumps(value)


def to_float(text: str | None) -> float:
    """A CSV cell as a float: NaN for '', ``None`` or text that is not a number."""
    if text is None or text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return math.nan


def fmt(value: Any, digits: int = 1, *, thousands: bool = True) -> str:
    """A number for a Markdown cell: fixed ``digits``, optional thousands separators.

    Missing values (``None``, NaN) give :data:`MISSING_CELL`; text is returned unchanged.
    """
    if is_missing(value):
        return MISSING_CELL
    if isinstance(value, str):
        return value
    separator = "," if thousands else ""
    return f"{float(value):{separator}.{digits}f}"


# ------------------------------------------------------------------------------------ CSV
def csv_columns(rows: Iterable[Row]) -> list[str]:
    """Column names of ``rows`` in first-seen order (rows may have different keys)."""
    columns: list[str] = []
    seen: set[str] = set()
    for row in rows:
        for name in row:
            if name not in seen:
                seen.add(name)
                columns.append(name)
    return columns


def write_csv(
    path: str | Path,
    rows: Sequence[Row],
    columns: Sequence[str] | None = None,
    *,
    exact_floats: bool = False,
) -> Path:
    """Write ``rows`` to ``path`` atomically; a row without a column gets an empty cell.

    Args:
        path: Destination; its folder is created.
        rows: One mapping per row.
        columns: Column order; default: every key of ``rows`` in first-seen order. An empty
            ``rows`` with no ``columns`` writes an empty file.
        exact_floats: Write floats at full precision instead of 6 significant digits
            (:func:`csv_cell`).

    Returns:
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = list(columns) if columns is not None else csv_columns(rows)
    if not header:
        return atomic.write_text(path, "")
    cells = [
        {name: csv_cell(row.get(name), exact_floats=exact_floats) for name in header}
        for row in rows
    ]
    return atomic.write_csv(path, cells, header=header)


def read_csv_rows(path: str | Path) -> list[dict[str, float]]:
    """Rows of a numeric CSV as floats (NaN where empty or not a number); [] if absent."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        return [
            {name: to_float(value) for name, value in row.items()} for row in csv.DictReader(handle)
        ]


def read_csv_columns(path: str | Path, names: Sequence[str]) -> tuple[np.ndarray, ...] | None:
    """The named columns of a numeric CSV as float arrays; None if absent, empty or lacking one."""
    rows = read_csv_rows(path)
    if not rows or any(name not in rows[0] for name in names):
        return None
    return tuple(np.array([row[name] for row in rows], dtype=float) for name in names)


# ------------------------------------------------------------------------------------ Markdown
def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub Markdown table; a missing cell shows as :data:`MISSING_CELL`."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = (MISSING_CELL if is_missing(cell) else str(cell) for cell in row)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ figures
def new_figure(
    rows: int = 1, columns: int = 1, *, size_in: tuple[float, float] | None = None, **subplots: Any
) -> tuple[Figure, Any]:
    """A figure and its axes (one ``Axes`` or an array), laid out with constrained layout.

    Args:
        rows, columns: Grid of axes.
        size_in: Figure size [inch]; default 6.4 per column by 4.2 per row.
        **subplots: Passed to :meth:`Figure.subplots` (e.g. ``sharex=True``).
    """
    from matplotlib.figure import Figure

    width, height = size_in if size_in is not None else (6.4 * columns, 4.2 * rows)
    figure = Figure(figsize=(width, height), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=True, **subplots)
    return figure, axes


def save_figure(figure: Figure, path: str | Path, *, dpi: int = FIGURE_DPI) -> Path:
    """Save ``figure`` as PNG to ``path`` atomically (its folder is created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_with(path, lambda temporary: figure.savefig(temporary, dpi=dpi, format="png"))
    return path
