"""Fitting the calibrated slot-energy model (:mod:`maup_mj.surrogate`, step 3) to measurements.

:func:`fit_calibration` takes measured per-slot energies (:class:`FitCase`, the case means
of experiment E3 of ``maup-mj validate-energy``) and fits the effective acceleration a_eff
and the linear coefficients c_hop and c_scale of
:class:`~maup_mj.surrogate.CalibratedSlotEnergy` by least squares on the relative error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from maup_mj.energy import slot_energy_j
from maup_mj.params import PowerParams, power_params
from maup_mj.surrogate import (
    CalibratedSlotEnergy,
    quasi_steady_power_w,
    quasi_steady_slot_energy_j,
)


@dataclass(frozen=True)
class FitCase:
    """One measured case: mean slot energy of repeated hops.

    Attributes:
        distance_m: Hop distance d [m].
        speed_mps: Cruise speed V [m/s].
        energy_j: Measured mean slot energy [J].
    """

    distance_m: float
    speed_mps: float
    energy_j: float


def mape_pct(predicted: np.ndarray, measured: np.ndarray) -> float:
    """Mean absolute percentage error of ``predicted`` against ``measured`` [%]."""
    predicted, measured = np.asarray(predicted, float), np.asarray(measured, float)
    if predicted.size == 0:
        return float("nan")
    return float(100.0 * np.mean(np.abs(predicted - measured) / np.abs(measured)))


def _quasi_steady_totals(
    cases: Sequence[FitCase], accel: float, slot_s: float, power: PowerParams, mode: str
) -> np.ndarray:
    totals = np.zeros(len(cases))
    for speed in sorted({c.speed_mps for c in cases}):
        rows = [i for i, c in enumerate(cases) if c.speed_mps == speed]
        d = np.array([cases[i].distance_m for i in rows])
        flight, hover = quasi_steady_slot_energy_j(d, speed, slot_s, accel, power, mode)
        totals[rows] = flight + hover
    return totals


def fit_calibration(
    cases: Sequence[FitCase],
    *,
    power_set: str,
    rotor_speed_mode: str,
    max_accel_mps2: float,
    slot_s: float,
    heldout_speeds_mps: Sequence[float] = (),
    accel_factors: Sequence[float] = tuple(np.linspace(0.5, 2.0, 121)),
    provenance: dict[str, Any] | None = None,
) -> CalibratedSlotEnergy:
    """Fit a_eff, c_hop and c_scale to measured slot energies (module docstring).

    For each candidate a_eff = factor * a_max the two linear coefficients solve a least-squares
    problem on the relative error; the candidate with the smallest relative residual on the
    fitted cases wins. Cases whose speed is in ``heldout_speeds_mps`` are left out of the fit
    and scored afterwards.

    Args:
        cases: Measured cases (d = 0 cases carry no information on the hop terms but are
            scored).
        power_set: Power set name of the runs.
        rotor_speed_mode: Rotor speed mode of the runs.
        max_accel_mps2: a_max of the runs [m/s^2].
        slot_s: Slot duration of the runs [s].
        heldout_speeds_mps: Speeds to hold out [m/s].
        accel_factors: Candidate a_eff / a_max values.
        provenance: Metadata stored with the fit.

    Raises:
        ValueError: If fewer than three fitted cases have d > 0.
    """
    power = power_params(power_set)
    held = np.array([any(math.isclose(c.speed_mps, s) for s in heldout_speeds_mps) for c in cases])
    hop = np.array([c.distance_m > 0.0 for c in cases])
    train = ~held & hop
    if train.sum() < 3:
        raise ValueError(
            f"need at least 3 fitted cases with d > 0, got {int(train.sum())} (held out "
            f"speeds {list(heldout_speeds_mps)})"
        )
    accels = [float(factor) * max_accel_mps2 for factor in accel_factors]
    accel, coef = _best_fit(cases, train, accels, slot_s, power, rotor_speed_mode)
    model = CalibratedSlotEnergy(
        power_set=power_set,
        rotor_speed_mode=rotor_speed_mode,
        max_accel_mps2=float(max_accel_mps2),
        effective_accel_mps2=accel,
        hop_offset_j=float(coef[0]),
        excess_scale=float(coef[1]),
        slot_s=float(slot_s),
    )
    scores = _scores(model, cases, held, slot_s, power)
    return replace(
        model,
        fit_speeds_mps=tuple(
            sorted({c.speed_mps for c, h in zip(cases, held, strict=True) if not h})
        ),
        fit_distances_m=tuple(sorted({c.distance_m for c in cases})),
        heldout_speeds_mps=tuple(float(s) for s in heldout_speeds_mps),
        provenance=dict(provenance or {}),
        **scores,
    )


def _best_fit(
    cases: Sequence[FitCase],
    train: np.ndarray,
    accels: Sequence[float],
    slot_s: float,
    power: PowerParams,
    mode: str,
) -> tuple[float, np.ndarray]:
    """(a_eff [m/s^2], (c_hop [J], c_scale [-])) with the smallest relative residual on the
    ``train`` cases among the candidate accelerations ``accels``."""
    measured = np.array([c.energy_j for c in cases])
    hop = np.array([c.distance_m > 0.0 for c in cases])
    hover_total = float(quasi_steady_power_w(0.0, 0.0, power, mode)) * slot_s
    best: tuple[float, float, np.ndarray] | None = None
    for accel in accels:
        excess = _quasi_steady_totals(cases, accel, slot_s, power, mode) - hover_total
        design = np.column_stack([hop.astype(float), excess]) / measured[:, None]
        target = (measured - hover_total) / measured
        coef, *_ = np.linalg.lstsq(design[train], target[train], rcond=None)
        residual = float(np.sum((design[train] @ coef - target[train]) ** 2))
        if best is None or residual < best[1]:
            best = (accel, residual, coef)
    assert best is not None
    return best[0], best[2]


def _scores(
    model: CalibratedSlotEnergy,
    cases: Sequence[FitCase],
    held: np.ndarray,
    slot_s: float,
    power: PowerParams,
) -> dict[str, float]:
    """Fit and held-out MAPE of ``model`` and held-out MAPE of eq. 5, on the hop cases only
    (d = 0 is hover, exact by construction) [%]."""
    measured = np.array([c.energy_j for c in cases])
    hop = np.array([c.distance_m > 0.0 for c in cases])
    predicted = np.zeros(len(cases))
    for i, c in enumerate(cases):
        flight, hover = model.energy_j(c.distance_m, c.speed_mps, slot_s)
        predicted[i] = float(flight + hover)
    kinematic = np.array(
        [float(sum(slot_energy_j(c.distance_m, c.speed_mps, slot_s, power))) for c in cases]
    )
    fitted = ~held & hop
    heldout = held & hop
    return {
        "fit_mape_pct": mape_pct(predicted[fitted], measured[fitted]),
        "heldout_mape_pct": mape_pct(predicted[heldout], measured[heldout]),
        "kinematic_heldout_mape_pct": mape_pct(kinematic[heldout], measured[heldout]),
    }
