"""NumPy oracle of the momentum rotor power (:mod:`maup_mj.rotor_power`), vectorised.

The package computes the rotor power once, in numba kernels; this independent NumPy
formulation of the same equations (steps 2-5 of that module's docstring) is what
tests/test_rotor_power.py checks them against.
"""

from __future__ import annotations

import numpy as np

from maup_mj.momentum_rotor import RotorPower, RotorPowerModel


def induced_velocity_mps(
    model: RotorPowerModel,
    thrust_n: np.ndarray,
    v_perp_mps: np.ndarray,
    v_par_mps: np.ndarray,
    guess_mps: np.ndarray | None = None,
) -> np.ndarray:
    """RotorPowerModel.induced_velocity_mps in NumPy (same bracket and warm start)."""
    vh2 = _hover_induced_velocity_squared(model, thrust_n)
    vh = np.sqrt(vh2)
    if guess_mps is not None:
        return _newton_from_guess(model, vh2, vh, v_perp_mps, v_par_mps, guess_mps)
    par2 = v_par_mps * v_par_mps
    # Bounds on every root: |(V_par, V_perp + l)| <= |V| + l gives f(lo) <= 0 for
    # lo (lo + |V|) = v_h^2; f(l) >= l V_par and f(v_h + max(-V_perp, 0)) >= 0 give hi.
    half_speed = 0.5 * np.sqrt(par2 + v_perp_mps * v_perp_mps)
    lo = vh2 / (half_speed + np.sqrt(half_speed * half_speed + vh2) + 1e-300)
    hi = np.minimum(vh + np.maximum(-v_perp_mps, 0.0), vh2 / np.maximum(v_par_mps, 1e-300))
    lam = lo
    for _ in range(model.newton_steps):
        inflow = v_perp_mps + lam
        root = np.sqrt(par2 + inflow * inflow)
        f = lam * root - vh2
        below = f < 0.0
        lo = np.where(below, lam, lo)
        hi = np.where(below, hi, lam)
        slope = root + lam * inflow / np.maximum(root, 1e-12)
        step = lam - f / np.where(slope > 0.0, slope, np.inf)
        inside = (step >= lo) & (step <= hi) & (slope > 0.0)
        lam = np.where(inside, step, 0.5 * (lo + hi))
    return np.where(vh2 > 0.0, lam, 0.0)


def _hover_induced_velocity_squared(model: RotorPowerModel, thrust_n: np.ndarray) -> np.ndarray:
    return np.maximum(thrust_n, 0.0) * (0.5 / (model.air_density_kgpm3 * model.rotor_disc_area_m2))


def _newton_from_guess(
    model: RotorPowerModel,
    vh2: np.ndarray,
    vh: np.ndarray,
    v_perp: np.ndarray,
    v_par: np.ndarray,
    guess: np.ndarray,
) -> np.ndarray:
    par2 = v_par * v_par
    upper = np.maximum(-v_perp, 0.0)
    upper += vh
    lam = np.clip(guess, 0.0, upper)
    inflow = np.empty_like(lam)
    root = np.empty_like(lam)
    work = np.empty_like(lam)
    for _ in range(model.newton_steps):
        np.add(v_perp, lam, out=inflow)
        np.multiply(inflow, inflow, out=root)
        root += par2
        np.sqrt(root, out=root)
        np.maximum(root, 1e-12, out=root)
        # step = (l root - v_h^2) / (root + l inflow / root)
        np.multiply(lam, inflow, out=work)
        work /= root
        work += root
        np.maximum(work, 1e-12, out=work)
        np.multiply(lam, root, out=root)
        root -= vh2
        root /= work
        lam -= root
        np.clip(lam, 0.0, upper, out=lam)
    return lam


def evaluate(
    model: RotorPowerModel,
    thrust_n: np.ndarray,
    v_perp_mps: np.ndarray,
    v_par_mps: np.ndarray,
    *,
    induced_guess_mps: np.ndarray | None = None,
) -> RotorPower:
    """RotorPowerModel.evaluate in NumPy (no input checks)."""
    thrust = np.asarray(thrust_n, dtype=np.float64)
    v_perp = np.asarray(v_perp_mps, dtype=np.float64)
    v_par = np.asarray(v_par_mps, dtype=np.float64)
    if induced_guess_mps is None:
        lam = induced_velocity_mps(model, thrust, v_perp, v_par)
        vh = model.hover_induced_velocity_mps(thrust)
    else:
        vh2 = _hover_induced_velocity_squared(model, thrust)
        vh = np.sqrt(vh2)
        lam = _newton_from_guess(model, vh2, vh, v_perp, v_par, induced_guess_mps)
    induced = model.induced_power_factor * thrust * lam
    axial = thrust * v_perp
    quarter_p0 = model.blade_profile_power_w / model.n_rotors
    edgewise = 3.0 * v_par * v_par / model.tip_speed_mps**2
    if model.rotor_speed_mode == "constant":
        profile = quarter_p0 * (1.0 + edgewise)
    else:
        # s^3 (1 + 3 V_par^2 / (s U_tip)^2) = s^3 + 3 s V_par^2 / U_tip^2 (finite at s = 0).
        s = np.sqrt(thrust / model.hover_thrust_n)
        profile = quarter_p0 * (s * s * s + s * edgewise)
    b = model.vortex_ring_boundary
    descent = -v_perp
    vortex = (
        (descent > b.min_descent_ratio * vh)
        & (descent < b.max_descent_ratio * vh)
        & (v_par < b.max_edgewise_ratio * vh)
    )
    return RotorPower(
        induced_w=induced,
        axial_w=axial,
        profile_w=profile,
        induced_velocity_mps=lam,
        vortex_ring=vortex,
    )
