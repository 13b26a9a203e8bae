"""Gymnasium view: all UAVs as one agent (joint observation and action), for single-agent
baselines and ``gymnasium.utils.env_checker.check_env``.

Registered as ``maup_mj/MAUP-v0`` (kinematic) and ``maup_mj/MAUP-MuJoCo-v0`` (physics).

Version history:
    v0: initial release.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from maup_mj.params import MAUPConfig
from maup_mj.task import BatchedMAUPEnv, Monitor


class MAUPJointEnv(gym.Env):
    """Joint MAUP environment: observation = concatenated agent observations (M * obs_dim),
    action = concatenated agent actions (M * 3), reward = sum over UAVs. The episode
    terminates when every UAV has left the area and truncates after T slots. Actions of
    UAVs that have left are ignored.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        config: MAUPConfig | None = None,
        backend: str = "kinematic",
        backend_kwargs: dict[str, Any] | None = None,
        monitor: Monitor | None = None,
    ) -> None:
        self.world = BatchedMAUPEnv(config, 1, backend, backend_kwargs, monitor)
        m = self.world.n_uavs
        low, high = self.world.observation_bounds()
        self.observation_space = spaces.Box(np.tile(low, m), np.tile(high, m), dtype=np.float32)
        self.action_space = spaces.Box(
            -1.0, 1.0, shape=(m * self.world.action_dim,), dtype=np.float32
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        world_options = None
        if options and "start_xy_m" in options:
            world_options = {"start_xy_m": np.asarray(options["start_xy_m"], dtype=float)[None]}
        observations, state = self.world.reset(seed=seed, options=world_options)
        return observations[0].reshape(-1).copy(), {"state": state[0]}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        m, k = self.world.n_uavs, self.world.action_dim
        array = np.asarray(action, dtype=float)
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

    def close(self) -> None:
        self.world.close()


def register_envs() -> None:
    """Register the versioned Gymnasium ids (idempotent)."""
    for env_id, backend in (("maup_mj/MAUP-v0", "kinematic"), ("maup_mj/MAUP-MuJoCo-v0", "mujoco")):
        if env_id not in gym.registry:
            gym.register(
                id=env_id, entry_point="maup_mj.gym_env:MAUPJointEnv", kwargs={"backend": backend}
            )


register_envs()
