"""Native Gymnasium vector environment: B worlds of the joint MAUP task in one batched call.

``gym.make_vec("maup_mj/MAUP-v0", num_envs=B, vectorization_mode="vector_entry_point")``
(or the MuJoCo id) builds :class:`MAUPVectorEnv`, which steps one
:class:`~maup_mj.task.BatchedMAUPEnv` of B worlds: one backend call per slot for all worlds
(the MuJoCo backend steps them in one compiled loop), no copies of the environment. Each
sub-environment is the joint view of :class:`maup_mj.gym_env.MAUPJointEnv`: observation
(M * obs_dim), action (M * 3), reward = sum over its UAVs.

Episodes run in lockstep, because the batched task resets every world together: the
episode of every world ends at the same step, when no UAV of any world is flying any more
(after T slots, or after ``max_episode_steps`` slots if that is smaller, or earlier when
every UAV of every world has left the area). A world whose UAVs have all left before then
earns zero reward (its observations hold the last positions) and reports neither
terminated nor truncated until that step. At that step a world is terminated if all its UAVs
left the area, else truncated. Autoreset is Gymnasium's next-step mode
(``metadata["autoreset_mode"]``): the following ``step`` ignores its actions and returns the
first observations of new episodes of every world, with zero reward.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from maup_mj.params import MAUPConfig
from maup_mj.task import BatchedMAUPEnv, Monitor


class MAUPVectorEnv(VectorEnv):
    """B joint MAUP environments stepped as one batch (see the module docstring).

    Args:
        num_envs: Number of worlds B.
        config: Problem definition; default :class:`MAUPConfig()`.
        backend: "kinematic" or "mujoco".
        backend_kwargs: Extra keyword arguments for the backend.
        monitor: Optional monitoring metrics (see :class:`maup_mj.task.Monitor`).
        out_of_range_actions: "clip" (default) or "raise" for finite action components
            outside [-1, 1] (see :func:`maup_mj.actions.validate_actions`).
        max_episode_steps: Episode length cap [slots]; None or >= T means T.
        render_mode: Only None (render single environments with ``gym.make``).

    Raises:
        ValueError: for a bad ``num_envs``, ``max_episode_steps`` or ``render_mode``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        config: MAUPConfig | None = None,
        backend: str = "kinematic",
        backend_kwargs: dict[str, Any] | None = None,
        monitor: Monitor | None = None,
        out_of_range_actions: str = "clip",
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(
                f"render_mode {render_mode!r}: the vector environment does not render; "
                "use gym.make(id, render_mode='rgb_array') for one world"
            )
        self.render_mode = None
        self.world = BatchedMAUPEnv(
            config,
            int(num_envs),
            backend,
            backend_kwargs,
            monitor,
            out_of_range_actions=out_of_range_actions,
        )
        n_slots = self.world.config.scenario.n_slots
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int | np.integer)
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be an int >= 1, got {max_episode_steps!r}")
        self.max_episode_steps = (
            n_slots if max_episode_steps is None else min(n_slots, int(max_episode_steps))
        )
        self.num_envs = int(num_envs)
        m, k = self.world.n_uavs, self.world.action_dim
        low, high = self.world.observation_bounds()
        self.single_observation_space = spaces.Box(
            np.tile(low, m), np.tile(high, m), dtype=np.float32
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(m * k,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = False
        self._left = np.zeros((self.num_envs, m), dtype=bool)

    @property
    def np_random(self) -> np.random.Generator:
        """The generator the worlds' start positions are drawn from."""
        return self.world.rng

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self.world.rng = value

    _np_random = np_random

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start new episodes in every world.

        Args:
            seed: One integer seeding all B worlds (None continues the generator).
            options: ``{"start_xy_m": (B, M, 2) or (M, 2) [m]}`` or None.

        Raises:
            ValueError: for a seed that is not an integer or None.
        """
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
            raise ValueError(
                f"seed must be one integer (it seeds every world) or None, got {seed!r}"
            )
        if seed is not None:
            self._np_random_seed = int(seed)
        observations, state = self.world.reset(seed=seed, options=options)
        self._autoreset = False
        self._left = np.zeros((self.num_envs, self.world.n_uavs), dtype=bool)
        return observations.reshape(self.num_envs, -1).copy(), {"state": state}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every world by one slot; actions (B, M * 3) (see the module docstring)."""
        b, m, k = self.num_envs, self.world.n_uavs, self.world.action_dim
        array = np.asarray(actions)
        if array.dtype.kind not in "iuf":
            raise TypeError(
                f"actions must be an array of real numbers, got {type(actions).__name__} with "
                f"dtype {array.dtype}"
            )
        if array.shape != (b, m * k):
            raise ValueError(
                f"actions have shape {array.shape}, expected ({b}, {m * k}) = {b} worlds x "
                f"{m} UAVs x {k}"
            )
        if self._autoreset:
            observations, _ = self.reset()
            zeros = np.zeros(b, dtype=bool)
            return observations, np.zeros(b), zeros, zeros.copy(), {}
        observations, state, reward, _terminated, _truncated, info = self.world.step(
            array.reshape(b, m, k)
        )
        active = self.world.active
        self._left |= info["out_of_area"]
        terminated = np.zeros(b, dtype=bool)
        truncated = np.zeros(b, dtype=bool)
        if not active.any() or self.world.slot >= self.max_episode_steps:
            terminated = self._left.all(axis=1)
            truncated = ~terminated
            self._autoreset = True
        infos = {
            "state": state,
            "energy_j": np.where(info["was_active"], info["energy_j"], 0.0),
            "active": active,
        }
        return (
            observations.reshape(b, -1).copy(),
            reward.sum(axis=1),
            terminated,
            truncated,
            infos,
        )

    def close_extras(self, **kwargs: Any) -> None:
        self.world.close()
