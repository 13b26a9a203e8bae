"""The one reporting module: missing values, CSV round trips, tables and figures."""

from __future__ import annotations

import math

import imageio
import numpy as np

from maup_mj import reporting


def test_missing_values_are_empty_csv_cells_and_n_a_in_tables(tmp_path):
    path = reporting.write_csv(
        tmp_path / "t.csv", [{"a": 1.0, "b": math.nan}, {"a": None, "c": "x"}]
    )
    assert path.read_text().splitlines() == ["a,b,c", "1,,", ",,x"]
    rows = reporting.read_csv_rows(path)
    assert rows[0]["a"] == 1.0 and math.isnan(rows[0]["b"]) and math.isnan(rows[1]["c"])
    table = reporting.markdown_table(["a", "b"], [[reporting.fmt(2.25, 1), math.nan]])
    assert table.splitlines()[-1] == "| 2.2 | n/a |"
    assert reporting.fmt(None) == reporting.MISSING_CELL
    assert reporting.fmt(12345.678, 1) == "12,345.7"


def test_csv_cells_keep_six_significant_digits_and_encode_lists():
    assert reporting.csv_cell(np.float32(0.1234567891)) == "0.123457"
    assert reporting.csv_cell(np.int64(7)) == 7
    assert reporting.csv_cell(True) is True
    assert reporting.csv_cell([1, 2]) == "[1, 2]"


def test_columns_keep_first_seen_order_and_explicit_columns_win(tmp_path):
    rows = [{"b": 1, "a": 2}, {"c": 3}]
    assert reporting.csv_columns(rows) == ["b", "a", "c"]
    path = reporting.write_csv(tmp_path / "x.csv", rows, columns=["c", "a"])
    assert path.read_text().splitlines() == ["c,a", ",2", "3,"]
    assert reporting.read_csv_columns(path, ["c", "a"])[0].tolist()[1] == 3.0
    assert reporting.read_csv_columns(path, ["missing"]) is None
    assert reporting.read_csv_rows(tmp_path / "absent.csv") == []


def test_figures_are_saved_atomically_as_png(tmp_path):
    figure, axes = reporting.new_figure(1, 2)
    axes[0].plot([0, 1], [1, 0])
    path = reporting.save_figure(figure, tmp_path / "sub" / "f.png")
    image = imageio.v3.imread(path)
    assert image.shape[:2] == (
        round(4.2 * reporting.FIGURE_DPI),
        round(12.8 * reporting.FIGURE_DPI),
    )
    assert image.std() > 0  # something was drawn
    assert sorted(p.name for p in path.parent.iterdir()) == ["f.png"]


def test_exact_floats_read_back_as_the_same_float(tmp_path):
    value = 1.0 / 3.0
    assert reporting.csv_cell(value) == "0.333333"
    assert float(reporting.csv_cell(value, exact_floats=True)) == value
    path = reporting.write_csv(tmp_path / "e.csv", [{"x": value, "y": math.nan}], exact_floats=True)
    assert path.read_text().splitlines() == ["x,y", f"{value!r},"]
