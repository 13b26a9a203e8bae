"""Rotor tables: BEMT coefficients tabulated on a (mu_z, mu_x) grid for a fast lookup.

:func:`build_rotor_table` solves the blade-element model of :mod:`maup_mj.bemt` once on a
uniform grid of ``mu_z = V_perp / (Omega R)`` and ``mu_x = V_par / (Omega R)`` at one reference
rotor speed (the 5 N hover speed) and stores ``C_T = T / (rho pi R^2 (Omega R)^2)``,
``C_Q = Q / (rho pi R^2 (Omega R)^2 R)`` and ``C_H = H / (rho pi R^2 (Omega R)^2)``. The
coefficients are assumed Reynolds-independent, which costs a few per cent away from the
reference speed (:func:`measure_interpolation_error` measures it; docs/rotor.md lists the
numbers). :class:`RotorTable` looks loads up with
:func:`maup_mj.bemt.rotor_loads_from_table`, the numba kernel the compiled slot loop calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maup_mj.bemt import (
    hover_point,
    rotor_loads_from_table,
    solve_bemt,
    solve_coefficients,
)
from maup_mj.params import SEA_LEVEL_AIR_DENSITY_KGPM3
from maup_mj.propeller import Propeller


@dataclass(frozen=True)
class InterpolationError:
    """Table-vs-direct-solve error over a random sample of operating points.

    Errors are divided by the hover thrust / torque at the sample's rotor speed (H by the
    hover thrust), so sign changes of T or Q near zero do not blow them up.

    Attributes:
        n_samples: Number of random points.
        omega_ratio_range: Range of rotor speed over the table's reference speed [-].
        max_thrust_error_pct: Max |T_table - T_direct| / T_hover [%].
        max_torque_error_pct: Max |Q_table - Q_direct| / Q_hover [%].
        max_h_force_error_pct: Max |H_table - H_direct| / T_hover [%].
        rms_thrust_error_pct: RMS thrust error [%].
        rms_torque_error_pct: RMS torque error [%].
    """

    n_samples: int
    omega_ratio_range: tuple[float, float]
    max_thrust_error_pct: float
    max_torque_error_pct: float
    max_h_force_error_pct: float
    rms_thrust_error_pct: float
    rms_torque_error_pct: float


@dataclass(frozen=True, eq=False)
class RotorTable:
    """Tabulated rotor coefficients on a uniform (mu_z, mu_x) grid.

    Attributes:
        ct: C_T, shape (n_mu_z, n_mu_x), C-contiguous float64.
        cq: C_Q, same shape.
        ch: C_H, same shape.
        mu_z_min: First mu_z value [-].
        mu_z_step: mu_z spacing [-].
        mu_x_min: First mu_x value [-].
        mu_x_step: mu_x spacing [-].
        radius_m: Rotor radius R [m].
        reference_omega_radps: Rotor speed the coefficients were solved at; they are used
            at every rotor speed (Reynolds-number independence assumed) [rad/s].
        air_density_kgpm3: Default density of :meth:`loads` [kg/m^3].
        propeller_name: Propeller designation.
    """

    ct: np.ndarray
    cq: np.ndarray
    ch: np.ndarray
    mu_z_min: float
    mu_z_step: float
    mu_x_min: float
    mu_x_step: float
    radius_m: float
    reference_omega_radps: float
    air_density_kgpm3: float
    propeller_name: str

    @property
    def mu_z(self) -> np.ndarray:
        """mu_z grid values [-]."""
        return self.mu_z_min + self.mu_z_step * np.arange(self.ct.shape[0])

    @property
    def mu_x(self) -> np.ndarray:
        """mu_x grid values [-]."""
        return self.mu_x_min + self.mu_x_step * np.arange(self.ct.shape[1])

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float, float]:
        """Leading arguments of :func:`rotor_loads_from_table`: three tables, four floats."""
        return (
            self.ct,
            self.cq,
            self.ch,
            self.mu_z_min,
            self.mu_z_step,
            self.mu_x_min,
            self.mu_x_step,
        )

    def loads(
        self,
        omega_radps: float,
        v_perp_mps: float,
        v_par_mps: float,
        air_density_kgpm3: float | None = None,
    ) -> tuple[float, float, float]:
        """(thrust_n, torque_nm, h_force_n) from the table (see :func:`rotor_loads_from_table`).

        Args:
            omega_radps: Rotor speed [rad/s].
            v_perp_mps: Axial air velocity, positive down through the disc [m/s].
            v_par_mps: Edgewise air speed [m/s].
            air_density_kgpm3: Air density [kg/m^3]; the table's density when None.
        """
        rho = self.air_density_kgpm3 if air_density_kgpm3 is None else air_density_kgpm3
        return rotor_loads_from_table(
            *self.arrays(),
            float(omega_radps),
            float(v_perp_mps),
            float(v_par_mps),
            float(rho),
            self.radius_m,
        )


DEFAULT_MU_Z_RANGE = (-0.5, 0.5)
DEFAULT_MU_X_RANGE = (0.0, 1.4)
DEFAULT_N_MU_Z = 101
DEFAULT_N_MU_X = 113
DEFAULT_REFERENCE_THRUST_N = 5.0
"""Thrust [N] of the hover point the table is solved around: W / 4 of the vehicle (20 N of
Table I; tied to the MJCF by tests/test_bemt.py)."""


def build_rotor_table(
    propeller: Propeller,
    air_density_kgpm3: float = SEA_LEVEL_AIR_DENSITY_KGPM3,
    *,
    reference_omega_radps: float | None = None,
    mu_z_range: tuple[float, float] = DEFAULT_MU_Z_RANGE,
    mu_x_range: tuple[float, float] = DEFAULT_MU_X_RANGE,
    n_mu_z: int = DEFAULT_N_MU_Z,
    n_mu_x: int = DEFAULT_N_MU_X,
    n_radial: int = 40,
    n_azimuth: int = 24,
) -> RotorTable:
    """Tabulate C_T, C_Q, C_H of ``propeller`` on a uniform (mu_z, mu_x) grid.

    The default grid (mu_z in [-0.5, 0.5] step 0.01, mu_x in [0, 1.4] step 0.0125) covers
    +-12 m/s axial and 35 m/s edgewise speed down to half the hover rotor speed of the 5 N
    rotor (Omega R about 53 m/s at hover, 26 m/s at half speed) and resolves the vortex-ring
    region (mu_z from about -0.15 to 0 at hover loading) with 15 points.

    Args:
        propeller: Geometry and polar.
        air_density_kgpm3: Density of the solve and default density of the table [kg/m^3].
        reference_omega_radps: Rotor speed of the solve (sets the blade Reynolds numbers);
            None for the hover speed at 5 N thrust and ``air_density_kgpm3``.
        mu_z_range: (min, max) of mu_z = V_perp / (Omega R).
        mu_x_range: (min, max) of mu_x = V_par / (Omega R), min >= 0.
        n_mu_z: Number of mu_z grid points.
        n_mu_x: Number of mu_x grid points.
        n_radial: Annuli of the solver.
        n_azimuth: Azimuth stations of the solver.

    Returns:
        The table.
    """
    if mu_x_range[0] < 0.0:
        raise ValueError("mu_x must be >= 0")
    if reference_omega_radps is None:
        reference_omega_radps = hover_point(
            propeller, DEFAULT_REFERENCE_THRUST_N, air_density_kgpm3, n_radial=n_radial
        ).omega_radps
    mu_z = np.linspace(mu_z_range[0], mu_z_range[1], n_mu_z)
    mu_x = np.linspace(mu_x_range[0], mu_x_range[1], n_mu_x)
    # Columns of constant mu_x, mu_z ascending: consecutive points warm-start each other.
    xx, zz = np.meshgrid(mu_x, mu_z, indexing="ij")
    ct, cq, ch = solve_coefficients(
        propeller,
        zz,
        xx,
        reference_omega_radps * propeller.radius_m,
        air_density_kgpm3,
        n_radial=n_radial,
        n_azimuth=n_azimuth,
    )
    return RotorTable(
        ct=np.ascontiguousarray(ct.T),
        cq=np.ascontiguousarray(cq.T),
        ch=np.ascontiguousarray(ch.T),
        mu_z_min=float(mu_z[0]),
        mu_z_step=float(mu_z[1] - mu_z[0]),
        mu_x_min=float(mu_x[0]),
        mu_x_step=float(mu_x[1] - mu_x[0]),
        radius_m=propeller.radius_m,
        reference_omega_radps=float(reference_omega_radps),
        air_density_kgpm3=float(air_density_kgpm3),
        propeller_name=propeller.geometry.name,
    )


def measure_interpolation_error(
    table: RotorTable,
    propeller: Propeller,
    n_samples: int = 300,
    *,
    seed: int = 0,
    omega_ratio_range: tuple[float, float] = (1.0, 1.0),
    v_perp_range_mps: tuple[float, float] = (-12.0, 12.0),
    v_par_range_mps: tuple[float, float] = (0.0, 35.0),
    n_radial: int = 40,
    n_azimuth: int = 24,
) -> InterpolationError:
    """Compare the table lookup with the direct solve on random operating points.

    Points are uniform in rotor speed (``omega_ratio_range`` times the table's reference
    speed), axial and edgewise speed. With the default ratio (1, 1) this is the pure
    interpolation error; with a wider range it adds the cost of assuming the coefficients
    Reynolds-independent.
    """
    rng = np.random.default_rng(seed)
    rho = table.air_density_kgpm3
    omega = table.reference_omega_radps * rng.uniform(*omega_ratio_range, n_samples)
    v_perp = rng.uniform(*v_perp_range_mps, n_samples)
    v_par = rng.uniform(*v_par_range_mps, n_samples)
    direct = solve_bemt(
        propeller, omega, v_perp, v_par, rho, n_radial=n_radial, n_azimuth=n_azimuth
    )
    looked_up = np.array(
        [table.loads(o, vz, vx, rho) for o, vz, vx in zip(omega, v_perp, v_par, strict=True)]
    )
    hover_tip = table.reference_omega_radps * table.radius_m
    ct_h, cq_h, _ = solve_coefficients(
        propeller, 0.0, 0.0, hover_tip, rho, n_radial=n_radial, n_azimuth=n_azimuth
    )
    norm = rho * math.pi * table.radius_m**2 * (omega * table.radius_m) ** 2
    t_ref = float(ct_h) * norm
    q_ref = float(cq_h) * norm * table.radius_m
    err_t = 100.0 * (looked_up[:, 0] - direct.thrust_n) / t_ref
    err_q = 100.0 * (looked_up[:, 1] - direct.torque_nm) / q_ref
    err_h = 100.0 * (looked_up[:, 2] - direct.h_force_n) / t_ref
    return InterpolationError(
        n_samples=n_samples,
        omega_ratio_range=(float(omega_ratio_range[0]), float(omega_ratio_range[1])),
        max_thrust_error_pct=float(np.max(np.abs(err_t))),
        max_torque_error_pct=float(np.max(np.abs(err_q))),
        max_h_force_error_pct=float(np.max(np.abs(err_h))),
        rms_thrust_error_pct=float(np.sqrt(np.mean(err_t**2))),
        rms_torque_error_pct=float(np.sqrt(np.mean(err_q**2))),
    )
