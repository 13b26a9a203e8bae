"""The calibrated slot-energy surrogate: its physics, its fit, its files and its use by the
kinematic backend."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from maup_mj.controllers.governor import DEFAULT_GENTLE_DISTANCE_M
from maup_mj.controllers.hop_profile import rest_to_rest_profile

from maup_mj.energy import propulsion_power_w, slot_energy_j
from maup_mj.kinematic import KinematicBackend
from maup_mj.momentum_rotor import RotorPowerModel, level_flight_power_w
from maup_mj.params import PAPER_POWER, ZENG_POWER, MAUPConfig
from maup_mj.surrogate import (
    PROFILE_STEP_S,
    CalibratedSlotEnergy,
    calibration_path,
    energy_model_backend_kwargs,
    load_calibrated,
    mjcf_vehicle,
    quasi_steady_power_w,
    quasi_steady_slot_energy_j,
    read_calibrations,
    write_calibrations,
)
from maup_mj.surrogate_fit import FitCase, fit_calibration

SURROGATE = CalibratedSlotEnergy(
    power_set="paper",
    rotor_speed_mode="constant",
    max_accel_mps2=10.0,
    effective_accel_mps2=11.0,
    hop_offset_j=-10.0,
    excess_scale=0.8,
)


# ---------------------------------------------------------------------------------- physics


@pytest.mark.parametrize("power", [PAPER_POWER, ZENG_POWER], ids=["paper", "zeng"])
def test_quasi_steady_hover_is_p0_plus_pi(power) -> None:
    hover = float(quasi_steady_power_w(0.0, 0.0, power))
    assert hover == pytest.approx(power.hover_power_w, rel=1e-4)


def test_quasi_steady_level_flight_is_the_rotor_model_at_trim() -> None:
    speeds = np.array([2.5, 10.0, 20.0, 30.0])
    vehicle = mjcf_vehicle()
    model = RotorPowerModel.from_params(PAPER_POWER, hover_thrust_n=vehicle.weight_n / 4)
    trim = level_flight_power_w(speeds, model, PAPER_POWER, vehicle.weight_n)
    np.testing.assert_allclose(quasi_steady_power_w(speeds, 0.0, PAPER_POWER), trim, rtol=1e-9)
    # ... which is eq. 4 to well within 1 %.
    np.testing.assert_allclose(trim, propulsion_power_w(speeds, PAPER_POWER), rtol=1e-2)


def test_accelerating_costs_more_than_cruising() -> None:
    cruise = quasi_steady_power_w(5.0, 0.0, PAPER_POWER)
    assert quasi_steady_power_w(5.0, 10.0, PAPER_POWER) > cruise
    assert quasi_steady_power_w(5.0, -10.0, PAPER_POWER) < quasi_steady_power_w(
        5.0, 10.0, PAPER_POWER
    )


def _trapezoid(distance: float, speed: float, accel: float, t: np.ndarray) -> tuple:
    """Analytic rest-to-rest trapezoid (an oracle written independently of the governor):
    speed [m/s] and acceleration [m/s^2] at times ``t``, and the arrival time [s]."""
    peak = min(speed, np.sqrt(accel * distance))
    t1 = peak / accel
    t2 = t1 + (distance - peak * t1) / peak
    arrival = t2 + t1
    v = np.where(t < t1, accel * t, np.where(t < t2, peak, np.maximum(peak - accel * (t - t2), 0)))
    a = np.where(t < t1, accel, np.where(t < t2, 0.0, np.where(t < arrival, -accel, 0.0)))
    return v, a, arrival


@pytest.mark.parametrize("distance", [12.0, 40.0, 120.0])
def test_hop_profile_is_the_trapezoid_for_hops_past_the_gentle_length(distance: float) -> None:
    speed, accel = 20.0, 10.0
    v, a, arrival = rest_to_rest_profile(np.array([distance]), speed, accel, 16.0, PROFILE_STEP_S)
    _, _, expected = _trapezoid(distance, speed, accel, np.zeros(1))
    assert arrival[0] == pytest.approx(expected, abs=PROFILE_STEP_S)
    peak = min(speed, np.sqrt(accel * distance))
    assert v.max() == pytest.approx(peak, abs=accel * PROFILE_STEP_S)  # mid-step samples
    assert np.abs(a).max() <= accel * (1 + 1e-4)  # braking-curve entry tolerance
    assert v.sum() * PROFILE_STEP_S == pytest.approx(distance, rel=1e-5)


def test_short_hops_from_rest_are_gentle() -> None:
    """Below the gentle length every hop from rest takes 2 sqrt(d_gentle / a_max)."""
    _, _, arrival = rest_to_rest_profile(np.array([0.01, 1.0, 5.0]), 15.0, 10.0, 4.0, 0.004)
    expected = 2.0 * np.sqrt(DEFAULT_GENTLE_DISTANCE_M / 10.0)
    np.testing.assert_allclose(arrival, expected, atol=0.004)


@pytest.mark.parametrize("distance", [10.0, 40.0, 60.0])
def test_slot_energy_matches_a_fine_sum_along_the_trapezoid(distance: float) -> None:
    """The governor-stepped slot energy == a 0.1 ms Riemann sum along the analytic profile
    (up to the 4 ms quantisation of the corners)."""
    speed, accel, slot = 15.0, 10.0, 4.0
    flight, hover = quasi_steady_slot_energy_j(distance, speed, slot, accel, PAPER_POWER)
    dt = 1e-4
    times = (np.arange(round(slot / dt)) + 0.5) * dt
    v, a, arrival = _trapezoid(distance, speed, accel, times)
    riemann = quasi_steady_power_w(v, a, PAPER_POWER).sum() * dt
    assert float(flight + hover) == pytest.approx(riemann, rel=2e-3)
    hover_power = float(quasi_steady_power_w(0.0, 0.0, PAPER_POWER))
    assert float(hover) == pytest.approx(hover_power * max(slot - arrival, 0.0), abs=1.0)


def test_no_hop_is_pure_hover() -> None:
    flight, hover = quasi_steady_slot_energy_j(0.0, 20.0, 4.0, 10.0, PAPER_POWER)
    assert float(flight) == 0.0
    assert float(hover) == pytest.approx(4.0 * PAPER_POWER.hover_power_w, rel=1e-4)
    flight, hover = SURROGATE(np.zeros(3), 20.0, 4.0, PAPER_POWER)
    np.testing.assert_allclose(flight, 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------- the model


def test_call_interpolates_the_direct_evaluation() -> None:
    d = np.array([[0.0, 3.3, 17.77], [25.0, 39.99, 40.0]])
    flight, hover = SURROGATE(d, 20.0, 4.0, PAPER_POWER)
    direct_flight, direct_hover = SURROGATE.energy_j(d, 20.0, 4.0)
    assert flight.shape == d.shape
    # The governor's 4 ms steps make E(d) a fine staircase: 0.05 m interpolation is good to
    # a few 1e-4.
    np.testing.assert_allclose(flight + hover, direct_flight + direct_hover, rtol=5e-4)
    assert np.all(hover >= 0.0) and np.all(flight >= -1e-9)
    # Longer hops than the cached table extend it.
    far, _ = SURROGATE(np.array([75.0]), 20.0, 4.0, PAPER_POWER)
    assert float(far[0]) == pytest.approx(float(SURROGATE.energy_j(75.0, 20.0, 4.0)[0]), abs=0.05)


def test_calibration_terms_act_as_documented() -> None:
    base = replace(SURROGATE, hop_offset_j=0.0, excess_scale=1.0)
    d = np.array([10.0, 40.0])
    raw = sum(quasi_steady_slot_energy_j(d, 20.0, 4.0, 11.0, PAPER_POWER))
    np.testing.assert_allclose(sum(base.energy_j(d, 20.0, 4.0)), raw, rtol=1e-12)
    shifted = replace(base, hop_offset_j=25.0)
    np.testing.assert_allclose(sum(shifted.energy_j(d, 20.0, 4.0)), raw + 25.0, rtol=1e-12)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="fitted for the 'paper' power set"):
        SURROGATE(np.array([10.0]), 20.0, 4.0, ZENG_POWER)
    with pytest.raises(ValueError, match="distance_m"):
        SURROGATE(np.array([-1.0]), 20.0, 4.0, PAPER_POWER)
    with pytest.raises(ValueError, match="speed_mps"):
        SURROGATE(np.array([1.0]), 0.0, 4.0, PAPER_POWER)
    with pytest.raises(ValueError, match="power_set"):
        replace(SURROGATE, power_set="moon")
    with pytest.raises(ValueError, match="effective_accel_mps2"):
        replace(SURROGATE, effective_accel_mps2=-1.0)


def test_fit_recovers_known_coefficients() -> None:
    truth = replace(SURROGATE, effective_accel_mps2=12.5, hop_offset_j=-7.0, excess_scale=0.9)
    cases = [
        FitCase(d, v, float(sum(truth.energy_j(d, v, 4.0))))
        for v in (10.0, 15.0, 20.0, 25.0, 30.0)
        for d in (0.0, 10.0, 20.0, 30.0, 40.0)
    ]
    fit = fit_calibration(
        cases,
        power_set="paper",
        rotor_speed_mode="constant",
        max_accel_mps2=10.0,
        slot_s=4.0,
        heldout_speeds_mps=(15.0, 25.0),
        accel_factors=np.linspace(1.0, 1.5, 21),
    )
    assert fit.effective_accel_mps2 == pytest.approx(12.5)
    assert fit.hop_offset_j == pytest.approx(-7.0, abs=1e-6)
    assert fit.excess_scale == pytest.approx(0.9, rel=1e-9)
    assert fit.heldout_mape_pct < 1e-6
    assert fit.fit_speeds_mps == (10.0, 20.0, 30.0)
    assert fit.kinematic_heldout_mape_pct > 1.0


def test_fit_needs_hop_cases() -> None:
    with pytest.raises(ValueError, match="at least 3"):
        fit_calibration(
            [FitCase(0.0, 20.0, 989.0), FitCase(10.0, 20.0, 1050.0)],
            power_set="paper",
            rotor_speed_mode="constant",
            max_accel_mps2=10.0,
            slot_s=4.0,
        )


# ---------------------------------------------------------------------------------- files


def test_json_round_trip(tmp_path: Path) -> None:
    scored = replace(
        SURROGATE,
        fit_speeds_mps=(10.0, 30.0),
        heldout_speeds_mps=(20.0,),
        fit_mape_pct=0.3,
        heldout_mape_pct=0.4,
        kinematic_heldout_mape_pct=5.0,
        provenance={"command": "x"},
    )
    fits = [scored, replace(SURROGATE, max_accel_mps2=15.0)]
    path = tmp_path / "cal.json"
    write_calibrations(path, fits)
    loaded = read_calibrations(path)
    assert loaded[0] == scored
    assert loaded[0].provenance == {"command": "x"}
    # Undefined scores travel as null and come back as NaN.
    assert "NaN" not in path.read_text()
    assert np.isnan(loaded[1].heldout_mape_pct)
    assert replace(
        loaded[1], fit_mape_pct=0.0, heldout_mape_pct=0.0, kinematic_heldout_mape_pct=0.0
    ) == replace(fits[1], fit_mape_pct=0.0, heldout_mape_pct=0.0, kinematic_heldout_mape_pct=0.0)


def test_stale_or_malformed_files_raise(tmp_path: Path) -> None:
    path = tmp_path / "cal.json"
    write_calibrations(path, [SURROGATE])
    document = json.loads(path.read_text())
    document["vehicle_mass_kg"] *= 1.01
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match="rerun"):
        read_calibrations(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_calibrations(path)
    with pytest.raises(ValueError, match="no calibration file"):
        read_calibrations(tmp_path / "missing.json")
    document = {"format": 1, "vehicle_mass_kg": mjcf_vehicle().mass_kg}
    document["gravity_mps2"] = mjcf_vehicle().gravity_mps2
    document["fits"] = [{"power_set": "paper"}]
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match="missing fields"):
        read_calibrations(path)


@pytest.mark.parametrize("power_set", ["paper", "zeng"])
def test_packaged_calibration_beats_eq5_on_held_out_cases(power_set: str) -> None:
    fit = load_calibrated(power_set)
    assert fit.power_set == power_set
    assert fit.max_accel_mps2 == 10.0
    assert calibration_path(power_set).is_file()
    assert fit.heldout_speeds_mps and fit.provenance.get("command", "").startswith("maup-mj")
    assert fit.heldout_mape_pct < fit.kinematic_heldout_mape_pct
    with pytest.raises(ValueError, match="no calibration for a_max"):
        load_calibrated(power_set, max_accel_mps2=7.0)


def test_energy_model_names() -> None:
    assert energy_model_backend_kwargs("kinematic", "paper") == {}
    assert energy_model_backend_kwargs("paper", "zeng") == {}
    kwargs = energy_model_backend_kwargs("calibrated", "paper")
    assert isinstance(kwargs["slot_energy"], CalibratedSlotEnergy)
    with pytest.raises(ValueError, match="unknown energy model"):
        energy_model_backend_kwargs("magic", "paper")
    with pytest.raises(ValueError, match="power_set"):
        calibration_path("moon")


def test_kinematic_backend_charges_the_calibrated_energy() -> None:
    config = MAUPConfig()
    backend = KinematicBackend(config, 3, **energy_model_backend_kwargs("calibrated", "paper"))
    start = np.full((3, 2, 2), 200.0)
    backend.reset(start)
    step = np.array([0.0, 10.0, 40.0])
    target = start.copy()
    target[:, :, 0] += step[:, None]
    result = backend.fly_slot(target, np.ones((3, 2), dtype=bool))
    fit = load_calibrated("paper")
    expected = sum(fit.energy_j(step, config.scenario.speed_mps, config.scenario.slot_s))
    np.testing.assert_allclose(result.energy_j[:, 0], expected, atol=0.05)
    kinematic = sum(slot_energy_j(step, config.scenario.speed_mps, 4.0, PAPER_POWER))
    assert np.all(result.energy_j[1:, 0] > kinematic[1:])
