"""Tests of the pure-NumPy flight controller (no MuJoCo): mixer, reference, cascade, closed loop.

The closed-loop tests fly a small rigid-body model written here (semi-implicit Euler at 500 Hz,
first-order motor lag 0.04 s, fuselage drag) with the vehicle numbers of docs/paper-model.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from maup_mj.controllers import (
    CascadedPIDController,
    ControllerGains,
    DroneState,
    PositionGains,
    QuadrotorProperties,
    RateGains,
    ReferenceSample,
    VelocityGains,
    WaypointReference,
    XMixer,
    quaternion_to_matrix,
    yaw_to_quaternion,
)

GRAVITY = 9.81
MOTOR_LAG_S = 0.04
PHYSICS_DT_S = 0.002
CONTROL_DT_S = 0.004  # 250 Hz


def design_vehicle() -> QuadrotorProperties:
    """The docs/paper-model.md vehicle (test values; the project reads them from the MJCF)."""
    return QuadrotorProperties.x_layout(
        mass_kg=2.0387,
        inertia_kgm2=[0.0325, 0.0325, 0.0635],
        arm_length_m=0.32,
        yaw_moment_m=0.0206,
        thrust_max_n=12.5,
        gravity_mps2=GRAVITY,
        drag_coefficient_kgpm=0.5 * 1.225 * 0.01509,
    )


class RigidBodyQuadrotors:
    """N independent rigid quadrotors: motor lag, thrust along body z, drag, Euler's equations."""

    def __init__(self, props: QuadrotorProperties, n: int) -> None:
        self.props = props
        self.allocation = XMixer(props).allocation
        self.position = np.zeros((n, 3))
        self.velocity = np.zeros((n, 3))
        self.quaternion = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.omega = np.zeros((n, 3))
        self.thrust = np.full((n, 4), props.hover_thrust_n)
        self._lag = 1.0 - math.exp(-PHYSICS_DT_S / MOTOR_LAG_S)

    def state(self) -> DroneState:
        return DroneState(
            self.position.copy(), self.velocity.copy(), self.quaternion.copy(), self.omega.copy()
        )

    def step(self, thrust_cmd: np.ndarray) -> None:
        p, dt = self.props, PHYSICS_DT_S
        self.thrust += self._lag * (thrust_cmd - self.thrust)
        wrench = self.thrust @ self.allocation.T
        rot = quaternion_to_matrix(self.quaternion)
        accel = rot[:, :, 2] * (wrench[:, 0] / p.mass_kg)[:, None]
        accel[:, 2] -= p.gravity_mps2
        speed = np.linalg.norm(self.velocity, axis=1, keepdims=True)
        accel -= p.drag_coefficient_kgpm / p.mass_kg * speed * self.velocity
        inertia = p.inertia_kgm2
        omega_dot = (wrench[:, 1:] - np.cross(self.omega, inertia * self.omega)) / inertia
        self.velocity += accel * dt
        self.position += self.velocity * dt
        self.omega += omega_dot * dt
        w, x, y, z = self.quaternion.T
        ox, oy, oz = self.omega.T
        q_dot = 0.5 * np.stack(
            [
                -x * ox - y * oy - z * oz,
                w * ox + y * oz - z * oy,
                w * oy + z * ox - x * oz,
                w * oz + x * oy - y * ox,
            ],
            axis=1,
        )
        self.quaternion += q_dot * dt
        self.quaternion /= np.linalg.norm(self.quaternion, axis=1, keepdims=True)


def fly(
    sim: RigidBodyQuadrotors,
    controller: CascadedPIDController,
    reference: WaypointReference,
    duration_s: float,
    yaw_ref_rad: float | np.ndarray = 0.0,
) -> dict[str, np.ndarray]:
    """Closed loop, controller at 250 Hz with zero-order hold; logs at the controller rate."""
    steps_per_control = round(CONTROL_DT_S / PHYSICS_DT_S)
    n_control = round(duration_s / CONTROL_DT_S)
    log: dict[str, list[np.ndarray]] = {
        key: [] for key in ("t", "position", "velocity", "tilt", "saturated", "quaternion")
    }
    for k in range(n_control):
        t = k * CONTROL_DT_S
        out = controller(sim.state(), reference.sample(t), yaw_ref_rad)
        log["t"].append(np.array(t))
        log["position"].append(sim.position.copy())
        log["velocity"].append(sim.velocity.copy())
        log["tilt"].append(out.tilt_rad)
        log["saturated"].append(out.saturated)
        log["quaternion"].append(sim.quaternion.copy())
        for _ in range(steps_per_control):
            sim.step(out.thrusts_n)
    return {key: np.stack(values) for key, values in log.items()}


def hover_state(n: int, altitude_m: float = 50.0) -> DroneState:
    position = np.zeros((n, 3))
    position[:, 2] = altitude_m
    quaternion = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return DroneState(position, np.zeros((n, 3)), quaternion, np.zeros((n, 3)))


@pytest.fixture
def props() -> QuadrotorProperties:
    return design_vehicle()


# --- vehicle and gains -----------------------------------------------------------------------


def test_properties_are_read_only_floats(props: QuadrotorProperties) -> None:
    assert props.inertia_kgm2.dtype == np.float64
    with pytest.raises(ValueError):
        props.rotor_positions_m[0, 0] = 1.0
    assert props.hover_thrust_n == pytest.approx(2.0387 * GRAVITY / 4)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mass_kg", -1.0),
        ("mass_kg", float("nan")),
        ("inertia_kgm2", np.array([0.1, 0.1])),
        ("inertia_kgm2", np.array([0.1, -0.1, 0.1])),
        ("rotor_positions_m", np.zeros((3, 3))),
        ("yaw_signs", np.array([1.0, 1.0, 1.0, -1.0])),
        ("yaw_signs", np.array([2.0, -2.0, 2.0, -2.0])),
        ("yaw_moment_m", 0.0),
        ("thrust_max_n", 4.0),
        ("gravity_mps2", 0.0),
        ("drag_coefficient_kgpm", -0.1),
    ],
)
def test_properties_reject_bad_values(
    props: QuadrotorProperties, field: str, value: object
) -> None:
    kwargs = {
        "mass_kg": props.mass_kg,
        "inertia_kgm2": props.inertia_kgm2,
        "rotor_positions_m": props.rotor_positions_m,
        "yaw_signs": props.yaw_signs,
        "yaw_moment_m": props.yaw_moment_m,
        "thrust_max_n": props.thrust_max_n,
        "gravity_mps2": props.gravity_mps2,
        "drag_coefficient_kgpm": props.drag_coefficient_kgpm,
    }
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        QuadrotorProperties(**kwargs)  # type: ignore[arg-type]


def test_gains_reject_bad_values() -> None:
    with pytest.raises(ValueError, match="kp_per_s"):
        PositionGains(kp_per_s=-1.0)
    with pytest.raises(ValueError, match="kp_xy_per_s"):
        VelocityGains(kp_xy_per_s=0.0)
    with pytest.raises(ValueError, match="ki_yaw_per_s2"):
        RateGains(ki_yaw_per_s2=-1.0)
    with pytest.raises(ValueError, match="max_tilt_rad"):
        ControllerGains(max_tilt_rad=math.pi / 2)
    with pytest.raises(ValueError, match="max_collective_fraction"):
        ControllerGains(max_collective_fraction=1.5)
    assert VelocityGains(ki_xy_per_s2=0.0).ki_xy_per_s2 == 0.0


def test_quaternion_to_matrix_matches_axis_rotation() -> None:
    angle = 0.7
    q = np.array([[math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]]) * 2.0  # not unit
    rot = quaternion_to_matrix(q)[0]
    expected = np.array(
        [[1, 0, 0], [0, math.cos(angle), -math.sin(angle)], [0, math.sin(angle), math.cos(angle)]]
    )
    np.testing.assert_allclose(rot, expected, atol=1e-12)
    rng = np.random.default_rng(0)
    rots = quaternion_to_matrix(rng.normal(size=(5, 4)))
    np.testing.assert_allclose(
        rots @ rots.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rots.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(rots), 1.0)
    yaw = quaternion_to_matrix(yaw_to_quaternion(np.array([0.5])))[0]
    np.testing.assert_allclose(yaw[:2, 0], [math.cos(0.5), math.sin(0.5)])


# --- mixer -----------------------------------------------------------------------------------


def test_mixer_round_trip_unsaturated(props: QuadrotorProperties) -> None:
    mixer = XMixer(props)
    rng = np.random.default_rng(1)
    collective = rng.uniform(15.0, 30.0, size=64)
    torques = rng.uniform(-0.3, 0.3, size=(64, 3)) * np.array([1.0, 1.0, 0.3])
    thrusts, saturated = mixer.thrusts(collective, torques)
    assert not saturated.any()
    back_collective, back_torques = mixer.wrench(thrusts)
    np.testing.assert_allclose(back_collective, collective, atol=1e-9)
    np.testing.assert_allclose(back_torques, torques, atol=1e-9)


def test_mixer_hover_is_equal_thrust(props: QuadrotorProperties) -> None:
    thrusts, saturated = XMixer(props).thrusts(np.array([props.weight_n]), np.zeros((1, 3)))
    np.testing.assert_allclose(thrusts, props.hover_thrust_n)
    assert not saturated[0]


def test_mixer_saturation_priority(props: QuadrotorProperties) -> None:
    mixer = XMixer(props)
    t_max = props.thrust_max_n
    collective = np.array([20.0, 20.0, 60.0, 20.0, 0.0])
    torques = np.array(
        [
            [0.5, -0.3, 3.0],  # moderate roll/pitch, impossible yaw: yaw is cut
            [20.0, 10.0, 0.5],  # impossible roll/pitch: scaled together, sign kept
            [0.2, 0.0, 0.0],  # collective above 4 T_max
            [-2.5, 0.5, -0.4],  # needs the collective moved to keep roll
            [0.3, 0.2, 0.1],  # zero collective: roll/pitch still delivered
        ]
    )
    thrusts, saturated = mixer.thrusts(collective, torques)
    assert saturated.all()
    assert np.all(thrusts >= 0.0)
    assert np.all(thrusts <= t_max + 1e-12)
    got_collective, got_torques = mixer.wrench(thrusts)
    # Case 0: roll/pitch and collective exact, yaw reduced but same sign.
    np.testing.assert_allclose(got_torques[0, :2], torques[0, :2], atol=1e-9)
    assert got_collective[0] == pytest.approx(20.0)
    assert 0.0 < got_torques[0, 2] < torques[0, 2]
    # Case 1: roll/pitch direction kept, magnitude reduced, yaw given up first.
    ratio = got_torques[1, :2] / torques[1, :2]
    assert ratio[0] == pytest.approx(ratio[1]) and 0.0 < ratio[0] < 1.0
    # Case 2: collective clipped to 4 T_max minus what roll needs.
    assert got_torques[2, 0] == pytest.approx(0.2)
    assert got_collective[2] < 4 * t_max
    # Case 3: roll kept in full (collective may move), pitch too.
    np.testing.assert_allclose(got_torques[3, :2], torques[3, :2], atol=1e-9)
    # Case 4: roll/pitch kept, collective raised from 0 to make room.
    np.testing.assert_allclose(got_torques[4, :2], torques[4, :2], atol=1e-9)
    assert got_collective[4] > 0.0


def test_mixer_rejects_bad_shapes(props: QuadrotorProperties) -> None:
    mixer = XMixer(props)
    with pytest.raises(ValueError, match="torques_nm"):
        mixer.thrusts(np.ones(3), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="thrusts_n"):
        mixer.wrench(np.ones((2, 3)))


# --- reference trajectory --------------------------------------------------------------------


def dense_samples(reference: WaypointReference, t_end: float, dt: float = 1e-3):
    times = np.arange(0.0, t_end, dt)
    samples = [reference.sample(t) for t in times]
    pos = np.stack([s.position_m for s in samples])
    vel = np.stack([s.velocity_mps for s in samples])
    acc = np.stack([s.acceleration_mps2 for s in samples])
    return times, pos, vel, acc


def test_reference_arrival_time_trapezoid_and_triangle() -> None:
    v_max, a_max = 20.0, 10.0
    distances = np.array([100.0, 40.0, 10.0, 0.0])  # trapezoid, boundary, triangle, none
    start = np.zeros((4, 3))
    goal = np.zeros((4, 3))
    goal[:, 0] = distances * 0.6
    goal[:, 1] = distances * 0.8
    t0 = 1.5
    reference = WaypointReference(4, acceleration_lead_s=0.0)
    reference.plan(start, goal, t0, v_max, a_max)
    expected = np.where(
        distances >= v_max**2 / a_max,
        distances / v_max + v_max / a_max,
        2.0 * np.sqrt(distances / a_max),
    )
    np.testing.assert_allclose(reference.arrival_time_s, t0 + expected)
    np.testing.assert_allclose(expected[:3], [7.0, 4.0, 2.0])
    at_arrival = [reference.sample(t) for t in reference.arrival_time_s]
    for i, sample in enumerate(at_arrival):
        np.testing.assert_allclose(sample.position_m[i], goal[i], atol=1e-9)
        np.testing.assert_allclose(sample.velocity_mps[i], 0.0, atol=1e-9)
    # Before t0: the start; long after: the goal at rest.
    early, late = reference.sample(0.0), reference.sample(100.0)
    np.testing.assert_allclose(early.position_m, start)
    np.testing.assert_allclose(late.position_m, goal)
    np.testing.assert_allclose(late.velocity_mps, 0.0)
    np.testing.assert_allclose(late.acceleration_mps2, 0.0)


def test_reference_respects_limits_and_is_consistent() -> None:
    rng = np.random.default_rng(2)
    n = 6
    start = rng.uniform(-50.0, 50.0, size=(n, 3))
    goal = start + rng.uniform(-60.0, 60.0, size=(n, 3))
    v_max = rng.uniform(5.0, 30.0, size=n)
    a_max = rng.uniform(2.0, 12.0, size=n)
    reference = WaypointReference(n, acceleration_lead_s=0.0)
    reference.plan(start, goal, 0.2, v_max, a_max)
    dt = 1e-3
    _, pos, vel, acc = dense_samples(reference, reference.arrival_time_s.max() + 0.5, dt)
    speed = np.linalg.norm(vel, axis=2)
    assert np.all(speed <= v_max + 1e-9)
    assert np.all(np.linalg.norm(acc, axis=2) <= a_max + 1e-9)
    # Velocity is the derivative of position (the midpoint rule is exact except across an
    # acceleration step, where it errs by at most a_max dt / 4), acceleration of velocity.
    np.testing.assert_allclose(
        np.diff(pos, axis=0) / dt, 0.5 * (vel[1:] + vel[:-1]), atol=a_max.max() * dt / 4 + 1e-6
    )
    vel_rate = np.diff(vel, axis=0) / dt
    acc_mid = 0.5 * (acc[1:] + acc[:-1])
    smooth = np.all(np.abs(np.diff(acc, axis=0)) < 1e-9, axis=2)
    np.testing.assert_allclose(vel_rate[smooth], acc_mid[smooth], atol=1e-6)
    # Straight line: every sample lies on the segment.
    direction = (goal - start) / np.linalg.norm(goal - start, axis=1, keepdims=True)
    offset = pos - start
    along = np.einsum("tni,ni->tn", offset, direction)
    np.testing.assert_allclose(offset, along[..., None] * direction, atol=1e-9)
    assert np.all(along >= -1e-9)
    assert np.all(along <= np.linalg.norm(goal - start, axis=1) + 1e-9)


def test_reference_acceleration_lead_previews_the_profile() -> None:
    exact = WaypointReference(1, acceleration_lead_s=0.0)
    lead = WaypointReference(1, acceleration_lead_s=0.2)
    start, goal = np.zeros((1, 3)), np.array([[40.0, 0.0, 0.0]])
    for reference in (exact, lead):
        reference.plan(start, goal, 0.0, 20.0, 10.0)
    for t in (-0.1, 1.0, 1.9, 3.5):
        led, ahead = lead.sample(t), exact.sample(t + 0.2)
        np.testing.assert_allclose(led.acceleration_mps2, ahead.acceleration_mps2)
        np.testing.assert_allclose(led.position_m, exact.sample(t).position_m)


def test_reference_mask_replans_only_selected() -> None:
    reference = WaypointReference(3)
    reference.hold(np.zeros((3, 3)), 0.0)
    goal = np.full((3, 3), 10.0)
    reference.plan(np.zeros((3, 3)), goal, 1.0, 5.0, 2.0, mask=np.array([False, True, False]))
    late = reference.sample(1e3)
    np.testing.assert_allclose(late.position_m[[0, 2]], 0.0)
    np.testing.assert_allclose(late.position_m[1], 10.0)
    assert reference.arrival_time_s[0] == 0.0
    assert reference.arrival_time_s[1] > 1.0
    assert np.isinf(late.speed_limit_mps[0]) and late.speed_limit_mps[1] == 5.0


def test_reference_continuous_flight_segments() -> None:
    v = 15.0
    reference = WaypointReference(1, acceleration_lead_s=0.0)
    start, corner = np.zeros((1, 3)), np.array([[30.0, 0.0, 0.0]])
    reference.plan(start, corner, 0.0, v, 5.0, end_speed_mps=v)
    t_corner = reference.arrival_time_s[0]
    assert t_corner == pytest.approx(30.0 / v + v / (2 * 5.0))  # accelerate, no braking
    past = reference.sample(t_corner + 1.0)  # keeps going past the goal at the end speed
    np.testing.assert_allclose(past.position_m, [[30.0 + v, 0.0, 0.0]])
    np.testing.assert_allclose(past.velocity_mps, [[v, 0.0, 0.0]])
    goal = np.array([[30.0, 45.0, 0.0]])
    reference.plan(corner, goal, t_corner, v, 5.0, start_speed_mps=v, end_speed_mps=v)
    assert reference.arrival_time_s[0] == pytest.approx(t_corner + 45.0 / v)
    mid = reference.sample(t_corner + 1.0)
    np.testing.assert_allclose(mid.velocity_mps, [[0.0, v, 0.0]])
    np.testing.assert_allclose(mid.acceleration_mps2, 0.0)
    # Cruise-to-stop on a segment too short to brake raises.
    with pytest.raises(ValueError, match="too short"):
        reference.plan(goal, goal + np.array([[5.0, 0.0, 0.0]]), 9.0, v, 5.0, start_speed_mps=v)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start_m": np.zeros((3, 2))}, "start_m"),
        ({"goal_m": np.zeros((2, 3))}, "goal_m"),
        ({"goal_m": np.full((3, 3), np.nan)}, "goal_m"),
        ({"v_max_mps": 0.0}, "v_max_mps"),
        ({"v_max_mps": np.ones(2)}, "v_max_mps"),
        ({"a_max_mps2": -1.0}, "a_max_mps2"),
        ({"a_max_mps2": float("inf")}, "a_max_mps2"),
        ({"t0_s": float("nan")}, "t0_s"),
        ({"mask": np.ones(3)}, "mask"),
        ({"mask": np.ones(2, dtype=bool)}, "mask"),
        ({"start_speed_mps": 30.0}, "start_speed_mps"),
        ({"end_speed_mps": -1.0}, "end_speed_mps"),
    ],
)
def test_reference_rejects_bad_inputs(kwargs: dict, match: str) -> None:
    args = {
        "start_m": np.zeros((3, 3)),
        "goal_m": np.ones((3, 3)) * 100.0,
        "t0_s": 0.0,
        "v_max_mps": 20.0,
        "a_max_mps2": 10.0,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        WaypointReference(3).plan(**args)


def test_reference_constructor_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="n_drones"):
        WaypointReference(0)
    with pytest.raises(ValueError, match="acceleration_lead_s"):
        WaypointReference(2, acceleration_lead_s=-0.1)
    with pytest.raises(ValueError, match="t_s"):
        WaypointReference(2).sample(float("nan"))


# --- cascaded controller ---------------------------------------------------------------------


def test_hover_with_zero_error_gives_equal_thrust(props: QuadrotorProperties) -> None:
    n = 4
    controller = CascadedPIDController(props, ControllerGains(), n, CONTROL_DT_S)
    state = hover_state(n)
    for _ in range(3):
        out = controller(state, ReferenceSample.hover(state.position_m))
    np.testing.assert_allclose(out.thrusts_n, props.hover_thrust_n, rtol=1e-12)
    np.testing.assert_allclose(out.torques_nm, 0.0, atol=1e-12)
    np.testing.assert_allclose(out.tilt_rad, 0.0, atol=1e-7)
    np.testing.assert_allclose(out.accel_cmd_mps2, 0.0, atol=1e-12)
    assert not out.saturated.any()


def test_controller_pushes_towards_the_reference(props: QuadrotorProperties) -> None:
    controller = CascadedPIDController(props, ControllerGains(), 1, CONTROL_DT_S)
    state = hover_state(1)
    ref = ReferenceSample.hover(state.position_m + np.array([[1.0, 0.0, 0.5]]))
    out = controller(state, ref)
    assert out.accel_cmd_mps2[0, 0] > 0.0 and out.accel_cmd_mps2[0, 2] > 0.0
    assert out.rate_cmd_radps[0, 1] > 0.0  # pitch nose down (about +y) to accelerate along +x
    assert out.collective_n[0] > props.weight_n


def test_controller_respects_tilt_and_accel_limits(props: QuadrotorProperties) -> None:
    gains = ControllerGains()
    controller = CascadedPIDController(props, gains, 2, CONTROL_DT_S)
    state = hover_state(2)
    far = ReferenceSample.hover(state.position_m + np.array([[1e4, 0.0, 0.0], [0.0, 1e4, -1e3]]))
    out = controller(state, far)
    accel_xy = np.linalg.norm(out.accel_cmd_mps2[:, :2], axis=1)
    assert np.all(accel_xy <= gains.max_accel_xy_mps2 + 1e-9)
    lift = out.accel_cmd_mps2[:, 2] + GRAVITY
    assert np.all(np.arctan2(accel_xy, lift) <= gains.max_tilt_rad + 1e-9)
    assert out.accel_cmd_mps2[1, 2] >= -0.9 * GRAVITY - 1e-9


def test_reset_zeroes_only_masked_integrators(props: QuadrotorProperties) -> None:
    n = 3
    controller = CascadedPIDController(props, ControllerGains(), n, CONTROL_DT_S)
    state = hover_state(n)
    ref = ReferenceSample.hover(state.position_m + np.array([0.3, -0.2, 0.1]))
    yaw = np.array([0.0, 0.1, 0.2])
    for _ in range(20):
        controller(state, ref, yaw)
    before_v = controller.velocity_integral_mps2
    before_r = controller.rate_integral_radps2
    assert np.all(np.abs(before_v) > 0.0)
    assert np.all(np.abs(before_r[:, :2]) > 0.0)
    controller.reset(np.array([True, False, True]))
    np.testing.assert_array_equal(controller.velocity_integral_mps2[[0, 2]], 0.0)
    np.testing.assert_array_equal(controller.rate_integral_radps2[[0, 2]], 0.0)
    np.testing.assert_array_equal(controller.velocity_integral_mps2[1], before_v[1])
    np.testing.assert_array_equal(controller.rate_integral_radps2[1], before_r[1])
    controller.reset()
    np.testing.assert_array_equal(controller.velocity_integral_mps2, 0.0)
    with pytest.raises(ValueError, match="mask"):
        controller.reset(np.array([1, 0, 1]))


def test_controller_rejects_bad_inputs(props: QuadrotorProperties) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        CascadedPIDController(props, ControllerGains(), 2, 0.0)
    with pytest.raises(ValueError, match="n_drones"):
        CascadedPIDController(props, ControllerGains(), 0, CONTROL_DT_S)
    controller = CascadedPIDController(props, ControllerGains(), 2, CONTROL_DT_S)
    good = hover_state(2)
    with pytest.raises(ValueError, match="quaternion_wxyz"):
        bad = DroneState(good.position_m, good.velocity_mps, np.zeros((2, 3)), good.velocity_mps)
        controller(bad, ReferenceSample.hover(good.position_m))
    with pytest.raises(ValueError, match=r"ref\.position_m"):
        controller(good, ReferenceSample.hover(np.zeros((3, 3))))


# --- closed loop -----------------------------------------------------------------------------


def test_closed_loop_40m_hop_reaches_goal(props: QuadrotorProperties) -> None:
    """The paper's slot manoeuvre (docs/paper-model.md): 40 m rest-to-rest at V = 20 m/s, a_max = 10 m/s^2."""
    n = 3
    sim = RigidBodyQuadrotors(props, n)
    sim.position[:, 2] = 50.0
    controller = CascadedPIDController(props, ControllerGains(), n, CONTROL_DT_S)
    reference = WaypointReference(n)
    start = sim.position.copy()
    hops = np.array([[40.0, 0.0, 0.0], [0.0, -40.0, 0.0], [28.28427, 28.28427, 0.0]])
    goal = start + hops
    t0 = 0.2
    reference.plan(start, goal, t0, 20.0, 10.0)
    np.testing.assert_allclose(reference.arrival_time_s, t0 + 4.0, rtol=1e-6)
    log = fly(
        sim, controller, reference, duration_s=t0 + 8.0, yaw_ref_rad=np.array([0.0, 0.5, -1.0])
    )
    assert np.all(np.isfinite(log["position"]))
    error = np.linalg.norm(log["position"] - goal, axis=2)  # (T, N)
    after = log["t"] >= t0 + 6.0
    assert np.all(error[after] < 0.5), error[after].max()
    assert np.all(log["tilt"] <= math.radians(60.0) + 1e-9)
    assert np.abs(log["position"][:, :, 2] - 50.0).max() < 0.5
    assert error[-1].max() < 0.1  # settled and stable at the end
    speed = np.linalg.norm(log["velocity"][-50:], axis=2)
    assert speed.max() < 0.1


def test_closed_loop_hover_holds_and_recovers(props: QuadrotorProperties) -> None:
    n = 2
    sim = RigidBodyQuadrotors(props, n)
    sim.position[:, 2] = 50.0
    hover_point = sim.position.copy()
    # Drone 1 starts knocked: 20 deg roll, 1 rad/s pitch rate, 2 m/s sideways.
    half = math.radians(20.0) / 2
    sim.quaternion[1] = [math.cos(half), math.sin(half), 0.0, 0.0]
    sim.omega[1] = [0.0, 1.0, 0.0]
    sim.velocity[1] = [0.0, 2.0, 0.0]
    controller = CascadedPIDController(props, ControllerGains(), n, CONTROL_DT_S)
    reference = WaypointReference(n)
    reference.hold(hover_point, 0.0)
    log = fly(sim, controller, reference, duration_s=5.0)
    error = np.linalg.norm(log["position"] - hover_point, axis=2)
    assert error[:, 0].max() < 1e-6  # undisturbed drone never moves
    assert error[:, 1].max() < 2.0
    assert error[-1, 1] < 0.05
    assert log["tilt"][-1].max() < math.radians(1.0)
    assert not log["saturated"][:, 0].any()


def test_closed_loop_tracks_yaw_reference(props: QuadrotorProperties) -> None:
    sim = RigidBodyQuadrotors(props, 1)
    controller = CascadedPIDController(props, ControllerGains(), 1, CONTROL_DT_S)
    reference = WaypointReference(1)
    reference.hold(np.zeros((1, 3)), 0.0)
    log = fly(sim, controller, reference, duration_s=4.0, yaw_ref_rad=1.2)
    heading = quaternion_to_matrix(log["quaternion"][-1])[0, :, 0]
    assert math.atan2(heading[1], heading[0]) == pytest.approx(1.2, abs=0.01)
    assert np.linalg.norm(log["position"][-1]) < 0.05


@pytest.mark.parametrize("axis", [0, 2])
def test_closed_loop_position_step_is_well_damped(props: QuadrotorProperties, axis: int) -> None:
    """A 1 m hover-point step (no trajectory): overshoot < 5 %, within 5 % after 2.5 s."""
    sim = RigidBodyQuadrotors(props, 1)
    controller = CascadedPIDController(props, ControllerGains(), 1, CONTROL_DT_S)
    reference = WaypointReference(1)
    target = np.zeros((1, 3))
    target[0, axis] = 1.0
    reference.hold(target, 0.0)
    log = fly(sim, controller, reference, duration_s=3.0)
    moved = log["position"][:, 0, axis]
    assert moved.max() < 1.05
    assert np.all(np.abs(moved[log["t"] >= 2.5] - 1.0) < 0.05)
    others = np.delete(log["position"][:, 0], axis, axis=1)
    assert np.abs(others).max() < 0.01


def test_controller_rejects_bad_yaw_shape(props: QuadrotorProperties) -> None:
    controller = CascadedPIDController(props, ControllerGains(), 2, CONTROL_DT_S)
    state = hover_state(2)
    with pytest.raises(ValueError, match="yaw_ref_rad"):
        controller(state, ReferenceSample.hover(state.position_m), np.zeros(3))
