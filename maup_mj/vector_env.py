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

Infos have the keys of Gymnasium's ``SyncVectorEnv`` over the same environments
(``vectorization_mode="sync"``), laid out the same way: each key holds the values of every
world stacked along the first axis, (B, ...) (per-UAV keys (B, M), positions (B, M, 3), the
global ``state`` (B, state_dim)), and ``"_<key>"`` is a (B,) bool mask of the worlds that
report it, all True here because the worlds run in lockstep. The keys:

* ``reset`` and the autoreset step: ``state`` of the new episodes.
* every other step: the per-UAV info of :meth:`maup_mj.task.BatchedMAUPEnv.step`
  (``energy_j``, ``reward_energy``, ``reward_boundary``, ``out_of_area``, ``sinr_db``,
  ``rate_bps``, ``was_active``, ... with the backend's and the monitor's extra keys) and
  ``state``, plus one key of the native environment only: ``active`` (B, M), the UAVs still
  flying after the step. ``energy_j`` is zero for UAVs that were no longer flying.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from maup_mj.actions import real_array
from maup_mj.gym_env import WorldGeneratorAndSpec, refuse_another_backend, registered_id
from maup_mj.params import MAUPConfig
from maup_mj.task import BatchedMAUPEnv, Monitor, check_seed


def batched_info(values: dict[str, np.ndarray], num_envs: int) -> dict[str, np.ndarray]:
    """Copies of per-world arrays (B, ...) with SyncVectorEnv's ``"_<key>"`` masks (B,), all
    True (every world reports every key)."""
    info: dict[str, np.ndarray] = {}
    for key, value in values.items():
        info[key] = np.array(value, copy=True)
        info[f"_{key}"] = np.ones(num_envs, dtype=bool)
    return info


class MAUPVectorEnv(WorldGeneratorAndSpec, VectorEnv):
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
        ValueError: for a bad ``num_envs``, ``max_episode_steps`` or ``render_mode`` (before
            any world is built), or a bad backend or ``out_of_range_actions``.
        TypeError: for a config that is not a :class:`MAUPConfig`.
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
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int | np.integer)
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be an int >= 1, got {max_episode_steps!r}")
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

    def _episode_slots(self) -> int:
        return self.max_episode_steps

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start new episodes in every world.

        Args:
            seed: One non-negative integer seeding all B worlds (None continues the
                generator).
            options: ``{"start_xy_m": (B, M, 2) or (M, 2) [m]}`` or None.

        Returns:
            (observations (B, M * obs_dim), info ``{"state", "_state"}``, see the module
            docstring).

        Raises:
            ValueError: for a sequence of seeds (one per world; one integer seeds them all),
                a negative seed, an unknown option or a bad ``start_xy_m``.
            TypeError: for a seed that is not an integer (bools included).
        """
        if isinstance(seed, list | tuple) or (isinstance(seed, np.ndarray) and seed.ndim > 0):
            raise ValueError(
                f"seed must be one integer (it seeds every world) or None, got {seed!r}"
            )
        seed = check_seed(seed)
        observations, state = self.world.reset(seed=seed, options=options)
        if seed is not None:
            self._np_random_seed = seed
        self._autoreset = False
        self._left = np.zeros((self.num_envs, self.world.n_uavs), dtype=bool)
        return observations.reshape(self.num_envs, -1).copy(), batched_info(
            {"state": state}, self.num_envs
        )

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every world by one slot; actions (B, M * 3) (see the module docstring).

        Raises:
            TypeError: for actions that are not one array of real numbers.
            ValueError: for another shape, or values :func:`maup_mj.actions.validate_actions`
                rejects.
        """
        b, m, k = self.num_envs, self.world.n_uavs, self.world.action_dim
        array = real_array(actions)
        if array.shape != (b, m * k):
            raise ValueError(
                f"actions have shape {array.shape}, expected ({b}, {m * k}) = {b} worlds x "
                f"{m} UAVs x {k}"
            )
        if self._autoreset:
            observations, reset_info = self.reset()
            zeros = np.zeros(b, dtype=bool)
            return observations, np.zeros(b), zeros, zeros.copy(), reset_info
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
        values = {
            **info,
            "energy_j": np.where(info["was_active"], info["energy_j"], 0.0),
            "state": state,
            "active": active,
        }
        return (
            observations.reshape(b, -1).copy(),
            reward.sum(axis=1),
            terminated,
            truncated,
            batched_info(values, b),
        )

    def close_extras(self, **kwargs: Any) -> None:
        self.world.close()


def make_kinematic(**kwargs: Any) -> MAUPVectorEnv:
    """Vector entry point of ``maup_mj/MAUP-v0``: :class:`MAUPVectorEnv`, refusing another
    backend before anything is built."""
    refuse_another_backend(registered_id("kinematic"), kwargs.get("backend", "kinematic"))
    return MAUPVectorEnv(**kwargs)


def make_mujoco(**kwargs: Any) -> MAUPVectorEnv:
    """Vector entry point of ``maup_mj/MAUP-MuJoCo-v1`` (see :func:`make_kinematic`)."""
    refuse_another_backend(registered_id("mujoco"), kwargs.get("backend", "mujoco"))
    return MAUPVectorEnv(**kwargs)
