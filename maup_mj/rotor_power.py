"""Compiled kernels of the momentum rotor power (:mod:`maup_mj.momentum_rotor`).

One implementation of steps 2-6 of :mod:`maup_mj.momentum_rotor`: induced velocity from
Glauert's relation (Newton steps, cold or warm started), induced, axial and profile power,
the vortex-ring flag and the clamped shaft power. :meth:`RotorPowerModel.evaluate
<maup_mj.momentum_rotor.RotorPowerModel.evaluate>` runs them through
:class:`RotorPowerBuffers`; the fused MuJoCo slot loop (:mod:`maup_mj.compiled`) inlines a
second compilation of :func:`rotor_power_kernel`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from maup_mj.momentum_rotor import RotorPowerModel

_jit = njit(cache=True, nogil=True, error_model="numpy")


class MomentumRotorConstants(NamedTuple):
    """A :class:`~maup_mj.momentum_rotor.RotorPowerModel`'s numbers as the kernels use them
    (numba takes the tuple).

    Attributes:
        half_over_rho_area: 0.5 / (rho A_r) [m/kg]: v_h^2 per newton of thrust.
        two_rho_area: 2 rho A_r [kg/m]: v_h^2 = T / this (vortex-ring test).
        kappa: Induced power factor kappa [-].
        profile_per_rotor_w: P0 / n [W].
        tip_speed_sq: U_tip^2 [m^2/s^2].
        hover_thrust_n: T_h [N].
        fixed_pitch: Omega_i = Omega_h sqrt(T_i / T_h) (else constant speed).
        newton_steps: Newton iterations for the induced velocity.
        vrs_min_descent, vrs_max_descent, vrs_max_edgewise: Vortex-ring region in units of v_h.
    """

    half_over_rho_area: float
    two_rho_area: float
    kappa: float
    profile_per_rotor_w: float
    tip_speed_sq: float
    hover_thrust_n: float
    fixed_pitch: bool
    newton_steps: int
    vrs_min_descent: float
    vrs_max_descent: float
    vrs_max_edgewise: float


@_jit
def _not_shape(a: np.ndarray, rows: int, columns: int) -> bool:
    return a.shape[0] != rows or a.shape[1] != columns


# The Newton solves run step by step over all rotors (rotor loop innermost) rather than rotor
# by rotor: the iterations of one rotor form a serial chain of sqrt and divisions, and
# interleaving independent rotors lets the CPU overlap them (about 4x faster at N = 64).
@_jit
def solve_induced_bracketed(
    steps: int,
    vh2: np.ndarray,
    v_perp: np.ndarray,
    v_par: np.ndarray,
    lam: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> None:
    """Glauert induced velocity, cold start (RotorPowerModel.induced_velocity_mps, no guess).

    Bracketed Newton from the lower bound of every root, (N, n) arrays: ``vh2`` = v_h^2
    [m^2/s^2], ``v_perp`` and ``v_par`` [m/s] in; ``lam`` [m/s] out; ``lo``, ``hi`` scratch.
    """
    n, m = vh2.shape
    for i in range(n):
        for r in range(m):
            h2, perp, par = vh2[i, r], v_perp[i, r], v_par[i, r]
            half_speed = 0.5 * math.sqrt(par * par + perp * perp)
            lower = h2 / (half_speed + math.sqrt(half_speed * half_speed + h2) + 1e-300)
            lo[i, r] = lower
            hi[i, r] = min(math.sqrt(h2) + max(-perp, 0.0), h2 / max(par, 1e-300))
            lam[i, r] = lower
    for _ in range(steps):
        for i in range(n):
            for r in range(m):
                x, perp, par = lam[i, r], v_perp[i, r], v_par[i, r]
                inflow = perp + x
                root = math.sqrt(par * par + inflow * inflow)
                f = x * root - vh2[i, r]
                below = f < 0.0
                lower = x if below else lo[i, r]
                upper = hi[i, r] if below else x
                lo[i, r] = lower
                hi[i, r] = upper
                slope = root + x * inflow / max(root, 1e-12)
                step = x - f / (slope if slope > 0.0 else math.inf)
                inside = (step >= lower) & (step <= upper) & (slope > 0.0)
                lam[i, r] = step if inside else 0.5 * (lower + upper)
    for i in range(n):
        for r in range(m):
            if not vh2[i, r] > 0.0:
                lam[i, r] = 0.0


@_jit
def solve_induced_from_guess(
    steps: int,
    vh2: np.ndarray,
    v_perp: np.ndarray,
    v_par: np.ndarray,
    lam: np.ndarray,
    upper: np.ndarray,
) -> None:
    """Glauert induced velocity, warm start (RotorPowerModel.induced_velocity_mps, guess).

    Plain Newton steps from the guess in ``lam`` (in and out, [m/s]), each clamped to
    [0, v_h + max(-V_perp, 0)]; (N, n) arrays, ``upper`` scratch.
    """
    n, m = vh2.shape
    for i in range(n):
        for r in range(m):
            bound = math.sqrt(vh2[i, r]) + max(-v_perp[i, r], 0.0)
            upper[i, r] = bound
            lam[i, r] = min(max(lam[i, r], 0.0), bound)
    for _ in range(steps):
        for i in range(n):
            for r in range(m):
                x, perp, par = lam[i, r], v_perp[i, r], v_par[i, r]
                inflow = perp + x
                root = max(math.sqrt(inflow * inflow + par * par), 1e-12)
                slope = max(x * inflow / root + root, 1e-12)
                x -= (x * root - vh2[i, r]) / slope
                lam[i, r] = min(max(x, 0.0), upper[i, r])


# numba kernel, kept whole: the compiled slot loop inlines it, one pass over the rotors.
# A numba kernel of the hot path (all rotors of a chunk per sample), kept whole so that
# it compiles and inlines as one unit.
@_jit
def rotor_power_kernel(  # noqa: C901
    rp: MomentumRotorConstants,
    thrust: np.ndarray,
    v_perp: np.ndarray,
    v_par: np.ndarray,
    warm_start: bool,
    dt_s: float,
    scratch: np.ndarray,
    out_induced: np.ndarray,
    out_axial: np.ndarray,
    out_profile: np.ndarray,
    out_induced_velocity: np.ndarray,
    out_vortex: np.ndarray,
    out_shaft: np.ndarray,
    out_unclamped: np.ndarray,
    energy_j: np.ndarray,
    unclamped_energy_j: np.ndarray,
    vortex_time_s: np.ndarray,
) -> None:
    """Rotor power terms for (N, n) rotors (RotorPowerModel.evaluate, no input checks).

    Args:
        rp: The model's constants (:attr:`~maup_mj.momentum_rotor.RotorPowerModel.constants`).
        thrust: (N, n) rotor thrusts [N] (>= 0). v_perp: (N, n) axial inflow, positive down
            through the disc [m/s]. v_par: (N, n) edgewise speed [m/s] (>= 0).
        warm_start: Plain clamped Newton steps from ``out_induced_velocity``'s current
            contents (the reference's ``induced_guess_mps`` path) instead of the bracketed
            cold start.
        dt_s: If > 0, add shaft power * dt_s to ``energy_j``, the unclamped sum * dt_s to
            ``unclamped_energy_j`` and dt_s to ``vortex_time_s`` where any rotor is in the
            vortex-ring region [s].
        scratch: (3, N, n) float64 work space.
        out_*: (N, n) per-rotor terms [W], induced velocity [m/s], vortex-ring flag (bool);
            out_shaft, out_unclamped: (N,) [W]. energy_j, unclamped_energy_j [J] and
            vortex_time_s [s]: (N,) accumulators.
    """
    n, n_rotors = thrust.shape[0], thrust.shape[1]
    if _not_shape(v_perp, n, n_rotors) or _not_shape(v_par, n, n_rotors):
        raise ValueError("v_perp and v_par must share the shape of thrust (N, n)")
    if (
        _not_shape(out_induced, n, n_rotors)
        or _not_shape(out_axial, n, n_rotors)
        or _not_shape(out_profile, n, n_rotors)
        or _not_shape(out_induced_velocity, n, n_rotors)
        or _not_shape(out_vortex, n, n_rotors)
    ):
        raise ValueError("per-rotor outputs must share the shape of thrust (N, n)")
    if (
        out_shaft.shape[0] != n
        or out_unclamped.shape[0] != n
        or energy_j.shape[0] != n
        or unclamped_energy_j.shape[0] != n
        or vortex_time_s.shape[0] != n
    ):
        raise ValueError("per-vehicle arrays must have shape (N,)")
    if scratch.shape[0] != 3 or scratch.shape[1] != n or scratch.shape[2] != n_rotors:
        raise ValueError("scratch must have shape (3, N, n)")
    vh2 = scratch[0]
    half_over_rho_area = rp.half_over_rho_area
    for i in range(n):
        for r in range(n_rotors):
            vh2[i, r] = max(thrust[i, r], 0.0) * half_over_rho_area
    steps = rp.newton_steps
    if warm_start:
        solve_induced_from_guess(steps, vh2, v_perp, v_par, out_induced_velocity, scratch[1])
    else:
        solve_induced_bracketed(
            steps, vh2, v_perp, v_par, out_induced_velocity, scratch[1], scratch[2]
        )
    two_rho_area = rp.two_rho_area
    kappa = rp.kappa
    profile_per_rotor = rp.profile_per_rotor_w
    tip_speed_sq = rp.tip_speed_sq
    fixed_pitch = rp.fixed_pitch
    for i in range(n):
        shaft = 0.0
        unclamped = 0.0
        any_vortex = False
        for r in range(n_rotors):
            t = thrust[i, r]
            perp = v_perp[i, r]
            par = v_par[i, r]
            lam = out_induced_velocity[i, r]
            induced = kappa * t * lam
            axial = t * perp
            edgewise = 3.0 * par * par / tip_speed_sq
            if fixed_pitch:
                # s^3 (1 + 3 V_par^2 / (s U_tip)^2) = s^3 + 3 s V_par^2 / U_tip^2.
                s = math.sqrt(t / rp.hover_thrust_n)
                profile = profile_per_rotor * (s * s * s + s * edgewise)
            else:
                profile = profile_per_rotor * (1.0 + edgewise)
            # v_h as the reference computes it on each path (they differ in the last bit).
            if warm_start:
                vh = math.sqrt(vh2[i, r])
            else:
                vh = math.sqrt(max(t, 0.0) / two_rho_area)
            descent = -perp
            vortex = (
                descent > rp.vrs_min_descent * vh
                and descent < rp.vrs_max_descent * vh
                and par < rp.vrs_max_edgewise * vh
            )
            out_induced[i, r] = induced
            out_axial[i, r] = axial
            out_profile[i, r] = profile
            out_vortex[i, r] = vortex
            total = induced + axial + profile
            unclamped += total
            shaft += max(total, 0.0)
            any_vortex = any_vortex or vortex
        out_shaft[i] = shaft
        out_unclamped[i] = unclamped
        if dt_s > 0.0:
            energy_j[i] += shaft * dt_s
            unclamped_energy_j[i] += unclamped * dt_s
            if any_vortex:
                vortex_time_s[i] += dt_s


class RotorPowerBuffers:
    """The rotor power of N vehicles in preallocated buffers, for loops that evaluate it often.

    Buffers (overwritten by every :meth:`evaluate`): ``induced_w``, ``axial_w``,
    ``profile_w`` [W], ``induced_velocity_mps`` [m/s], ``vortex_ring`` (bool), each (N, n);
    ``shaft_w`` (sum of max(rotor power, 0)) and ``unclamped_w`` (N,) [W]. Accumulators
    (grown by :meth:`evaluate` with ``dt_s > 0``, zeroed by :meth:`reset_energy`):
    ``energy_j`` and ``unclamped_energy_j`` (N,) [J], ``vortex_ring_time_s`` (N,) [s].

    Args:
        model: The rotor power model (its constants are packed once).
        n_vehicles: Number of vehicles N (>= 1).
    """

    def __init__(self, model: RotorPowerModel, n_vehicles: int) -> None:
        if isinstance(n_vehicles, bool) or not isinstance(n_vehicles, int | np.integer):
            raise ValueError(f"n_vehicles must be an int >= 1, got {n_vehicles!r}")
        if n_vehicles < 1:
            raise ValueError(f"n_vehicles must be >= 1, got {n_vehicles}")
        self.model = model
        self.params = model.constants
        shape = (int(n_vehicles), model.n_rotors)
        self.induced_w = np.zeros(shape)
        self.axial_w = np.zeros(shape)
        self.profile_w = np.zeros(shape)
        self.induced_velocity_mps = np.zeros(shape)
        self.vortex_ring = np.zeros(shape, dtype=np.bool_)
        self.shaft_w = np.zeros(shape[0])
        self.unclamped_w = np.zeros(shape[0])
        self.energy_j = np.zeros(shape[0])
        self.unclamped_energy_j = np.zeros(shape[0])
        self.vortex_ring_time_s = np.zeros(shape[0])
        self._scratch = np.zeros((3, *shape))

    def evaluate(
        self,
        thrust_n: np.ndarray,
        v_perp_mps: np.ndarray,
        v_par_mps: np.ndarray,
        *,
        warm_start: bool = False,
        dt_s: float = 0.0,
    ) -> None:
        """Fill the buffers for rotor thrusts and hub air velocities (no input validation).

        Args:
            thrust_n: (N, n) rotor thrusts [N], >= 0.
            v_perp_mps: (N, n) axial inflow, positive down through the disc [m/s].
            v_par_mps: (N, n) edgewise speed [m/s], >= 0.
            warm_start: Start the Newton iteration from the previous ``induced_velocity_mps``
                (as ``RotorPowerModel.evaluate(..., induced_guess_mps=previous)``: plain
                Newton steps clamped to [0, v_h + max(-V_perp, 0)], no bracket).
            dt_s: Duration to accumulate into the energy and vortex-ring-time buffers [s];
                0 accumulates nothing.
        """
        rotor_power_kernel(
            self.params,
            thrust_n,
            v_perp_mps,
            v_par_mps,
            warm_start,
            dt_s,
            self._scratch,
            self.induced_w,
            self.axial_w,
            self.profile_w,
            self.induced_velocity_mps,
            self.vortex_ring,
            self.shaft_w,
            self.unclamped_w,
            self.energy_j,
            self.unclamped_energy_j,
            self.vortex_ring_time_s,
        )

    def reset_energy(self, mask: np.ndarray | None = None) -> None:
        """Zero the accumulators of all vehicles or of the masked ones ((N,) bool)."""
        sel: slice | np.ndarray = slice(None) if mask is None else np.asarray(mask)
        if mask is not None and (sel.shape != self.shaft_w.shape or sel.dtype != np.bool_):
            raise ValueError(
                f"mask must be a bool array of shape {self.shaft_w.shape}, got "
                f"{sel.dtype} {sel.shape}"
            )
        self.energy_j[sel] = 0.0
        self.unclamped_energy_j[sel] = 0.0
        self.vortex_ring_time_s[sel] = 0.0
