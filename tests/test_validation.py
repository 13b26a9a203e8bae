"""The energy validation: the per-control-period flight trace of the backend's slot loop, the
experiments and ``maup-mj validate-energy --quick`` (files written, pipeline checks, traceable
numbers)."""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_drawn_figure

from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.params import MAUPConfig
from maup_mj.surrogate import calibration_path, read_calibrations
from maup_mj.validation import add_validate_energy_command
from maup_mj.validation.checks import pipeline_checks
from maup_mj.validation.flight import FlightTrace, TraceRecorder
from maup_mj.validation.hops import fly_hop_slots, run_sensitivity
from maup_mj.validation.ladder import START_XY_M, flight_backend, fly_offsets, level_flight_offsets
from maup_mj.validation.settings import ValidationSettings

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


# ---------------------------------------------------------------------- the flight trace


@pytest.fixture(scope="module", params=["bemt", "momentum-constant-speed"])
def two_hop_slots(request: pytest.FixtureRequest) -> tuple[MujocoBackend, FlightTrace, list]:
    """Two slots traced on the backend: rest-to-rest hops of 40 m and 10 m (two worlds), then
    back by 20 m and on by 30 m, with their slot results."""
    backend = MujocoBackend(ONE_UAV, 2, rotor_model=request.param)
    recorder = TraceRecorder(backend)
    start = np.array([[[100.0, 0.0]], [[100.0, 10.0]]])
    backend.reset(start)
    first = start.copy()
    first[:, 0, 0] += [40.0, 10.0]
    second = first.copy()
    second[:, 0, 0] += [-20.0, 30.0]
    active = np.ones((2, 1), dtype=bool)
    results = [recorder.fly_slot(first, active), recorder.fly_slot(second, active)]
    return backend, recorder.trace(), results


def test_trace_has_one_sample_per_control_period(two_hop_slots) -> None:
    backend, trace, _ = two_hop_slots
    tau = ONE_UAV.scenario.slot_s
    periods = round(tau / backend.control_period_s)
    assert periods == 1000  # 4 s at 250 Hz
    assert trace.time_s.shape == (2 * periods,)
    assert trace.power_w.shape == (2 * periods, 2)
    assert trace.position_m.shape == (2 * periods, 2, 3)
    np.testing.assert_allclose(
        trace.time_s, backend.control_period_s * np.arange(1, 2 * periods + 1), atol=1e-9
    )


def test_trace_energy_is_each_slots_energy(two_hop_slots) -> None:
    """Integrating the traced power over each slot gives what the backend charged that slot,
    term by term (so no sample is lost or counted twice, also across the slot boundary)."""
    _, trace, results = two_hop_slots
    tau = ONE_UAV.scenario.slot_s
    for k, slot in enumerate(results):
        begin, end = k * tau, (k + 1) * tau
        np.testing.assert_allclose(trace.energy_j(begin, end), slot.energy_j[:, 0], rtol=1e-9)
        for series, key in (
            (trace.shaft_w, "energy_shaft_j"),
            (trace.axial_w, "energy_axial_j"),
            (trace.induced_w, "energy_induced_j"),
            (trace.profile_w, "energy_profile_j"),
        ):
            np.testing.assert_allclose(
                trace.integral(series, begin, end), slot.extras[key][:, 0], rtol=1e-9, atol=1e-9
            )
        end_sample = round(end / trace.control_period_s) - 1
        np.testing.assert_array_equal(trace.position_m[end_sample], slot.position_m[:, 0])
    assert np.all(trace.power_w >= 0.0)


def test_trace_rotor_quantities_follow_the_rotor_model(two_hop_slots) -> None:
    backend, trace, _ = two_hop_slots
    hover = backend.vehicle.weight_n
    if backend.bemt:
        # Motor and ESC losses: the battery pays more than the shaft (except while a rotor
        # brakes: the ESC does not regenerate, the electrical power is then 0 W); the thrust
        # is not measured.
        assert np.all(trace.power_w[0] > trace.shaft_w[0])
        end = trace.time_s[-1]
        assert np.all(trace.energy_j(0.0, end) > trace.integral(trace.shaft_w, 0.0, end))
        assert np.all(np.isnan(trace.thrust_n))
        with pytest.raises(ValueError, match="bemt"):
            backend.rotor_thrusts_n()
    else:
        np.testing.assert_array_equal(trace.power_w, trace.shaft_w)
        # Shaft power = sum over rotors of max(induced + profile + axial, 0): equal to the
        # sum of the terms while no rotor's power would be negative (hover), above it when
        # one would (braking).
        unclamped = trace.induced_w + trace.profile_w + trace.axial_w
        np.testing.assert_allclose(trace.power_w[0], unclamped[0], rtol=1e-9)
        assert np.all(trace.power_w >= unclamped - 1e-9)
        assert np.any(trace.power_w > unclamped + 1.0)
        # Hover at the start: thrust = weight; tilted flight needs more.
        assert trace.thrust_n[0] == pytest.approx([hover, hover], rel=2e-3)
        assert trace.thrust_n.max() > 1.1 * hover
    # Level in the first period (from hover); accelerating at up to 10 m/s^2 tilts it.
    assert np.all(trace.tilt_rad[0] < math.radians(1.0))
    assert np.all(trace.tilt_rad.max(axis=0) > math.radians(20.0))


def test_trace_integral_splits_cleanly(two_hop_slots) -> None:
    _, trace, _ = two_hop_slots
    whole = trace.energy_j(0.0, 2.0)
    parts = trace.energy_j(0.0, 0.7331) + trace.energy_j(0.7331, 1.3) + trace.energy_j(1.3, 2.0)
    np.testing.assert_allclose(parts, whole, rtol=1e-12)
    assert float(trace.energy_j(0.5, 0.5)[0]) == 0.0


@pytest.mark.parametrize("rotor_model", ["bemt", "momentum-constant-speed"])
def test_steady_level_flight_holds_its_speed(rotor_model: str) -> None:
    """Four through-mode slots at 10 m/s from rest: in the last two the speed stays within
    0.02 m/s (0.2 %) of 10 m/s, the altitude within 1 cm, and the leg keeps its schedule."""
    speed, slots = 10.0, 4
    backend = flight_backend(speed, "through", rotor_model=rotor_model)
    tau = backend.config.scenario.slot_s
    recorder = TraceRecorder(backend)
    fly_offsets(
        backend, level_flight_offsets(speed, tau, backend.max_accel_mps2, slots), recorder.fly_slot
    )
    trace = recorder.trace()
    steady = trace.window(2 * tau, slots * tau)
    velocity = trace.velocity_mps[steady, 0]
    np.testing.assert_allclose(velocity[:, 0], speed, atol=0.02)
    np.testing.assert_allclose(velocity[:, 1:], 0.0, atol=0.01)
    altitude = backend.config.scenario.altitude_m
    np.testing.assert_allclose(trace.position_m[steady, 0, 2], altitude, atol=0.01)
    ramp_s = speed / backend.max_accel_mps2
    scheduled = START_XY_M[0] + speed * (slots * tau - 0.5 * ramp_s)
    assert trace.position_m[-1, 0, 0] == pytest.approx(scheduled, abs=0.5)
    assert float(trace.power_w[steady, 0].std()) < 0.01 * float(trace.power_w[steady, 0].mean())


def test_recorder_and_side_by_side_reject_what_they_cannot_trace() -> None:
    with pytest.raises(ValueError, match="MujocoBackend"):
        TraceRecorder(object())
    backend = MujocoBackend(ONE_UAV.with_scenario(slot_s=0.04), 1)
    recorder = TraceRecorder(backend)
    with pytest.raises(ValueError, match="no slot"):
        recorder.trace()
    start = backend.reset(np.full((1, 1, 2), 100.0))[..., :2]
    recorder.fly_slot(start, np.ones((1, 1), dtype=bool))
    once = recorder.trace()
    assert once.time_s.size == 10
    recorder.fly_slot(start, np.ones((1, 1), dtype=bool))
    assert FlightTrace.side_by_side([once, once]).power_w.shape == (10, 2)
    with pytest.raises(ValueError, match="sample times"):
        FlightTrace.side_by_side([once, recorder.trace()])
    with pytest.raises(ValueError, match="at least one"):
        FlightTrace.side_by_side([])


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


def test_threads_option_caps_the_physics_threads_of_the_whole_command(monkeypatch) -> None:
    from maup_mj.mujoco_arguments import PHYSICS_THREADS_VARIABLE, default_threads
    from maup_mj.validation import command

    monkeypatch.delenv(PHYSICS_THREADS_VARIABLE, raising=False)
    seen: list[int] = []
    monkeypatch.setattr(command, "_validate_energy", lambda args: seen.append(default_threads()))
    parser = argparse.ArgumentParser(prog="maup-mj")
    add_validate_energy_command(parser.add_subparsers())
    args = parser.parse_args(["validate-energy", "--quick", "--threads", "1"])
    command.run_validate_energy(args)
    assert seen == [1] and PHYSICS_THREADS_VARIABLE not in os.environ
    with pytest.raises(SystemExit):  # the parser refuses it, before anything runs
        parser.parse_args(["validate-energy", "--threads", "0"])
    assert seen == [1]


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
    readme = (out / "README.md").read_text()
    for heading in ("## E1", "## E2", "## E3", "## E4", "## E5", "## Calibrated"):
        assert heading in readme
    assert "--quick" in readme


def test_quick_run_figures_are_drawn_at_their_size(quick_run: tuple[Path, int]) -> None:
    """Each figure decodes to its size [inch] x FIGURE_DPI pixels and is not blank."""
    out, _ = quick_run
    accels = {float(row["max_accel_mps2"]) for row in _read(out / "e3_cases.csv")}
    fitted = {float(row["max_accel_mps2"]) for row in _read(out / "surrogate_cases.csv")}
    sizes_in = {
        "e1_hover.png": (6.0, 3.0),
        "e2_level_flight.png": (12.0, 3.6),
        "e3_ratio.png": (5.5 * len(accels), 3.8),  # one panel per a_max
        "e3_decomposition.png": (7.0, 4.0),
        "e3_trace.png": (11.0, 3.6),
        "e4_continuous.png": (7.0, 4.0),
        "e5_sensitivity.png": (9.0, 3.8),
        "surrogate.png": (5.0 * len(fitted), 4.0),  # one panel per a_max
        "ladder_level_flight.png": (11.0, 4.0),
    }
    assert set(sizes_in) == {path.name for path in out.glob("*.png")}  # every figure written
    for name, size_in in sizes_in.items():
        assert_drawn_figure(out / name, size_in)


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
