"""Line-of-sight UAV-to-base-station link (eqs. 1-3 of the paper), vectorised."""

from __future__ import annotations

import numpy as np

from maup_mj.params import CommParams


def link_distance_m(
    uav_xy_m: np.ndarray, altitude_m: float, base_station_xy_m: tuple[float, float]
) -> np.ndarray:
    """3-D distance sqrt(|U_j - U_B|^2 + H^2) from each UAV to the ground base station [m].

    Args:
        uav_xy_m: Horizontal UAV positions, shape (..., 2) [m].
    """
    delta = np.asarray(uav_xy_m, dtype=float) - np.asarray(base_station_xy_m, dtype=float)
    return np.sqrt(np.sum(delta * delta, axis=-1) + altitude_m * altitude_m)


def received_power_w(distance_m: np.ndarray, comm: CommParams) -> np.ndarray:
    """Free-space received power P_r = P_t G (lambda / (4 pi d))^2 (eq. 1) [W]."""
    ratio = comm.wavelength_m / (4.0 * np.pi * np.asarray(distance_m, dtype=float))
    return comm.tx_power_w * comm.antenna_gain * ratio * ratio


def sinr(received_w: np.ndarray, transmitting: np.ndarray, comm: CommParams) -> np.ndarray:
    """Signal-to-interference-plus-noise ratio of each UAV's uplink (eq. 2) [-].

    The interference at the base station for UAV j is the received power of every other
    transmitting UAV of the same world.

    Args:
        received_w: Received power per UAV, shape (..., M) [W].
        transmitting: Bool mask (..., M) of UAVs that transmit (still in their episode).
    """
    power = np.where(transmitting, received_w, 0.0)
    interference = power.sum(axis=-1, keepdims=True) - power
    return power / (interference + comm.noise_power_w)


def shannon_rate_bps(sinr_linear: np.ndarray, comm: CommParams) -> np.ndarray:
    """Achievable rate R = b log2(1 + SINR) (eq. 3) [bit/s]."""
    return comm.bandwidth_hz * np.log2(1.0 + sinr_linear)
