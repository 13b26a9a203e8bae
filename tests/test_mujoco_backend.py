"""The MuJoCo physics stack: swarm composition, the slot backend and its energy accounting."""

from __future__ import annotations

import math
import os
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from maup_mj.controllers.gains import AttitudeGains, ControllerGains

from maup_mj.energy import slot_energy_j
from maup_mj.momentum_rotor import RotorPowerModel
from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.mujoco_backend import MujocoBackend as _Backend
from maup_mj.mujoco_divergence import SimulationDivergedError
from maup_mj.mujoco_slot import EXTRA_KEYS
from maup_mj.params import PAPER_POWER, ZENG_POWER, MAUPConfig, PowerParams
from maup_mj.swarm_model import (
    build_swarm,
    contact_impossible,
    drone_prefix,
    flight_disable_flags,
    without_motors,
    without_visuals,
)
from maup_mj.vehicle import yaw_moment_for_power

ONE_UAV = MAUPConfig().with_scenario(n_uavs=1)
TWO_UAVS = MAUPConfig()


def _momentum_backend(*args, **kwargs) -> _Backend:
    """The backend with the momentum rotor model whose invariants (hover power P0 + Pi,
    thrust sensors, the energy audit) these tests check; the bemt rotor has its own tests."""
    if "rotor_speed_mode" not in kwargs:
        kwargs.setdefault("rotor_model", "momentum-constant-speed")
    return _Backend(*args, **kwargs)


def _start(backend: MujocoBackend, xy: list[list[float]] | None = None) -> np.ndarray:
    if xy is None:
        xy = [[100.0 + 50.0 * i, 100.0] for i in range(backend.n_uavs)]
    start = np.broadcast_to(np.array(xy), (backend.n_worlds, backend.n_uavs, 2))
    return backend.reset(np.array(start))


def _ladder_hop_ratio(rotor_model: str, speed_mps: float, distance_m: float) -> float:
    """The hop ratio over eq. 5 that reports/energy-validation states for one hop."""
    import csv
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "reports" / "energy-validation"
    with (path / f"ladder_hops_{rotor_model}.csv").open(newline="") as handle:
        for row in csv.DictReader(handle):
            if float(row["speed_mps"]) == speed_mps and float(row["distance_m"]) == distance_m:
                return float(row["ratio"])
    raise AssertionError(f"no {rotor_model} hop of {distance_m} m at {speed_mps} m/s in {path}")


def _all(backend: MujocoBackend) -> np.ndarray:
    return np.ones((backend.n_worlds, backend.n_uavs), dtype=bool)


# ------------------------------------------------------------------------------ composition


@pytest.mark.parametrize(("n_worlds", "n_uavs"), [(1, 3), (2, 2)])
def test_every_swarm_element_has_a_drone_prefix(n_worlds: int, n_uavs: int) -> None:
    swarm = build_swarm(n_worlds, n_uavs, PAPER_POWER)
    model = swarm.model
    prefixes = [drone_prefix(b, i, n_worlds) for b in range(n_worlds) for i in range(n_uavs)]
    assert [p for row in swarm.prefixes for p in row] == prefixes
    if n_worlds == 1:
        assert prefixes[0] == "drone_0/"
    else:
        assert prefixes[-1] == f"world_{n_worlds - 1}/drone_{n_uavs - 1}/"
    for obj, count, first in (
        (mujoco.mjtObj.mjOBJ_BODY, model.nbody, 1),
        (mujoco.mjtObj.mjOBJ_JOINT, model.njnt, 0),
        (mujoco.mjtObj.mjOBJ_SITE, model.nsite, 0),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu, 0),
        (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor, 0),
        (mujoco.mjtObj.mjOBJ_CAMERA, model.ncam, 0),
    ):
        names = [mujoco.mj_id2name(model, obj, i) for i in range(first, count)]
        assert all(name and name.startswith(tuple(prefixes)) for name in names), names
        per_drone = [sum(name.startswith(p) for name in names) for p in prefixes]
        assert len(set(per_drone)) == 1  # every drone owns the same elements
    geom_names = [model.geom(i).name for i in range(model.ngeom)]
    drone_geoms = [i for i, name in enumerate(geom_names) if name.startswith(tuple(prefixes))]
    assert len(drone_geoms) == model.ngeom - 1  # all but the ground plane
    assert np.all(model.geom_contype[drone_geoms] == 0)
    assert np.all(model.geom_conaffinity[drone_geoms] == 0)


def test_index_arrays_address_each_drone() -> None:
    swarm = build_swarm(2, 2, PAPER_POWER)
    model = swarm.model
    data = mujoco.MjData(model)
    data.qpos[swarm.qpos_index[1, 0, 2]] = 7.0
    mujoco.mj_forward(model, data)
    assert data.xpos[swarm.body_ids[1, 0], 2] == pytest.approx(7.0)
    assert model.sensor(
        int(np.flatnonzero(model.sensor_adr == swarm.velocimeter_index[1, 1, 3, 0])[0])
    ).name == ("world_1/drone_1/rotor_vel_3")
    assert model.actuator(int(swarm.actuator_ids[0, 1, 2])).name == "world_0/drone_1/motor_2"
    assert swarm.qvel_index.shape == (2, 2, 6)
    assert swarm.velocimeter_index.shape == (2, 2, 4, 3)


def test_a_swarm_without_motors_keeps_every_other_element_and_index() -> None:
    swarm = build_swarm(2, 3, PAPER_POWER)
    bare = without_motors(swarm)
    full, stripped = swarm.model, bare.model
    assert (stripped.nu, stripped.na, stripped.nsensor) == (0, 0, 0)
    assert full.nu == swarm.n_drones * swarm.vehicle.n_rotors and full.nsensor > 0
    for obj, count in (
        (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
        (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
        (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
        (mujoco.mjtObj.mjOBJ_SITE, "nsite"),
        (mujoco.mjtObj.mjOBJ_CAMERA, "ncam"),
    ):
        n = getattr(full, count)
        assert getattr(stripped, count) == n
        names = [mujoco.mj_id2name(full, obj, i) for i in range(n)]
        assert names == [mujoco.mj_id2name(stripped, obj, i) for i in range(n)]
    np.testing.assert_array_equal(stripped.body_mass, full.body_mass)
    np.testing.assert_array_equal(stripped.body_inertia, full.body_inertia)
    np.testing.assert_array_equal(stripped.jnt_qposadr, full.jnt_qposadr)
    assert bare.vehicle == swarm.vehicle
    np.testing.assert_array_equal(bare.qpos_index, swarm.qpos_index)
    assert swarm.has_motors and not bare.has_motors
    assert np.all(bare.actuator_ids == -1) and np.all(bare.thrust_sensor_index == -1)
    with pytest.raises(ValueError, match="no motors"):
        without_motors(bare)


def test_a_swarm_without_visuals_keeps_its_bodies_joints_and_inertia() -> None:
    swarm = without_motors(build_swarm(2, 3, PAPER_POWER, camera_fovy_deg=50.0))
    flight = without_visuals(swarm)
    full, stripped = swarm.model, flight.model
    drones = swarm.body_ids.ravel()
    one = build_swarm(1, 1, PAPER_POWER)  # what one drone brings
    geoms_per_drone = int(np.isin(one.model.geom_bodyid, one.body_ids).sum())
    assert geoms_per_drone > 0 and one.model.nsite > 0 and one.model.ncam > 0
    assert np.isin(full.geom_bodyid, drones).sum() == 6 * geoms_per_drone
    assert (full.nsite, full.ncam) == (6 * one.model.nsite, 6 * one.model.ncam)
    assert not np.isin(stripped.geom_bodyid, drones).any()
    assert (stripped.nsite, stripped.ncam) == (0, 0)
    assert stripped.ngeom == full.ngeom - 6 * geoms_per_drone  # the ground plane stays
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "jnt_qposadr"):
        np.testing.assert_array_equal(getattr(stripped, field), getattr(full, field))
    np.testing.assert_array_equal(flight.qvel_index, swarm.qvel_index)
    assert flight.vehicle == swarm.vehicle and flight.camera_fovy_deg == 50.0
    assert swarm.has_visuals and not flight.has_visuals
    assert np.all(flight.camera_ids == -1) and np.all(flight.thrust_site_ids == -1)
    with pytest.raises(ValueError, match="without motors that has visuals"):
        without_visuals(flight)
    with pytest.raises(ValueError, match="without motors that has visuals"):
        without_visuals(build_swarm(1, 1, PAPER_POWER))


def test_models_keep_their_visuals_where_they_are_rendered_or_carry_motors() -> None:
    """Without an arena nobody renders the physics models (env.render() composes its own
    scene), so the bemt rotor's models drop the drones' geoms, sites and cameras."""
    assert not _Backend(TWO_UAVS, 2).swarm.has_visuals
    assert _Backend(TWO_UAVS, 1, arena=mujoco.MjSpec()).swarm.has_visuals
    assert _momentum_backend(TWO_UAVS, 2).swarm.has_visuals
    assert _Backend(TWO_UAVS, 2, skip_unused_physics=False).swarm.has_visuals


@pytest.mark.parametrize(
    ("rotor_model", "skip", "motors"),
    [("bemt", True, False), ("bemt", False, True), ("momentum-constant-speed", True, True)],
)
def test_only_the_bemt_rotor_flies_models_without_motors(
    rotor_model: str, skip: bool, motors: bool
) -> None:
    """The bemt rotor applies its own forces, so with skip_unused_physics its models have
    no motors (MuJoCo would compute their moment arms for nothing); the momentum models
    fly the motors."""
    backend = _Backend(TWO_UAVS, 3, rotor_model=rotor_model, skip_unused_physics=skip)
    assert all((model.nu > 0) == motors for model in backend.models)
    assert backend.swarm.has_motors == motors


@pytest.mark.parametrize("power", [PAPER_POWER, ZENG_POWER], ids=["paper", "zeng"])
def test_composed_numbers_match_params(power: PowerParams) -> None:
    swarm = build_swarm(1, 2, power, camera_fovy_deg=55.0)
    vehicle = swarm.vehicle
    assert vehicle.weight_n == pytest.approx(power.weight_n, rel=1e-9)
    assert vehicle.rotor_disc_area_m2 == pytest.approx(power.rotor_disc_area_m2, rel=1e-3)
    expected_km = power.hover_power_w / (
        power.tip_speed_mps / vehicle.rotor_radius_m * vehicle.weight_n
    )
    assert vehicle.yaw_moment_m == pytest.approx(expected_km, rel=1e-12)
    assert expected_km == pytest.approx({"paper": 0.0206, "zeng": 0.0140}[power.name], abs=1e-4)
    assert vehicle.yaw_moment_m == pytest.approx(
        yaw_moment_for_power(vehicle, power.hover_power_w, power.tip_speed_mps)
    )
    np.testing.assert_array_equal(swarm.model.cam_fovy[swarm.camera_ids], 55.0)
    assert swarm.camera_fovy_deg == 55.0
    assert swarm.model.opt.timestep == pytest.approx(0.002)
    assert swarm.model.opt.density == 0.0


def test_dm_control_arena_is_accepted_and_conflicts_refused() -> None:
    from dm_control import mjcf

    arena = mjcf.RootElement(model="arena")
    arena.worldbody.add("geom", name="floor", type="plane", size=[10, 10, 0.1])
    swarm = build_swarm(1, 2, PAPER_POWER, arena=arena)
    assert swarm.model.geom("floor").id >= 0
    assert swarm.model.opt.gravity[2] == pytest.approx(-9.80665)
    arena.option.timestep = 0.01
    with pytest.raises(ValueError, match="timestep"):
        build_swarm(1, 2, PAPER_POWER, arena=arena)


def test_bad_composition_arguments() -> None:
    with pytest.raises(ValueError, match="n_worlds"):
        build_swarm(0, 2, PAPER_POWER)
    with pytest.raises(ValueError, match="n_uavs"):
        build_swarm(1, 2.0, PAPER_POWER)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="camera_fovy_deg"):
        build_swarm(1, 1, PAPER_POWER, camera_fovy_deg=180.0)
    with pytest.raises(ValueError, match="arena"):
        build_swarm(1, 1, PAPER_POWER, arena="highway")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------- backend


@pytest.fixture(scope="module")
def hover_run() -> tuple[MujocoBackend, list, np.ndarray]:
    backend = _momentum_backend(TWO_UAVS, split_worlds=False)  # world 0 whole in backend.data
    start = _start(backend)
    thrust_sums = []

    def record(_: float) -> None:
        data = backend.data
        thrust_sums.append(data.actuator_force.reshape(2, 4).sum(axis=1))

    results = [
        backend.fly_slot(start[..., :2], _all(backend), observer=record, observer_period_s=0.1)
        for _ in range(5)
    ]
    return backend, results, np.array(thrust_sums)


def test_hover_holds_position_for_20_s(hover_run) -> None:
    backend, results, thrust_sums = hover_run
    start = np.array([[[100.0, 100.0, 50.0], [150.0, 100.0, 50.0]]])
    assert backend.time_s == pytest.approx(20.0)
    for result in results:
        np.testing.assert_allclose(result.position_m, start, atol=0.05)
        assert np.all(result.extras["peak_tilt_deg"] < 0.5)
        assert np.all(result.flight_time_s == 0.0)
        np.testing.assert_allclose(result.hover_time_s, 4.0)
    assert thrust_sums.shape == (200, 2)
    np.testing.assert_allclose(thrust_sums, backend.vehicle.weight_n, rtol=1e-3)


def test_hover_power_is_p0_plus_pi(hover_run) -> None:
    _, results, _ = hover_run
    for result in results:
        np.testing.assert_allclose(
            result.energy_hover_j / 4.0, PAPER_POWER.hover_power_w, rtol=1e-3
        )
        np.testing.assert_allclose(
            result.extras["mean_power_w"], PAPER_POWER.hover_power_w, rtol=1e-3
        )
        assert np.all(result.energy_flight_j == 0.0)
        assert set(result.extras) == set(EXTRA_KEYS)
        for value in result.extras.values():
            assert value.shape == (1, 2)


def test_observer_runs_on_its_own_clock() -> None:
    backend = _momentum_backend(ONE_UAV)
    start = _start(backend)
    times: list[float] = []
    backend.fly_slot(start[..., :2], _all(backend), observer=times.append, observer_period_s=0.04)
    np.testing.assert_allclose(times, 0.04 * np.arange(1, 101), atol=1e-9)
    with pytest.raises(ValueError, match="integer multiple"):
        backend.fly_slot(
            start[..., :2], _all(backend), observer=times.append, observer_period_s=0.003
        )
    with pytest.raises(ValueError, match="observer_period_s is required"):
        backend.fly_slot(start[..., :2], _all(backend), observer=times.append)


@pytest.fixture(scope="module")
def hop_40m() -> tuple[MujocoBackend, object]:
    backend = _momentum_backend(ONE_UAV)
    start = _start(backend)
    target = start[..., :2] + np.array([40.0, 0.0])
    return backend, backend.fly_slot(target, _all(backend))


def test_40m_hop_reaches_the_waypoint_in_one_slot(hop_40m) -> None:
    _, result = hop_40m
    assert result.extras["waypoint_reached"][0, 0] == 1.0
    assert result.extras["tracking_error_m"][0, 0] < 0.5
    assert result.flight_time_s[0, 0] == pytest.approx(4.0)  # triangle profile 2 sqrt(d / a)
    # Accelerating at 10 m/s^2 needs about 45 deg of tilt.
    assert 40.0 < result.extras["peak_tilt_deg"][0, 0] < 60.0


def test_40m_hop_energy_against_the_kinematic_model(hop_40m) -> None:
    _, result = hop_40m
    flight, hover = slot_energy_j(40.0, 20.0, 4.0, PAPER_POWER)
    kinematic = float(flight + hover)
    physical = float(result.energy_j[0, 0])
    ratio = physical / kinematic
    print(f"40 m hop: physics {physical:.1f} J, eq. 5 {kinematic:.1f} J, ratio {ratio:.3f}")
    # Most of the 408 J of kinetic energy comes back while braking (the tilted-back disc takes
    # power from the air), so the ratio stays near 1. The committed ladder report states the
    # same hop (a consistency check between the report and the code, same loop):
    assert 1.0 < ratio < 1.2
    assert ratio == pytest.approx(
        _ladder_hop_ratio("momentum-constant-speed", 20.0, 40.0), rel=1e-6
    )
    terms = result.extras
    total = terms["energy_induced_j"] + terms["energy_profile_j"] + terms["energy_axial_j"]
    np.testing.assert_allclose(terms["energy_unclamped_j"], total)
    # Clamping drops only negative rotor powers, so it can only raise the energy.
    assert np.all(result.energy_j >= terms["energy_unclamped_j"] - 1e-9)


def test_warm_started_induced_velocity_matches_a_cold_solve(hop_40m) -> None:
    backend, _ = hop_40m
    hub, thrust = backend.rotor_inflow_mps(), backend.rotor_thrusts_n()
    cold = RotorPowerModel.from_params(
        PAPER_POWER, hover_thrust_n=backend.vehicle.hover_thrust_n, newton_steps=50
    ).induced_velocity_mps(thrust, hub[..., 2], np.hypot(hub[..., 0], hub[..., 1]))
    # One warm-started Newton step per sample (PhysicsParams.induced_newton_steps) tracks the root to 1e-4.
    np.testing.assert_allclose(backend.induced_velocities_mps(), cold, rtol=1e-3)


def test_energy_audit_thrust_work_equals_mechanical_energy_plus_drag() -> None:
    """Integral of sum_i T_i V_perp,i = delta (kinetic + potential) + drag loss, within 1 %."""
    backend = _momentum_backend(ONE_UAV)
    _start(backend)
    # Start 10 m below the scenario altitude: the slot is a 30 m hop with a 10 m climb.
    data, swarm = backend.data, backend.swarm
    data.qpos[swarm.qpos_index[0, 0, 2]] = 40.0
    mujoco.mj_forward(backend.model, data)
    backend.reference.hold(np.array([[100.0, 100.0, 40.0]]), 0.0)
    result = backend.fly_slot(np.array([[[130.0, 100.0]]]), _all(backend))
    vehicle = backend.vehicle
    qvel = data.qvel[swarm.qvel_index[0, 0]]
    kinetic = (
        0.5 * vehicle.mass_kg * qvel[:3] @ qvel[:3]
        + 0.5 * (np.array(vehicle.inertia_kgm2) * qvel[3:]) @ qvel[3:]
    )
    potential = vehicle.weight_n * (data.qpos[swarm.qpos_index[0, 0, 2]] - 40.0)
    drag = result.extras["energy_drag_j"][0, 0]
    thrust_work = result.extras["energy_axial_j"][0, 0]
    expected = kinetic + potential + drag
    print(f"audit: thrust work {thrust_work:.2f} J, dE + drag {expected:.2f} J")
    assert potential > 190.0 and drag > 40.0
    assert thrust_work == pytest.approx(expected, rel=0.01)


def test_power_sampling_rate_does_not_matter() -> None:
    """Once per control period (the default) vs after every physics step."""
    energies = []
    for every_step in (False, True):
        backend = _momentum_backend(ONE_UAV, power_every_physics_step=every_step)
        start = _start(backend)
        energies.append(
            backend.fly_slot(start[..., :2] + np.array([30.0, 0.0]), _all(backend)).energy_j
        )
    np.testing.assert_allclose(energies[0], energies[1], rtol=1e-4)


def test_same_inputs_give_identical_trajectories() -> None:
    runs = []
    for _ in range(2):
        backend = _momentum_backend(TWO_UAVS, 2)
        start = _start(backend)
        result = backend.fly_slot(start[..., :2] + np.array([25.0, -10.0]), np.ones((2, 2), bool))
        runs.append((result, np.array(backend.data.qpos), np.array(backend.data.act)))
    (first, qpos_a, act_a), (second, qpos_b, act_b) = runs
    np.testing.assert_array_equal(qpos_a, qpos_b)
    np.testing.assert_array_equal(act_a, act_b)
    np.testing.assert_array_equal(first.energy_j, second.energy_j)
    for key in EXTRA_KEYS:
        np.testing.assert_array_equal(first.extras[key], second.extras[key])


def test_physics_chunks_equal_one_model() -> None:
    results = []
    for per_model in (2, None):
        backend = _momentum_backend(TWO_UAVS, 3, drones_per_model=per_model)
        assert backend.n_physics_models == (3 if per_model else 1)
        start = _start(backend)
        target = start[..., :2] + np.array([[[20.0, 0.0]], [[0.0, 15.0]], [[-5.0, 5.0]]])
        results.append(backend.fly_slot(target, np.ones((3, 2), bool)))
    np.testing.assert_allclose(results[0].position_m, results[1].position_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(results[0].energy_j, results[1].energy_j, rtol=1e-12)
    chunked = _momentum_backend(TWO_UAVS, 3, drones_per_model=2)
    # Names carry the batch-wide world index in every chunk: chunk k holds world k only.
    for k, model in enumerate(chunked.models):
        for world in range(3):
            for drone in range(2):
                body = mujoco.mj_name2id(
                    model, mujoco.mjtObj.mjOBJ_BODY, f"world_{world}/drone_{drone}/quadrotor"
                )
                assert (body >= 0) == (world == k), (k, world, drone)


@pytest.mark.parametrize("rotor_model", ["bemt", "momentum-constant-speed"])
def test_a_world_split_over_models_flies_bit_identically(rotor_model: str) -> None:
    """split_worlds puts one world's drones into several MuJoCo models (one per thread); no
    contact is possible between drones, so every trajectory and energy is unchanged."""
    config = MAUPConfig().with_scenario(n_uavs=3)
    runs = []
    for split in (False, True):
        backend = _Backend(config, 1, rotor_model=rotor_model, threads=2, split_worlds=split)
        assert backend.n_physics_models == (2 if split else 1)
        start = _start(backend)
        results = [
            backend.fly_slot(
                start[..., :2] + np.array([[[25.0, -10.0], [0.0, 30.0], [-20.0, 5.0]]]),
                _all(backend),
            ),
            backend.fly_slot(start[..., :2], _all(backend)),
        ]
        runs.append((results, backend.positions_m(), backend.orientations_wxyz()))
    (split_off, p_a, q_a), (split_on, p_b, q_b) = runs
    np.testing.assert_array_equal(p_a, p_b)
    np.testing.assert_array_equal(q_a, q_b)
    for a, b in zip(split_off, split_on, strict=True):
        np.testing.assert_array_equal(a.energy_j, b.energy_j)
        for key in EXTRA_KEYS:
            np.testing.assert_array_equal(a.extras[key], b.extras[key])
    split = _Backend(config, 1, threads=2, split_worlds=True)
    names = [
        [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, model.nbody)]
        for model in split.models
    ]
    assert names == [["drone_0/quadrotor", "drone_1/quadrotor"], ["drone_2/quadrotor"]]


def test_the_default_threads_respect_the_physics_threads_variable(monkeypatch) -> None:
    from maup_mj.mujoco_arguments import PHYSICS_THREADS_VARIABLE, available_cores, default_threads

    monkeypatch.delenv(PHYSICS_THREADS_VARIABLE, raising=False)
    assert default_threads() == available_cores()
    monkeypatch.setenv(PHYSICS_THREADS_VARIABLE, "1")
    assert default_threads() == 1 and _Backend(TWO_UAVS, 1).threads == 1
    monkeypatch.setenv(PHYSICS_THREADS_VARIABLE, str(available_cores() + 7))
    assert default_threads() == available_cores()
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(PHYSICS_THREADS_VARIABLE, bad)
        with pytest.raises(ValueError, match=f"{PHYSICS_THREADS_VARIABLE} = '{bad}' must be"):
            default_threads()


def test_the_threads_cap_holds_inside_its_block_and_is_undone_after(monkeypatch) -> None:
    from maup_mj.mujoco_arguments import (
        PHYSICS_THREADS_VARIABLE,
        available_cores,
        default_threads,
        physics_threads_cap,
    )

    monkeypatch.delenv(PHYSICS_THREADS_VARIABLE, raising=False)
    with physics_threads_cap(1):
        assert default_threads() == 1 and _Backend(TWO_UAVS, 1).threads == 1
    assert PHYSICS_THREADS_VARIABLE not in os.environ
    monkeypatch.setenv(PHYSICS_THREADS_VARIABLE, "3")
    with physics_threads_cap(None):
        assert os.environ[PHYSICS_THREADS_VARIABLE] == "3"
    with physics_threads_cap(1):
        assert default_threads() == 1
    assert os.environ[PHYSICS_THREADS_VARIABLE] == "3"
    assert default_threads() == min(3, available_cores())
    with pytest.raises(ValueError, match="threads must be an int >= 1"), physics_threads_cap(0):
        pass
    assert os.environ[PHYSICS_THREADS_VARIABLE] == "3"


def test_one_world_is_split_over_the_threads_by_default() -> None:
    assert _Backend(TWO_UAVS, 1, threads=2).n_physics_models == 2
    assert _Backend(TWO_UAVS, 1, threads=1).n_physics_models == 1
    assert _Backend(TWO_UAVS, 1, threads=2, split_worlds=False).n_physics_models == 1


def test_worlds_are_not_split_with_enough_worlds_or_one_drone() -> None:
    assert _Backend(TWO_UAVS, 2, threads=2, split_worlds=True).n_physics_models == 1
    assert _Backend(ONE_UAV, 1, threads=2, split_worlds=True).n_physics_models == 1
    # A split keeps drones_per_model too: 20 drones on 2 threads make 3 models of 7, 7, 6.
    large = _Backend(MAUPConfig().with_scenario(n_uavs=20), threads=2, split_worlds=True)
    assert [model.nbody - 1 for model in large.models] == [7, 7, 6]


@pytest.mark.parametrize("rotor_model", ["bemt", "momentum-constant-speed"])
def test_skipping_unused_mujoco_stages_changes_nothing(rotor_model: str) -> None:
    """The disable bits of flight_disable_flags, and with the bemt rotor the models without
    motors and visuals, leave two slots bit-identical."""
    bits = mujoco.mjtDisableBit
    runs = []
    for skip in (True, False):
        backend = _Backend(TWO_UAVS, 2, rotor_model=rotor_model, skip_unused_physics=skip)
        start = _start(backend)
        flags = backend.models[0].opt.disableflags
        results = [
            backend.fly_slot(start[..., :2] + np.array([25.0, -10.0]), _all(backend)),
            backend.fly_slot(start[..., :2] + np.array([-5.0, 30.0]), _all(backend)),
        ]
        assert (backend.models[0].nu == 0) == (skip and rotor_model == "bemt")
        assert backend.swarm.has_visuals == (not skip or rotor_model != "bemt")
        runs.append((flags, results, np.array(backend.data.qpos), np.array(backend.data.qvel)))
    (skipped, fast, qpos_a, qvel_a), (full, slow, qpos_b, qvel_b) = runs
    always = (
        int(bits.mjDSBL_CONTACT)
        | int(bits.mjDSBL_CONSTRAINT)
        | int(bits.mjDSBL_SPRING)
        | int(bits.mjDSBL_DAMPER)
    )
    rotor = int(bits.mjDSBL_SENSOR) | int(bits.mjDSBL_ACTUATION)
    assert skipped & always == always and full & always == 0
    assert bool(skipped & rotor) == (rotor_model == "bemt")
    np.testing.assert_array_equal(qpos_a, qpos_b)
    np.testing.assert_array_equal(qvel_a, qvel_b)
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(a.energy_j, b.energy_j)
        for key in EXTRA_KEYS:
            np.testing.assert_array_equal(a.extras[key], b.extras[key])


def test_contacts_stay_on_when_a_drone_can_collide() -> None:
    swarm = build_swarm(1, 2, PAPER_POWER)
    model = swarm.model
    assert contact_impossible(model)
    model.geom_contype[model.geom_bodyid == int(swarm.body_ids[0, 0])] = 1
    assert not contact_impossible(model)
    flags = flight_disable_flags(model, rotor_forces_applied=True)
    assert not flags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert flags & int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


def test_passive_forces_stay_on_when_the_model_has_damping_or_a_medium() -> None:
    bits = mujoco.mjtDisableBit
    passive = int(bits.mjDSBL_SPRING) | int(bits.mjDSBL_DAMPER)
    model = build_swarm(1, 1, PAPER_POWER).model
    assert flight_disable_flags(model, rotor_forces_applied=True) & passive == passive
    model.dof_damping[3] = 1e-4
    assert flight_disable_flags(model, rotor_forces_applied=True) & passive == 0
    model = build_swarm(1, 1, PAPER_POWER).model
    model.opt.density = 1.2  # MuJoCo's fluid model would now act on the drone
    assert flight_disable_flags(model, rotor_forces_applied=True) & passive == 0


def test_bemt_hover_shaft_power_is_the_propeller_hover_point() -> None:
    """Consistency check: hovering on the bemt rotor costs the tabulated propeller's hover
    shaft power (4 x Q Omega at m g / 4), and the battery pays more than the shaft gets."""
    from maup_mj.bemt import hover_point
    from maup_mj.propeller import load_propeller

    backend = MujocoBackend(ONE_UAV, rotor_model="bemt")
    start = backend.reset(np.array([[[100.0, 100.0]]]))
    result = backend.fly_slot(start[..., :2], np.ones((1, 1), bool))
    point = hover_point(load_propeller(), backend.vehicle.hover_thrust_n)
    shaft_w = result.extras["energy_shaft_j"][0, 0] / ONE_UAV.scenario.slot_s
    assert shaft_w == pytest.approx(4.0 * point.power_w, rel=0.01)
    electrical_w = result.energy_j[0, 0] / ONE_UAV.scenario.slot_s
    assert shaft_w < electrical_w < 2.0 * shaft_w
    assert result.extras["energy_electrical_j"][0, 0] == pytest.approx(result.energy_j[0, 0])
    np.testing.assert_allclose(result.position_m, start, atol=0.02)


def test_bemt_hop_reaches_the_waypoint() -> None:
    backend = MujocoBackend(ONE_UAV, rotor_model="bemt")
    start = backend.reset(np.array([[[100.0, 100.0]]]))
    result = backend.fly_slot(start[..., :2] + np.array([30.0, 0.0]), np.ones((1, 1), bool))
    # The reference arrives (triangle profile, 2 sqrt(d / a_max) = 3.46 s); the vehicle on its
    # motors lags it by the rotor-speed response, so only the reference arrival is exact.
    assert result.extras["arrival_time_s"][0, 0] == pytest.approx(2.0 * math.sqrt(3.0), abs=0.01)
    assert result.extras["residual_distance_m"][0, 0] == 0.0
    assert result.position_m[0, 0, 0] == pytest.approx(130.0, abs=1.0)
    assert result.extras["peak_tilt_deg"][0, 0] > 10.0


@pytest.mark.parametrize("mode", ["stop", "through"])
def test_reference_velocity_is_continuous_across_slots(mode: str) -> None:
    """Straight 40 m hops at V = 10 m/s: no reference speed jump at any slot boundary (one
    control period of acceleration at most); in through mode the waypoints are reached at
    the slot ends after the first (which starts from rest)."""
    config = ONE_UAV.with_scenario(speed_mps=10.0)
    backend = MujocoBackend(config, rotor_model="momentum-constant-speed", waypoint_mode=mode)
    position = backend.reset(np.array([[[50.0, 100.0]]]))
    reached = []
    for _ in range(4):
        result = backend.fly_slot(position[..., :2] + np.array([40.0, 0.0]), np.ones((1, 1), bool))
        assert result.extras["reference_speed_jump_mps"][0, 0] <= 0.1
        reached.append(result.extras["waypoint_reached"][0, 0])
        position = result.position_m
    if mode == "through":
        assert reached[1:] == [1.0, 1.0, 1.0]
    else:
        # d / V + V / a_max = 5 s > tau: a stop-mode 40 m hop at 10 m/s never finishes.
        assert reached == [0.0, 0.0, 0.0, 0.0]
        assert result.extras["residual_distance_m"][0, 0] > 0.5


def test_inactive_uavs_hover_and_report_zeros() -> None:
    backend = _momentum_backend(TWO_UAVS)
    start = _start(backend)
    active = np.array([[True, False]])
    result = backend.fly_slot(start[..., :2] + np.array([20.0, 0.0]), active)
    np.testing.assert_allclose(result.position_m[0, 1], start[0, 1], atol=0.05)
    assert result.position_m[0, 0, 0] == pytest.approx(start[0, 0, 0] + 20.0, abs=0.5)
    assert result.energy_j[0, 1] == 0.0 and result.flight_time_s[0, 1] == 0.0
    assert result.hover_time_s[0, 1] == 0.0
    assert all(value[0, 1] == 0.0 for value in result.extras.values())
    assert result.energy_j[0, 0] > 0.0


def test_wind_costs_power_and_is_held_against() -> None:
    calm = _momentum_backend(ONE_UAV)
    windy = _momentum_backend(ONE_UAV, wind_mps=(6.0, 0.0, 0.0))
    for backend in (calm, windy):
        _start(backend)
        backend.fly_slot(np.array([[[100.0, 100.0]]]), _all(backend))  # settle
    calm_result = calm.fly_slot(np.array([[[100.0, 100.0]]]), _all(calm))
    windy_result = windy.fly_slot(np.array([[[100.0, 100.0]]]), _all(windy))
    np.testing.assert_allclose(windy_result.position_m[0, 0], [100.0, 100.0, 50.0], atol=0.1)
    drag = 0.5 * 1.225 * PAPER_POWER.flat_plate_area_m2 * 36.0
    tilt = math.degrees(math.atan2(drag, windy.vehicle.weight_n))
    assert windy_result.extras["peak_tilt_deg"][0, 0] == pytest.approx(tilt, abs=0.2)
    # Holding station in wind is forward flight through the air: less power than hover.
    assert windy_result.energy_j[0, 0] < calm_result.energy_j[0, 0]


# ------------------------------------------------------------------------------ divergence


def test_non_finite_state_raises() -> None:
    backend = _momentum_backend(TWO_UAVS, split_worlds=False)  # world 0 whole in backend.data
    start = _start(backend)
    backend.data.qvel[backend.swarm.qvel_index[0, 1, 0]] = np.nan
    with pytest.raises(SimulationDivergedError, match=r"world 0, drone 1 \('drone_1/'\)"):
        backend.fly_slot(start[..., :2], _all(backend))


def test_unstable_attitude_loop_raises() -> None:
    gains = ControllerGains(
        attitude=AttitudeGains(kp_roll_pitch_per_s=200.0, max_rate_roll_pitch_radps=100.0)
    )
    backend = _momentum_backend(ONE_UAV, gains=gains)
    start = _start(backend)
    with pytest.raises(SimulationDivergedError, match="tilted past 90 deg") as error:
        backend.fly_slot(start[..., :2] + np.array([10.0, 0.0]), _all(backend))
    assert isinstance(error.value, RuntimeError)
    assert "slot started at 0.000 s" in str(error.value)


def test_mujoco_warning_raises() -> None:
    backend = _momentum_backend(ONE_UAV)
    start = _start(backend)
    backend.data.ctrl[0] = np.nan  # MuJoCo zeroes a bad control and counts a warning
    mujoco.mj_step(backend.model, backend.data)
    with pytest.raises(SimulationDivergedError, match="mjWARN_BADCTRL"):
        backend.fly_slot(start[..., :2], _all(backend))


# ---------------------------------------------------------------------------- bad arguments


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"control_hz": 300.0},
            r"0.00333333 s must be an integer multiple of the physics timestep 0.002 s",
        ),
        ({"control_hz": 1000.0}, "integer multiple of the physics timestep"),
        ({"control_hz": 0.0}, "control_hz"),
        (
            {"control_hz": 500.0 / 3.0},
            "slot duration 4 s must be an integer multiple of the control period 0.006 s",
        ),
        ({"max_accel_mps2": -1.0}, "max_accel_mps2"),
        ({"rotor_speed_mode": "variable"}, "rotor_speed_mode"),
        ({"wind_mps": (1.0, 2.0)}, "wind_mps"),
        ({"gains": "fast"}, "gains"),
        ({"drones_per_model": 0}, "drones_per_model"),
        ({"n_worlds": 0}, "n_worlds"),
    ],
)
def test_bad_construction_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _momentum_backend(TWO_UAVS, **kwargs)


def test_bad_slot_arguments() -> None:
    backend = _momentum_backend(TWO_UAVS)
    with pytest.raises(ValueError, match="reset"):
        backend.fly_slot(np.zeros((1, 2, 2)), _all(backend))
    with pytest.raises(ValueError, match="start_xy_m"):
        backend.reset(np.zeros((1, 3, 2)))
    start = _start(backend)
    with pytest.raises(ValueError, match="target_xy_m"):
        backend.fly_slot(np.zeros((2, 2)), _all(backend))
    with pytest.raises(ValueError, match="target_xy_m"):
        backend.fly_slot(np.full((1, 2, 2), np.nan), _all(backend))
    with pytest.raises(ValueError, match="active"):
        backend.fly_slot(start[..., :2], np.ones((1, 2)))
    with pytest.raises(ValueError, match="observer_period_s was given"):
        backend.fly_slot(start[..., :2], _all(backend), observer_period_s=0.04)


@pytest.mark.parametrize("rotor_model", ["bemt", "momentum-constant-speed"])
def test_the_fuselage_drag_is_the_airframe_s_with_bemt_and_the_power_set_s_with_momentum(
    rotor_model: str,
) -> None:
    """The bemt vehicle is one airframe: a power set with another d0 (as the fitted set has)
    changes the energy model, not the drag the drone flies with; the momentum models fly
    eq. 4's vehicle, whose parasite power is that drag's."""
    other = replace(PAPER_POWER, name="other-d0", fuselage_drag_ratio=1.32)
    backend = MujocoBackend(replace(MAUPConfig(), power=other), 1, rotor_model=rotor_model)
    try:
        drag_set = PAPER_POWER if rotor_model == "bemt" else other
        expected = 0.5 * drag_set.air_density_kgpm3 * drag_set.flat_plate_area_m2
        assert backend.drag_coefficient_kgpm == pytest.approx(expected, rel=1e-15)
        mass = backend.vehicle.mass_kg
        assert backend.controller.params.drag_per_mass == backend.drag_coefficient_kgpm / mass
    finally:
        backend.close()
