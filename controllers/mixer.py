"""Control allocation for a quadrotor: collective thrust and body torques <-> rotor thrusts."""

from __future__ import annotations

import numpy as np

from .vehicle import QuadrotorProperties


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
        if np.linalg.matrix_rank(allocation) < 4:
            raise ValueError(
                f"rotor layout {r.tolist()} with yaw signs {props.yaw_signs.tolist()} gives a "
                "singular allocation matrix"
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
