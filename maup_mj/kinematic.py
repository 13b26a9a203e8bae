"""The paper's kinematic slot model as a batched backend (B worlds x M UAVs).

A UAV moves instantly along a straight line to its waypoint at speed V, then hovers for the
rest of the slot; energy follows eq. 5. No physics, no per-world Python loop.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from maup_mj.backend import SlotResult
from maup_mj.energy import flight_time_s, slot_energy_j
from maup_mj.params import MAUPConfig, PowerParams

SlotEnergyModel = Callable[[np.ndarray, float, float, PowerParams], tuple[np.ndarray, np.ndarray]]
"""(distance [m], speed [m/s], slot [s], power) -> (flight energy [J], hover energy [J])."""


class KinematicBackend:
    """Closed-form slot dynamics (see module docstring).

    Args:
        config: Problem definition (scenario and power parameters).
        n_worlds: Number of independent worlds B.
        slot_energy: Slot energy model; eq. 5 (:func:`maup_mj.energy.slot_energy_j`) by
            default. A calibrated surrogate with the same signature can be plugged in.
    """

    name = "kinematic"
    observes_velocity = False

    def __init__(
        self, config: MAUPConfig, n_worlds: int = 1, slot_energy: SlotEnergyModel | None = None
    ) -> None:
        if not isinstance(n_worlds, int) or n_worlds < 1:
            raise ValueError(f"n_worlds = {n_worlds!r} must be an integer >= 1")
        self.config = config
        self.n_worlds = n_worlds
        self.n_uavs = config.scenario.n_uavs
        self._slot_energy = slot_energy or slot_energy_j
        self._position = np.zeros((n_worlds, self.n_uavs, 3))

    def reset(self, start_xy_m: np.ndarray) -> np.ndarray:
        """Place every UAV at ``start_xy_m`` (B, M, 2) at the scenario altitude [m]."""
        self._position[..., :2] = start_xy_m
        self._position[..., 2] = self.config.scenario.altitude_m
        return self._position.copy()

    def fly_slot(self, target_xy_m: np.ndarray, active: np.ndarray) -> SlotResult:
        """Move active UAVs to their waypoints; charge eq. 5 for the distance flown."""
        scenario = self.config.scenario
        step = np.where(active[..., None], target_xy_m - self._position[..., :2], 0.0)
        distance = np.sqrt(np.sum(step * step, axis=-1))
        flight, hover = self._slot_energy(
            distance, scenario.speed_mps, scenario.slot_s, self.config.power
        )
        t_flight = flight_time_s(distance, scenario.speed_mps, scenario.slot_s)
        self._position[..., :2] += step
        inactive = ~active
        return SlotResult(
            position_m=self._position.copy(),
            velocity_mps=np.zeros_like(self._position),
            energy_flight_j=np.where(inactive, 0.0, flight),
            energy_hover_j=np.where(inactive, 0.0, hover),
            flight_time_s=np.where(inactive, 0.0, t_flight),
            hover_time_s=np.where(inactive, 0.0, scenario.slot_s - t_flight),
        )

    def close(self) -> None:
        """Nothing to release."""
