"""The numba cascade (maup_mj.controllers.cascade) agrees with the NumPy oracle (tests/oracles).

Random states and references (gentle and saturating), many consecutive steps so the
integrators evolve, masked resets, scalar and per-drone yaw, strided input views; the derived
constants; the governed kernel (governor step + cascade, what the fused slot loop runs) against
the governor stepped on its own followed by the oracle; the same code as plain Python
(NUMBA_DISABLE_JIT=1).
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
import time
from types import SimpleNamespace

import numpy as np
import pytest
from maup_mj.controllers import (
    AttitudeGains,
    CascadedPIDController,
    ControllerGains,
    DroneState,
    QuadrotorProperties,
    RateGains,
    ReferenceSample,
    VelocityGains,
)
from maup_mj.controllers.cascade import cascade_kernel
from maup_mj.controllers.governor import ReferenceGovernor
from oracles.numpy_cascade import NumpyCascadedPIDController

from maup_mj.numba_cache import compile_notice
from maup_mj.params import power_params
from maup_mj.vehicle import load_quadrotor_model, read_vehicle

RTOL = 1e-9
ATOL = 1e-9
CONTROL_DT_S = 0.004


def assert_close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=ATOL, err_msg=what)


@pytest.fixture(scope="module")
def model_vehicle() -> QuadrotorProperties:
    """The project vehicle (assets/quadrotor.xml) with the paper set's fuselage drag."""
    power = power_params("paper")
    drag = 0.5 * power.air_density_kgpm3 * power.flat_plate_area_m2
    return read_vehicle(load_quadrotor_model()).to_controller(drag)


def skewed_vehicle(base: QuadrotorProperties) -> QuadrotorProperties:
    """An asymmetric variant (uneven arms, offset hub height) so the mixer rows all differ."""
    positions = base.rotor_positions_m * np.array([1.15, 0.85, 1.0]) + np.array([0.02, -0.01, 0])
    return QuadrotorProperties(
        mass_kg=base.mass_kg * 1.1,
        inertia_kgm2=base.inertia_kgm2 * np.array([1.0, 1.3, 1.1]),
        rotor_positions_m=positions,
        yaw_signs=base.yaw_signs,
        yaw_moment_m=base.yaw_moment_m * 1.5,
        thrust_max_n=base.thrust_max_n,
        gravity_mps2=base.gravity_mps2,
        drag_coefficient_kgpm=base.drag_coefficient_kgpm,
    )


def variant_gains() -> ControllerGains:
    """Non-default gains: derivative terms on, no gyroscopic feedforward, tighter limits."""
    return ControllerGains(
        attitude=AttitudeGains(kp_roll_pitch_per_s=7.0, max_rate_yaw_radps=2.0),
        rate=RateGains(kd_roll_pitch=0.05, kd_yaw=0.02, ki_yaw_per_s2=1.0),
        max_tilt_rad=np.radians(45.0),
        max_speed_xy_mps=18.0,
        gyroscopic_feedforward=False,
    )


def random_unit_quaternions(rng: np.random.Generator, n: int, max_tilt_rad: float) -> np.ndarray:
    """Random heading and a random tilt up to ``max_tilt_rad``, (w, x, y, z), not normalised."""
    yaw = rng.uniform(-np.pi, np.pi, n)
    tilt = rng.uniform(0.0, max_tilt_rad, n)
    axis_angle = rng.uniform(-np.pi, np.pi, n)
    q_yaw = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
    s = np.sin(tilt / 2)
    q_tilt = np.stack([np.cos(tilt / 2), s * np.cos(axis_angle), s * np.sin(axis_angle), 0 * s], 1)
    w1, x1, y1, z1 = q_yaw.T
    w2, x2, y2, z2 = q_tilt.T
    product = np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=1,
    )
    return product * rng.uniform(0.9, 1.1, (n, 1))  # both implementations divide by |q|^2


def random_inputs(
    rng: np.random.Generator, n: int, aggressive: bool
) -> tuple[DroneState, ReferenceSample, np.ndarray]:
    """A state, a reference and per-drone yaw; ``aggressive`` drives every limit."""
    scale = 8.0 if aggressive else 0.3
    ref_position = rng.uniform(-50.0, 50.0, (n, 3))
    ref_velocity = rng.normal(0.0, 10.0 if aggressive else 2.0, (n, 3))
    ref_acceleration = rng.normal(0.0, 8.0 if aggressive else 0.5, (n, 3))
    state = DroneState(
        position_m=ref_position + rng.normal(0.0, scale, (n, 3)),
        velocity_mps=ref_velocity + rng.normal(0.0, scale, (n, 3)),
        quaternion_wxyz=random_unit_quaternions(rng, n, np.pi if aggressive else 0.3),
        angular_velocity_radps=rng.normal(0.0, 3.0 if aggressive else 0.3, (n, 3)),
    )
    speed_limit = np.where(rng.random(n) < 0.3, np.inf, rng.uniform(5.0, 30.0, n))
    ref = ReferenceSample(ref_position, ref_velocity, ref_acceleration, speed_limit)
    return state, ref, rng.uniform(-np.pi, np.pi, n)


def assert_same_step(
    oracle: NumpyCascadedPIDController, compiled: CascadedPIDController, out, exp
) -> None:
    np.testing.assert_array_equal(out.saturated, exp.saturated, err_msg="saturated")
    for name in ("thrusts_n", "tilt_rad", "accel_cmd_mps2", "collective_n", "torques_nm"):
        assert_close(getattr(out, name), getattr(exp, name), name)
    assert_close(out.rate_cmd_radps, exp.rate_cmd_radps, "rate_cmd_radps")
    assert_close(compiled.velocity_integral_mps2, oracle.velocity_integral_mps2, "vel integral")
    assert_close(compiled.rate_integral_radps2, oracle.rate_integral_radps2, "rate integral")


@pytest.mark.parametrize("variant", ["model", "skewed"])
def test_params_equal_the_oracles_constants(
    model_vehicle: QuadrotorProperties, variant: str
) -> None:
    """cascade_params derives every constant exactly as the oracle does (bit for bit)."""
    props = model_vehicle if variant == "model" else skewed_vehicle(model_vehicle)
    gains = ControllerGains() if variant == "model" else variant_gains()
    params = CascadedPIDController(props, gains, 2, CONTROL_DT_S).params
    oracle = NumpyCascadedPIDController(props, gains, 2, CONTROL_DT_S)
    mixer = oracle.mixer
    pairs = {
        "kp_pos": oracle._kp_pos,
        "kp_vel": oracle._kp_vel,
        "ki_vel_dt": oracle._ki_vel_dt,
        "vel_integral_limit": oracle._vel_integral_limit,
        "max_rate": oracle._max_rate,
        "kp_rate": oracle._kp_rate,
        "ki_rate_dt": oracle._ki_rate_dt,
        "kd_rate_per_dt": oracle._kd_rate_per_dt,
        "inertia": oracle._inertia,
        "mix_roll": mixer._roll_pitch_t[0],
        "mix_pitch": mixer._roll_pitch_t[1],
        "mix_collective": mixer._collective_dir,
        "mix_yaw": mixer._yaw_dir,
        "gravity": oracle._g,
        "mass": oracle._mass,
        "drag_per_mass": oracle._drag_per_mass,
        "max_speed_xy": gains.max_speed_xy_mps,
        "max_speed_z": gains.max_speed_z_mps,
        "max_accel_down": oracle._max_accel_down,
        "max_accel_up": oracle._max_accel_up,
        "max_accel_xy": gains.max_accel_xy_mps2,
        "tan_tilt": oracle._tan_tilt,
        "max_thrust_accel": oracle._max_thrust_accel,
        "two_kp_tilt": oracle._two_kp_tilt,
        "kp_yaw": oracle._kp_yaw,
        "rate_integral_limit": oracle._rate_integral_limit,
        "thrust_max": mixer.thrust_max_n,
        "roll_pitch_room": mixer.thrust_max_n / mixer._collective_dir.max(),
        "gyroscopic": gains.gyroscopic_feedforward,
    }
    assert set(pairs) == set(params._fields)
    for name, expected in pairs.items():
        np.testing.assert_array_equal(getattr(params, name), expected, err_msg=name)


@pytest.mark.parametrize("n", [1, 7, 64])
@pytest.mark.parametrize("variant", ["model", "skewed"])
def test_controller_matches_numpy_over_many_steps(
    model_vehicle: QuadrotorProperties, n: int, variant: str
) -> None:
    props = model_vehicle if variant == "model" else skewed_vehicle(model_vehicle)
    gains = ControllerGains() if variant == "model" else variant_gains()
    oracle = NumpyCascadedPIDController(props, gains, n, CONTROL_DT_S)
    compiled = CascadedPIDController(props, gains, n, CONTROL_DT_S)
    rng = np.random.default_rng(n)
    saturated_seen = np.zeros(n, dtype=bool)
    unsaturated_seen = np.zeros(n, dtype=bool)
    for step in range(120):
        state, ref, yaw = random_inputs(rng, n, aggressive=step % 3 == 0)
        if step % 5 == 1:
            ref = ref._replace(speed_limit_mps=None)
        if step % 7 == 2:
            yaw = float(yaw[0])
        if step == 40 or step == 80:
            mask = rng.random(n) < 0.5
            oracle.reset(mask)
            compiled.reset(mask)
        exp = oracle(state, ref, yaw)
        out = compiled(state, ref, yaw)
        assert_same_step(oracle, compiled, out, exp)
        saturated_seen |= exp.saturated
        unsaturated_seen |= ~exp.saturated
    # Both mixer branches were exercised (the integrator clamps are driven by
    # test_integrator_clamps_match_numpy_when_saturated: random steps never reach them).
    assert saturated_seen.any() and unsaturated_seen.any()
    vel_limit = gains.velocity.integral_limit_xy_mps2
    assert np.any(np.abs(oracle.velocity_integral_mps2[:, :2]) < vel_limit)


def test_integrator_clamps_match_numpy_when_saturated(model_vehicle: QuadrotorProperties) -> None:
    """A persistent error winds every integral up to its clamp; the kernel clamps like the oracle.

    Drones 0 and 1 hold opposite velocity errors (position on the reference, so v_cmd is the
    reference velocity) and wind the velocity integral to +-limit on x, y and z; drones 2 and 3
    hold level attitude with opposite body-rate errors (commanded rates zero) and wind the rate
    integral to +-limit on all three axes without saturating the mixer (a small rate limit,
    so that the mixer keeps its authority and the integral is not frozen). Raised integral
    gains get there in 2 s of control steps.
    """
    gains = ControllerGains(
        velocity=VelocityGains(ki_xy_per_s2=4.0, ki_z_per_s2=4.0),
        rate=RateGains(ki_roll_pitch_per_s2=40.0, ki_yaw_per_s2=40.0, integral_limit_radps2=4.0),
    )
    n = 4
    oracle = NumpyCascadedPIDController(model_vehicle, gains, n, CONTROL_DT_S)
    compiled = CascadedPIDController(model_vehicle, gains, n, CONTROL_DT_S)
    position = np.array([[0.0, 0.0, 50.0], [5.0, 5.0, 30.0], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    ref_velocity = np.array([[0.3, 0.0, 0.0], [-0.3, 0.2, 0.0], [0, 0, 0], [0, 0, 0]])
    velocity_error = np.array([[1.0, -0.5, 0.4], [-1.0, 0.5, -0.4], [0, 0, 0], [0, 0, 0]])
    omega = np.array([[0, 0, 0], [0, 0, 0], [0.2, -0.2, 0.1], [-0.2, 0.2, -0.1]])
    state = DroneState(
        position, ref_velocity - velocity_error, np.tile([1.0, 0, 0, 0], (n, 1)), omega
    )
    ref = ReferenceSample(position, ref_velocity, np.zeros((n, 3)), None)
    for _ in range(500):
        exp = oracle(state, ref, 0.0)
        out = compiled(state, ref, 0.0)
        assert_same_step(oracle, compiled, out, exp)
    v = gains.velocity
    vel_limit = np.array(
        [v.integral_limit_xy_mps2, v.integral_limit_xy_mps2, v.integral_limit_z_mps2]
    )
    np.testing.assert_array_equal(
        oracle.velocity_integral_mps2[:2], np.sign(velocity_error[:2]) * vel_limit
    )
    rate_limit = gains.rate.integral_limit_radps2
    np.testing.assert_array_equal(oracle.rate_integral_radps2[2:], -np.sign(omega[2:]) * rate_limit)
    assert not exp.saturated[2:].any()


def test_upside_down_and_exact_hover_branches(model_vehicle: QuadrotorProperties) -> None:
    """Exactly vertical thrust with the vehicle inverted takes the 'flipped' branch."""
    n = 3
    oracle = NumpyCascadedPIDController(model_vehicle, ControllerGains(), n, CONTROL_DT_S)
    compiled = CascadedPIDController(model_vehicle, ControllerGains(), n, CONTROL_DT_S)
    position = np.array([[0.0, 0.0, 50.0], [1.0, 2.0, 3.0], [0.0, 0.0, 10.0]])
    quaternion = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    state = DroneState(position, np.zeros((n, 3)), quaternion, np.zeros((n, 3)))
    ref = ReferenceSample.hover(position)
    for _ in range(3):
        exp = oracle(state, ref)
        out = compiled(state, ref)
        assert_same_step(oracle, compiled, out, exp)
    # Flipped branch: roll about body x at the full rate (2 kp exceeds the rate bound).
    assert exp.rate_cmd_radps[0, 0] == ControllerGains().attitude.max_rate_roll_pitch_radps


def test_kernel_accepts_strided_views(model_vehicle: QuadrotorProperties) -> None:
    """qpos / qvel-like (N, 7) and (N, 6) column views work without copies."""
    n = 5
    rng = np.random.default_rng(3)
    oracle = NumpyCascadedPIDController(model_vehicle, ControllerGains(), n, CONTROL_DT_S)
    compiled = CascadedPIDController(model_vehicle, ControllerGains(), n, CONTROL_DT_S)
    thrust = np.zeros((n, 4))
    for _ in range(4):
        state, ref, yaw = random_inputs(rng, n, aggressive=False)
        qpos = np.concatenate([state.position_m, state.quaternion_wxyz], axis=1)
        qvel = np.concatenate([state.velocity_mps, state.angular_velocity_radps], axis=1)
        cascade_kernel(
            compiled.params,
            compiled.memory,
            qpos[:, :3],
            qvel[:, :3],
            qpos[:, 3:],
            qvel[:, 3:],
            ref,
            yaw,
            thrust,
            compiled.diagnostics,
        )
        exp = oracle(state, ref, yaw)
        assert_close(thrust, exp.thrusts_n, "thrusts")
        np.testing.assert_array_equal(compiled.diagnostics.saturated, exp.saturated)
        assert_close(compiled.diagnostics.tilt_rad, exp.tilt_rad, "tilt")
        assert_close(compiled.diagnostics.accel_cmd_mps2, exp.accel_cmd_mps2, "accel")


def test_kernel_rejects_wrong_shapes(model_vehicle: QuadrotorProperties) -> None:
    n = 2
    compiled = CascadedPIDController(model_vehicle, ControllerGains(), n, CONTROL_DT_S)
    good3, quat = np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1))
    ref = ReferenceSample(good3, good3, good3, np.ones(n))

    def call(quaternion: np.ndarray, reference: ReferenceSample, thrust: np.ndarray) -> None:
        cascade_kernel(
            compiled.params,
            compiled.memory,
            good3,
            good3,
            quaternion,
            good3,
            reference,
            np.zeros(n),
            thrust,
            compiled.diagnostics,
        )

    with pytest.raises(ValueError, match="quat"):
        call(good3, ref, np.zeros((n, 4)))
    with pytest.raises(ValueError, match="out_thrust"):
        call(quat, ref, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="reference"):
        call(quat, ref._replace(speed_limit_mps=np.ones(3)), np.zeros((n, 4)))
    with pytest.raises(ValueError, match="yaw_ref_rad"):
        compiled(DroneState(good3, good3, quat, good3), ReferenceSample.hover(good3), np.zeros(3))


@pytest.mark.parametrize("mode", ["stop", "through"])
@pytest.mark.parametrize("n", [1, 7])
def test_governed_step_matches_governor_then_numpy_controller(
    model_vehicle: QuadrotorProperties, mode: str, n: int
) -> None:
    """One compiled call (governor + cascade) == the governor stepped alone, then the oracle.

    To rounding, not bit for bit: the kernels are compiled with fast-math flags
    (``numba_cache.KERNEL_OPTIONS``), so LLVM may order the governor's arithmetic differently
    where it is inlined into the fused call."""
    rng = np.random.default_rng(5)
    start = rng.uniform(-100.0, 100.0, (n, 3))
    goal = start + rng.normal(0.0, 30.0, (n, 3))
    governors = [ReferenceGovernor(n, mode) for _ in range(2)]
    for governor in governors:
        governor.hold(start, 0.0)
        governor.set_waypoints(goal, 0.0, 4.0, 15.0, 8.0, mask=np.arange(n) % 4 != 3)
    fused, alone = governors
    oracle = NumpyCascadedPIDController(model_vehicle, ControllerGains(), n, CONTROL_DT_S)
    compiled = CascadedPIDController(model_vehicle, ControllerGains(), n, CONTROL_DT_S)
    thrust = np.zeros((n, 4))
    moving_seen = False
    for step in range(150):
        t = step * CONTROL_DT_S * 10.0
        position, velocity, acceleration = alone.step(t, CONTROL_DT_S)
        ref = ReferenceSample(position, velocity, acceleration, alone.state.speed_limit_mps.copy())
        state, around, yaw = random_inputs(rng, n, aggressive=step % 4 == 0)
        state = DroneState(
            ref.position_m + state.position_m - around.position_m,
            state.velocity_mps,
            state.quaternion_wxyz,
            state.angular_velocity_radps,
        )
        compiled.governed_step(
            fused,
            t,
            state.position_m,
            state.velocity_mps,
            state.quaternion_wxyz,
            state.angular_velocity_radps,
            yaw,
            thrust,
        )
        exp = oracle(state, ref, yaw)
        sample = compiled.reference_sample
        for name in ReferenceSample._fields:
            assert_close(getattr(sample, name), getattr(ref, name), name)
        assert_close(thrust, exp.thrusts_n, "thrusts")
        np.testing.assert_array_equal(compiled.diagnostics.saturated, exp.saturated)
        assert_close(compiled.diagnostics.tilt_rad, exp.tilt_rad, "tilt")
        assert_close(compiled.diagnostics.torques_nm, exp.torques_nm, "torques")
        assert_close(compiled.velocity_integral_mps2, oracle.velocity_integral_mps2, "vel int")
        assert_close(compiled.rate_integral_radps2, oracle.rate_integral_radps2, "rate int")
        moving_seen |= bool(np.any(np.abs(acceleration) > 0.0))
    assert moving_seen
    assert_close(fused.state.position_m, alone.state.position_m, "governor position")


_PLAIN_PYTHON_RUN = """
import sys
import numpy as np
from maup_mj.controllers import CascadedPIDController, ControllerGains, DroneState
from maup_mj.controllers import QuadrotorProperties, ReferenceSample
props = QuadrotorProperties.x_layout(
    mass_kg=2.0, inertia_kgm2=[0.03, 0.03, 0.06], arm_length_m=0.3, yaw_moment_m=0.02,
    thrust_max_n=12.5, gravity_mps2=9.81, drag_coefficient_kgpm=0.01,
)
controller = CascadedPIDController(props, ControllerGains(), 3, 0.004)
rng = np.random.default_rng(0)
rows = []
for _ in range(5):
    q = rng.normal(size=(3, 4))
    state = DroneState(rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), q, rng.normal(size=(3, 3)))
    ref = ReferenceSample(rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=(3, 3)))
    rows.append(controller(state, ref, 0.3).thrusts_n)
np.save(sys.argv[1], np.stack(rows))
"""


def test_cascade_runs_as_plain_python(tmp_path) -> None:
    """With NUMBA_DISABLE_JIT=1 the same functions run as Python and give the same thrusts."""
    script = textwrap.dedent(_PLAIN_PYTHON_RUN)
    results = []
    for disable in ("1", "0"):
        path = tmp_path / f"thrusts_{disable}.npy"
        env = dict(os.environ, NUMBA_DISABLE_JIT=disable)
        subprocess.run([sys.executable, "-c", script, str(path)], check=True, env=env)
        results.append(np.load(path))
    np.testing.assert_allclose(results[0], results[1], rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(results[1]))


def test_a_kernel_cache_is_dropped_when_a_called_module_changes(tmp_path) -> None:
    from maup_mj.numba_cache import drop_stale_cache

    kernel, helper = tmp_path / "kernels.py", tmp_path / "helper.py"
    kernel.write_text("x = 1\n")
    helper.write_text("y = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()

    def cached_entries() -> list[str]:
        (cache / "kernels.f-1.py311.nbi").touch()  # what numba would have written
        drop_stale_cache(str(kernel), [str(helper)])
        return sorted(path.name for path in cache.glob("kernels.*.nbi"))

    assert cached_entries() == []  # first import: no stamp yet, so nothing is trusted
    assert cached_entries() == ["kernels.f-1.py311.nbi"]  # unchanged helper: kept
    helper.write_text("y = 2\n")
    assert cached_entries() == []  # the helper changed: dropped


def test_compile_notice_speaks_only_while_a_first_call_compiles() -> None:
    said = io.StringIO()
    with compile_notice(SimpleNamespace(overloads={}), "the loop", after_s=0.05, stream=said):
        deadline = time.monotonic() + 30.0
        while not said.getvalue() and time.monotonic() < deadline:
            time.sleep(0.01)  # a first call still compiling
    assert said.getvalue().startswith("Compiling the loop for this machine")

    quiet = io.StringIO()
    loaded = SimpleNamespace(overloads={})
    with compile_notice(loaded, "the loop", after_s=0.05, stream=quiet):
        loaded.overloads["signature"] = object()  # loaded from numba's cache
        time.sleep(0.2)
    with compile_notice(SimpleNamespace(overloads={}), "the loop", after_s=0.05, stream=quiet):
        pass  # done within the grace period
    compiled = SimpleNamespace(overloads={"signature": object()})
    for kernel in (compiled, lambda: None):  # compiled before; plain Python (no JIT)
        with compile_notice(kernel, "the loop", after_s=0.05, stream=quiet):
            time.sleep(0.2)
    time.sleep(0.2)
    assert quiet.getvalue() == ""
