"""Pickling and deep copies of the environments (MuJoCo included): a copy continues
bit-identically, and the vectorisers that pickle environments (SuperSuit's
``concat_vec_envs_v1``, Gymnasium's ``AsyncVectorEnv``) work on both backends."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from helpers import small_config

import maup_mj
from maup_mj.scene import build_highway_arena
from maup_mj.task import BatchedMAUPEnv
from maup_mj.traffic import TrafficModel

N_SLOTS = 4
"""Episode length of the small configurations [slots]."""


def _assert_same_step(a: tuple, b: tuple) -> None:
    for x, y in zip(a[:5], b[:5], strict=True):
        np.testing.assert_array_equal(x, y)
    assert a[5].keys() == b[5].keys()
    for key in a[5]:
        np.testing.assert_array_equal(a[5][key], b[5][key], err_msg=key)


@pytest.mark.parametrize("n_worlds", [2, 5])  # one physics chunk; two chunks
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_mujoco_copy_continues_bit_identically_for_one_slot(n_worlds: int, how: str) -> None:
    env = BatchedMAUPEnv(small_config(N_SLOTS), n_worlds, "mujoco")
    rng = np.random.default_rng(1)
    env.reset(seed=0)
    env.step(rng.uniform(-1.0, 1.0, (n_worlds, 2, 3)))  # mid-flight: controller state, lags
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.backend is not env.backend
    assert twin.backend.n_physics_models == env.backend.n_physics_models
    actions = rng.uniform(-1.0, 1.0, (n_worlds, 2, 3))
    _assert_same_step(env.step(actions), twin.step(actions))
    for original, copied in zip(env.backend.datas, twin.backend.datas, strict=True):
        for name in ("qpos", "qvel", "act", "ctrl", "sensordata"):
            np.testing.assert_array_equal(getattr(original, name), getattr(copied, name))
        assert original.time == copied.time
    # The copy is independent: stepping it leaves the original alone.
    before = env.backend.data.qpos.copy()
    twin.step(actions)
    np.testing.assert_array_equal(env.backend.data.qpos, before)


def test_parallel_env_with_arena_deep_copies() -> None:
    config = small_config(N_SLOTS)
    arena = build_highway_arena(config.scenario, TrafficModel.from_seed(config.scenario, 0, 4))
    env = maup_mj.parallel_env(config=config, backend="mujoco", backend_kwargs={"arena": arena})
    env.reset(seed=0)
    east = {agent: np.array([1.0, 0.0, 1.0]) for agent in env.agents}
    env.step(east)
    twin = pickle.loads(pickle.dumps(copy.deepcopy(env)))
    assert "overview" in [twin.world.backend.model.camera(k).name for k in range(6)]
    a, b = env.step(east), twin.step(east)
    for agent in env.possible_agents:
        np.testing.assert_array_equal(a[0][agent], b[0][agent])
        assert a[1][agent] == b[1][agent]


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_supersuit_concat_vec_envs(backend: str) -> None:
    ss = pytest.importorskip("supersuit")
    env = maup_mj.parallel_env(config=small_config(N_SLOTS), backend=backend, done_agents="keep")
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0, base_class="gymnasium"
    )
    observations, _ = vec.reset(seed=0)
    assert observations.shape[0] == 4  # 2 copies x 2 UAVs
    for _ in range(N_SLOTS):
        observations, rewards, terminated, truncated, _ = vec.step(
            np.tile([1.0, 0.0, -1.0], (4, 1))
        )
    assert np.all(rewards > 0.0) and np.all(truncated) and not np.any(terminated)
    vec.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["maup_mj/MAUP-v0", "maup_mj/MAUP-MuJoCo-v1"])
def test_gymnasium_async_vector_env(env_id: str) -> None:
    config = small_config(N_SLOTS, boundary="hover")
    vec = gym.make_vec(
        env_id, num_envs=2, vectorization_mode="async", config=config, max_episode_steps=4
    )
    observations, _ = vec.reset(seed=0)
    single, _ = gym.make(env_id, config=config).reset(seed=0)
    np.testing.assert_array_equal(observations[0], single)
    for _ in range(4):
        _, rewards, terminated, truncated, _ = vec.step(vec.action_space.sample())
    assert np.all(rewards > 0.0) and np.all(truncated) and not np.any(terminated)
    vec.close()
