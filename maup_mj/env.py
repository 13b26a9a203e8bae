"""PettingZoo views of the MAUP task (one world), on either backend.

PettingZoo module conventions: :func:`parallel_env` builds the parallel environment
:class:`MAUPParallelEnv`, :func:`aec_env` the AEC environment (``parallel_to_aec``), and the
module itself is callable, so ``maup_mj.env(**kwargs)`` is :func:`aec_env` (``import maup_mj``
is enough for both). Keyword arguments are those of :class:`MAUPParallelEnv`.
"""

from __future__ import annotations

import dataclasses
import sys
import types
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv

from maup_mj.actions import ACTION_DIM, real_array
from maup_mj.env_render import RendersWorld
from maup_mj.params import MAUPConfig
from maup_mj.task import BatchedMAUPEnv, Monitor, check_config, check_seed

RENDER_MODES = ("rgb_array",)
"""Render modes of every maup-mj environment view (``None`` renders nothing)."""
RENDER_FPS = 4
"""Playback rate [frames/s] of rendered episodes: one frame per slot (tau = 4 s by default),
so a video plays 16x faster than simulated time."""
DONE_AGENT_MODES = ("remove", "keep")


def check_render_mode(render_mode: str | None) -> str | None:
    """Return ``render_mode`` if it is None or one of :data:`RENDER_MODES`.

    Raises:
        ValueError: naming the supported modes otherwise.
    """
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(
            f"render_mode {render_mode!r} is not supported; expected None or one of "
            f"{list(RENDER_MODES)} (maup-mj renders off-screen only)"
        )
    return render_mode


def config_with_max_cycles(config: MAUPConfig | None, max_cycles: int | None) -> MAUPConfig:
    """The configuration of a PettingZoo view given ``config`` and ``max_cycles`` [slots].

    ``max_cycles`` is PettingZoo's name for the episode length T =
    ``config.scenario.n_slots``: alone it sets T of the default configuration; with a config
    it must agree with the config's T.

    Raises:
        TypeError: for a config that is not a :class:`MAUPConfig`, or a non-int
            ``max_cycles``.
        ValueError: for ``max_cycles`` < 1, or one that disagrees with ``config``.
    """
    base = check_config(config)
    if max_cycles is None:
        return base
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, int | np.integer):
        raise TypeError(f"max_cycles must be an int >= 1 or None, got {max_cycles!r}")
    if max_cycles < 1:
        raise ValueError(f"max_cycles must be an int >= 1 or None, got {max_cycles}")
    if config is not None and base.scenario.n_slots != max_cycles:
        raise ValueError(
            f"max_cycles = {max_cycles} disagrees with config.scenario.n_slots = "
            f"{base.scenario.n_slots} (both are the episode length T); give one of them"
        )
    scenario = dataclasses.replace(base.scenario, n_slots=int(max_cycles))
    return dataclasses.replace(base, scenario=scenario)


class WorldGenerator:
    """``np_random`` of a view of a :class:`BatchedMAUPEnv` (``world``): the worlds' own
    generator, which their start positions are drawn from."""

    world: BatchedMAUPEnv

    @property
    def np_random(self) -> np.random.Generator:
        """The generator the worlds' start positions are drawn from."""
        return self.world.rng

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self.world.rng = value


class MAUPParallelEnv(WorldGenerator, RendersWorld, ParallelEnv):
    """M UAVs (agents ``uav_0`` ... ``uav_{M-1}``) monitoring a square area, one slot per step.

    Observations, action mapping and rewards are documented in :mod:`maup_mj.task` and
    :mod:`maup_mj.actions`. All agents are truncated after T slots (:attr:`max_cycles`
    = ``config.scenario.n_slots``; the ``max_cycles`` argument sets it too).
    What happens to a UAV that leaves the area (boundary rule "terminate"; it receives the
    penalty P1) depends on ``done_agents``:

    * ``"remove"`` (default): it is terminated and removed from ``agents``; the others fly on.
    * ``"keep"``: it stays in ``agents`` with zero observations and zero reward (its actions
      are ignored) until the episode ends, so ``agents`` never changes during an episode, as
      parameter sharing through SuperSuit (``pettingzoo_env_to_vec_env_v1``) requires. The
      episode ends when no UAV is flying any more (after T slots, or earlier if every UAV
      left); then every agent is done: terminated if it left the area, else truncated. The
      step info of every agent has ``"active"`` (False once it left).

    ``state()`` returns the global state for centralised critics.

    Args:
        config: Problem definition; default :class:`MAUPConfig()`.
        backend: "kinematic" or "mujoco".
        backend_kwargs: Extra keyword arguments for the backend.
        monitor: Optional monitoring metrics (see :class:`maup_mj.task.Monitor`).
        render_mode: None or "rgb_array" (see :mod:`maup_mj.env_render`: the camera grid of
            the videos on MuJoCo, a top-down plot on the kinematic backend).
        out_of_range_actions: "clip" (default) or "raise" for finite action components
            outside [-1, 1] (see :func:`maup_mj.actions.validate_actions`).
        done_agents: "remove" (default) or "keep" (see above).
        max_cycles: Episode length T [slots], PettingZoo's name for
            ``config.scenario.n_slots``; None (default) keeps the config's T (see
            :func:`config_with_max_cycles`).

    Raises:
        ValueError: for an unknown render mode, ``done_agents`` or backend, or a
            ``max_cycles`` below 1 or that disagrees with ``config``.
        TypeError: for a config that is not a :class:`MAUPConfig`, or a ``max_cycles`` that
            is not an int.
    """

    metadata = {
        "name": "maup_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: MAUPConfig | None = None,
        backend: str = "kinematic",
        backend_kwargs: dict[str, Any] | None = None,
        monitor: Monitor | None = None,
        render_mode: str | None = None,
        out_of_range_actions: str = "clip",
        done_agents: str = "remove",
        max_cycles: int | None = None,
    ) -> None:
        self.render_mode = check_render_mode(render_mode)
        if done_agents not in DONE_AGENT_MODES:
            raise ValueError(
                f"done_agents = {done_agents!r}; expected one of {list(DONE_AGENT_MODES)}"
            )
        config = config_with_max_cycles(config, max_cycles)
        self.done_agents = done_agents
        self.world = BatchedMAUPEnv(
            config, 1, backend, backend_kwargs, monitor, out_of_range_actions=out_of_range_actions
        )
        self.config = self.world.config
        self.max_cycles = self.config.scenario.n_slots
        self.possible_agents = [f"uav_{i}" for i in range(self.world.n_uavs)]
        self.agents: list[str] = []
        low, high = self.world.observation_bounds()
        s_low, s_high = self.world.state_bounds()
        self.state_space = spaces.Box(s_low, s_high, dtype=np.float32)
        # One space object per agent, so seeding one agent's space leaves the others alone.
        self.observation_spaces = {
            a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents
        }
        self.action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
            for a in self.possible_agents
        }
        self._state = np.zeros(self.state_space.shape, dtype=np.float32)
        self._left = np.zeros(self.world.n_uavs, dtype=bool)

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start a new episode.

        Args:
            seed: A non-negative int seeding the start positions and the agents' spaces
                (agent i's with ``seed + i``), or None (continue).
            options: Only ``"start_xy_m"`` (M, 2) [m] is understood; other keys are
                ignored, as PettingZoo's API test passes arbitrary options.

        Raises:
            TypeError: for a seed that is not an int (bools included).
            ValueError: for a negative seed or a bad ``start_xy_m``; nothing changes before.
        """
        seed = check_seed(seed)
        world_options = None
        if options and "start_xy_m" in options:
            world_options = {"start_xy_m": options["start_xy_m"]}
        observations, state = self.world.reset(seed=seed, options=world_options)
        if seed is not None:
            for i, agent in enumerate(self.possible_agents):
                self.action_spaces[agent].seed(seed + i)
                self.observation_spaces[agent].seed(seed + i)
        self.agents = list(self.possible_agents)
        self._state = state[0]
        self._left[:] = False
        obs = {a: observations[0, i].copy() for i, a in enumerate(self.possible_agents)}
        return obs, {a: {} for a in self.agents}

    def step(self, actions: Mapping[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        if not isinstance(actions, Mapping):
            raise TypeError(
                "actions must be a dict keyed by agent, e.g. {'uav_0': ..., ...}, got "
                f"{type(actions).__name__}"
            )
        if not self.agents:
            raise RuntimeError("all agents are done; call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.possible_agents]
        done = [a for a in actions if a in self.possible_agents and a not in self.agents]
        if done:  # an action for an agent that has left is a caller error
            raise ValueError(f"actions given for agents that are done {done}; live: {self.agents}")
        if missing or unknown:
            raise ValueError(
                f"actions must be given for exactly the live agents {self.agents}; missing {missing}, unknown {unknown}"
            )
        was_active = self.world.active[0]
        joint = np.zeros((1, self.world.n_uavs, ACTION_DIM))
        joint[..., 0] = 1.0
        for i, agent in enumerate(self.possible_agents):
            if agent in self.agents:
                action = _agent_action(agent, actions[agent])
                if was_active[i]:
                    joint[0, i] = action
        observations, state, reward, terminated, truncated, info = self.world.step(joint)
        self._state = state[0]
        if self.done_agents == "keep":
            return self._step_keep(observations, reward, terminated, info, was_active)
        live = list(self.agents)
        index = {a: i for i, a in enumerate(self.possible_agents)}
        obs = {a: observations[0, index[a]].copy() for a in live}
        rewards = {a: float(reward[0, index[a]]) for a in live}
        terms = {a: bool(terminated[0, index[a]]) for a in live}
        truncs = {a: bool(truncated[0, index[a]]) for a in live}
        infos = {a: _agent_info(info, index[a]) for a in live}
        self.agents = [a for a in live if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def _step_keep(
        self,
        observations: np.ndarray,
        reward: np.ndarray,
        terminated: np.ndarray,
        info: dict[str, np.ndarray],
        was_active: np.ndarray,
    ) -> tuple[dict, dict, dict, dict, dict]:
        """The ``done_agents="keep"`` step: every agent stays until nobody flies."""
        self._left |= terminated[0]
        episode_over = self.world.done
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for i, agent in enumerate(self.possible_agents):
            if was_active[i]:
                obs[agent] = observations[0, i].copy()
                rewards[agent] = float(reward[0, i])
                infos[agent] = _agent_info(info, i)
            else:
                obs[agent] = np.zeros_like(observations[0, i])
                rewards[agent] = 0.0
                infos[agent] = {}
            infos[agent]["active"] = bool(was_active[i] and not self._left[i])
            terms[agent] = bool(episode_over and self._left[i])
            truncs[agent] = bool(episode_over and not self._left[i])
        if episode_over:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        return self._state.copy()


def _agent_action(agent: str, action: Any) -> np.ndarray:
    """One agent's action as an array of real numbers of shape (3,) (values checked later)."""
    array = real_array(action, f"action of {agent}")
    if array.shape != (ACTION_DIM,):
        raise ValueError(f"action of {agent} has shape {array.shape}, expected ({ACTION_DIM},)")
    return array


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


def parallel_env(**kwargs: Any) -> MAUPParallelEnv:
    """PettingZoo convention: the parallel environment, ``MAUPParallelEnv(**kwargs)``."""
    return MAUPParallelEnv(**kwargs)


def aec_env(**kwargs: Any) -> AECEnv:
    """PettingZoo convention: the AEC environment, ``parallel_to_aec(MAUPParallelEnv(**kwargs))``."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(MAUPParallelEnv(**kwargs))


raw_env = MAUPParallelEnv
"""PettingZoo convention: the unwrapped environment class."""


class _CallableModule(types.ModuleType):
    """This module's type: calling the module, ``maup_mj.env(**kwargs)``, is :func:`aec_env`."""

    def __call__(self, **kwargs: Any) -> AECEnv:
        return aec_env(**kwargs)


sys.modules[__name__].__class__ = _CallableModule
