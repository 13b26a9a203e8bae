"""The energy validation: the continuous-flight driver, the experiments and
``maup-mj validate-energy --quick`` (files written, pipeline checks, traceable numbers)."""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.params import MAUPConfig
from maup_mj.surrogate import calibration_path, read_calibrations
from maup_mj.validation import add_validate_energy_command
from maup_mj.validation.experiments import (
    ValidationSettings,
    fly_hop_slots,
    run_sensitivity,
)
from maup_mj.validation.flight import ContinuousFlight
from maup_mj.validation.pipeline import pipeline_checks

ONE_UAV = MAUPConfig().with_scenario(n_uavs=1)

EXPECTED_FILES = (
    "README.md",
    "calibrated_energy.json",
    "checks.csv",
    "e1_hover.csv",
    "e1_hover.png",
    "e1_summary.csv",
    "e2_level_flight.csv",
    "e2_level_flight.png",
    "e3_cases.csv",
    "e3_decomposition.png",
    "e3_ratio.png",
    "e3_slots.csv",
    "e3_trace.csv",
    "e3_trace.png",
    "e4_continuous.csv",
    "e4_continuous.png",
    "e5_cases.csv",
    "e5_sensitivity.png",
    "e5_slots.csv",
    "settings.csv",
    "summary.csv",
    "surrogate.png",
    "surrogate_cases.csv",
    "surrogate_scores.csv",
)


def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


# ------------------------------------------------------------------------- flight driver


def test_rest_to_rest_hop_costs_what_the_backend_charges() -> None:
    """The legacy driver (its own trapezoid reference and loop, momentum rotor) and the
    backend's slot loop (governor reference) agree on a rest-to-rest hop: the governor
    reproduces the trapezoid from rest, so only the acceleration preview at the first corner
    and the arrival step differ."""
    start = np.array([[[100.0, 0.0]], [[100.0, 10.0]]])
    backend = MujocoBackend(ONE_UAV, 2, rotor_model="momentum-constant-speed")
    backend.reset(start)
    target = start.copy()
    target[:, 0, 0] += [40.0, 10.0]
    slot = backend.fly_slot(target, np.ones((2, 1), dtype=bool))

    flight = ContinuousFlight(ONE_UAV, 2)
    start3 = np.column_stack([start.reshape(2, 2), [50.0, 50.0]])
    flight.reset(start3)
    goal = start3.copy()
    goal[:, 0] += [40.0, 10.0]
    flight.plan(start3, goal, 20.0, 10.0)
    trace = flight.fly(4.0)
    np.testing.assert_allclose(trace.energy_j(0.0, 4.0), slot.energy_j[:, 0], rtol=0.03)
    np.testing.assert_allclose(
        trace.induced_w.sum(axis=0) * trace.control_period_s,
        slot.extras["energy_induced_j"][:, 0],
        rtol=0.02,
    )
    np.testing.assert_allclose(trace.position_m[-1], slot.position_m[:, 0], atol=0.2)


def test_trace_integral_splits_cleanly() -> None:
    flight = ContinuousFlight(ONE_UAV, 1)
    flight.reset(np.array([[0.0, 0.0, 50.0]]))
    flight.plan(np.array([[0.0, 0.0, 50.0]]), np.array([[500.0, 0.0, 50.0]]), 15.0, 5.0)
    trace = flight.fly(2.0)
    whole = trace.energy_j(0.0, 2.0)
    parts = trace.energy_j(0.0, 0.7331) + trace.energy_j(0.7331, 1.3) + trace.energy_j(1.3, 2.0)
    np.testing.assert_allclose(parts, whole, rtol=1e-12)
    assert float(trace.energy_j(0.5, 0.5)[0]) == 0.0


def test_driver_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n_drones"):
        ContinuousFlight(ONE_UAV, 0)
    with pytest.raises(ValueError, match="integer multiple"):
        ContinuousFlight(ONE_UAV, 1, control_hz=300.0)
    flight = ContinuousFlight(ONE_UAV, 1)
    with pytest.raises(ValueError, match="reset"):
        flight.fly(1.0)
    flight.reset(np.array([[0.0, 0.0, 50.0]]))
    with pytest.raises(ValueError, match="multiple of the control period"):
        flight.fly(0.001)


# ------------------------------------------------------------------------------ experiments


def test_hops_shuttle_between_two_waypoints() -> None:
    settings = ValidationSettings(slots=2, warmup_slots=1)
    rows = fly_hop_slots(settings, 20.0, 10.0, (0.0, 20.0), 2)
    assert len(rows) == 4
    hover = [r for r in rows if r["distance_m"] == 0.0]
    hop = [r for r in rows if r["distance_m"] == 20.0]
    for row in hover:
        assert row["energy_j"] == pytest.approx(4.0 * settings.power.hover_power_w, rel=1e-4)
    for row in hop:
        assert row["distance_flown_m"] == pytest.approx(20.0, abs=0.5)
        assert row["waypoint_reached"] == 1
        assert row["energy_j"] > row["kinematic_j"]
        # eq. 4 on the measured speed lies between hover-only and the measurement.
        assert row["eq4_on_measured_profile_j"] < row["energy_j"]


def test_bad_settings_raise() -> None:
    with pytest.raises(ValueError, match="moon"):
        ValidationSettings(power_set="moon")
    with pytest.raises(ValueError, match="rotor_speed_mode"):
        ValidationSettings(rotor_speed_mode="variable")
    with pytest.raises(ValueError, match="hover_s"):
        ValidationSettings(hover_s=2.5)
    with pytest.raises(ValueError, match="slots"):
        ValidationSettings(slots=0)


def test_unknown_sensitivity_variant_raises() -> None:
    settings = replace(ValidationSettings.quick_check(), sensitivity_names=("baseline", "nope"))
    with pytest.raises(ValueError, match="nope"):
        run_sensitivity(settings)


# ------------------------------------------------------------------------- the command


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("energy-validation")
    parser = argparse.ArgumentParser(prog="maup-mj")
    add_validate_energy_command(parser.add_subparsers())
    packaged = calibration_path("paper")
    before = packaged.read_bytes() if packaged.is_file() else None
    args = parser.parse_args(["validate-energy", "--quick", "--no-progress", "--out", str(out)])
    code = args.func(args)
    after = packaged.read_bytes() if packaged.is_file() else None
    assert before == after, "--quick must not rewrite the packaged calibration"
    return out, code


def test_quick_run_writes_every_file(quick_run: tuple[Path, int]) -> None:
    out, code = quick_run
    assert code == 0
    for name in EXPECTED_FILES:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    readme = (out / "README.md").read_text()
    for heading in ("## E1", "## E2", "## E3", "## E4", "## E5", "## Calibrated"):
        assert heading in readme
    assert "--quick" in readme


def test_quick_run_passes_the_pipeline_checks(quick_run: tuple[Path, int]) -> None:
    out, _ = quick_run
    hover = _read(out / "e1_summary.csv")[0]
    assert abs(float(hover["error_pct"])) < 0.5
    assert float(hover["measured_power_w"]) == pytest.approx(
        float(hover["model_power_w"]), rel=5e-3
    )
    level = _read(out / "e2_level_flight.csv")
    assert {float(r["speed_mps"]) for r in level} == {0.0, 15.0, 30.0}
    assert max(abs(float(r["error_pct"])) for r in level) < 1.0
    checks = _read(out / "checks.csv")
    assert [c["check"] for c in checks] == ["e1_hover", "e2_level_flight"]
    assert all(c["passed"] == "1" for c in checks)


def test_summary_numbers_trace_back_to_the_csvs(quick_run: tuple[Path, int]) -> None:
    out, _ = quick_run
    summary = {row["key"]: row for row in _read(out / "summary.csv")}
    cases = _read(out / "e3_cases.csv")
    traced = 0
    for key, row in summary.items():
        if not key.startswith("e3_ratio_"):
            continue
        source = row["source"].split()
        assert source[0] == "e3_cases.csv"
        match = dict(item.split("=") for item in source[1:])
        found = [
            c for c in cases if all(math.isclose(float(c[k]), float(v)) for k, v in match.items())
        ]
        assert len(found) == 1
        assert float(found[0]["ratio"]) == pytest.approx(float(row["value"]), rel=1e-5)
        traced += 1
    assert traced >= 4
    hover = _read(out / "e1_summary.csv")[0]
    assert float(summary["e1_figure_of_merit"]["value"]) == pytest.approx(
        float(hover["figure_of_merit"]), rel=1e-5
    )
    readme = (out / "README.md").read_text()
    ratio = float(summary["e3_ratio_a10_v20_d40"]["value"])
    assert f"costs {ratio:.3f}x the kinematic estimate" in readme


def test_quick_run_coefficients_are_loadable(quick_run: tuple[Path, int]) -> None:
    out, _ = quick_run
    fits = read_calibrations(out / "calibrated_energy.json")
    assert [f.max_accel_mps2 for f in fits] == [10.0]
    assert fits[0].provenance["quick"] is True
    document = json.loads((out / "calibrated_energy.json").read_text())
    assert document["power_set"] == "paper"


def test_pipeline_checks_can_fail() -> None:
    """The checks are real: a 1 % hover error fails E1, a 2 % level-flight error fails E2."""
    level = [{"error_pct": 0.1, "error_vs_trim_model_pct": 2.0}, {"error_pct": -0.6}]
    checks = pipeline_checks({"error_pct": -1.0}, level[:1], "constant")
    assert [c.passed for c in checks] == [False, True]
    checks = pipeline_checks({"error_pct": 0.0}, [{"error_pct": -2.0}], "constant")
    assert [c.passed for c in checks] == [True, False]
    # Fixed-pitch rotors are checked against the rotor model at trim, not eq. 4.
    checks = pipeline_checks({"error_pct": 0.0}, level[:1], "fixed-pitch")
    assert checks[1].value == 2.0 and not checks[1].passed
