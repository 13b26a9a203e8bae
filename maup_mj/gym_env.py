"""Gymnasium view: all UAVs as one agent (joint observation and action), for single-agent
baselines and ``gymnasium.utils.env_checker.check_env``.

``import maup_mj`` registers it as ``maup_mj/MAUP-v0`` (kinematic) and
``maup_mj/MAUP-MuJoCo-v1`` (physics), each with a vector entry point
(:class:`maup_mj.vector_env.MAUPVectorEnv`) and no ``TimeLimit``: an episode lasts
T = ``config.scenario.n_slots`` slots, whatever the config (the environment truncates
itself), and ``env.spec.max_episode_steps`` reports that T. ``gym.make(id,
max_episode_steps=k)`` still adds a ``TimeLimit`` of k slots. Each id builds its own backend:
``backend=`` must not name the other one: the ids' entry points (:func:`make_kinematic`,
:func:`make_mujoco`) refuse it before anything is built, and :func:`complete_spec` checks
the spec an environment is given.

Version history:
    ``maup_mj/MAUP-v0`` (kinematic backend, eq. 5):
        v0: initial release.
    ``maup_mj/MAUP-MuJoCo-v1`` (MuJoCo backend):
        v0: initial release as ``maup_mj/MAUP-MuJoCo-v0``, no longer registered.
        v1: the default physics became the bemt rotor on a motor, with waypoints flown from
        the current state; every result changed, so the id was bumped (Gymnasium's
        versioning rule).
    Both ids: registered without a ``TimeLimit`` (before, ``max_episode_steps`` = 200, the
    default T, cut episodes of a config with T > 200 at 200 slots); episodes of T <= 200
    slots are unchanged, so the versions stay.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from maup_mj import GYM_ENV_IDS, register_envs
from maup_mj.actions import real_array
from maup_mj.env import RENDER_FPS, RENDER_MODES, WorldGenerator, check_render_mode
from maup_mj.env_render import RendersWorld
from maup_mj.params import MAUPConfig
from maup_mj.task import BatchedMAUPEnv, Monitor, check_seed


def refuse_another_backend(env_id: str, backend: str) -> None:
    """Refuse ``backend`` for ``env_id`` when the id is one of :data:`maup_mj.GYM_ENV_IDS`
    and names another backend.

    Raises:
        ValueError: naming the id to use instead (``gym.make("maup_mj/MAUP-v0",
            backend="mujoco")``).
    """
    expected = GYM_ENV_IDS.get(env_id)
    if expected is None or backend == expected:
        return
    ids = {name: registered for registered, name in GYM_ENV_IDS.items()}
    hint = f"use {ids[backend]!r}" if backend in ids else f"its backend is {expected!r}"
    raise ValueError(
        f"backend={backend!r} given to {env_id!r}, the id of the {expected} backend; "
        f"{hint} (each id builds one backend, so results stay comparable by id)"
    )


def registered_id(backend: str) -> str:
    """The id of :data:`maup_mj.GYM_ENV_IDS` that builds ``backend``."""
    return next(env_id for env_id, name in GYM_ENV_IDS.items() if name == backend)


def make_kinematic(**kwargs: Any) -> MAUPJointEnv:
    """Entry point of ``maup_mj/MAUP-v0``: :class:`MAUPJointEnv`, refusing another backend
    before anything is built."""
    refuse_another_backend(registered_id("kinematic"), kwargs.get("backend", "kinematic"))
    return MAUPJointEnv(**kwargs)


def make_mujoco(**kwargs: Any) -> MAUPJointEnv:
    """Entry point of ``maup_mj/MAUP-MuJoCo-v1`` (see :func:`make_kinematic`)."""
    refuse_another_backend(registered_id("mujoco"), kwargs.get("backend", "mujoco"))
    return MAUPJointEnv(**kwargs)


def complete_spec(
    spec: EnvSpec | None, world: BatchedMAUPEnv, episode_slots: int
) -> EnvSpec | None:
    """The spec ``gym.make`` gives an environment, checked against its id and completed.

    Args:
        spec: Set by ``gym.make`` / ``gym.make_vec`` (None: no spec).
        world: The environment's worlds (their backend is checked; closed if refused, since
            ``gym.make`` then drops the environment).
        episode_slots: The environment's own episode length [slots].

    Returns:
        ``spec`` with ``max_episode_steps`` = ``episode_slots`` where it was None (the ids are
        registered without a ``TimeLimit``; the environment truncates itself). Since the
        spec then carries this T, ``gym.make(env.spec, config=...)`` with a longer T gets a
        ``TimeLimit`` at the old T: make such an environment from its id instead.

    Raises:
        ValueError: if ``spec`` is one of :data:`maup_mj.GYM_ENV_IDS` and the backend is not
            that id's backend (``gym.make("maup_mj/MAUP-v0", backend="mujoco")``).
    """
    if spec is None:
        return None
    try:
        refuse_another_backend(spec.id, world.backend_name)
    except ValueError:
        world.close()
        raise
    if spec.max_episode_steps is None:
        spec = dataclasses.replace(spec, max_episode_steps=int(episode_slots))
    return spec


class WorldGeneratorAndSpec(WorldGenerator):
    """``np_random`` and ``spec`` of a Gymnasium view of a :class:`BatchedMAUPEnv` (``world``).

    ``np_random`` is the worlds' own generator (:class:`~maup_mj.env.WorldGenerator`);
    gymnasium keeps an environment's generator in ``_np_random`` (read by the env checker), so
    that name is the same property. ``spec`` is the one ``gym.make`` / ``gym.make_vec`` set,
    checked and completed by :func:`complete_spec` with the view's episode length
    (:meth:`_episode_slots`).
    """

    world: BatchedMAUPEnv

    def _episode_slots(self) -> int:
        raise NotImplementedError

    _np_random = WorldGenerator.np_random

    @property
    def spec(self) -> EnvSpec | None:
        """The spec ``gym.make`` set, with ``max_episode_steps`` = the episode length."""
        return getattr(self, "_spec", None)

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self._spec = complete_spec(value, self.world, self._episode_slots())


class MAUPJointEnv(WorldGeneratorAndSpec, RendersWorld, gym.Env):
    """Joint MAUP environment: observation = concatenated agent observations (M * obs_dim),
    action = concatenated agent actions (M * 3), reward = sum over UAVs. The episode
    terminates when every UAV has left the area and truncates after T slots
    (``config.scenario.n_slots``). Actions of UAVs that have left are ignored.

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

    def _episode_slots(self) -> int:
        return self.world.config.scenario.n_slots

    @property
    def np_random_seed(self) -> int | None:
        """The seed of the last ``reset(seed=...)`` (None before any)."""
        return getattr(self, "_np_random_seed", None)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode.

        Args:
            seed: A non-negative int seeding the start positions, or None (continue).
            options: None or ``{"start_xy_m": (M, 2) [m]}``.

        Raises:
            TypeError: for a seed that is not an int (bools included).
            ValueError: for a negative seed, an unknown option or a bad ``start_xy_m``;
                nothing changes before either is raised.
        """
        seed = check_seed(seed)
        observations, state = self.world.reset(seed=seed, options=options)
        if seed is not None:
            self._np_random_seed = seed
        return observations[0].reshape(-1).copy(), {"state": state[0]}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        m, k = self.world.n_uavs, self.world.action_dim
        array = real_array(action, "action")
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


__all__ = ["MAUPJointEnv", "complete_spec", "register_envs"]
