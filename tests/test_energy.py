"""The paper's closed-form energy model against the reference numbers of docs/paper-model.md."""

import numpy as np
import pytest

from maup_mj.comms import link_distance_m, received_power_w, shannon_rate_bps, sinr
from maup_mj.energy import (
    crossover_speed_mps,
    energy_lower_bound_j,
    episode_energy_j,
    propulsion_power_w,
    slot_energy_j,
)
from maup_mj.params import PAPER_POWER, ZENG_POWER, CommParams, ScenarioParams

SPEEDS = [0, 10, 15, 20, 25, 30]
PAPER_TABLE = [247.39, 206.58, 221.15, 263.78, 338.13, 449.98]
ZENG_TABLE = [168.49, 126.03, 138.55, 178.30, 248.96, 356.29]


@pytest.mark.parametrize(("power", "table"), [(PAPER_POWER, PAPER_TABLE), (ZENG_POWER, ZENG_TABLE)])
def test_propulsion_power_matches_reference_table(power, table):
    np.testing.assert_allclose(propulsion_power_w(np.array(SPEEDS, float), power), table, atol=0.01)


def test_crossover_speed_paper_set():
    assert crossover_speed_mps(PAPER_POWER) == pytest.approx(18.45, abs=0.005)
    v = crossover_speed_mps(PAPER_POWER)
    assert propulsion_power_w(v, PAPER_POWER) == pytest.approx(PAPER_POWER.hover_power_w, abs=1e-6)


def test_slot_energy_splits_flight_and_hover():
    flight, hover = slot_energy_j(np.array([0.0, 40.0]), 20.0, 4.0, PAPER_POWER)
    np.testing.assert_allclose(flight, [0.0, 263.77 * 2.0], atol=0.02)
    np.testing.assert_allclose(hover, [247.39 * 4.0, 247.39 * 2.0], atol=0.02)


def test_flight_time_capped_at_slot():
    flight, hover = slot_energy_j(40.0, 5.0, 4.0, PAPER_POWER)
    assert hover == pytest.approx(0.0)
    assert flight == pytest.approx(propulsion_power_w(5.0, PAPER_POWER) * 4.0)


def test_episode_energy_sums_slots():
    d = np.array([[0.0, 10.0, 40.0]])
    flight, hover = slot_energy_j(d, 20.0, 4.0, PAPER_POWER)
    assert episode_energy_j(d, 20.0, 4.0, PAPER_POWER)[0] == pytest.approx((flight + hover).sum())


def test_negative_distance_or_speed_rejected():
    with pytest.raises(ValueError, match="distance_m"):
        slot_energy_j(-1.0, 20.0, 4.0, PAPER_POWER)
    with pytest.raises(ValueError, match="speed_mps"):
        propulsion_power_w(-3.0, PAPER_POWER)


@pytest.mark.parametrize(
    ("speed", "bound"), [(20.0, 197_912.0), (15.0, 183_915.0), (10.0, 165_262.0)]
)
def test_lower_bound_per_uav(speed, bound):
    scenario = ScenarioParams(speed_mps=speed)
    assert energy_lower_bound_j(scenario, PAPER_POWER) == pytest.approx(bound, abs=1.5)


def test_received_power_free_space():
    comm = CommParams()
    d = link_distance_m(np.array([[200.0, 200.0]]), 50.0, (200.0, 200.0))
    assert d[0] == pytest.approx(50.0)
    expected = 0.1 * (comm.wavelength_m / (4 * np.pi * 50.0)) ** 2
    assert received_power_w(d, comm)[0] == pytest.approx(expected)


def test_sinr_counts_other_transmitting_uavs_as_interference():
    comm = CommParams()
    p = np.array([[1e-9, 1e-9]])
    both = sinr(p, np.array([[True, True]]), comm)
    alone = sinr(p, np.array([[True, False]]), comm)
    assert both[0, 0] == pytest.approx(1e-9 / (1e-9 + comm.noise_power_w))
    assert alone[0, 0] == pytest.approx(1e-9 / comm.noise_power_w)
    assert alone[0, 1] == 0.0
    assert shannon_rate_bps(np.array([1.0]), comm)[0] == pytest.approx(1e6)
