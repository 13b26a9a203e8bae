"""The quadrotor MJCF: it compiles cleanly, its numbers agree with params.py, and its
actuators, sensors and hover keyframe behave as documented in assets/README.md."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from maup_mj.params import PAPER_POWER, STANDARD_GRAVITY, ZENG_POWER
from maup_mj.vehicle import (
    ASSETS_DIR,
    QUADROTOR_XML,
    load_quadrotor_model,
    read_vehicle,
    yaw_moment_for_power,
)

SCENE_XML = ASSETS_DIR / "scene.xml"


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_quadrotor_model()


def _hover_data(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    return data


@pytest.mark.parametrize("path", [QUADROTOR_XML, SCENE_XML], ids=["quadrotor", "scene"])
def test_models_step_without_warnings(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = _hover_data(model)
    mujoco.mj_step(model, data, 500)
    assert np.all(data.warning.number == 0), [
        mujoco.mjtWarning(i).name for i in np.flatnonzero(data.warning.number)
    ]
    assert np.all(np.isfinite(data.qpos))


def test_physics_options(model: mujoco.MjModel) -> None:
    assert model.opt.timestep == pytest.approx(0.002)
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -STANDARD_GRAVITY])
    # MuJoCo's fluid model is off: fuselage drag is applied explicitly by the simulation.
    assert model.opt.density == 0.0
    assert model.opt.viscosity == 0.0


def test_vehicle_matches_table_one(model: mujoco.MjModel) -> None:
    vehicle = read_vehicle(model)
    for power in (PAPER_POWER, ZENG_POWER):
        assert vehicle.weight_n == pytest.approx(power.weight_n, rel=1e-9)
        assert vehicle.rotor_disc_area_m2 == pytest.approx(power.rotor_disc_area_m2, rel=1e-3)
    assert vehicle.mass_kg == pytest.approx(PAPER_POWER.vehicle_mass_kg, rel=1e-9)
    assert vehicle.inertia_kgm2 == pytest.approx((0.0325, 0.0325, 0.0635))
    assert vehicle.arm_length_m == pytest.approx(0.32, rel=1e-6)
    assert vehicle.thrust_min_n == 0.0
    assert vehicle.thrust_max_n == pytest.approx(12.5)
    assert 4 * vehicle.thrust_max_n / vehicle.weight_n == pytest.approx(2.5, rel=1e-6)
    assert vehicle.motor_time_constant_s == pytest.approx(0.04)
    assert vehicle.yaw_signs == (1, -1, 1, -1)
    # The MJCF carries the paper set's k_m; composition overrides it per power set.
    paper_km = yaw_moment_for_power(vehicle, PAPER_POWER.hover_power_w, PAPER_POWER.tip_speed_mps)
    assert vehicle.yaw_moment_m == pytest.approx(paper_km, rel=2e-3)
    # Hover rotor speed 600 rad/s keeps the blade tip at U_tip = 120 m/s.
    assert vehicle.hover_rotor_speed_radps(120.0) == pytest.approx(600.0, rel=1e-3)


def test_rotor_numbering(model: mujoco.MjModel) -> None:
    positions = np.array(read_vehicle(model).rotor_positions_m)
    signs = np.sign(positions[:, :2])
    # 0 front-left, 1 back-left, 2 back-right, 3 front-right.
    np.testing.assert_array_equal(signs, [[1, 1], [-1, 1], [-1, -1], [1, -1]])


def test_drone_geoms_never_collide(model: mujoco.MjModel) -> None:
    assert np.all(model.geom_contype == 0)
    assert np.all(model.geom_conaffinity == 0)


def test_every_element_is_named(model: mujoco.MjModel) -> None:
    for obj, count in (
        (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
        (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
        (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor),
        (mujoco.mjtObj.mjOBJ_CAMERA, model.ncam),
    ):
        start = 1 if obj == mujoco.mjtObj.mjOBJ_BODY else 0  # the world body
        for index in range(start, count):
            assert mujoco.mj_id2name(model, obj, index), (obj, index)


def test_sensors_and_camera(model: mujoco.MjModel) -> None:
    names = {model.sensor(i).name: model.sensor(i) for i in range(model.nsensor)}
    expected = {"imu_gyro", "imu_accelerometer", "imu_quat"}
    expected |= {f"rotor_vel_{i}" for i in range(4)} | {f"motor_thrust_{i}" for i in range(4)}
    assert set(names) == expected
    for i in range(4):
        assert names[f"rotor_vel_{i}"].type == mujoco.mjtSensor.mjSENS_VELOCIMETER
        assert names[f"motor_thrust_{i}"].type == mujoco.mjtSensor.mjSENS_ACTUATORFRC
    camera = model.camera("down")
    assert 30.0 <= camera.fovy[0] <= 50.0
    data = _hover_data(model)
    mujoco.mj_forward(model, data)
    view_direction = -data.cam_xmat[camera.id].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(view_direction, [0.0, 0.0, -1.0], atol=1e-12)


def test_hover_keyframe_holds_position(model: mujoco.MjModel) -> None:
    key = model.key("hover")
    vehicle = read_vehicle(model)
    assert key.qpos[2] == 50.0
    assert key.ctrl.sum() == pytest.approx(vehicle.weight_n, rel=1e-9)
    assert key.act.sum() == pytest.approx(vehicle.weight_n, rel=1e-9)
    data = _hover_data(model)
    mujoco.mj_step(model, data, 1000)  # 2 s
    np.testing.assert_allclose(data.qpos[:3], key.qpos[:3], atol=1e-6)
    np.testing.assert_allclose(data.qpos[3:], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    thrust = np.array([data.sensor(f"motor_thrust_{i}").data[0] for i in range(4)])
    assert thrust.sum() == pytest.approx(vehicle.weight_n, rel=1e-9)


def test_motor_lag_is_first_order(model: mujoco.MjModel) -> None:
    data = _hover_data(model)
    tau = read_vehicle(model).motor_time_constant_s
    data.ctrl[:] = 10.0
    steps = round(tau / model.opt.timestep)
    mujoco.mj_step(model, data, steps)
    expected = 10.0 + (5.0 - 10.0) * math.exp(-1.0)
    np.testing.assert_allclose(data.act, expected, rtol=1e-9)


def test_yaw_sign_convention(model: mujoco.MjModel) -> None:
    """Extra thrust on one rotor yaws the body by sign * k_m * dT / Izz."""
    vehicle = read_vehicle(model)
    for rotor in range(4):
        data = _hover_data(model)
        data.act[rotor] += 1.0
        mujoco.mj_forward(model, data)
        yaw_accel = data.qacc[5]  # body-frame angular acceleration about z
        expected = vehicle.yaw_signs[rotor] * vehicle.yaw_moment_m * 1.0 / vehicle.inertia_kgm2[2]
        assert yaw_accel == pytest.approx(expected, rel=1e-9)


def test_thrust_acts_along_rotor_axis(model: mujoco.MjModel) -> None:
    data = _hover_data(model)
    data.act[:] = 6.0  # 24 N total against 20 N weight
    mujoco.mj_forward(model, data)
    vehicle = read_vehicle(model)
    expected = (24.0 - vehicle.weight_n) / vehicle.mass_kg
    np.testing.assert_allclose(data.qacc[:3], [0.0, 0.0, expected], atol=1e-9)


def test_the_mixer_yaw_coefficient_is_the_plant_s_own(model: mujoco.MjModel) -> None:
    """docs/physics.md: with the bemt rotor the plant's Q / T at hover is 0.02077 m and the
    mixer's k_m is that value whatever the power set; with a momentum rotor the mixer's k_m is
    the power set's (P0 + Pi) / (Omega_h W), which is also the plant's yaw coefficient."""
    from dataclasses import replace

    from maup_mj.mujoco_backend import MujocoBackend
    from maup_mj.params import MAUPConfig, power_params
    from maup_mj.propulsion import Propulsion

    vehicle = read_vehicle(model)
    rho = PAPER_POWER.air_density_kgpm3
    propulsion = Propulsion.default(rho, vehicle.hover_thrust_n)
    thrust, torque, _ = propulsion.table.loads(propulsion.hover_speed_radps, 0.0, 0.0, rho)
    plant = torque / thrust
    assert round(plant, 5) == 0.02077
    assert propulsion.hover_torque_per_thrust_m == pytest.approx(plant, rel=1e-12)
    power_set_k_m = {"paper": 0.02063, "zeng": 0.01405, "fitted": 0.02875}  # assets/README.md
    for name, k_m in power_set_k_m.items():
        power = power_params(name)
        config = replace(MAUPConfig().with_scenario(n_uavs=1), power=power)
        bemt = MujocoBackend(config, rotor_model="bemt", threads=1)
        assert bemt.controller.props.yaw_moment_m == pytest.approx(plant, rel=1e-12), name
        momentum = MujocoBackend(config, rotor_model="momentum-constant-speed", threads=1)
        computed = yaw_moment_for_power(vehicle, power.hover_power_w, power.tip_speed_mps)
        assert round(computed, 5) == k_m, name
        assert momentum.controller.props.yaw_moment_m == pytest.approx(computed, rel=1e-12)
        assert momentum.vehicle.yaw_moment_m == pytest.approx(computed, rel=1e-12), name
