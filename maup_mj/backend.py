"""The contract between the MAUP task and a slot dynamics backend.

A backend moves B independent worlds of M UAVs through one slot of tau seconds: it receives
each UAV's horizontal waypoint and returns where the UAVs ended up and what the slot cost.
The task layer (:mod:`maup_mj.task`) owns everything else: action decoding, boundary rules,
rewards, observations. Two backends implement this contract:

* :class:`maup_mj.kinematic.KinematicBackend` -- the paper's closed-form model (eq. 5).
* :class:`maup_mj.mujoco_backend.MujocoBackend` -- MuJoCo rigid bodies, cascaded PID and the
  rotor power model.

All arrays are batched with leading shape (B, M) = (n_worlds, n_uavs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class SlotResult:
    """Outcome of one slot for every UAV of every world.

    Inactive UAVs (those whose episode already ended) report zero energy and times.

    Attributes:
        position_m: Position at the end of the slot, (B, M, 3) [m].
        velocity_mps: Velocity at the end of the slot, (B, M, 3) [m/s].
        energy_flight_j: Energy spent while the UAV flies towards its waypoint, (B, M) [J].
        energy_hover_j: Energy spent hovering for the rest of the slot, (B, M) [J].
        flight_time_s: Time spent flying, T_f, (B, M) [s].
        hover_time_s: Time spent hovering, T_h, (B, M) [s].
        extras: Backend-specific per-UAV diagnostics, each (B, M) (for example the rotor
            power decomposition of the physics backend). Keys are stable per backend and
            become entries of the step info.
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    energy_flight_j: np.ndarray
    energy_hover_j: np.ndarray
    flight_time_s: np.ndarray
    hover_time_s: np.ndarray
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def energy_j(self) -> np.ndarray:
        """Total slot energy E_j(t), (B, M) [J]."""
        return self.energy_flight_j + self.energy_hover_j


class SlotBackend(Protocol):
    """Slot dynamics of B worlds x M UAVs (see module docstring)."""

    name: str
    n_worlds: int
    n_uavs: int
    observes_velocity: bool
    """Whether the task adds each UAV's velocity to its observation."""

    def reset(self, start_xy_m: np.ndarray) -> np.ndarray:
        """Place every UAV at rest at ``start_xy_m`` (B, M, 2) and the scenario altitude.

        Returns:
            Positions (B, M, 3) [m].
        """
        ...

    def fly_slot(self, target_xy_m: np.ndarray, active: np.ndarray) -> SlotResult:
        """Fly every active UAV towards its waypoint ``target_xy_m`` (B, M, 2) for one slot.

        ``active`` (B, M) bool marks UAVs whose episode is still running; inactive UAVs hold
        position and are not charged energy.
        """
        ...

    def close(self) -> None:
        """Release resources (renderers, native memory)."""
        ...
