"""NumPy oracle of the cascaded PID and X mixer (:mod:`maup_mj.controllers.cascade`), vectorised.

The package computes the cascade once, in numba kernels; this independent NumPy formulation
(its own derived constants, allocation and saturation arithmetic, vectorised over drones
instead of looping) is what tests/test_compiled.py checks them against to ~1e-9.

Loop chain and saturation priority as in the package's module docstring.
"""

from __future__ import annotations

import numpy as np
from maup_mj.controllers import (
    ControllerGains,
    ControlOutput,
    DroneState,
    QuadrotorProperties,
    ReferenceSample,
    quaternion_to_matrix,
)


class XMixer:
    """Maps (collective thrust, body torques) to four rotor thrusts and back.

    The allocation matrix A (4 x 4) gives the wrench of rotor thrusts t (each along body +z at
    hub position r_i): collective = sum t_i, tau_x = sum r_iy t_i, tau_y = -sum r_ix t_i,
    tau_z = sum s_i k_m t_i.

    Saturation (:meth:`thrusts`) keeps, in this order of priority:

    1. roll/pitch torque: if the spread of the roll/pitch part alone exceeds [0, T_max], both
       torques are scaled down together (their ratio and signs are kept);
    2. collective thrust: shifted (along the pure-collective direction of A^-1) into the range
       that leaves the roll/pitch part inside [0, T_max];
    3. yaw torque: scaled down (towards zero) until every rotor fits.

    Args:
        props: Vehicle properties (rotor positions, yaw signs, k_m, thrust limit).

    Raises:
        ValueError: If the rotor layout cannot produce every wrench (singular allocation).
    """

    def __init__(self, props: QuadrotorProperties) -> None:
        r = props.rotor_positions_m
        allocation = np.stack(
            [np.ones(4), r[:, 1], -r[:, 0], props.yaw_signs * props.yaw_moment_m], axis=0
        )
        inverse = np.linalg.inv(allocation)
        self._thrust_max = props.thrust_max_n
        self._allocation_t = np.ascontiguousarray(allocation.T)  # (4 rotors, 4 wrench)
        self._inverse_t = np.ascontiguousarray(inverse.T)  # (4 wrench, 4 rotors)
        self._collective_dir = inverse[:, 0].copy()  # rotor thrusts per newton of collective
        if np.any(self._collective_dir <= 0.0):
            raise ValueError(
                "rotor layout needs every rotor to carry part of the collective thrust, got "
                f"{self._collective_dir.tolist()} N per N"
            )
        self._roll_pitch_t = np.ascontiguousarray(inverse[:, 1:3].T)  # (2, 4)
        self._yaw_dir = inverse[:, 3].copy()  # (4,)
        self.allocation = allocation
        self.allocation.setflags(write=False)

    @property
    def thrust_max_n(self) -> float:
        """Per-rotor thrust limit [N]."""
        return self._thrust_max

    def wrench(self, thrusts_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Collective thrust (N,) [N] and body torques (N, 3) [N m] of rotor thrusts (N, 4) [N]."""
        thrusts = np.asarray(thrusts_n, dtype=np.float64)
        if thrusts.ndim != 2 or thrusts.shape[1] != 4:
            raise ValueError(f"thrusts_n must have shape (N, 4), got {thrusts.shape}")
        w = thrusts @ self._allocation_t
        return w[:, 0], w[:, 1:]

    def thrusts(
        self, collective_n: np.ndarray, torques_nm: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rotor thrusts for a wrench, with the saturation priority of the class docstring.

        Args:
            collective_n: Collective thrust, (N,) [N].
            torques_nm: Body torques (roll, pitch, yaw), (N, 3) [N m].

        Returns:
            Rotor thrusts (N, 4) [N] inside [0, thrust_max], and (N,) bool that is True where
            the unconstrained allocation had to be changed (any rotor would leave the range).
        """
        collective = np.asarray(collective_n, dtype=np.float64)
        torques = np.asarray(torques_nm, dtype=np.float64)
        if collective.ndim != 1 or torques.shape != (collective.shape[0], 3):
            raise ValueError(
                f"collective_n must be (N,) and torques_nm (N, 3), got {collective.shape} "
                f"and {torques.shape}"
            )
        t_max = self._thrust_max
        roll_pitch = torques[:, :2] @ self._roll_pitch_t  # (N, 4)
        yaw = torques[:, 2:3] * self._yaw_dir  # (N, 4)
        base = roll_pitch + collective[:, None] * self._collective_dir
        raw = base + yaw
        saturated = np.any((raw < -1e-9) | (raw > t_max + 1e-9), axis=1)

        # 1. roll/pitch alone must fit: scale its spread (in collective-normalised units).
        scaled = roll_pitch / self._collective_dir
        low = scaled.min(axis=1)
        high = scaled.max(axis=1)
        room = t_max / self._collective_dir.max()
        spread = high - low
        rp_scale = np.minimum(1.0, room / np.maximum(spread, 1e-12))
        roll_pitch *= rp_scale[:, None]
        low *= rp_scale
        high *= rp_scale
        # 2. collective: the shift c with 0 <= rp + c v <= T_max for every rotor.
        c_min = -low
        c_max = np.min((t_max - roll_pitch) / self._collective_dir, axis=1)
        c = np.maximum(np.minimum(collective, np.maximum(c_max, c_min)), c_min)
        base = roll_pitch + c[:, None] * self._collective_dir
        # 3. yaw: largest k in [0, 1] keeping base + k yaw inside [0, T_max].
        headroom = np.where(yaw > 0.0, t_max - base, -base)
        ratio = np.divide(headroom, yaw, out=np.full_like(yaw, np.inf), where=np.abs(yaw) > 1e-15)
        k = np.maximum(np.minimum(ratio.min(axis=1), 1.0), 0.0)
        out = base + k[:, None] * yaw
        np.minimum(out, t_max, out=out)
        np.maximum(out, 0.0, out=out)
        return out, saturated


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


class NumpyCascadedPIDController:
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
        """Zero the integrators and the rate-derivative memory of all drones or the masked
        ones (input checks are the package controller's; this oracle only computes)."""
        sel: slice | np.ndarray = slice(None) if mask is None else np.asarray(mask)
        self._vel_integral[sel] = 0.0
        self._rate_integral[sel] = 0.0
        self._prev_omega[sel] = 0.0
        self._has_prev[sel] = 0.0

    def __call__(
        self,
        state: DroneState,
        ref: ReferenceSample,
        yaw_ref_rad: float | np.ndarray = 0.0,
    ) -> ControlOutput:
        """One step of the same cascade, in NumPy (rotor thrusts and diagnostics)."""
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
