"""Motor + ESC + battery model of maup_mj.motor: steady state, stability, energy, validation."""

from __future__ import annotations

import dataclasses
import json
import math

import numba
import numpy as np
import pytest

from maup_mj.motor import (
    DEFAULT_MOTOR_FILE,
    RPM_PER_RADPS,
    MotorConstants,
    MotorParams,
    load_bench_test,
    load_motor_params,
    motor_step,
    motor_step_at_voltage,
    pack_motor_params,
    speed_droop,
    steady_state,
    steady_state_at_voltage,
    unsaturated_motor_step,
)
from maup_mj.params import CONTROL_HZ

DT = 0.002  # the 500 Hz physics step
HOVER_OMEGA = 500.0  # [rad/s]
HOVER_TORQUE = 0.10  # [N m]
SHIPPED_INERTIA = load_motor_params().rotor_inertia_kgm2  # [kg m^2], the data file's J


@pytest.fixture(scope="module")
def params() -> MotorParams:
    return load_motor_params()


@pytest.fixture(scope="module")
def packed(params: MotorParams) -> MotorConstants:
    return params.packed()


def quadratic_load(omega: float, torque_at_hover: float = HOVER_TORQUE) -> float:
    """Fixed-pitch propeller torque Q = C_Q Omega^2 through the hover point."""
    return torque_at_hover * (omega / HOVER_OMEGA) ** 2


def run(
    packed: MotorConstants,
    omega0: float,
    command: float,
    seconds: float,
    dt: float = DT,
    load=quadratic_load,
) -> np.ndarray:
    """Rows (omega, current, duty, battery current, power) after each step."""
    rows = []
    omega = omega0
    for _ in range(round(seconds / dt)):
        out = motor_step(omega, command, load(omega), dt, packed)
        omega = out[0]
        rows.append(out)
    return np.array(rows)


def test_constants_have_sources_and_derived_values(params: MotorParams) -> None:
    numeric = [f.name for f in dataclasses.fields(MotorParams) if f.name not in ("name", "sources")]
    for name in numeric:
        assert params.sources.get(name), f"no source for {name}"
    assert params.torque_constant_nm_per_a == pytest.approx(60.0 / (2.0 * math.pi * 400.0))
    assert params.battery_voltage_v == pytest.approx(22.2)
    assert params.speed_gain_a_per_radps == pytest.approx(
        params.rotor_inertia_kgm2
        / (params.torque_constant_nm_per_a * params.speed_loop_time_constant_s)
    )


def test_inertia_matches_its_stated_derivation(params: MotorParams) -> None:
    """J = the vehicle propeller's published spin inertia + half the motor mass as a ring."""
    from maup_mj.propeller import DEFAULT_PROPELLER_FILE

    inputs = json.loads(DEFAULT_MOTOR_FILE.read_text())["inertia_inputs"]
    value = {key: entry["value"] for key, entry in inputs.items()}
    propeller = json.loads(DEFAULT_PROPELLER_FILE.read_text())["spin_inertia_kgm2"]
    bell = 0.5 * value["motor_mass_bare_kg"] * value["motor_outer_radius_m"] ** 2
    assert params.rotor_inertia_kgm2 == pytest.approx(propeller + bell, rel=0.005)


def test_kernel_constants_are_the_parameters(params: MotorParams, packed) -> None:
    assert packed.torque_constant == params.torque_constant_nm_per_a
    assert packed.inertia == params.rotor_inertia_kgm2
    assert packed.bus_voltage == params.battery_voltage_v
    assert packed.speed_gain == params.speed_gain_a_per_radps
    assert packed.regenerative is params.regenerative
    assert pack_motor_params(params) == packed


@pytest.mark.parametrize(
    ("command", "torque_at_hover"),
    [(500.0, 0.10), (300.0, 0.10), (650.0, 0.15), (450.0, 0.0)],
)
def test_step_converges_to_steady_state(
    packed: MotorConstants, command: float, torque_at_hover: float
) -> None:
    def load(omega: float) -> float:
        return quadratic_load(omega, torque_at_hover)

    last = run(packed, 0.0, command, 1.5, load=load)[-1]
    omega, current, duty, battery_current, power = last
    ss_current, ss_voltage, ss_duty, ss_power, _ = steady_state(omega, load(omega), packed)
    assert current == pytest.approx(ss_current, rel=1e-6, abs=1e-9)
    assert duty == pytest.approx(ss_duty, rel=1e-6)
    assert ss_voltage == pytest.approx(duty * packed.bus_voltage, rel=1e-6)
    assert power == pytest.approx(ss_power, rel=1e-6, abs=1e-9)
    assert battery_current * packed.bus_voltage == pytest.approx(power, rel=1e-12)
    # The proportional loop settles short of the command by the documented droop.
    assert command - omega == pytest.approx(speed_droop(load(omega), packed), rel=1e-6, abs=1e-9)


def test_zero_load_speed_follows_kv_voltage_and_duty(params: MotorParams) -> None:
    packed = params.packed()
    kt, resistance, no_load = (
        params.torque_constant_nm_per_a,
        params.winding_resistance_ohm,
        params.no_load_current_a,
    )
    volts = params.battery_voltage_v

    def no_load_torque(_omega: float) -> float:
        return 0.0

    # Full duty: Omega -> (V - I0 R) / K_e, i.e. Kv V minus the I0 R drop.
    omega, current, duty, _, _ = run(packed, 0.0, 5000.0, 2.0, load=no_load_torque)[-1]
    assert duty == pytest.approx(1.0)
    assert current == pytest.approx(no_load)
    assert omega == pytest.approx((volts - no_load * resistance) / kt, rel=1e-9)
    kv_radps_per_v = params.kv_rpm_per_v / RPM_PER_RADPS
    assert omega == pytest.approx(kv_radps_per_v * volts, rel=0.005)

    # Partial duty: Omega = Kv (d V - I0 R).
    omega, _, duty, _, _ = run(packed, 0.0, 400.0, 2.0, load=no_load_torque)[-1]
    assert omega == pytest.approx(kv_radps_per_v * (duty * volts - no_load * resistance), rel=1e-9)


@pytest.mark.parametrize("regenerative", [False, True])
def test_electrical_power_exceeds_shaft_power_everywhere(
    params: MotorParams, regenerative: bool
) -> None:
    packed = dataclasses.replace(params, regenerative=regenerative).packed()
    kt, no_load = params.torque_constant_nm_per_a, params.no_load_current_a
    checked = 0
    for omega in np.linspace(0.0, 950.0, 20):
        for command in np.linspace(0.0, 950.0, 20):
            for torque in (-0.2, 0.0, 0.05, 0.15, 0.3, 0.6):
                new_omega, current, _, _, power = motor_step(omega, command, torque, DT, packed)
                shaft = kt * (current - no_load * min(1.0, new_omega)) * new_omega
                assert power >= shaft - 1e-9
                checked += 1
    assert checked == 2400
    for omega in np.linspace(50.0, 900.0, 18):
        for torque in np.linspace(0.01, 0.6, 12):
            efficiency = steady_state(omega, torque, packed)[4]
            assert 0.0 < efficiency < 1.0


def braking_run(params: MotorParams, regenerative: bool) -> tuple[np.ndarray, float, float]:
    """Decelerate from 800 to 200 rad/s with no load: rows, energy drawn, kinetic energy lost."""
    packed = dataclasses.replace(params, regenerative=regenerative).packed()

    def no_load_torque(_omega: float) -> float:
        return 0.0

    rows = run(packed, 800.0, 200.0, 0.6, load=no_load_torque)
    drawn = float(np.sum(rows[:, 4]) * DT)
    kinetic = 0.5 * params.rotor_inertia_kgm2 * (800.0**2 - rows[-1, 0] ** 2)
    return rows, drawn, kinetic


def test_no_energy_returned_without_regeneration_flag(params: MotorParams) -> None:
    rows, drawn, _ = braking_run(params, regenerative=False)
    assert np.any(rows[:, 1] < -1.0)  # the ESC does brake actively
    assert np.all(rows[:, 3] >= 0.0)  # battery current never negative
    assert np.all(rows[:, 4] >= 0.0)
    assert drawn > 0.0
    assert rows[-1, 0] == pytest.approx(200.0, abs=1.0)


def test_regeneration_returns_less_than_the_kinetic_energy(params: MotorParams) -> None:
    rows, drawn, kinetic = braking_run(params, regenerative=True)
    assert np.any(rows[:, 3] < 0.0)
    assert drawn < 0.0  # net energy flows back to the battery
    assert -drawn < kinetic  # but never more than the rotor gave up


def test_freewheeling_esc_never_drives_negative_current(params: MotorParams) -> None:
    packed = dataclasses.replace(params, active_braking=False).packed()
    rows = run(packed, 800.0, 0.0, 6.0)
    assert np.all(rows[:, 1] >= 0.0)
    assert np.all(np.diff(rows[:, 0]) <= 1e-12)  # coasts down under the propeller torque
    assert rows[-1, 0] < 50.0


@pytest.mark.parametrize("dt", [1e-4, DT, 0.01, 0.05])
# The 15x5 carbon propeller's estimate (docs/motor.md: extremes and middle) and the shipped J.
@pytest.mark.parametrize("inertia", [1.27e-4, 2.55e-4, 4.08e-4, SHIPPED_INERTIA])
def test_speed_steps_are_monotone_without_overshoot(
    params: MotorParams, dt: float, inertia: float
) -> None:
    packed = dataclasses.replace(params, rotor_inertia_kgm2=inertia).packed()
    up = run(packed, 400.0, 600.0, 0.5, dt=dt)[:, 0]
    final_up = up[-1]
    assert np.all(np.diff(up) >= -1e-9)
    assert up.max() <= final_up + 1e-9
    down = run(packed, 600.0, 400.0, 0.5, dt=dt)[:, 0]
    assert np.all(np.diff(down) <= 1e-9)
    assert down.min() >= down[-1] - 1e-9
    assert np.all(np.isfinite(up)) and np.all(np.isfinite(down))


def time_to_settle(omega: np.ndarray, start: float, tolerance: float, dt: float = DT) -> float:
    """Time [s] after which |omega - final| stays below tolerance x |final - start|."""
    error = np.abs(omega - omega[-1])
    outside = np.nonzero(error > tolerance * abs(omega[-1] - start))[0]
    return (outside[-1] + 2) * dt if outside.size else dt


def test_small_step_settles_within_five_time_constants(params: MotorParams) -> None:
    # 10 rad/s asks ~27 A: below the 30 A limit, so the linear loop (tau_s = 5 ms) acts.
    packed = params.packed()
    omega = run(packed, 500.0, 510.0, 0.3)[:, 0]
    assert omega.max() <= omega[-1] + 1e-9
    assert time_to_settle(omega, 500.0, 0.02) <= 5 * params.speed_loop_time_constant_s + 2 * DT


def test_large_step_is_current_limited_and_settles_in_tens_of_ms(params: MotorParams) -> None:
    packed = params.packed()
    rows = run(packed, 400.0, 500.0, 0.3)
    assert rows[0, 1] == pytest.approx(params.max_current_a)
    assert rows[:, 0].max() <= rows[-1, 0] + 1e-9
    assert time_to_settle(rows[:, 0], 400.0, 0.01) <= 0.08


def test_documented_gain_droop_and_time_constant(params: MotorParams, packed) -> None:
    """K_p, the hover droop and the mechanical time constant quoted in docs/motor.md."""
    assert packed.speed_gain == pytest.approx(3.53, abs=0.005)
    assert speed_droop(HOVER_TORQUE, packed) == pytest.approx(1.19, abs=0.005)
    assert params.mechanical_time_constant_s == pytest.approx(0.050, abs=0.0005)


def test_documented_droop_at_the_vehicles_hover(packed) -> None:
    """docs/motor.md: 1.23 rad/s (0.48 %) at the bemt vehicle's hover, 259 rad/s, 0.104 N m."""
    from maup_mj.params import PAPER_POWER
    from maup_mj.propulsion import Propulsion

    propulsion = Propulsion.default(PAPER_POWER.air_density_kgpm3, PAPER_POWER.weight_n / 4)
    omega = propulsion.hover_speed_radps
    _, torque, _ = propulsion.table.loads(omega, 0.0, 0.0, PAPER_POWER.air_density_kgpm3)
    assert (round(omega), round(torque, 3)) == (259, 0.104)
    droop = speed_droop(torque, packed)
    assert (round(droop, 2), round(100 * droop / omega, 2)) == (1.23, 0.48)


# docs/motor.md's step-response table: (start, command) -> 90 % and 99 % times [ms] and peak
# phase current [A] with the quadratic load, for the shipped constants, at the simulator's
# motor step (one control period) and at the 2 ms physics step.
MOTOR_DT = 1.0 / CONTROL_HZ
DOCUMENTED_STEP_RESPONSES = {
    MOTOR_DT: [
        ((500.0, 510.0), (16, 32, 22.5)),
        ((400.0, 500.0), (64, 80, 30.0)),
        ((500.0, 300.0), (96, 112, -30.0)),
        ((300.0, 700.0), (256, 288, 30.0)),
        ((0.0, 500.0), (288, 320, 30.0)),
    ],
    DT: [
        ((500.0, 510.0), (14, 28, 27.4)),
        ((400.0, 500.0), (62, 76, 30.0)),
        ((500.0, 300.0), (96, 110, -30.0)),
        ((300.0, 700.0), (254, 286, 30.0)),
        ((0.0, 500.0), (286, 318, 30.0)),
    ],
}


@pytest.mark.parametrize(
    ("dt", "step", "documented"),
    [(dt, step, row) for dt, rows in DOCUMENTED_STEP_RESPONSES.items() for step, row in rows],
)
def test_step_responses_match_the_documented_table(
    packed: MotorConstants, dt: float, step: tuple[float, float], documented: tuple[int, int, float]
) -> None:
    start, command = step
    rows = run(packed, start, command, 1.5, dt=dt)
    omega = rows[:, 0]
    peak = rows[np.argmax(np.abs(rows[:, 1])), 1]
    computed = (
        round(time_to_settle(omega, start, 0.10, dt) * 1e3),
        round(time_to_settle(omega, start, 0.01, dt) * 1e3),
        round(float(peak), 1),
    )
    assert computed == documented
    if command > start:  # no overshoot
        assert omega.max() <= omega[-1] + 1e-9
    else:
        assert omega.min() >= omega[-1] - 1e-9


def test_the_simulator_steps_the_motor_once_per_control_period() -> None:
    """The table's 4 ms: the bemt rotors and motors are stepped once per control period."""
    from maup_mj.mujoco_backend import MujocoBackend
    from maup_mj.params import MAUPConfig

    backend = MujocoBackend(MAUPConfig().with_scenario(n_uavs=1))
    try:
        assert backend.rotor_model == "bemt" and not backend.power_every_physics_step
        assert backend.physics_steps_per_control == 2
        assert backend._accounts.sample_dt_s == pytest.approx(MOTOR_DT)
    finally:
        backend.close()


def test_lower_bus_voltage_limits_top_speed(packed: MotorConstants) -> None:
    omega = 0.0
    for _ in range(1500):
        omega, _, duty, _, _ = motor_step_at_voltage(
            omega, 2000.0, quadratic_load(omega), DT, 19.8, packed
        )
    assert duty == pytest.approx(1.0)
    full = run(packed, 0.0, 2000.0, 3.0)[-1, 0]
    assert omega < full


def test_kernels_compile_inside_a_caller_njit_loop(packed: MotorConstants) -> None:
    @numba.njit
    def four_rotors(omegas: np.ndarray, command: float, steps: int, p: np.ndarray) -> float:
        energy = 0.0
        for _ in range(steps):
            for k in range(omegas.size):
                load = 0.1 * (omegas[k] / 500.0) ** 2
                omegas[k], _, _, _, power = motor_step(omegas[k], command, load, 0.002, p)
                energy += power * 0.002
        return energy

    omegas = np.zeros(4)
    energy = four_rotors(omegas, 500.0, 500, packed)
    assert np.allclose(omegas, omegas[0]) and omegas[0] > 490.0
    assert energy > 0.0


def test_hover_operating_point(packed: MotorConstants) -> None:
    current, voltage, duty, power, efficiency = steady_state(HOVER_OMEGA, HOVER_TORQUE, packed)
    assert current == pytest.approx(5.189, abs=1e-3)
    assert voltage == pytest.approx(12.284, abs=1e-3)
    assert duty == pytest.approx(0.5533, abs=1e-4)
    assert power == pytest.approx(67.95, abs=0.01)
    assert efficiency == pytest.approx(0.7358, abs=1e-4)
    nominal = packed.bus_voltage
    assert steady_state_at_voltage(HOVER_OMEGA, HOVER_TORQUE, nominal, packed) == (
        current,
        voltage,
        duty,
        power,
        efficiency,
    )
    # A sagging pack needs more duty for the same point; the power drawn is unchanged.
    sagged = steady_state_at_voltage(HOVER_OMEGA, HOVER_TORQUE, 19.8, packed)
    assert sagged[2] == pytest.approx(duty * nominal / 19.8)
    assert sagged[3] == pytest.approx(power)


def test_model_reproduces_the_manufacturer_bench_table(params: MotorParams) -> None:
    """One propeller constant fitted at 50 % throttle; the other four points are held out."""
    packed = params.packed()
    bench = load_bench_test()
    assert bench["voltage_v"] == pytest.approx(params.battery_voltage_v)
    kt, resistance = params.torque_constant_nm_per_a, params.winding_resistance_ohm

    def torque_from_power(omega: float, power: float) -> float:
        # Invert P = (K_e w + R I) I / eta for the phase current, then Q = K_t (I - I0).
        a, b, c = resistance, kt * omega, -params.esc_efficiency * power
        current = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
        return kt * (current - params.no_load_current_a)

    points = bench["points"]
    omega50 = points[0]["rpm"] / RPM_PER_RADPS
    torque_coefficient = torque_from_power(omega50, points[0]["power_w"]) / omega50**2
    disc_area = math.pi * (0.381 / 2.0) ** 2
    for point in points:
        omega = point["rpm"] / RPM_PER_RADPS
        power = steady_state(omega, torque_coefficient * omega**2, packed)[3]
        assert power == pytest.approx(point["power_w"], rel=0.06)
        # Independent check with the measured thrust: plausible figure of merit.
        thrust = point["thrust_g"] * 9.80665e-3
        ideal = thrust**1.5 / math.sqrt(2.0 * 1.225 * disc_area)
        shaft = torque_from_power(omega, point["power_w"]) * omega
        assert 0.6 < ideal / shaft < 0.85


@pytest.mark.parametrize(
    ("field_name", "value"),
    [
        ("winding_resistance_ohm", -0.01),
        ("winding_resistance_ohm", 0.0),
        ("kv_rpm_per_v", 0.0),
        ("kv_rpm_per_v", -400.0),
        ("esc_efficiency", 0.0),
        ("esc_efficiency", 1.2),
        ("esc_efficiency", -0.5),
        ("rotor_inertia_kgm2", 0.0),
        ("no_load_current_a", -1.0),
        ("max_current_a", 0.5),
        ("speed_loop_time_constant_s", 0.0),
        ("cells_in_series", 0),
        ("kv_rpm_per_v", math.nan),
    ],
)
def test_non_physical_parameters_raise(params: MotorParams, field_name: str, value: float) -> None:
    with pytest.raises(ValueError, match=field_name):
        dataclasses.replace(params, **{field_name: value})


def test_unit_efficiency_is_allowed_and_unknown_fields_rejected(params: MotorParams) -> None:
    assert dataclasses.replace(params, esc_efficiency=1.0).esc_efficiency == 1.0
    with pytest.raises(ValueError, match="unknown"):
        load_motor_params(inductance_h=1e-5)
    assert load_motor_params(esc_efficiency=0.9).sources["esc_efficiency"] == "set by the caller"


def test_the_unsaturated_step_is_motor_step_bit_for_bit_where_it_solves(packed) -> None:
    """The fused loop's SIMD pass trusts unsaturated_motor_step wherever it reports solved and
    steps the other rotors with motor_step: both must agree exactly there."""
    rng = np.random.default_rng(3)
    solved_count = 0
    samples = 4000
    for _ in range(samples):
        omega = float(rng.uniform(0.0, 1200.0))
        command = float(rng.choice([rng.uniform(-50.0, 1200.0), omega + rng.normal(0.0, 5.0)]))
        load = float(rng.uniform(-0.05, 0.6))
        solved, new_omega, power = unsaturated_motor_step(omega, command, load, DT, packed)
        full = motor_step(omega, command, load, DT, packed)
        if solved:
            solved_count += 1
            assert (new_omega, power) == (full[0], full[4]), (omega, command, load)
    # Both branches occur: small speed errors stay on the speed law, large ones saturate.
    assert 0 < solved_count < samples
