"""E1 hover: one drone holds position; measured shaft power vs P0 + Pi, and the hover figure
of merit against ideal momentum theory."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.params import PAPER_POWER, ZENG_POWER, MAUPConfig
from maup_mj.validation.rows import Row
from maup_mj.validation.settings import ValidationSettings


@dataclass(frozen=True)
class HoverResult:
    """E1: hover power and the hover figure of merit.

    Attributes:
        rows: Per-second power samples (one row per 1 s slot).
        summary: Means, model values, errors and the figure of merit.
    """

    rows: list[Row]
    summary: Row


def ideal_hover_power_w(weight_n: float, air_density_kgpm3: float, disc_area_m2: float) -> float:
    """Ideal momentum-theory hover power W^1.5 / sqrt(2 rho A) [W]."""
    return weight_n**1.5 / math.sqrt(2.0 * air_density_kgpm3 * disc_area_m2)


def run_hover(settings: ValidationSettings) -> HoverResult:
    """E1: hold position for ``hover_s`` seconds in 1 s slots; compare with P0 + Pi."""
    config = MAUPConfig(power=settings.power).with_scenario(n_uavs=1, slot_s=1.0)
    backend = MujocoBackend(
        config, 1, control_hz=settings.control_hz, rotor_speed_mode=settings.rotor_speed_mode
    )
    start = np.zeros((1, 1, 2))
    backend.reset(start)
    power = settings.power
    rows: list[Row] = []
    for k in range(round(settings.hover_s)):
        result = backend.fly_slot(start, np.ones((1, 1), dtype=bool))
        rows.append(
            {
                "t_end_s": float(k + 1),
                "power_w": float(result.energy_j[0, 0]),
                "profile_w": float(result.extras["energy_profile_j"][0, 0]),
                "induced_w": float(result.extras["energy_induced_j"][0, 0]),
                "axial_w": float(result.extras["energy_axial_j"][0, 0]),
                "position_error_m": float(result.extras["tracking_error_m"][0, 0]),
            }
        )
    measured = float(np.mean([row["power_w"] for row in rows]))
    vehicle = backend.vehicle
    ideal = ideal_hover_power_w(
        vehicle.weight_n, power.air_density_kgpm3, vehicle.rotor_disc_area_m2
    )
    other = {published.name: published for published in (PAPER_POWER, ZENG_POWER)}
    summary: Row = {
        "duration_s": settings.hover_s,
        "measured_power_w": measured,
        "model_power_w": power.hover_power_w,
        "error_pct": 100.0 * (measured / power.hover_power_w - 1.0),
        "profile_w": float(np.mean([row["profile_w"] for row in rows])),
        "induced_w": float(np.mean([row["induced_w"] for row in rows])),
        "axial_w": float(np.mean([row["axial_w"] for row in rows])),
        "p0_w": power.blade_profile_power_w,
        "pi_w": power.induced_power_w,
        "weight_n": vehicle.weight_n,
        "disc_area_m2": vehicle.rotor_disc_area_m2,
        "ideal_power_w": ideal,
        "measured_over_ideal": measured / ideal,
        "figure_of_merit": ideal / measured,
        "paper_set_over_ideal": other["paper"].hover_power_w / ideal,
        "zeng_set_over_ideal": other["zeng"].hover_power_w / ideal,
        "max_position_error_m": float(max(row["position_error_m"] for row in rows)),
    }
    return HoverResult(rows=rows, summary=summary)
