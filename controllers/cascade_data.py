"""Data of the cascaded PID controller: states, references, constants, memory, diagnostics.

:class:`CascadeParams` holds the derived constants (built by :func:`cascade_params` from a
vehicle, its gains and the controller period), :class:`CascadeMemory` the integrators and
rate memory, :class:`CascadeDiagnostics` what one step reports, :class:`ReferenceSample` the
reference of every drone at one instant. The kernels of :mod:`maup_mj.controllers.cascade`
take these named tuples; :class:`DroneState` and :class:`ControlOutput` are the Python API's
(:class:`maup_mj.controllers.pid.CascadedPIDController`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, TypeVar

import numpy as np

from .gains import ControllerGains
from .vehicle import QuadrotorProperties


@dataclass(frozen=True)
class DroneState:
    """Measured state of N drones.

    Attributes:
        position_m: Centre-of-mass position in the world frame, (N, 3) [m].
        velocity_mps: Linear velocity in the world frame, (N, 3) [m/s].
        quaternion_wxyz: Attitude, body to world, MuJoCo order (w, x, y, z), (N, 4).
        angular_velocity_radps: Angular velocity in the body frame, (N, 3) [rad/s].
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    quaternion_wxyz: np.ndarray
    angular_velocity_radps: np.ndarray


@dataclass(frozen=True)
class ControlOutput:
    """One controller step for N drones.

    Attributes:
        thrusts_n: Rotor thrust commands, clipped to [0, thrust_max], (N, 4) [N].
        tilt_rad: Current tilt (angle between body z and world z), (N,) [rad].
        saturated: True where any rotor command had to be clipped this step, (N,).
        accel_cmd_mps2: Commanded acceleration after all limits, (N, 3) [m/s^2].
        collective_n: Collective thrust command before the mixer, (N,) [N].
        torques_nm: Body torque command before the mixer, (N, 3) [N m].
        rate_cmd_radps: Body-rate command of the attitude loop, (N, 3) [rad/s].
    """

    thrusts_n: np.ndarray
    tilt_rad: np.ndarray
    saturated: np.ndarray
    accel_cmd_mps2: np.ndarray
    collective_n: np.ndarray | None = None
    torques_nm: np.ndarray | None = None
    rate_cmd_radps: np.ndarray | None = None


class ReferenceSample(NamedTuple):
    """Reference for every drone at one instant (the kernels take it with every field set).

    Attributes:
        position_m: Reference position, (N, 3) [m].
        velocity_mps: Reference velocity, (N, 3) [m/s].
        acceleration_mps2: Reference acceleration, (N, 3) [m/s^2].
        speed_limit_mps: Bound for the horizontal velocity command, (N,) [m/s] (the cruise
            speed; inf for none); None in :meth:`CascadedPIDController.__call__`: none.
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    speed_limit_mps: np.ndarray | None = None

    @classmethod
    def hover(cls, position_m: np.ndarray) -> ReferenceSample:
        """Hover at rest at ``position_m`` (N, 3) [m]."""
        position = np.array(position_m, dtype=np.float64)
        if position.ndim != 2 or position.shape[1] != 3:
            raise ValueError(f"position_m must have shape (N, 3), got {position.shape}")
        zeros = np.zeros_like(position)
        return cls(position_m=position, velocity_mps=zeros, acceleration_mps2=zeros.copy())


class CascadeParams(NamedTuple):
    """Derived constants of the cascade and its mixer (see :func:`cascade_params`).

    Per-axis (x, y, z) constants are 3-tuples of floats, mixer rows 4-tuples over the rotors:
    tuples, not arrays, so that compiled code reads them without reference counting.

    Attributes:
        kp_pos: Position gains [1/s]. kp_vel: Velocity gains [1/s].
        ki_vel_dt: Velocity integral gains times the period [1/s].
        vel_integral_limit: Velocity integral bounds [m/s^2].
        max_rate: Body-rate command bounds [rad/s]. kp_rate: Rate gains [1/s].
        ki_rate_dt: Rate integral gains times the period [1/s].
        kd_rate_per_dt: Rate derivative gains over the period [1/s].
        inertia: Principal moments of inertia [kg m^2].
        mix_roll, mix_pitch: Rotor thrust per N m of roll / pitch torque [1/m].
        mix_collective: Rotor thrust per N of collective [-]. mix_yaw: per N m of yaw [1/m].
        gravity: g [m/s^2]. mass: [kg]. drag_per_mass: c / m [1/m].
        max_speed_xy, max_speed_z: Velocity command bounds [m/s].
        max_accel_down, max_accel_up, max_accel_xy: Acceleration command bounds [m/s^2].
        tan_tilt: tan(max tilt) [-]. max_thrust_accel: Largest collective over m [m/s^2].
        two_kp_tilt: 2 x roll/pitch attitude gain [1/s]. kp_yaw: Yaw attitude gain [1/s].
        rate_integral_limit: Rate integral bound [rad/s^2]. thrust_max: Per rotor [N].
        roll_pitch_room: thrust_max / max(mix_collective), in collective-normalised units [N].
        gyroscopic: Add omega x (I omega) to the torque command.
    """

    kp_pos: tuple[float, float, float]
    kp_vel: tuple[float, float, float]
    ki_vel_dt: tuple[float, float, float]
    vel_integral_limit: tuple[float, float, float]
    max_rate: tuple[float, float, float]
    kp_rate: tuple[float, float, float]
    ki_rate_dt: tuple[float, float, float]
    kd_rate_per_dt: tuple[float, float, float]
    inertia: tuple[float, float, float]
    mix_roll: tuple[float, float, float, float]
    mix_pitch: tuple[float, float, float, float]
    mix_collective: tuple[float, float, float, float]
    mix_yaw: tuple[float, float, float, float]
    gravity: float
    mass: float
    drag_per_mass: float
    max_speed_xy: float
    max_speed_z: float
    max_accel_down: float
    max_accel_up: float
    max_accel_xy: float
    tan_tilt: float
    max_thrust_accel: float
    two_kp_tilt: float
    kp_yaw: float
    rate_integral_limit: float
    thrust_max: float
    roll_pitch_room: float
    gyroscopic: bool


class CascadeMemory(NamedTuple):
    """Per-drone state the cascade carries between steps.

    Attributes:
        velocity_integral_mps2: Integral term of the velocity loop, (N, 3) [m/s^2].
        rate_integral_radps2: Integral term of the body-rate loop, (N, 3) [rad/s^2].
        previous_omega_radps: Body rates of the previous step, (N, 3) [rad/s].
        has_previous: 1.0 once a previous rate sample exists, else 0.0, (N,) (it multiplies
            the rate derivative).
    """

    velocity_integral_mps2: np.ndarray
    rate_integral_radps2: np.ndarray
    previous_omega_radps: np.ndarray
    has_previous: np.ndarray


class CascadeDiagnostics(NamedTuple):
    """What one cascade step reports per drone (see :class:`ControlOutput`).

    Attributes:
        tilt_rad: (N,) [rad]. accel_cmd_mps2: (N, 3) [m/s^2]. collective_n: (N,) [N].
        torques_nm: (N, 3) [N m]. rate_cmd_radps: (N, 3) [rad/s]. saturated: (N,) bool.
    """

    tilt_rad: np.ndarray
    accel_cmd_mps2: np.ndarray
    collective_n: np.ndarray
    torques_nm: np.ndarray
    rate_cmd_radps: np.ndarray
    saturated: np.ndarray


_Rows = TypeVar("_Rows", ReferenceSample, CascadeMemory, CascadeDiagnostics)


def new_cascade_memory(n_drones: int) -> CascadeMemory:
    """Zeroed memory of ``n_drones`` drones (no previous rate sample)."""
    n = check_drone_count(n_drones)
    return CascadeMemory(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n))


def new_cascade_diagnostics(n_drones: int) -> CascadeDiagnostics:
    """Zeroed diagnostics buffers of ``n_drones`` drones."""
    n = check_drone_count(n_drones)
    return CascadeDiagnostics(
        np.zeros(n),
        np.zeros((n, 3)),
        np.zeros(n),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros(n, dtype=np.bool_),
    )


def new_reference_sample(n_drones: int) -> ReferenceSample:
    """A reference buffer of ``n_drones`` drones at rest at the origin, no speed limit."""
    n = check_drone_count(n_drones)
    return ReferenceSample(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, np.inf))


def rows_of(arrays: _Rows, rows: slice) -> _Rows:
    """Views of the rows ``rows`` of every array of a per-drone tuple (writes go through)."""
    return type(arrays)(*(array[rows] for array in arrays))


def check_drone_count(n_drones: int) -> int:
    if isinstance(n_drones, bool) or not isinstance(n_drones, int | np.integer) or n_drones < 1:
        raise ValueError(f"n_drones must be an int >= 1, got {n_drones!r}")
    return int(n_drones)


def _floats(values: np.ndarray | list[float], length: int) -> tuple[float, ...]:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != (length,):
        raise ValueError(f"expected {length} values, got shape {array.shape}")
    return tuple(float(value) for value in array)


def allocation_matrix(props: QuadrotorProperties) -> np.ndarray:
    """The X layout's allocation matrix A (4 wrench rows x 4 rotors).

    Rotor thrusts t (each along body +z at hub r_i) give collective = sum t_i,
    tau_x = sum r_iy t_i, tau_y = -sum r_ix t_i and tau_z = sum s_i k_m t_i.

    Raises:
        ValueError: If the rotor layout cannot produce every wrench (singular matrix).
    """
    r = props.rotor_positions_m
    allocation = np.stack(
        [np.ones(4), r[:, 1], -r[:, 0], props.yaw_signs * props.yaw_moment_m], axis=0
    )
    if np.linalg.matrix_rank(allocation) < 4:
        raise ValueError(
            f"rotor layout {r.tolist()} with yaw signs {props.yaw_signs.tolist()} gives a "
            "singular allocation matrix"
        )
    return allocation


def cascade_params(
    props: QuadrotorProperties, gains: ControllerGains, dt_s: float
) -> CascadeParams:
    """The cascade's constants for a vehicle, its gains and the controller period ``dt_s`` [s].

    Raises:
        ValueError: On a wrong type, a bad period, a singular rotor layout, a rotor that
            carries no collective thrust, or a collective limit below the hover thrust.
    """
    if not isinstance(props, QuadrotorProperties):
        raise ValueError(f"props must be a QuadrotorProperties, got {type(props).__name__}")
    if not isinstance(gains, ControllerGains):
        raise ValueError(f"gains must be a ControllerGains, got {type(gains).__name__}")
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    dt = float(dt_s)
    g = props.gravity_mps2
    mass = props.mass_kg
    max_thrust_accel = gains.max_collective_fraction * 4.0 * props.thrust_max_n / mass
    if max_thrust_accel <= g:
        raise ValueError(
            f"max_collective_fraction {gains.max_collective_fraction} leaves "
            f"{max_thrust_accel * mass} N of collective thrust, not enough to hover "
            f"({props.weight_n} N)"
        )
    inverse = np.linalg.inv(allocation_matrix(props))
    collective_dir = inverse[:, 0]
    if np.any(collective_dir <= 0.0):
        raise ValueError(
            "rotor layout needs every rotor to carry part of the collective thrust, got "
            f"{collective_dir.tolist()} N per N"
        )
    position, v, a, r = gains.position, gains.velocity, gains.attitude, gains.rate
    return CascadeParams(
        kp_pos=_floats([position.kp_per_s, position.kp_per_s, position.kp_z_per_s], 3),
        kp_vel=_floats([v.kp_xy_per_s, v.kp_xy_per_s, v.kp_z_per_s], 3),
        ki_vel_dt=_floats(np.array([v.ki_xy_per_s2, v.ki_xy_per_s2, v.ki_z_per_s2]) * dt, 3),
        vel_integral_limit=_floats(
            [v.integral_limit_xy_mps2, v.integral_limit_xy_mps2, v.integral_limit_z_mps2], 3
        ),
        max_rate=_floats(
            [a.max_rate_roll_pitch_radps, a.max_rate_roll_pitch_radps, a.max_rate_yaw_radps], 3
        ),
        kp_rate=_floats([r.kp_roll_pitch_per_s, r.kp_roll_pitch_per_s, r.kp_yaw_per_s], 3),
        ki_rate_dt=_floats(
            np.array([r.ki_roll_pitch_per_s2, r.ki_roll_pitch_per_s2, r.ki_yaw_per_s2]) * dt, 3
        ),
        kd_rate_per_dt=_floats(np.array([r.kd_roll_pitch, r.kd_roll_pitch, r.kd_yaw]) / dt, 3),
        inertia=_floats(props.inertia_kgm2, 3),
        mix_roll=_floats(inverse[:, 1], 4),
        mix_pitch=_floats(inverse[:, 2], 4),
        mix_collective=_floats(collective_dir, 4),
        mix_yaw=_floats(inverse[:, 3], 4),
        gravity=float(g),
        mass=float(mass),
        drag_per_mass=float(props.drag_coefficient_kgpm / mass),
        max_speed_xy=float(gains.max_speed_xy_mps),
        max_speed_z=float(gains.max_speed_z_mps),
        max_accel_down=float(min(gains.max_accel_z_mps2, 0.9 * g)),
        max_accel_up=float(min(gains.max_accel_z_mps2, max_thrust_accel - g)),
        max_accel_xy=float(gains.max_accel_xy_mps2),
        tan_tilt=float(np.tan(gains.max_tilt_rad)),
        max_thrust_accel=float(max_thrust_accel),
        two_kp_tilt=float(2.0 * a.kp_roll_pitch_per_s),
        kp_yaw=float(a.kp_yaw_per_s),
        rate_integral_limit=float(r.integral_limit_radps2),
        thrust_max=float(props.thrust_max_n),
        roll_pitch_room=float(props.thrust_max_n / collective_dir.max()),
        gyroscopic=bool(gains.gyroscopic_feedforward),
    )
