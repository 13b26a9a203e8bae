"""Induced velocity of a loaded rotor annulus in every working state (numba kernels).

The blade-element solver (:mod:`maup_mj.bemt`) needs the induced velocity v_i that belongs
to an annulus' loading w = sqrt(dT / (2 rho F dA)) (its "hover induced velocity") at an axial
inflow V_perp and an edgewise speed V_par. :func:`induced_velocity_ratio` gives v_i / w:
momentum theory in the normal working and windmill-brake states (:func:`axial_induced_ratio`),
Leishman's empirical polynomial in the vortex-ring state, Glauert's relation once the
edgewise speed is large.
"""

from __future__ import annotations

import math

import numba

# Leishman, Principles of Helicopter Aerodynamics (2nd ed., 2006), ch. 2, empirical fit of the
# measured induced velocity in the vortex-ring state, v_i / v_h = kappa + k1 x + k2 x^2 + k3 x^3
# + k4 x^4 for -2 <= x = V_c / v_h <= 0. Leishman's kappa = 1.15 (the induced-power factor) is
# replaced by 1 so the curve meets momentum theory at hover.
VRS_K1 = -1.125
VRS_K2 = -1.372
VRS_K3 = -1.718
VRS_K4 = -0.655
# In descent with edgewise speed y = V_par / w above GLAUERT_UNIQUE_SLOPE * |x|, Glauert's relation
# lambda^2 (y^2 + (x + lambda)^2) = 1 has exactly one root, so the empirical axial curve fades
# into it between that line and twice that edgewise speed.
GLAUERT_UNIQUE_SLOPE = 1.0 / (2.0 * math.sqrt(2.0))


@numba.njit(cache=True, nogil=True)
def _vrs_polynomial(x: float) -> float:
    return 1.0 + x * (VRS_K1 + x * (VRS_K2 + x * (VRS_K3 + x * VRS_K4)))


@numba.njit(cache=True, nogil=True)
def _windmill_ratio(x: float) -> float:
    return -0.5 * x - math.sqrt(max(0.25 * x * x - 1.0, 0.0))


def _vrs_windmill_crossing() -> float:
    """Descent ratio x < -2 where the VRS polynomial meets the windmill momentum branch."""
    lo, hi = -2.3, -2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        poly = 1.0 + mid * (VRS_K1 + mid * (VRS_K2 + mid * (VRS_K3 + mid * VRS_K4)))
        windmill = -0.5 * mid - math.sqrt(max(0.25 * mid * mid - 1.0, 0.0))
        if poly - windmill > 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


# About -2.04: below it the windmill momentum branch, above it the polynomial.
VRS_WINDMILL_CROSSING = _vrs_windmill_crossing()


@numba.njit(cache=True, nogil=True)
def axial_induced_ratio(x: float) -> float:
    """Universal axial induced-velocity curve v_i / v_h at x = V_perp / v_h [-].

    Momentum theory for climb (x >= 0) and the windmill brake state (x below the crossing
    near -2.04), Leishman's empirical polynomial in between (vortex-ring and turbulent-wake
    states). Continuous; the crossing with the windmill branch replaces the polynomial's own
    end at x = -2 so the curve has no jump.
    """
    if x >= 0.0:
        return -0.5 * x + math.sqrt(0.25 * x * x + 1.0)
    if x >= VRS_WINDMILL_CROSSING:
        return _vrs_polynomial(x)
    return _windmill_ratio(x)


@numba.njit(cache=True, nogil=True)
def _glauert_ratio(x: float, y: float) -> float:
    """Positive root lambda of lambda^2 (y^2 + (x + lambda)^2) = 1 (Glauert, normalised by w).

    Only called where the root is unique (x >= 0, or y >= |x| / (2 sqrt 2)); safeguarded
    Newton on the bracket [0, 1 + max(0, -x)].
    """
    lo = 0.0
    hi = 1.0 + max(0.0, -x)
    lam = hi
    for _ in range(80):
        u = x + lam
        g = lam * lam * (y * y + u * u) - 1.0
        if g > 0.0:
            hi = lam
        else:
            lo = lam
        dg = 2.0 * lam * (y * y + u * u) + 2.0 * lam * lam * u
        lam_new = 0.5 * (lo + hi)
        if dg > 0.0:
            newton = lam - g / dg
            if lo < newton < hi:
                lam_new = newton
        if abs(lam_new - lam) < 1e-13 * (1.0 + lam):
            return lam_new
        lam = lam_new
    return lam


@numba.njit(cache=True, nogil=True)
def induced_velocity_ratio(x: float, y: float) -> float:
    """Induced velocity over the loading velocity, v_i / w, for a positively loaded annulus.

    Args:
        x: Axial inflow ratio V_perp / w (positive in climb) [-].
        y: Edgewise ratio V_par / w >= 0 [-].

    Returns:
        v_i / w, where w = sqrt(dT / (2 rho F dA)) is the hover induced velocity of the
        annulus' loading. In climb this is Glauert's momentum relation exactly; in descent the
        universal axial curve holds at y <= |x| / (2 sqrt 2) (where Glauert's relation has
        several roots) and blends smoothly (cubic smoothstep) into Glauert's single root by
        y = |x| / sqrt 2.
    """
    if x >= 0.0:
        return _glauert_ratio(x, y)
    y_lo = GLAUERT_UNIQUE_SLOPE * (-x)
    if y <= y_lo:
        return axial_induced_ratio(x)
    t = (y - y_lo) / y_lo
    if t >= 1.0:
        return _glauert_ratio(x, y)
    s = 1.0 - t * t * (3.0 - 2.0 * t)
    return s * axial_induced_ratio(x) + (1.0 - s) * _glauert_ratio(x, y)


@numba.njit(cache=True, nogil=True)
def induced_velocity(w: float, v_perp: float, v_par: float) -> float:
    """Signed induced velocity [m/s] (positive down through the disc) of loading ``w`` [m/s].

    A negatively loaded annulus (w < 0) is the mirror image of a positively loaded one with
    the axial flow reversed.
    """
    aw = abs(w)
    if aw < 1e-12:
        return 0.0
    if w > 0.0:
        return aw * induced_velocity_ratio(v_perp / aw, v_par / aw)
    return -aw * induced_velocity_ratio(-v_perp / aw, v_par / aw)
