"""BEMT rotor model (maup_mj.bemt) and its independent checks (maup_mj.validation.rotor_checks)."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from maup_mj import bemt, induced_velocity, rotor_table
from maup_mj.params import SEA_LEVEL_AIR_DENSITY_KGPM3
from maup_mj.propeller import Propeller, load_propeller
from maup_mj.validation import rotor_checks

RHO = SEA_LEVEL_AIR_DENSITY_KGPM3
# Stated interpolation error of the default grid steps at the reference rotor speed (docs/rotor.md),
# in % of the hover thrust / torque.
TABLE_THRUST_ERROR_PCT = 2.0
TABLE_TORQUE_ERROR_PCT = 4.5


@pytest.fixture(scope="module")
def propeller() -> Propeller:
    return load_propeller()


@pytest.fixture(scope="module")
def hover(propeller: Propeller) -> bemt.HoverPoint:
    return bemt.hover_point(propeller, 5.0, RHO)


@pytest.fixture(scope="module")
def small_table(propeller: Propeller, hover: bemt.HoverPoint) -> rotor_table.RotorTable:
    """Default grid steps over |mu_z| <= 0.3 and mu_x <= 0.35 only, to keep the test fast."""
    step_x = (rotor_table.DEFAULT_MU_X_RANGE[1] - rotor_table.DEFAULT_MU_X_RANGE[0]) / (
        rotor_table.DEFAULT_N_MU_X - 1
    )
    return rotor_table.build_rotor_table(
        propeller,
        RHO,
        reference_omega_radps=hover.omega_radps,
        mu_z_range=(-0.3, 0.3),
        n_mu_z=61,
        mu_x_range=(0.0, 28 * step_x),
        n_mu_x=29,
    )


def test_geometry_is_the_published_16_inch_two_blade_propeller(propeller: Propeller) -> None:
    geo = propeller.geometry
    assert geo.n_blades == 2
    assert geo.radius_m == pytest.approx(8.0 * 0.0254)
    assert geo.hub_radius_m == pytest.approx(1.4 * 0.0254)
    # Constant 8 in geometric pitch: tan(twist) = P / (2 pi r) at mid-blade.
    r = 6.1183 * 0.0254
    pitch_in = 2.0 * math.pi * 6.1183 * math.tan(float(geo.twist_at(np.array([r]))[0]))
    assert pitch_in == pytest.approx(8.0, rel=0.03)


def test_polar_matches_its_fitted_reynolds_rows(propeller: Propeller) -> None:
    foil = propeller.airfoil
    cl, cd = foil.coefficients(np.radians([0.0, 5.0]), 6.0e4)
    assert cl[0] == pytest.approx(0.386, abs=0.02)  # XFLR5 Re 6e4: 0.3862 at 0 deg
    assert cl[1] == pytest.approx(0.944, abs=0.03)  # 0.9442 at 5 deg
    assert cd[1] == pytest.approx(0.0258, abs=0.003)
    cl_hi, cd_hi = foil.coefficients(np.radians([0.0]), 1.3e5)
    assert cl_hi[0] > cl[0] and cd_hi[0] < cd[0]  # less camber loss and drag at higher Re
    cl_90, cd_90 = foil.coefficients(np.radians([90.0]))
    assert abs(cl_90[0]) < 0.05 and cd_90[0] == pytest.approx(2.0, abs=0.05)


def test_hover_figure_of_merit_from_momentum(hover: bemt.HoverPoint, propeller) -> None:
    # The hover point is a solution: the blade-element solve at its rotor speed gives its
    # thrust (the fixed-point iteration converged) and torque.
    direct = bemt.solve_bemt(propeller, hover.omega_radps, 0.0, 0.0, RHO)
    assert float(direct.thrust_n) == pytest.approx(hover.thrust_n, rel=1e-8)
    assert float(direct.torque_nm) == pytest.approx(hover.torque_nm, rel=1e-8)
    # Consistency checks, true by construction (hover_point computes power_w and
    # figure_of_merit with these very formulas): P = Q Omega, FoM = T^1.5 / sqrt(2 rho A) / P.
    ideal_power = hover.thrust_n**1.5 / math.sqrt(2.0 * RHO * math.pi * propeller.radius_m**2)
    assert hover.power_w == pytest.approx(hover.torque_nm * hover.omega_radps)
    assert ideal_power / hover.power_w == pytest.approx(hover.figure_of_merit)
    assert 0.5 < hover.figure_of_merit < 0.8
    # docs/paper-model.md, docs/rotor.md: 0.738, i.e. 1.36x the ideal power, at 5 N (W / 4).
    assert hover.thrust_n == 5.0
    assert hover.figure_of_merit == pytest.approx(0.738, abs=5e-4)
    assert 1.0 / hover.figure_of_merit == pytest.approx(1.36, abs=5e-3)
    assert 2000.0 < hover.rpm < 3000.0


def test_thrust_rises_with_omega_and_falls_with_climb(propeller, hover) -> None:
    omega = hover.omega_radps * np.array([0.5, 0.8, 1.0, 1.3, 1.6])
    thrust = bemt.solve_bemt(propeller, omega, 0.0, 0.0, RHO).thrust_n
    assert np.all(np.diff(thrust) > 0.0)
    climb = np.array([0.0, 2.0, 4.0, 8.0, 12.0])
    loads = bemt.solve_bemt(propeller, hover.omega_radps, climb, 0.0, RHO)
    assert np.all(np.diff(loads.thrust_n) < 0.0)


def test_h_force_opposes_edgewise_motion(propeller, hover) -> None:
    v_par = np.array([0.0, 5.0, 10.0, 20.0, 35.0])
    loads = bemt.solve_bemt(propeller, hover.omega_radps, 0.0, v_par, RHO)
    assert loads.h_force_n[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(loads.h_force_n[1:] > 0.0)
    assert np.all(np.diff(loads.h_force_n) > 0.0)


def test_vortex_ring_band_gives_finite_smooth_loads(propeller, hover) -> None:
    v_h = math.sqrt(hover.thrust_n / (2.0 * RHO * propeller.geometry.disc_area_m2))
    descent = -np.linspace(0.0, 3.0 * v_h, 61)
    loads = bemt.solve_bemt(propeller, hover.omega_radps, descent, 0.0, RHO)
    assert np.all(np.isfinite(loads.thrust_n)) and np.all(np.isfinite(loads.torque_nm))
    assert np.all(loads.thrust_n > 0.5 * hover.thrust_n)
    assert np.all(loads.thrust_n < 1.5 * hover.thrust_n)
    # No jumps larger than 5 % of hover thrust between 0.05 v_h steps.
    assert np.max(np.abs(np.diff(loads.thrust_n))) < 0.05 * hover.thrust_n


def test_induced_velocity_law_is_continuous() -> None:
    xs = np.linspace(-4.0, 2.0, 2001)
    f = np.array([induced_velocity.axial_induced_ratio(x) for x in xs])
    assert induced_velocity.axial_induced_ratio(0.0) == pytest.approx(1.0)
    assert np.max(np.abs(np.diff(f))) < 0.02
    ys = np.linspace(0.0, 4.0, 801)
    for x in (-3.0, -1.5, -0.5, 0.5):
        g = np.array([induced_velocity.induced_velocity_ratio(x, y) for y in ys])
        assert np.all(np.isfinite(g)) and np.max(np.abs(np.diff(g))) < 0.05


def test_table_equals_direct_solve(propeller, hover, small_table) -> None:
    rng = np.random.default_rng(1)
    n = 120
    tip_speed = hover.omega_radps * propeller.radius_m
    v_perp = rng.uniform(-12.0, 12.0, n)
    v_par = rng.uniform(0.0, small_table.mu_x[-1] * tip_speed, n)
    direct = bemt.solve_bemt(propeller, hover.omega_radps, v_perp, v_par, RHO)
    table = np.array(
        [
            small_table.loads(hover.omega_radps, a, b, RHO)
            for a, b in zip(v_perp, v_par, strict=True)
        ]
    )
    err_t = 100.0 * np.abs(table[:, 0] - direct.thrust_n) / hover.thrust_n
    err_q = 100.0 * np.abs(table[:, 1] - direct.torque_nm) / hover.torque_nm
    assert np.max(err_t) < TABLE_THRUST_ERROR_PCT
    assert np.max(err_q) < TABLE_TORQUE_ERROR_PCT
    # Consistency check, true by construction: RotorTable.loads is a one-line wrapper of the
    # compiled lookup (the lookup itself is checked against the direct solve above, through it).
    numba_out = bemt.rotor_loads_from_table(
        *small_table.arrays(), hover.omega_radps, v_perp[0], v_par[0], RHO, propeller.radius_m
    )
    assert numba_out == pytest.approx(tuple(table[0]), rel=1e-12)


def test_table_hover_point_and_density_scaling(small_table, hover) -> None:
    t, q, h = small_table.loads(hover.omega_radps, 0.0, 0.0, RHO)
    assert t == pytest.approx(hover.thrust_n, rel=1e-6)
    assert q == pytest.approx(hover.torque_nm, rel=1e-6)
    assert h == pytest.approx(0.0, abs=1e-12)
    t_half, _, _ = small_table.loads(hover.omega_radps, 0.0, 0.0, 0.5 * RHO)
    assert t_half == pytest.approx(0.5 * t)


def test_lookup_clamps_sanely(small_table, hover) -> None:
    omega = hover.omega_radps
    edge = small_table.loads(omega, small_table.mu_z[-1] * omega * small_table.radius_m, 0.0)
    beyond = small_table.loads(
        omega, 5.0 * small_table.mu_z[-1] * omega * small_table.radius_m, 0.0
    )
    assert beyond == pytest.approx(edge)
    assert small_table.loads(0.0, 3.0, 4.0) == (0.0, 0.0, 0.0)
    assert small_table.loads(-10.0, 3.0, 4.0) == (0.0, 0.0, 0.0)
    assert small_table.loads(float("nan"), 3.0, 4.0) == (0.0, 0.0, 0.0)
    slow = small_table.loads(1e-2, 10.0, 30.0)
    assert all(math.isfinite(v) and abs(v) < 1e-3 for v in slow)
    # Negative edgewise input is read as its magnitude.
    assert small_table.loads(omega, 1.0, -5.0) == pytest.approx(small_table.loads(omega, 1.0, 5.0))


def test_measured_coefficient_check_within_tolerance() -> None:
    checks, points = rotor_checks.measured_coefficient_check()
    assert len(points) == 48
    assert {c["kind"] for c in checks} == {"independent evidence"}
    by_name = {c["name"]: c for c in checks}
    vehicle = [c for name, c in by_name.items() if "vehicle range" in name]
    assert len(vehicle) == 2
    for check in vehicle:
        assert check["max_error_pct"] <= check["tolerance_pct"], check
    for check in checks:
        assert math.isfinite(check["max_error_pct"])


def test_dynbem_check_outside_vortex_ring() -> None:
    pytest.importorskip("dynbem")
    checks, points = rotor_checks.dynbem_check()
    assert {p["regime"] for p in points} == {"axial", "vortex ring", "edgewise"}
    by_name = {c["name"]: c for c in checks}
    # Like-for-like code check: same swirl convention as dynbem's QuasiStaticBEM.
    matched = [c for name, c in by_name.items() if "dynbem's swirl convention" in name]
    assert len(matched) == 2
    for check in matched:
        assert check["max_error_pct"] <= check["tolerance_pct"], check
    pitt_peters_thrust = by_name[
        "dynbem thrust: axial flow outside VRS vs Pitt-Peters (no tip loss)"
    ]
    assert pitt_peters_thrust["max_error_pct"] <= pitt_peters_thrust["tolerance_pct"]
    vrs = [c for c in checks if "vortex-ring band" in c["name"]]
    assert len(vrs) == 2 and all(math.isinf(c["tolerance_pct"]) for c in vrs)


def test_lookup_is_callable_from_compiled_code(small_table, hover) -> None:
    import numba

    @numba.njit(cache=False)
    def four_rotor_thrust(ct, cq, ch, z0, dz, x0, dx, omega, v_perp, v_par, rho, radius):
        total = 0.0
        for k in range(4):
            t, _, _ = bemt.rotor_loads_from_table(
                ct, cq, ch, z0, dz, x0, dx, omega[k], v_perp[k], v_par[k], rho, radius
            )
            total += t
        return total

    omega = np.full(4, hover.omega_radps)
    zeros = np.zeros(4)
    total = four_rotor_thrust(*small_table.arrays(), omega, zeros, zeros, RHO, small_table.radius_m)
    assert total == pytest.approx(4.0 * hover.thrust_n, rel=1e-6)


def test_table_and_check_literals_are_the_vehicles_hover_point() -> None:
    """The rotor table's reference thrust is the vehicle's hover thrust W / 4, and the UIUC
    check's hover speed (its in-range selection) is the propeller's hover speed, rounded:
    literals kept so that the table and the check's point selection stay fixed, tied to
    the vehicle here (a consistency check)."""
    from maup_mj.vehicle import load_quadrotor_model, read_vehicle

    vehicle = read_vehicle(load_quadrotor_model())
    assert rotor_table.DEFAULT_REFERENCE_THRUST_N == pytest.approx(vehicle.hover_thrust_n, rel=1e-6)
    hover = bemt.hover_point(load_propeller(), vehicle.hover_thrust_n, RHO)
    hover_rpm = hover.omega_radps * 60.0 / (2.0 * math.pi)
    default_rpm = (
        inspect.signature(rotor_checks.measured_coefficient_check).parameters["hover_rpm"].default
    )
    assert default_rpm == pytest.approx(hover_rpm, rel=2e-3)


@pytest.mark.parametrize(
    ("v_perp_mps", "v_par_mps"), [(0.0, 0.0), (-2.0, 5.0), (1.0, 20.0), (0.0, 30.0)]
)
def test_speed_command_is_a_newton_step_on_the_table(v_perp_mps: float, v_par_mps: float) -> None:
    """bemt_step.speed_for_thrust: the current speed for the current thrust; within a
    Newton step's second-order error of the table's inverse for nearby commands; never
    negative, even for a command near zero."""
    from maup_mj.bemt_step import speed_for_thrust
    from maup_mj.propulsion import Propulsion

    propulsion = Propulsion.default(SEA_LEVEL_AIR_DENSITY_KGPM3, 5.0)
    table, grid = propulsion.table, propulsion.grid()
    floor = 0.25 * grid.hover_ct * grid.air_density * math.pi * grid.radius**4
    omega = 1.1 * propulsion.hover_speed_radps
    thrust, _, _ = table.loads(omega, v_perp_mps, v_par_mps)

    def command(thrust_command_n: float) -> float:
        return speed_for_thrust(
            table.arrays(), grid, thrust_command_n, omega, thrust, v_perp_mps, v_par_mps, floor
        )

    assert command(thrust) == omega
    for ratio in (0.9, 0.98, 1.02, 1.1):
        reached, _, _ = table.loads(command(ratio * thrust), v_perp_mps, v_par_mps)
        miss = abs(reached / (ratio * thrust) - 1.0)
        assert miss < (ratio - 1.0) ** 2, ratio  # second order in the step
    assert 0.0 < command(1e-6 * thrust) < omega
    assert command(0.0) == 0.0
