"""Blade-element momentum theory (BEMT) of a fixed-pitch propeller, tabulated for a numba lookup.

The rotor sees, at its hub, an axial air velocity ``V_perp`` (positive when air flows *down*
through the disc, i.e. positive in climb, negative in descent) and an in-plane (edgewise) speed
``V_par >= 0``, and spins at ``Omega`` [rad/s]. The model returns

* thrust ``T`` [N] along the rotor axis, positive upwards (against the flow through the disc);
* aerodynamic torque ``Q`` [N m] about the shaft, positive when it opposes the rotation (the
  motor has to supply it; a windmilling rotor gives ``Q < 0``);
* H-force ``H`` [N] in the rotor plane along the in-plane air velocity relative to the hub, i.e.
  positive values resist the edgewise motion of the rotor through the air.

Method (see docs/rotor.md for the equations and the sources):

1. Blade elements on ``n_radial`` annuli between the hub cut-out and the tip, each evaluated at
   ``n_azimuth`` blade azimuths with tangential velocity ``Omega r + V_par sin(psi)`` and
   normal velocity ``V_perp + v_i(r)``; lift and drag from the propeller's section polar
   (:class:`~maup_mj.propeller.AirfoilPolar`) at the local angle of attack over the full
   +-180 deg range (reverse flow included).
2. Momentum per annulus with Glauert's mass flux: the azimuth-averaged blade-element thrust
   equals ``2 rho F w|w| dA`` with Prandtl's tip and hub loss ``F`` and ``w`` the annulus'
   "hover induced velocity". The induced velocity follows from ``w`` through
   :func:`maup_mj.induced_velocity.induced_velocity_ratio`: momentum theory in the normal
   working and windmill states, Leishman's empirical polynomial in the vortex-ring state,
   Glauert's relation once the edgewise speed is large. The induced velocity is uniform in
   azimuth on each annulus, so the side force is zero by symmetry and is not returned.
3. :func:`maup_mj.rotor_table.build_rotor_table` tabulates the coefficients
   ``C_T = T / (rho pi R^2 (Omega R)^2)``, ``C_Q = Q / (rho pi R^2 (Omega R)^2 R)``,
   ``C_H = H / (rho pi R^2 (Omega R)^2)`` on a uniform grid of ``mu_z = V_perp / (Omega R)``
   and ``mu_x = V_par / (Omega R)``, solved at one reference rotor speed (the 5 N hover
   speed). The direct solve has a Reynolds-dependent polar (no Mach effect); the table
   assumes the coefficients Reynolds-independent, which costs a few per cent away from the
   reference speed (measured in docs/rotor.md); :func:`rotor_loads_from_table` is the numba
   lookup (bilinear, clamped at the grid edges), here next to :class:`TableGrid` (and with
   no MuJoCo import) because the compiled slot loop (:mod:`maup_mj.compiled`) inlines it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from maup_mj import induced_velocity as induced_velocity_module
from maup_mj import numba_cache
from maup_mj import propeller as propeller_module
from maup_mj.induced_velocity import induced_velocity
from maup_mj.numba_cache import INLINED_OPTIONS, drop_stale_cache
from maup_mj.params import SEA_LEVEL_AIR_DENSITY_KGPM3
from maup_mj.propeller import Propeller, PropellerGeometry, polar_at

# The solver calls numba functions of these modules; the lookup compiles with INLINED_OPTIONS.
drop_stale_cache(
    __file__, [induced_velocity_module.__file__, propeller_module.__file__, numba_cache.__file__]
)


# ---------------------------------------------------------------------------------------------
# Compiled kernels (scalar): annulus solve
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _prandtl_factor(n_blades: int, r: float, radius: float, hub: float, sin_phi: float) -> float:
    if sin_phi < 1e-9:
        return 1.0
    f_tip = 0.5 * n_blades * (radius - r) / (r * sin_phi)
    f_hub = 0.5 * n_blades * (r - hub) / (hub * sin_phi)
    big_f = (2.0 / math.pi) ** 2 * math.acos(math.exp(-f_tip)) * math.acos(math.exp(-f_hub))
    return max(big_f, 1e-4)


@numba.njit(cache=True, nogil=True)
def _annulus_loads(
    w: float,
    r: float,
    dr: float,
    chord: float,
    twist: float,
    n_blades: int,
    radius: float,
    hub: float,
    omega: float,
    v_perp: float,
    v_par: float,
    rho: float,
    nu: float,
    polar: np.ndarray,
    sin_psi: np.ndarray,
    tip_loss: bool,
    swirl_sign: float,
) -> tuple[float, float, float, float]:
    """(residual, dT, dQ, dH) of annulus ``r`` for loading ``w``; residual = BE - momentum.

    ``sin_psi`` holds sin(psi) of blade azimuths uniform over (-90, 90) deg: with an inflow
    that is uniform in azimuth, psi and 180 deg - psi load the blade alike. ``swirl_sign``
    0 neglects the swirl; +-1 adds a tangential induction a' with u_t = Omega r (1 +- a'),
    a' / (1 +- a') = sigma c_t / (4 F sin(phi) cos(phi)) (see :func:`solve_bemt`).
    """
    v_i = induced_velocity(w, v_perp, v_par)
    u_p = v_perp + v_i
    omega_r = omega * r
    big_f = 1.0
    if tip_loss:
        sin_phi = abs(u_p) / math.sqrt(u_p * u_p + omega_r * omega_r)
        big_f = _prandtl_factor(n_blades, r, radius, hub, sin_phi)
    sigma_r = n_blades * chord / (2.0 * math.pi * r)
    d_t = 0.0
    d_q = 0.0
    d_h = 0.0
    n_psi = sin_psi.size
    for k in range(n_psi):
        a_swirl = 0.0
        n_iter = 1 if swirl_sign == 0.0 else 12
        for _ in range(n_iter):
            u_t = omega_r * (1.0 + swirl_sign * a_swirl) + v_par * sin_psi[k]
            phi = math.atan2(u_p, u_t)
            speed_sq = u_t * u_t + u_p * u_p
            log_re = math.log(max(math.sqrt(speed_sq) * chord / nu, 1.0))
            cl, cd = polar_at(twist - phi, polar, log_re)
            cphi = math.cos(phi)
            sphi = math.sin(phi)
            if swirl_sign != 0.0:
                sc = sphi * cphi
                k_t = (
                    sigma_r * (cl * sphi + cd * cphi) / (4.0 * big_f * sc)
                    if abs(sc) > 1e-8
                    else 0.0
                )
                a_new = (
                    k_t / (1.0 - swirl_sign * k_t) if abs(1.0 - swirl_sign * k_t) > 1e-8 else 0.0
                )
                a_swirl = 0.5 * a_swirl + 0.5 * min(max(a_new, -0.5), 0.5)
        q = 0.5 * rho * speed_sq * chord * dr
        d_t += q * (cl * cphi - cd * sphi)
        f_t = q * (cl * sphi + cd * cphi)
        d_q += f_t * r
        d_h += f_t * sin_psi[k]
    scale = n_blades / n_psi
    d_t *= scale
    d_q *= scale
    d_h *= scale
    momentum = 2.0 * rho * big_f * w * abs(w) * 2.0 * math.pi * r * dr
    return d_t - momentum, d_t, d_q, d_h


# A numba kernel, kept whole: the bracket search and the Illinois iteration share their state.
@numba.njit(cache=True, nogil=True)
def _solve_annulus(  # noqa: C901
    w_guess: float,
    r: float,
    dr: float,
    chord: float,
    twist: float,
    n_blades: int,
    radius: float,
    hub: float,
    omega: float,
    v_perp: float,
    v_par: float,
    rho: float,
    nu: float,
    polar: np.ndarray,
    sin_psi: np.ndarray,
    tip_loss: bool,
    swirl_sign: float,
) -> tuple[float, float, float, float]:
    """Loading ``w`` [m/s] and (dT, dQ, dH) of one annulus.

    A bracket grown around ``w_guess`` (falling back to +-w_max, which always brackets: a
    huge downwash or upwash makes the blade-element thrust finite and the momentum thrust
    unbounded), then Illinois regula falsi with a bisection step every fourth iteration.
    """
    w_max = 2.0 * (omega * radius + abs(v_perp) + v_par) + 1.0
    step = 0.25 * abs(w_guess) + 0.02 * omega * radius + 0.01
    a = max(w_guess - step, -w_max)
    b = min(w_guess + step, w_max)
    args = (
        r,
        dr,
        chord,
        twist,
        n_blades,
        radius,
        hub,
        omega,
        v_perp,
        v_par,
        rho,
        nu,
        polar,
        sin_psi,
        tip_loss,
        swirl_sign,
    )
    fa = _annulus_loads(a, *args)[0]
    fb = _annulus_loads(b, *args)[0]
    for _ in range(30):
        if fa * fb <= 0.0:
            break
        # Residual decreases with w: a positive residual means the root lies above.
        if fb > 0.0:
            a = b
            fa = fb
            step *= 2.0
            b = min(b + step, w_max)
            fb = _annulus_loads(b, *args)[0]
        else:
            b = a
            fb = fa
            step *= 2.0
            a = max(a - step, -w_max)
            fa = _annulus_loads(a, *args)[0]
    if fa * fb > 0.0:
        a = -w_max
        b = w_max
        fa = _annulus_loads(a, *args)[0]
        fb = _annulus_loads(b, *args)[0]
        if fa * fb > 0.0:
            out = _annulus_loads(0.0, *args)
            return 0.0, out[1], out[2], out[3]
    side = 0
    c = a
    tol = 1e-9 * (omega * radius + 1.0)
    for it in range(200):
        if it % 4 == 3:
            c = 0.5 * (a + b)
        else:
            c = (a * fb - b * fa) / (fb - fa)
        fc = _annulus_loads(c, *args)[0]
        if fc * fb > 0.0:
            b = c
            fb = fc
            if side == -1:
                fa *= 0.5
            side = -1
        elif fa * fc > 0.0:
            a = c
            fa = fc
            if side == 1:
                fb *= 0.5
            side = 1
        else:
            break
        if abs(b - a) < tol:
            break
    out = _annulus_loads(c, *args)
    return c, out[1], out[2], out[3]


@numba.njit(cache=True, nogil=True)
def _rotor_loads_batch(
    r_nodes: np.ndarray,
    dr_nodes: np.ndarray,
    chord_nodes: np.ndarray,
    twist_nodes: np.ndarray,
    n_blades: int,
    radius: float,
    hub: float,
    polar: np.ndarray,
    omega: np.ndarray,
    v_perp: np.ndarray,
    v_par: np.ndarray,
    rho: np.ndarray,
    nu: float,
    n_azimuth: int,
    tip_loss: bool,
    swirl_sign: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Loads of many operating points; each annulus warm-starts from the previous point."""
    n = omega.size
    thrust = np.zeros(n)
    torque = np.zeros(n)
    h_force = np.zeros(n)
    n_half = max(n_azimuth // 2, 1)
    psi_half = -0.5 * math.pi + (np.arange(n_half) + 0.5) * (math.pi / n_half)
    sin_half = np.sin(psi_half)
    sin_axial = np.zeros(1)
    w_prev = np.zeros(r_nodes.size)
    for i in range(n):
        if omega[i] <= 0.0:
            continue
        sin_psi = sin_axial if v_par[i] == 0.0 else sin_half
        for j in range(r_nodes.size):
            w, d_t, d_q, d_h = _solve_annulus(
                w_prev[j],
                r_nodes[j],
                dr_nodes[j],
                chord_nodes[j],
                twist_nodes[j],
                n_blades,
                radius,
                hub,
                omega[i],
                v_perp[i],
                v_par[i],
                rho[i],
                nu,
                polar,
                sin_psi,
                tip_loss,
                swirl_sign,
            )
            w_prev[j] = w
            thrust[i] += d_t
            torque[i] += d_q
            h_force[i] += d_h
    return thrust, torque, h_force


# ---------------------------------------------------------------------------------------------
# Direct solve (Python API)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RotorLoads:
    """Rotor loads from a BEMT solve (arrays broadcast from the inputs).

    Attributes:
        thrust_n: Thrust along the rotor axis, positive up [N].
        torque_nm: Aerodynamic shaft torque, positive opposing rotation [N m].
        h_force_n: In-plane force along the in-plane air velocity, positive resisting [N].
        omega_radps: Rotor speed [rad/s].
    """

    thrust_n: np.ndarray
    torque_nm: np.ndarray
    h_force_n: np.ndarray
    omega_radps: np.ndarray

    @property
    def power_w(self) -> np.ndarray:
        """Shaft power Q Omega [W]."""
        return self.torque_nm * self.omega_radps


def radial_nodes(geometry: PropellerGeometry, n_radial: int) -> tuple[np.ndarray, np.ndarray]:
    """Mid-points and widths [m] of ``n_radial`` equal annuli from the hub cut-out to the tip."""
    edges = np.linspace(geometry.hub_radius_m, geometry.radius_m, n_radial + 1)
    return 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)


def solve_bemt(
    propeller: Propeller,
    omega_radps: np.ndarray | float,
    v_perp_mps: np.ndarray | float,
    v_par_mps: np.ndarray | float,
    air_density_kgpm3: np.ndarray | float = SEA_LEVEL_AIR_DENSITY_KGPM3,
    *,
    n_radial: int = 40,
    n_azimuth: int = 24,
    tip_loss: bool = True,
    swirl_sign: float = 0.0,
) -> RotorLoads:
    """Solve the BEMT for one or many operating points (inputs broadcast together).

    Args:
        propeller: Geometry and polar.
        omega_radps: Rotor speed Omega > 0 [rad/s] (non-positive values give zero loads).
        v_perp_mps: Axial air velocity through the disc, positive downwards (climb) [m/s].
        v_par_mps: Edgewise air speed in the rotor plane, >= 0 [m/s].
        air_density_kgpm3: Air density [kg/m^3].
        n_radial: Number of annuli.
        n_azimuth: Blade azimuth stations per revolution in edgewise flow (even; 1 station
            is used in axial flow).
        tip_loss: Apply Prandtl's tip and hub loss factor.
        swirl_sign: 0 (default, the model) neglects the wake swirl, as helicopter BEMT
            usually does. -1 adds the propeller tangential induction u_t = Omega r (1 - a');
            +1 uses u_t = Omega r (1 + a'), the convention of dynbem's QuasiStaticBEM, and
            exists only to cross-check that code.

    Returns:
        The loads, shaped like the broadcast inputs.
    """
    arrays = (omega_radps, v_perp_mps, v_par_mps, air_density_kgpm3)
    omega, v_perp, v_par, rho = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in arrays)
    )
    shape = omega.shape
    geo = propeller.geometry
    r_nodes, dr_nodes = radial_nodes(geo, n_radial)
    thrust, torque, h_force = _rotor_loads_batch(
        r_nodes,
        dr_nodes,
        geo.chord_at(r_nodes),
        geo.twist_at(r_nodes),
        geo.n_blades,
        geo.radius_m,
        geo.hub_radius_m,
        propeller.airfoil.as_array(),
        np.ascontiguousarray(omega.ravel()),
        np.ascontiguousarray(v_perp.ravel()),
        np.ascontiguousarray(np.abs(v_par).ravel()),
        np.ascontiguousarray(rho.ravel()),
        float(propeller.kinematic_viscosity_m2ps),
        int(n_azimuth),
        bool(tip_loss),
        float(swirl_sign),
    )
    return RotorLoads(
        thrust_n=thrust.reshape(shape),
        torque_nm=torque.reshape(shape),
        h_force_n=h_force.reshape(shape),
        omega_radps=omega.copy(),
    )


def solve_coefficients(
    propeller: Propeller,
    mu_z: np.ndarray | float,
    mu_x: np.ndarray | float,
    tip_speed_mps: float,
    air_density_kgpm3: float = SEA_LEVEL_AIR_DENSITY_KGPM3,
    **solver_options: int | bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C_T, C_Q, C_H) at ``mu_z = V_perp/(Omega R)``, ``mu_x = V_par/(Omega R)``.

    Args:
        propeller: Geometry and polar.
        mu_z: Axial inflow ratio(s) [-].
        mu_x: Edgewise advance ratio(s) [-].
        tip_speed_mps: Tip speed Omega R of the solve; it sets the blade Reynolds numbers,
            the only way the coefficients depend on rotor speed [m/s].
        air_density_kgpm3: Density of the solve (enters only through Re = U c rho / mu,
            here with the propeller's fixed kinematic viscosity, so not at all) [kg/m^3].
        **solver_options: Passed to :func:`solve_bemt`.
    """
    omega = tip_speed_mps / propeller.radius_m
    loads = solve_bemt(
        propeller,
        omega,
        np.asarray(mu_z, dtype=np.float64) * tip_speed_mps,
        np.asarray(mu_x, dtype=np.float64) * tip_speed_mps,
        air_density_kgpm3,
        **solver_options,
    )
    norm = air_density_kgpm3 * propeller.geometry.disc_area_m2 * tip_speed_mps**2
    return (
        loads.thrust_n / norm,
        loads.torque_nm / (norm * propeller.radius_m),
        loads.h_force_n / norm,
    )


@dataclass(frozen=True)
class HoverPoint:
    """Static (hover) operating point of one rotor.

    Attributes:
        thrust_n: Thrust [N].
        omega_radps: Rotor speed [rad/s].
        torque_nm: Shaft torque [N m].
        power_w: Shaft power [W].
        figure_of_merit: Ideal momentum power T^1.5 / sqrt(2 rho A) over shaft power [-].
        ct: C_T = T / (rho A (Omega R)^2) [-].
        cq: C_Q = Q / (rho A (Omega R)^2 R) [-].
    """

    thrust_n: float
    omega_radps: float
    torque_nm: float
    power_w: float
    figure_of_merit: float
    ct: float
    cq: float

    @property
    def rpm(self) -> float:
        """Rotor speed [rev/min]."""
        return self.omega_radps * 30.0 / math.pi


def hover_point(
    propeller: Propeller,
    thrust_n: float,
    air_density_kgpm3: float = SEA_LEVEL_AIR_DENSITY_KGPM3,
    **solver_options: int | bool,
) -> HoverPoint:
    """Rotor speed, torque, power and figure of merit giving ``thrust_n`` [N] in still air.

    C_T depends weakly on the rotor speed through the Reynolds number, so the tip speed is
    found by fixed-point iteration on T = C_T(Omega R) rho A (Omega R)^2.
    """
    area = propeller.geometry.disc_area_m2
    radius = propeller.radius_m
    tip_speed = 50.0
    ct = cq = 0.0
    for _ in range(8):
        ct_a, cq_a, _ = solve_coefficients(
            propeller, 0.0, 0.0, tip_speed, air_density_kgpm3, **solver_options
        )
        ct, cq = float(ct_a), float(cq_a)
        new = math.sqrt(thrust_n / (ct * air_density_kgpm3 * area))
        if abs(new - tip_speed) < 1e-9 * tip_speed:
            break
        tip_speed = new
    omega = tip_speed / radius
    torque = cq * air_density_kgpm3 * area * tip_speed**2 * radius
    power = torque * omega
    ideal = thrust_n**1.5 / math.sqrt(2.0 * air_density_kgpm3 * area)
    return HoverPoint(
        thrust_n=thrust_n,
        omega_radps=omega,
        torque_nm=torque,
        power_w=power,
        figure_of_merit=ideal / power,
        ct=ct,
        cq=cq,
    )


# ---------------------------------------------------------------------------------------------
# Table and numba lookup
# ---------------------------------------------------------------------------------------------


@numba.njit(**INLINED_OPTIONS)
def _bilinear(table: np.ndarray, iz: int, ix: int, tz: float, tx: float) -> float:
    return (1.0 - tz) * ((1.0 - tx) * table[iz, ix] + tx * table[iz, ix + 1]) + tz * (
        (1.0 - tx) * table[iz + 1, ix] + tx * table[iz + 1, ix + 1]
    )


class TableGrid(NamedTuple):
    """Grid and air constants of a rotor table, as the compiled slot loop reads them.

    Attributes:
        mu_z_min, mu_z_step: First value and spacing of the axial inflow ratio grid [-].
        mu_x_min, mu_x_step: First value and spacing of the edgewise advance ratio grid [-].
        air_density: rho [kg/m^3].
        radius: Rotor radius R [m].
        hover_ct: C_T at the static hover point (floor of the thrust-to-speed inversion) [-].
    """

    mu_z_min: float
    mu_z_step: float
    mu_x_min: float
    mu_x_step: float
    air_density: float
    radius: float
    hover_ct: float


@numba.njit(**INLINED_OPTIONS)
def rotor_loads_from_table(
    ct_table: np.ndarray,
    cq_table: np.ndarray,
    ch_table: np.ndarray,
    mu_z_min: float,
    mu_z_step: float,
    mu_x_min: float,
    mu_x_step: float,
    omega_radps: float,
    v_perp_mps: float,
    v_par_mps: float,
    rho: float,
    radius: float,
) -> tuple[float, float, float]:
    """Rotor loads from the coefficient tables (bilinear in mu_z, mu_x; clamped at the edges).

    Args:
        ct_table: C_T on the grid, shape (n_mu_z, n_mu_x), float64, C-contiguous.
        cq_table: C_Q on the same grid.
        ch_table: C_H on the same grid.
        mu_z_min: First mu_z grid value [-].
        mu_z_step: mu_z grid spacing [-].
        mu_x_min: First mu_x grid value [-].
        mu_x_step: mu_x grid spacing [-].
        omega_radps: Rotor speed [rad/s]; values below 1e-3 rad/s give zero loads.
        v_perp_mps: Axial air velocity through the disc, positive downwards (climb) [m/s].
        v_par_mps: Edgewise air speed in the rotor plane [m/s] (its magnitude is used).
        rho: Air density [kg/m^3].
        radius: Rotor radius R [m] (the table's propeller radius).

    Returns:
        (thrust_n, torque_nm, h_force_n): thrust along the axis (positive up), shaft torque
        (positive opposing rotation) and H-force (positive along the in-plane air velocity,
        i.e. resisting edgewise motion). Outside the grid the edge coefficients are used with
        the actual tip speed, so loads stay bounded and vanish like Omega^2 as Omega -> 0.
    """
    if not omega_radps > 1e-3:
        return 0.0, 0.0, 0.0
    tip_speed = omega_radps * radius
    n_z = ct_table.shape[0]
    n_x = ct_table.shape[1]
    fz = (v_perp_mps / tip_speed - mu_z_min) / mu_z_step
    fx = (abs(v_par_mps) / tip_speed - mu_x_min) / mu_x_step
    fz = min(max(fz, 0.0), n_z - 1.0)
    fx = min(max(fx, 0.0), n_x - 1.0)
    iz = min(int(fz), n_z - 2)
    ix = min(int(fx), n_x - 2)
    tz = fz - iz
    tx = fx - ix
    norm = rho * math.pi * radius * radius * tip_speed * tip_speed
    thrust = norm * _bilinear(ct_table, iz, ix, tz, tx)
    torque = norm * radius * _bilinear(cq_table, iz, ix, tz, tx)
    h_force = norm * _bilinear(ch_table, iz, ix, tz, tx)
    return thrust, torque, h_force


# UIUC coefficient conventions (n in rev/s, D = 2R): CT_uiuc = T / (rho n^2 D^4) = C_T pi^3 / 4,
# CP_uiuc = P / (rho n^3 D^5) = C_Q pi^4 / 4 and J = V / (n D) = pi mu_z.
UIUC_CT_FACTOR = math.pi**3 / 4.0
UIUC_CP_FACTOR = math.pi**4 / 4.0
