"""Per-rotor momentum-theory power (maup_mj.momentum_rotor) against eq. 4 and its own invariants."""

from __future__ import annotations

import numpy as np
import pytest
from oracles import numpy_rotor_power as oracle

from maup_mj.energy import propulsion_power_w
from maup_mj.momentum_rotor import (
    RotorPowerModel,
    VortexRingBoundary,
    level_flight_power_w,
    level_flight_trim,
)
from maup_mj.params import PAPER_POWER, ZENG_POWER, PowerParams, power_params
from maup_mj.rotor_power import RotorPowerBuffers

WEIGHT_N = 20.0
SETS = [PAPER_POWER, ZENG_POWER]
SET_IDS = ["paper", "zeng"]


def _model(power: PowerParams, mode: str = "constant", steps: int = 8) -> RotorPowerModel:
    return RotorPowerModel.from_params(
        power, hover_thrust_n=WEIGHT_N / 4, rotor_speed_mode=mode, newton_steps=steps
    )


def _rotors(value: float | np.ndarray) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float)[..., None], (*np.shape(value), 4))


@pytest.mark.parametrize("power", SETS, ids=SET_IDS)
@pytest.mark.parametrize("mode", ["constant", "fixed-pitch"])
def test_hover_power_is_p0_plus_pi(power: PowerParams, mode: str) -> None:
    model = _model(power, mode)
    terms = model.evaluate(_rotors(WEIGHT_N / 4), _rotors(0.0), _rotors(0.0))
    assert terms.shaft_w == pytest.approx(power.hover_power_w, rel=5e-3)
    # Tighter than the 0.5 % asked for: Table I rounds Pi to 88.63 W.
    assert terms.induced_w.sum() == pytest.approx(power.induced_power_w, rel=1e-4)
    assert terms.profile_w.sum() == pytest.approx(power.blade_profile_power_w, rel=1e-12)
    assert terms.axial_w.sum() == 0.0
    # In hover the induced velocity is v0 of Table I.
    np.testing.assert_allclose(
        terms.induced_velocity_mps, power.mean_induced_velocity_mps, rtol=1e-3
    )


@pytest.mark.parametrize("power", SETS, ids=SET_IDS)
def test_level_flight_reproduces_eq4(power: PowerParams) -> None:
    """Constant rotor speed: the per-rotor model is eq. 4 within 0.5 % up to 25 m/s.

    At 30 m/s the paper set differs by 0.54 %: eq. 4 takes the advance ratio as V / U_tip,
    the per-rotor model the edgewise component V cos(tilt) (tilt 22.6 deg at 30 m/s). With
    V_par = V the difference falls below 0.3 % (next test).
    """
    speeds = np.arange(0.0, 30.5, 1.0)
    model = _model(power)
    ratio = level_flight_power_w(speeds, model, power, WEIGHT_N) / propulsion_power_w(speeds, power)
    low = speeds <= 25.0
    np.testing.assert_array_less(np.abs(ratio[low] - 1.0), 5e-3)
    np.testing.assert_array_less(np.abs(ratio[~low] - 1.0), 6e-3)


@pytest.mark.parametrize("power", SETS, ids=SET_IDS)
def test_high_speed_difference_is_the_edgewise_component(power: PowerParams) -> None:
    speeds = np.arange(0.0, 30.5, 1.0)
    trim = level_flight_trim(speeds, power, WEIGHT_N)
    model = _model(power)
    small_tilt = model.evaluate(
        _rotors(trim.rotor_thrust_n), _rotors(trim.v_perp_mps), _rotors(speeds)
    )
    ratio = small_tilt.shaft_w / propulsion_power_w(speeds, power)
    np.testing.assert_array_less(np.abs(ratio - 1.0), 3e-3)


@pytest.mark.parametrize("power", SETS, ids=SET_IDS)
def test_axial_power_is_parasite_power(power: PowerParams) -> None:
    speeds = np.array([5.0, 10.0, 20.0, 30.0])
    trim = level_flight_trim(speeds, power, WEIGHT_N)
    terms = _model(power).evaluate(
        _rotors(trim.rotor_thrust_n), _rotors(trim.v_perp_mps), _rotors(trim.v_par_mps)
    )
    parasite = 0.5 * power.air_density_kgpm3 * power.flat_plate_area_m2 * speeds**3
    np.testing.assert_allclose(terms.axial_w.sum(axis=-1), parasite, rtol=1e-12)


def test_design_table_values() -> None:
    """docs/paper-model.md table: P(V) of eq. 4, reproduced by the per-rotor model."""
    speeds = np.array([0.0, 10.0, 15.0, 20.0, 25.0, 30.0])
    table = {
        "paper": [247.39, 206.58, 221.15, 263.78, 338.13, 449.98],
        "zeng": [168.49, 126.03, 138.55, 178.30, 248.96, 356.29],
    }
    for power in SETS:
        per_rotor = level_flight_power_w(speeds, _model(power), power, WEIGHT_N)
        np.testing.assert_allclose(per_rotor, table[power.name], rtol=6e-3)


def test_trim_geometry() -> None:
    trim = level_flight_trim(np.array([0.0, 20.0]), PAPER_POWER, WEIGHT_N)
    assert trim.tilt_rad[0] == 0.0
    assert trim.thrust_n[0] == WEIGHT_N
    drag = 0.5 * 1.225 * PAPER_POWER.flat_plate_area_m2 * 400.0
    assert trim.drag_n[1] == pytest.approx(drag)
    assert np.tan(trim.tilt_rad[1]) == pytest.approx(drag / WEIGHT_N)
    assert np.hypot(trim.v_perp_mps[1], trim.v_par_mps[1]) == pytest.approx(20.0)


def test_glauert_relation_is_solved() -> None:
    model = _model(PAPER_POWER)
    thrust, v_perp, v_par = np.meshgrid(
        np.linspace(0.5, 12.5, 13), np.linspace(-15, 15, 31), np.linspace(0, 30, 16)
    )
    lam = model.induced_velocity_mps(thrust, v_perp, v_par)
    vh = model.hover_induced_velocity_mps(thrust)
    residual = lam * np.hypot(v_par, v_perp + lam) - vh**2
    # Outside the band around the vortex-ring region, where f has a (near) double root.
    regular = (v_par > 1.5 * vh) | (v_perp >= 0.0) | (-v_perp > 3.0 * vh)
    np.testing.assert_allclose(residual[regular] / vh[regular] ** 2, 0.0, atol=1e-9)
    assert np.all(lam >= 0.0)


def test_warm_start_matches_cold_solve() -> None:
    rng = np.random.default_rng(3)
    thrust = rng.uniform(1.0, 12.0, (50, 4))
    v_perp = rng.uniform(-3.0, 8.0, (50, 4))
    v_par = rng.uniform(5.0, 25.0, (50, 4))
    cold = _model(PAPER_POWER, steps=50).induced_velocity_mps(thrust, v_perp, v_par)
    warm = _model(PAPER_POWER, steps=2).induced_velocity_mps(
        thrust, v_perp, v_par, guess_mps=cold * 1.01
    )
    np.testing.assert_allclose(warm, cold, rtol=1e-7)


def test_zero_thrust_costs_only_profile_power() -> None:
    for mode, expected in (
        ("constant", PAPER_POWER.blade_profile_power_w / 4),
        ("fixed-pitch", 0.0),
    ):
        terms = _model(PAPER_POWER, mode).evaluate(_rotors(0.0), _rotors(3.0), _rotors(10.0))
        assert np.all(terms.induced_w == 0.0)
        assert np.all(terms.axial_w == 0.0)
        np.testing.assert_allclose(
            terms.profile_w, expected * (1 + 3 * 100 / 120**2) ** (mode == "constant")
        )


def test_fixed_pitch_profile_scales_with_rotor_speed_cubed() -> None:
    model = _model(PAPER_POWER, "fixed-pitch")
    hover = model.evaluate(_rotors(5.0), _rotors(0.0), _rotors(0.0)).profile_w
    double = model.evaluate(_rotors(20.0), _rotors(0.0), _rotors(0.0)).profile_w
    # T = 4 T_h means Omega = 2 Omega_h.
    np.testing.assert_allclose(double, 8.0 * hover)


def test_negative_rotor_power_is_clamped() -> None:
    """Braking with the disc tilted back: air flows up through the disc, no regeneration."""
    model = _model(ZENG_POWER)
    thrust = np.array([[2.0, 2.0, 8.0, 8.0]])
    v_perp = np.array([[-20.0, -20.0, 0.0, 0.0]])
    v_par = np.array([[5.0, 5.0, 0.0, 0.0]])
    terms = model.evaluate(thrust, v_perp, v_par)
    assert np.all(terms.rotor_w[0, :2] < 0.0)
    assert terms.shaft_w[0] == pytest.approx(terms.rotor_w[0, 2:].sum())
    assert terms.unclamped_w[0] < terms.shaft_w[0]


def test_vortex_ring_flag() -> None:
    model = _model(PAPER_POWER)
    vh = float(model.hover_induced_velocity_mps(5.0))
    cases = {
        "hover": (0.0, 0.0, False),
        "slow descent": (-0.1 * vh, 0.0, False),
        "vortex ring": (-1.0 * vh, 0.2 * vh, True),
        "windmill": (-3.0 * vh, 0.0, False),
        "fast forward descent": (-1.0 * vh, 3.0 * vh, False),
        "climb": (1.0 * vh, 0.0, False),
    }
    for name, (v_perp, v_par, expected) in cases.items():
        flag = model.evaluate(_rotors(5.0), _rotors(v_perp), _rotors(v_par)).vortex_ring
        assert np.all(flag == expected), name


def test_bad_inputs_raise() -> None:
    model = _model(PAPER_POWER)
    good = np.full((2, 4), 5.0)
    with pytest.raises(ValueError, match="thrust_n must be >= 0"):
        model.evaluate(-good, good, good)
    with pytest.raises(ValueError, match="v_par_mps must be >= 0"):
        model.evaluate(good, good, -good)
    with pytest.raises(ValueError, match="finite"):
        model.evaluate(good, np.full((2, 4), np.nan), good)
    with pytest.raises(ValueError, match="share one shape"):
        model.evaluate(good, good[:1], good)
    with pytest.raises(ValueError, match="4 rotors"):
        model.evaluate(good[:, :3], good[:, :3], good[:, :3])
    with pytest.raises(ValueError, match="rotor_speed_mode"):
        _model(PAPER_POWER, "variable")
    with pytest.raises(ValueError, match="newton_steps"):
        _model(PAPER_POWER, steps=0)
    with pytest.raises(ValueError, match="hover_thrust_n"):
        RotorPowerModel.from_params(PAPER_POWER, hover_thrust_n=0.0)
    with pytest.raises(ValueError, match="speed_mps"):
        level_flight_trim(-1.0, PAPER_POWER, WEIGHT_N)
    with pytest.raises(ValueError, match="min_descent_ratio"):
        VortexRingBoundary(min_descent_ratio=3.0)


# ------------------------------------------------- the compiled kernel against the NumPy oracle


def assert_close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-9, err_msg=what)


def rotor_inputs(rng: np.random.Generator, n: int, thrust_max: float) -> tuple[np.ndarray, ...]:
    """Thrust, V_perp, V_par covering hover, climb, forward flight, braking and steep descent."""
    thrust = rng.uniform(0.0, thrust_max, (n, 4))
    thrust[rng.random((n, 4)) < 0.05] = 0.0
    v_perp = rng.uniform(-15.0, 15.0, (n, 4))
    v_par = rng.uniform(0.0, 30.0, (n, 4))
    slow = rng.random((n, 4)) < 0.3  # near-axial flight, descent included (vortex ring)
    v_par[slow] *= 0.05
    v_perp[slow] = rng.uniform(-10.0, 2.0, int(slow.sum()))
    v_par[rng.random((n, 4)) < 0.05] = 0.0
    return thrust, v_perp, v_par


@pytest.mark.parametrize("mode", ["constant", "fixed-pitch"])
@pytest.mark.parametrize("n", [1, 7, 64])
def test_kernel_matches_the_numpy_oracle(mode: str, n: int) -> None:
    model = RotorPowerModel.from_params(
        power_params("zeng" if mode == "constant" else "paper"),
        hover_thrust_n=WEIGHT_N / 4,
        rotor_speed_mode=mode,
        newton_steps=8 if mode == "constant" else 12,
        vortex_ring_boundary=None if mode == "constant" else VortexRingBoundary(0.1, 1.8, 0.8),
    )
    compiled = RotorPowerBuffers(model, n)
    rng = np.random.default_rng(n + 100)
    dt_s = 0.004
    energy = np.zeros(n)
    unclamped_energy = np.zeros(n)
    vortex_time = np.zeros(n)
    previous_lambda = None
    for step in range(6):
        thrust, v_perp, v_par = rotor_inputs(rng, n, 2.5 * WEIGHT_N / 4)
        warm = step % 2 == 1
        exp = oracle.evaluate(
            model, thrust, v_perp, v_par, induced_guess_mps=previous_lambda if warm else None
        )
        compiled.evaluate(thrust, v_perp, v_par, warm_start=warm, dt_s=dt_s)
        assert_close(compiled.induced_w, exp.induced_w, "induced")
        assert_close(compiled.axial_w, exp.axial_w, "axial")
        assert_close(compiled.profile_w, exp.profile_w, "profile")
        assert_close(compiled.induced_velocity_mps, exp.induced_velocity_mps, "lambda")
        np.testing.assert_array_equal(compiled.vortex_ring, exp.vortex_ring)
        assert_close(compiled.shaft_w, exp.shaft_w, "shaft")
        assert_close(compiled.unclamped_w, exp.unclamped_w, "unclamped")
        energy += exp.shaft_w * dt_s
        unclamped_energy += exp.unclamped_w * dt_s
        vortex_time += exp.vortex_ring.any(axis=1) * dt_s
        previous_lambda = exp.induced_velocity_mps

        # The one-shot API (RotorPowerModel.evaluate) runs the same kernel.
        cold = exp if not warm else oracle.evaluate(model, thrust, v_perp, v_par)
        once = model.evaluate(thrust, v_perp, v_par)
        for name in ("induced_w", "axial_w", "profile_w", "induced_velocity_mps"):
            assert_close(getattr(once, name), getattr(cold, name), name)
        np.testing.assert_array_equal(once.vortex_ring, cold.vortex_ring)
        lam = model.induced_velocity_mps(thrust, v_perp, v_par)
        assert_close(lam, oracle.induced_velocity_mps(model, thrust, v_perp, v_par), "solve")
    assert_close(compiled.energy_j, energy, "energy")
    assert_close(compiled.unclamped_energy_j, unclamped_energy, "unclamped energy")
    assert_close(compiled.vortex_ring_time_s, vortex_time, "vortex-ring time")
    if n >= 7:
        assert vortex_time.any() and (compiled.shaft_w > compiled.unclamped_w - 1e-12).all()
    compiled.reset_energy(np.arange(n) % 2 == 0)
    assert np.all(compiled.energy_j[::2] == 0.0) and np.all(compiled.energy_j[1::2] > 0.0)


def test_buffers_hover_equals_p0_plus_pi() -> None:
    """Hover with the 'paper' set's own weight: sum of rotor power is P0 + Pi (docs/paper-model.md)."""
    power = power_params("paper")
    model = RotorPowerModel.from_params(power, hover_thrust_n=power.weight_n / 4)
    compiled = RotorPowerBuffers(model, 1)
    zeros = np.zeros((1, 4))
    compiled.evaluate(np.full((1, 4), power.weight_n / 4), zeros, zeros)
    expected = power.blade_profile_power_w + power.induced_power_w
    assert compiled.shaft_w[0] == pytest.approx(expected, rel=2e-3)


def test_buffers_reject_bad_shapes() -> None:
    model = RotorPowerModel.from_params(power_params("paper"), hover_thrust_n=WEIGHT_N / 4)
    compiled = RotorPowerBuffers(model, 2)
    with pytest.raises(ValueError, match="share the shape"):
        compiled.evaluate(np.ones((2, 4)), np.ones((2, 3)), np.ones((2, 4)))
    with pytest.raises(ValueError, match="per-rotor outputs"):
        compiled.evaluate(np.ones((3, 4)), np.ones((3, 4)), np.ones((3, 4)))
    with pytest.raises(ValueError, match="n_vehicles"):
        RotorPowerBuffers(model, 0)
