"""PettingZoo ParallelEnv view of the MAUP task (one world), on either backend."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from maup_mj.params import MAUPConfig
from maup_mj.task import BatchedMAUPEnv, Monitor


class MAUPParallelEnv(ParallelEnv):
    """M UAVs (agents ``uav_0`` ... ``uav_{M-1}``) monitoring a square area, one slot per step.

    Observations, action mapping and rewards are documented in :mod:`maup_mj.task` and
    :mod:`maup_mj.actions`. An agent that leaves the area (boundary rule "terminate")
    receives the penalty P1 and is removed from ``agents``; all agents are truncated after
    T slots. ``state()`` returns the global state for centralised critics.

    Args:
        config: Problem definition; default :class:`MAUPConfig()`.
        backend: "kinematic" or "mujoco".
        backend_kwargs: Extra keyword arguments for the backend.
        monitor: Optional monitoring metrics (see :class:`maup_mj.task.Monitor`).
        render_mode: None or "rgb_array" (MuJoCo backend; overview camera).
    """

    metadata = {"name": "maup_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(
        self,
        config: MAUPConfig | None = None,
        backend: str = "kinematic",
        backend_kwargs: dict[str, Any] | None = None,
        monitor: Monitor | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode {render_mode!r} not in {[None, *self.metadata['render_modes']]}"
            )
        if render_mode is not None and backend != "mujoco":
            raise ValueError("render_mode='rgb_array' needs backend='mujoco'")
        self.render_mode = render_mode
        self.world = BatchedMAUPEnv(config, 1, backend, backend_kwargs, monitor)
        self.config = self.world.config
        self.possible_agents = [f"uav_{i}" for i in range(self.world.n_uavs)]
        self.agents: list[str] = []
        low, high = self.world.observation_bounds()
        self._observation_space = spaces.Box(low, high, dtype=np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, shape=(self.world.action_dim,), dtype=np.float32)
        s_low, s_high = self.world.state_bounds()
        self.state_space = spaces.Box(s_low, s_high, dtype=np.float32)
        self._observation_spaces = {a: self._observation_space for a in self.possible_agents}
        self._action_spaces = {a: self._action_space for a in self.possible_agents}
        self._state = np.zeros(self.state_space.shape, dtype=np.float32)
        self._renderer = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            for i, agent in enumerate(self.possible_agents):
                self._action_spaces[agent].seed(seed + i)
                self._observation_spaces[agent].seed(seed + i)
        # Only "start_xy_m" (M, 2) [m] is understood; other keys are ignored, as the
        # PettingZoo API test passes arbitrary options.
        world_options = None
        if options and "start_xy_m" in options:
            world_options = {"start_xy_m": np.asarray(options["start_xy_m"], dtype=float)[None]}
        observations, state = self.world.reset(seed=seed, options=world_options)
        self.agents = list(self.possible_agents)
        self._state = state[0]
        obs = {a: observations[0, i].copy() for i, a in enumerate(self.possible_agents)}
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("all agents are done; call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.possible_agents]
        if missing or unknown:
            raise ValueError(
                f"actions must be given for exactly the live agents {self.agents}; missing {missing}, unknown {unknown}"
            )
        joint = np.zeros((1, self.world.n_uavs, self.world.action_dim))
        joint[..., 0] = 1.0
        for i, agent in enumerate(self.possible_agents):
            if agent in self.agents:
                action = np.asarray(actions[agent], dtype=float)
                if action.shape != (self.world.action_dim,):
                    raise ValueError(
                        f"action of {agent} has shape {action.shape}, expected ({self.world.action_dim},)"
                    )
                joint[0, i] = action
        observations, state, reward, terminated, truncated, info = self.world.step(joint)
        self._state = state[0]
        live = list(self.agents)
        index = {a: i for i, a in enumerate(self.possible_agents)}
        obs = {a: observations[0, index[a]].copy() for a in live}
        rewards = {a: float(reward[0, index[a]]) for a in live}
        terms = {a: bool(terminated[0, index[a]]) for a in live}
        truncs = {a: bool(truncated[0, index[a]]) for a in live}
        infos = {a: _agent_info(info, index[a]) for a in live}
        self.agents = [a for a in live if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        return self._state.copy()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from maup_mj.rendering import OffscreenRenderer

            self._renderer = OffscreenRenderer(self.world.backend.model)
        return self._renderer.render(self.world.backend.data, camera="overview")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.world.close()


def _agent_info(info: dict[str, np.ndarray], index: int) -> dict[str, Any]:
    """Per-agent slice of a batched info dict (world 0), as Python scalars or arrays."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if key == "was_active":
            continue
        array = np.asarray(value)
        if array.ndim >= 2:
            item = array[0, index]
            out[key] = item.item() if np.ndim(item) == 0 else item.copy()
        elif array.ndim == 1:
            out[key] = array[0].item()
    return out
