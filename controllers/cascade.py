"""Cascaded PID flight controller for N quadrotors, vectorised (no loop over drones).

Loop chain (docs/physics.md, "Low-level control"):

1. position P with velocity feedforward: v_cmd = v_ref + K_p (p_ref - p); the horizontal norm
   of v_cmd is clipped to the reference's speed limit (the cruise speed V) and to
   ``max_speed_xy_mps``, the vertical part to ``max_speed_z_mps``;
2. velocity PI with conditional-integration anti-windup, plus acceleration feedforward a_ref
   and fuselage-drag feedforward c |v_ref| v_ref / m. The vertical command is clipped first,
   then the horizontal norm to the smallest of ``max_accel_xy_mps2``, the tilt limit
   (a_z + g) tan(max_tilt) and the collective-thrust limit;
3. thrust vector F = m (a_cmd + g z_world) gives the desired body z axis; with the yaw
   reference it defines the desired attitude. The collective thrust is F projected on the
   current body z axis;
4. tilt-prioritised attitude P (reduced-attitude quaternion for roll/pitch, heading error about
   the thrust axis for yaw) -> body-rate command;
5. body-rate PID -> angular acceleration -> torque I alpha (+ omega x I omega);
6. X mixer with saturation priority roll/pitch > collective > yaw, clipped to [0, T_max].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gains import ControllerGains
from .mixer import XMixer
from .rotation import quaternion_to_matrix
from .trajectory import ReferenceSample
from .vehicle import QuadrotorProperties


def _levi_civita() -> np.ndarray:
    epsilon = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        epsilon[i, j, k] = 1.0
        epsilon[i, k, j] = -1.0
    return epsilon


_LEVI_CIVITA = _levi_civita()


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (one einsum: cheaper than np.cross for small N)."""
    return np.einsum("ijk,nj,nk->ni", _LEVI_CIVITA, a, b)


def _clip_inplace(x: np.ndarray, low: np.ndarray | float, high: np.ndarray | float) -> None:
    """np.clip(x, low, high, out=x) without np.clip's Python-level overhead."""
    np.minimum(x, high, out=x)
    np.maximum(x, low, out=x)


def _row_norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ni,ni->n", x, x))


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


class CascadedPIDController:
    """Position -> velocity -> attitude -> body-rate cascade for N identical quadrotors.

    Args:
        props: Vehicle properties.
        gains: Gains and limits.
        n_drones: Number of drones N (>= 1).
        dt_s: Controller period [s] (integrators and the rate derivative use it).

    Call the instance once per controller period with the measured state and the reference.
    """

    def __init__(
        self, props: QuadrotorProperties, gains: ControllerGains, n_drones: int, dt_s: float
    ) -> None:
        if not isinstance(props, QuadrotorProperties):
            raise ValueError(f"props must be a QuadrotorProperties, got {type(props).__name__}")
        if not isinstance(gains, ControllerGains):
            raise ValueError(f"gains must be a ControllerGains, got {type(gains).__name__}")
        if isinstance(n_drones, bool) or not isinstance(n_drones, int | np.integer) or n_drones < 1:
            raise ValueError(f"n_drones must be an int >= 1, got {n_drones!r}")
        if not (np.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        self.props = props
        self.gains = gains
        self.n_drones = int(n_drones)
        self.dt_s = float(dt_s)
        self.mixer = XMixer(props)

        g = gains
        self._g = props.gravity_mps2
        self._mass = props.mass_kg
        self._drag_per_mass = props.drag_coefficient_kgpm / props.mass_kg
        self._inertia = props.inertia_kgm2.copy()
        self._kp_pos = np.array([g.position.kp_per_s, g.position.kp_per_s, g.position.kp_z_per_s])
        v = g.velocity
        self._kp_vel = np.array([v.kp_xy_per_s, v.kp_xy_per_s, v.kp_z_per_s])
        self._ki_vel_dt = np.array([v.ki_xy_per_s2, v.ki_xy_per_s2, v.ki_z_per_s2]) * self.dt_s
        self._vel_integral_limit = np.array(
            [v.integral_limit_xy_mps2, v.integral_limit_xy_mps2, v.integral_limit_z_mps2]
        )
        a = g.attitude
        self._two_kp_tilt = 2.0 * a.kp_roll_pitch_per_s
        self._kp_yaw = a.kp_yaw_per_s
        self._max_rate = np.array(
            [a.max_rate_roll_pitch_radps, a.max_rate_roll_pitch_radps, a.max_rate_yaw_radps]
        )
        r = g.rate
        self._kp_rate = np.array([r.kp_roll_pitch_per_s, r.kp_roll_pitch_per_s, r.kp_yaw_per_s])
        self._ki_rate_dt = (
            np.array([r.ki_roll_pitch_per_s2, r.ki_roll_pitch_per_s2, r.ki_yaw_per_s2]) * self.dt_s
        )
        self._kd_rate_per_dt = np.array([r.kd_roll_pitch, r.kd_roll_pitch, r.kd_yaw]) / self.dt_s
        self._rate_integral_limit = r.integral_limit_radps2
        self._max_accel_up = g.max_accel_z_mps2
        self._max_accel_down = min(g.max_accel_z_mps2, 0.9 * self._g)
        self._tan_tilt = float(np.tan(g.max_tilt_rad))
        self._max_thrust_accel = g.max_collective_fraction * 4.0 * props.thrust_max_n / self._mass
        if self._max_thrust_accel <= self._g:
            raise ValueError(
                f"max_collective_fraction {g.max_collective_fraction} leaves "
                f"{self._max_thrust_accel * self._mass} N of collective thrust, not enough to "
                f"hover ({props.weight_n} N)"
            )
        self._max_accel_up = min(self._max_accel_up, self._max_thrust_accel - self._g)

        n = self.n_drones
        self._vel_integral = np.zeros((n, 3))
        self._rate_integral = np.zeros((n, 3))
        self._prev_omega = np.zeros((n, 3))
        self._has_prev = np.zeros((n, 1))

    @property
    def velocity_integral_mps2(self) -> np.ndarray:
        """Integral term of the velocity loop, (N, 3) [m/s^2] (a copy)."""
        return self._vel_integral.copy()

    @property
    def rate_integral_radps2(self) -> np.ndarray:
        """Integral term of the body-rate loop, (N, 3) [rad/s^2] (a copy)."""
        return self._rate_integral.copy()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the integrators and the rate-derivative memory of all drones or the masked ones.

        Args:
            mask: Optional (N,) bool array selecting the drones to reset.
        """
        if mask is None:
            sel: slice | np.ndarray = slice(None)
        else:
            sel = np.asarray(mask)
            if sel.shape != (self.n_drones,) or sel.dtype != np.bool_:
                raise ValueError(
                    f"mask must be a bool array of shape ({self.n_drones},), got "
                    f"{sel.dtype} {sel.shape}"
                )
        self._vel_integral[sel] = 0.0
        self._rate_integral[sel] = 0.0
        self._prev_omega[sel] = 0.0
        self._has_prev[sel] = 0.0

    def _check_inputs(self, state: DroneState, ref: ReferenceSample) -> None:
        n = self.n_drones
        vec3, quat = (n, 3), (n, 4)
        for name, value, shape in (
            ("state.position_m", state.position_m, vec3),
            ("state.velocity_mps", state.velocity_mps, vec3),
            ("state.quaternion_wxyz", state.quaternion_wxyz, quat),
            ("state.angular_velocity_radps", state.angular_velocity_radps, vec3),
            ("ref.position_m", ref.position_m, vec3),
            ("ref.velocity_mps", ref.velocity_mps, vec3),
            ("ref.acceleration_mps2", ref.acceleration_mps2, vec3),
        ):
            if np.shape(value) != shape:
                raise ValueError(f"{name} must have shape {shape}, got {np.shape(value)}")
        if ref.speed_limit_mps is not None and np.shape(ref.speed_limit_mps) != (n,):
            raise ValueError(
                f"ref.speed_limit_mps must have shape ({n},), got {np.shape(ref.speed_limit_mps)}"
            )

    def __call__(
        self,
        state: DroneState,
        ref: ReferenceSample,
        yaw_ref_rad: float | np.ndarray = 0.0,
    ) -> ControlOutput:
        """One controller step.

        Args:
            state: Measured state of the N drones.
            ref: Reference sample for the same instant.
            yaw_ref_rad: Heading reference [rad] about world z, scalar or (N,).

        Returns:
            Rotor thrust commands and diagnostics.
        """
        self._check_inputs(state, ref)
        g = self._g
        rot = quaternion_to_matrix(state.quaternion_wxyz)
        omega = np.asarray(state.angular_velocity_radps, dtype=np.float64)
        v_ref = np.asarray(ref.velocity_mps, dtype=np.float64)

        # Position P + velocity feedforward, with speed limits.
        v_cmd = v_ref + self._kp_pos * (ref.position_m - state.position_m)
        limit = self.gains.max_speed_xy_mps
        if ref.speed_limit_mps is not None:
            limit = np.minimum(ref.speed_limit_mps, limit)
        speed_xy = np.hypot(v_cmd[:, 0], v_cmd[:, 1])
        v_cmd[:, :2] *= np.minimum(1.0, limit / np.maximum(speed_xy, 1e-9))[:, None]
        _clip_inplace(v_cmd[:, 2], -self.gains.max_speed_z_mps, self.gains.max_speed_z_mps)

        # Velocity PI + acceleration and drag feedforward.
        v_err = v_cmd - state.velocity_mps
        accel = (
            ref.acceleration_mps2
            + (self._drag_per_mass * _row_norm(v_ref))[:, None] * v_ref
            + self._kp_vel * v_err
            + self._vel_integral
        )
        az_free = accel[:, 2].copy()
        _clip_inplace(accel[:, 2], -self._max_accel_down, self._max_accel_up)
        lift = accel[:, 2] + g
        xy_limit = np.minimum(
            np.minimum(self.gains.max_accel_xy_mps2, lift * self._tan_tilt),
            np.sqrt(np.maximum(self._max_thrust_accel**2 - lift**2, 0.0)),
        )
        accel_xy = np.hypot(accel[:, 0], accel[:, 1])
        xy_scale = np.minimum(1.0, xy_limit / np.maximum(accel_xy, 1e-9))
        accel[:, :2] *= xy_scale[:, None]
        # Conditional integration: freeze the axes whose command was limited.
        free = np.empty((self.n_drones, 3))
        free[:, :2] = (xy_scale >= 1.0)[:, None]
        free[:, 2] = accel[:, 2] == az_free
        self._vel_integral += free * self._ki_vel_dt * v_err
        _clip_inplace(self._vel_integral, -self._vel_integral_limit, self._vel_integral_limit)

        # Thrust vector -> desired body z; collective on the current body z.
        force = accel * self._mass
        force[:, 2] += self._mass * g
        z_des = force / _row_norm(force)[:, None]
        body_z = rot[:, :, 2]
        collective = np.maximum(np.einsum("ni,ni->n", force, body_z), 0.0)

        # Roll/pitch: body-frame quaternion (w, a, b, 0) taking body z onto z_des.
        z_des_body = np.einsum("nij,ni->nj", rot, z_des)
        qw = 1.0 + z_des_body[:, 2]
        qa = -z_des_body[:, 1]
        qb = z_des_body[:, 0]
        norm = np.sqrt(qw * qw + qa * qa + qb * qb)
        flipped = norm < 1e-9  # upside down: any horizontal axis; roll about body x
        qa = np.where(flipped, 1.0, qa)
        norm = np.where(flipped, 1.0, norm)
        qw, qa, qb = qw / norm, qa / norm, qb / norm
        rate_cmd = np.empty((self.n_drones, 3))
        rate_cmd[:, 0] = self._two_kp_tilt * qa
        rate_cmd[:, 1] = self._two_kp_tilt * qb
        # Yaw: heading error about z_des between the tilt-corrected body x and the desired x.
        yaw = np.asarray(yaw_ref_rad, dtype=np.float64)
        if yaw.ndim != 0 and yaw.shape != (self.n_drones,):
            raise ValueError(
                f"yaw_ref_rad must be a scalar or shape ({self.n_drones},), got {yaw.shape}"
            )
        heading = np.zeros((self.n_drones, 3))
        heading[:, 0] = np.cos(yaw)
        heading[:, 1] = np.sin(yaw)
        y_des = _cross(z_des, heading)
        y_des /= np.maximum(_row_norm(y_des), 1e-9)[:, None]
        x_des = _cross(y_des, z_des)
        tilt_x_body = np.stack([1.0 - 2.0 * qb * qb, 2.0 * qa * qb, -2.0 * qw * qb], axis=1)
        x_tilted = np.einsum("nij,nj->ni", rot, tilt_x_body)
        yaw_error = np.arctan2(
            np.einsum("ni,ni->n", _cross(x_tilted, x_des), z_des),
            np.einsum("ni,ni->n", x_tilted, x_des),
        )
        rate_cmd[:, 2] = self._kp_yaw * yaw_error
        _clip_inplace(rate_cmd, -self._max_rate, self._max_rate)

        # Body-rate PID (derivative on measurement) -> torque.
        rate_err = rate_cmd - omega
        omega_dot = (omega - self._prev_omega) * self._has_prev
        alpha = self._kp_rate * rate_err + self._rate_integral - self._kd_rate_per_dt * omega_dot
        torques = self._inertia * alpha
        if self.gains.gyroscopic_feedforward:
            torques += _cross(omega, self._inertia * omega)
        thrusts, saturated = self.mixer.thrusts(collective, torques)

        self._rate_integral += (~saturated)[:, None] * self._ki_rate_dt * rate_err
        _clip_inplace(self._rate_integral, -self._rate_integral_limit, self._rate_integral_limit)
        self._prev_omega[:] = omega
        self._has_prev[:] = 1.0
        tilt = np.arccos(np.minimum(np.maximum(rot[:, 2, 2], -1.0), 1.0))
        return ControlOutput(
            thrusts_n=thrusts,
            tilt_rad=tilt,
            saturated=saturated,
            accel_cmd_mps2=accel,
            collective_n=collective,
            torques_nm=torques,
            rate_cmd_radps=rate_cmd,
        )
