"""Baseline policies of the paper and the analytic optimum.

Every policy is a callable ``policy(observations, env) -> actions`` over a
:class:`~maup_mj.task.BatchedMAUPEnv` (observations (B, M, obs_dim), actions (B, M, 3)),
with ``reset(seed)`` called at the start of each evaluation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from maup_mj.actions import encode_actions
from maup_mj.energy import propulsion_power_w

if TYPE_CHECKING:
    from maup_mj.task import BatchedMAUPEnv


class Policy(Protocol):
    """A (possibly stateful) policy over a batched MAUP environment."""

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Reset internal state and reseed any randomness."""
        ...

    def __call__(self, observations: np.ndarray, env: BatchedMAUPEnv) -> np.ndarray:
        """Actions (B, M, 3) in [-1, 1] for observations (B, M, obs_dim)."""
        ...


class HoverPolicy:
    """Stay in place every slot (d = 0)."""

    name = "hover"

    def reset(self, seed: int | None = None) -> None:
        """Stateless."""

    def __call__(self, observations: np.ndarray, env: BatchedMAUPEnv) -> np.ndarray:
        actions = np.zeros((env.n_worlds, env.n_uavs, 3))
        actions[..., 0] = 1.0
        actions[..., 2] = -1.0
        return actions


class RandomPolicy:
    """The paper's Random baseline: w ~ U[0, 2 pi), d ~ U[0, d_max] every slot.

    The paper replaces a move that would leave the area by hovering; evaluate it with the
    scenario's ``boundary="hover"`` rule to reproduce that.
    """

    name = "random"

    def __init__(self) -> None:
        self._rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def __call__(self, observations: np.ndarray, env: BatchedMAUPEnv) -> np.ndarray:
        shape = (env.n_worlds, env.n_uavs)
        d_max = env.config.scenario.max_distance_m
        direction = self._rng.uniform(0.0, 2.0 * np.pi, size=shape)
        distance = self._rng.uniform(0.0, d_max, size=shape)
        return encode_actions(direction, distance, d_max)


class OraclePolicy:
    """The analytic optimum of the kinematic model.

    Slot energy is linear in the distance flown, with slope (P(V) - P(0)) / V, so the
    optimum hovers when P(V) >= P(0) and otherwise flies the full reachable distance every
    slot. The path is a billiard inside the area: a heading component is reversed when the
    next hop would cross that boundary (always sufficient when d_max <= S / 2; otherwise the
    UAV heads for the area centre).
    """

    name = "oracle"

    def __init__(self) -> None:
        self._heading: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        self._heading = None

    def __call__(self, observations: np.ndarray, env: BatchedMAUPEnv) -> np.ndarray:
        scenario = env.config.scenario
        power = env.config.power
        if propulsion_power_w(scenario.speed_mps, power) >= power.hover_power_w:
            return HoverPolicy()(observations, env)
        return self.billiard(env, env.reachable_distance_m)

    def billiard(self, env: BatchedMAUPEnv, step: float) -> np.ndarray:
        """Actions of a hop of ``step`` [m] along the billiard path (see the class docstring)."""
        scenario = env.config.scenario
        position = env.positions_m[..., :2]
        if self._heading is None or self._heading.shape != position.shape:
            self._heading = np.broadcast_to(
                np.array([1.0, 1.0]) / np.sqrt(2.0), position.shape
            ).copy()
        side = scenario.area_side_m
        next_xy = position + step * self._heading
        self._heading = np.where((next_xy < 0.0) | (next_xy > side), -self._heading, self._heading)
        next_xy = position + step * self._heading
        stuck = np.any((next_xy < 0.0) | (next_xy > side), axis=-1)
        if np.any(stuck):
            to_centre = side / 2.0 - position
            norm = np.maximum(np.linalg.norm(to_centre, axis=-1, keepdims=True), 1e-9)
            self._heading = np.where(stuck[..., None], to_centre / norm, self._heading)
        direction = np.arctan2(self._heading[..., 1], self._heading[..., 0])
        distance = np.full(direction.shape, min(step, scenario.max_distance_m))
        return encode_actions(direction, distance, scenario.max_distance_m)


BASELINES: dict[str, type] = {"hover": HoverPolicy, "random": RandomPolicy, "oracle": OraclePolicy}
