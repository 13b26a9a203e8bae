"""The paper's closed-form (kinematic) energy model: eqs. 4-6 and the energy lower bound.

All functions are vectorised over NumPy arrays and take SI units.
"""

from __future__ import annotations

import numpy as np

from maup_mj.params import PowerParams, ScenarioParams


def propulsion_power_w(speed_mps: np.ndarray | float, power: PowerParams) -> np.ndarray:
    """Propulsion power P(V) of a rotary-wing UAV in steady level flight (eq. 4).

    P(V) = P0 (1 + 3 V^2 / U_tip^2)
         + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
         + 0.5 d0 rho s A V^3

    Args:
        speed_mps: Horizontal flight speed V [m/s], any shape, V >= 0.
        power: Power parameter set.

    Returns:
        Power [W], same shape as ``speed_mps``.
    """
    v = np.asarray(speed_mps, dtype=float)
    if np.any(v < 0) or not np.all(np.isfinite(v)):
        raise ValueError(f"speed_mps must be finite and >= 0, got {speed_mps!r}")
    blade, induced, parasite = eq4_terms_w(v, power)
    return blade + induced + parasite


def eq4_terms_w(
    speed_mps: np.ndarray | float, power: PowerParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three terms of eq. 4 [W]: blade profile, induced and parasite power, each the
    shape of ``speed_mps`` [m/s] (their sum is :func:`propulsion_power_w`)."""
    v = np.asarray(speed_mps, dtype=float)
    v2 = v * v
    v0_2 = power.mean_induced_velocity_mps**2
    blade = power.blade_profile_power_w * (1.0 + 3.0 * v2 / power.tip_speed_mps**2)
    induced = power.induced_power_w * np.sqrt(
        np.sqrt(1.0 + v2 * v2 / (4.0 * v0_2 * v0_2)) - v2 / (2.0 * v0_2)
    )
    parasite = (
        0.5
        * power.fuselage_drag_ratio
        * power.air_density_kgpm3
        * power.rotor_solidity
        * power.rotor_disc_area_m2
        * v2
        * v
    )
    return blade, induced, parasite


def flight_time_s(distance_m: np.ndarray | float, speed_mps: float, slot_s: float) -> np.ndarray:
    """Flight time T_f = d / V within one slot, capped at the slot duration tau [s]."""
    return np.minimum(np.asarray(distance_m, dtype=float) / speed_mps, slot_s)


def slot_energy_j(
    distance_m: np.ndarray | float, speed_mps: float, slot_s: float, power: PowerParams
) -> tuple[np.ndarray, np.ndarray]:
    """Energy of one slot (eq. 5): flying d at speed V, then hovering for the rest of tau.

    E = P(V) T_f + P(0) T_h with T_f = d / V (at most tau) and T_h = tau - T_f.

    Args:
        distance_m: Distance flown in the slot d [m], any shape, d >= 0.
        speed_mps: Flight speed V [m/s].
        slot_s: Slot duration tau [s].
        power: Power parameter set.

    Returns:
        (flight energy P(V) T_f, hover energy P(0) T_h), each [J] with the shape of
        ``distance_m``. Their sum is the slot energy.
    """
    d = np.asarray(distance_m, dtype=float)
    if np.any(d < 0):
        raise ValueError(f"distance_m must be >= 0, got min {d.min()!r}")
    t_flight = flight_time_s(d, speed_mps, slot_s)
    p_flight = propulsion_power_w(speed_mps, power)
    return p_flight * t_flight, power.hover_power_w * (slot_s - t_flight)


def episode_energy_j(
    distances_m: np.ndarray, speed_mps: float, slot_s: float, power: PowerParams
) -> np.ndarray:
    """Episode energy of each UAV (eq. 6): sum of slot energies over the last axis [J].

    Args:
        distances_m: Distances flown per slot, shape (..., T) [m].
    """
    flight, hover = slot_energy_j(distances_m, speed_mps, slot_s, power)
    return (flight + hover).sum(axis=-1)


def crossover_speed_mps(power: PowerParams, upper_mps: float = 60.0) -> float:
    """Speed V* > 0 at which P(V*) = P(0) [m/s], found by bisection.

    Below V*, flying costs less power than hovering (the induced power falls faster than
    the profile and parasite powers rise); above it, hovering in place is optimal.
    """
    hover = power.hover_power_w
    low, high = 1e-6, upper_mps
    if propulsion_power_w(high, power) < hover:
        raise ValueError(f"P(V) stays below P(0) up to {upper_mps} m/s; no crossover found")
    for _ in range(100):
        mid = 0.5 * (low + high)
        if propulsion_power_w(mid, power) < hover:
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def best_slot_energy_j(scenario: ScenarioParams, power: PowerParams) -> float:
    """Least energy one UAV can spend in one slot under the kinematic model [J].

    min(P(0) tau, P(V) T_f + P(0) (tau - T_f)) with T_f = d_max / V capped at tau: slot
    energy is linear in the distance flown, so the optimum is either hovering or flying the
    full reachable distance.
    """
    tau = scenario.slot_s
    hover = power.hover_power_w * tau
    flight, rest = slot_energy_j(scenario.max_distance_m, scenario.speed_mps, tau, power)
    return float(min(hover, float(flight + rest)))


def energy_lower_bound_j(scenario: ScenarioParams, power: PowerParams) -> float:
    """Oracle lower bound on one UAV's episode energy, T * best slot energy [J].

    Reached by hovering when P(V) >= P(0), else by flying the full reachable distance every
    slot on a path that stays inside the area (always possible when d_max <= S / 2).
    """
    return scenario.n_slots * best_slot_energy_j(scenario, power)
