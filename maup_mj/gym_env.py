"""Gymnasium view: all UAVs as one agent (joint observation and action), for single-agent
baselines and ``gymnasium.utils.env_checker.check_env``.

``import maup_mj`` registers it as ``maup_mj/MAUP-v0`` (kinematic) and
``maup_mj/MAUP-MuJoCo-v1`` (physics), with ``max_episode_steps`` = the default T and a
vector entry point (:class:`maup_mj.vector_env.MAUPVectorEnv`).

Version history:
    v0: initial release.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from maup_mj import register_envs
from maup_mj.env import RENDER_FPS, RENDER_MODES, check_render_mode
from maup_mj.env_render import RendersWorld
from maup_mj.params import MAUPConfig
from maup_mj.task import BatchedMAUPEnv, Monitor


class MAUPJointEnv(RendersWorld, gym.Env):
    """Joint MAUP environment: observation = concatenated agent observations (M * obs_dim),
    action = concatenated agent actions (M * 3), reward = sum over UAVs. The episode
    terminates when every UAV has left the area and truncates after T slots. Actions of
    UAVs that have left are ignored.

    Args:
        config: Problem definition; default :class:`MAUPConfig()`.
        backend: "kinematic" or "mujoco".
        backend_kwargs: Extra keyword arguments for the backend.
        monitor: Optional monitoring metrics (see :class:`maup_mj.task.Monitor`).
        render_mode: None or "rgb_array" (see :mod:`maup_mj.env_render`).
        out_of_range_actions: "clip" (default) or "raise" for finite action components
            outside [-1, 1] (see :func:`maup_mj.actions.validate_actions`).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS}

    def __init__(
        self,
        config: MAUPConfig | None = None,
        backend: str = "kinematic",
        backend_kwargs: dict[str, Any] | None = None,
        monitor: Monitor | None = None,
        render_mode: str | None = None,
        out_of_range_actions: str = "clip",
    ) -> None:
        self.render_mode = check_render_mode(render_mode)
        self.world = BatchedMAUPEnv(
            config, 1, backend, backend_kwargs, monitor, out_of_range_actions=out_of_range_actions
        )
        m = self.world.n_uavs
        low, high = self.world.observation_bounds()
        self.observation_space = spaces.Box(np.tile(low, m), np.tile(high, m), dtype=np.float32)
        self.action_space = spaces.Box(
            -1.0, 1.0, shape=(m * self.world.action_dim,), dtype=np.float32
        )

    @property
    def np_random(self) -> np.random.Generator:
        """The generator the environment draws its start positions from."""
        return self.world.rng

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self.world.rng = value

    # gymnasium.Env keeps its generator in `_np_random` (read by the env checker): the same one.
    _np_random = np_random

    @property
    def np_random_seed(self) -> int | None:
        """The seed of the last ``reset(seed=...)`` (None before any)."""
        return getattr(self, "_np_random_seed", None)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._np_random_seed = seed
        world_options = None
        if options and "start_xy_m" in options:
            world_options = {"start_xy_m": np.asarray(options["start_xy_m"], dtype=float)[None]}
        observations, state = self.world.reset(seed=seed, options=world_options)
        return observations[0].reshape(-1).copy(), {"state": state[0]}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        m, k = self.world.n_uavs, self.world.action_dim
        array = np.asarray(action)
        if array.dtype.kind not in "iuf":
            raise TypeError(
                f"action must be an array of real numbers, got {type(action).__name__} with "
                f"dtype {array.dtype}"
            )
        if array.shape != (m * k,):
            raise ValueError(
                f"action has shape {array.shape}, expected ({m * k},) = {m} UAVs x {k}"
            )
        observations, state, reward, _terminated, truncated, info = self.world.step(
            array.reshape(1, m, k)
        )
        done_all = not self.world.active.any()
        info_out = {key: np.asarray(v)[0].copy() for key, v in info.items()}
        info_out["state"] = state[0]
        return (
            observations[0].reshape(-1).copy(),
            float(reward.sum()),
            bool(done_all and not truncated.any()),
            bool(truncated.any()),
            info_out,
        )


__all__ = ["MAUPJointEnv", "register_envs"]
