"""The public API's answers to inputs at its edges: info of the native vector environment,
episode length and registration, config and seed types, reset options, action containers,
``max_cycles``, a broken ``MUJOCO_GL`` and the examples without their optional packages."""

from __future__ import annotations

import functools
import os
import re
import subprocess
import sys
import types
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import run_python, small_config

import maup_mj
from maup_mj import gym_env, vector_env
from maup_mj.env import MAUPParallelEnv
from maup_mj.params import MAUPConfig, ScenarioParams
from maup_mj.task import BatchedMAUPEnv
from maup_mj.vector_env import MAUPVectorEnv

N_SLOTS = 3
"""Episode length of the small configurations [slots]."""
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


# ----------------------------------------------------------------------------- vector info
def _layout(info: dict) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    return {key: (np.asarray(v).shape, np.asarray(v).dtype) for key, v in info.items()}


@pytest.mark.parametrize("env_id", list(maup_mj.GYM_ENV_IDS))
def test_native_vector_info_has_the_keys_and_layout_of_sync_mode(env_id):
    config = small_config(2)
    envs = {
        mode: gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, config=config)
        for mode in ("sync", "vector_entry_point")
    }
    layouts: dict[str, list] = {mode: [] for mode in envs}
    for mode, vec in envs.items():
        _, info = vec.reset(seed=0)
        layouts[mode].append(_layout(info))
        for _ in range(3):  # 2 slots, then the autoreset step
            info = vec.step(np.zeros((2, 6), dtype=np.float32))[-1]
            layouts[mode].append(_layout(info))
        vec.close()
    native_only = {"active", "_active"}
    for sync, native in zip(layouts["sync"], layouts["vector_entry_point"], strict=True):
        assert {k: v for k, v in native.items() if k not in native_only} == sync
    assert set(layouts["vector_entry_point"][-1]) == {"state", "_state"}  # the autoreset step
    assert {"reward_energy", "reward_boundary", "out_of_area", "sinr_db", "rate_bps"} <= set(
        layouts["vector_entry_point"][1]
    )


def test_native_vector_info_of_world_0_is_the_single_environment_info():
    config = small_config(N_SLOTS)
    vec = gym.make_vec(
        "maup_mj/MAUP-v0", num_envs=2, vectorization_mode="vector_entry_point", config=config
    )
    single = gym.make("maup_mj/MAUP-v0", config=config)
    _, vec_info = vec.reset(seed=4)
    _, single_info = single.reset(seed=4)
    np.testing.assert_array_equal(vec_info["state"][0], single_info["state"])
    action = np.linspace(-1.0, 1.0, 6, dtype=np.float32)
    vec_info = vec.step(np.stack([action, action]))[-1]
    single_info = single.step(action)[-1]
    for key, value in single_info.items():
        np.testing.assert_array_equal(vec_info[key][0], value, err_msg=key)
        assert vec_info[f"_{key}"].tolist() == [True, True]
    np.testing.assert_array_equal(vec_info["active"], [[True, True], [True, True]])


def test_native_vector_autoreset_step_returns_the_reset_state():
    vec = MAUPVectorEnv(2, config=small_config(1))
    vec.reset(seed=0)
    vec.step(np.zeros((2, 6)))
    observations, reward, _, _, info = vec.step(np.zeros((2, 6)))
    assert np.all(reward == 0.0) and set(info) == {"state", "_state"}
    assert info["state"].shape == (2, vec.world.state_dim) and info["_state"].all()
    np.testing.assert_array_equal(info["state"][:, -1], 0.0)  # time fraction of new episodes
    assert observations.shape == (2, vec.single_observation_space.shape[0])


# ----------------------------------------------------------------------------- episode length
def test_an_episode_longer_than_the_default_t_is_not_cut_by_a_time_limit():
    slots = ScenarioParams().n_slots + 3
    config = small_config(slots, boundary="hover")
    env = gym.make("maup_mj/MAUP-v0", config=config)
    assert env.spec.max_episode_steps == slots
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(6, dtype=np.float32))
        done = terminated or truncated
        steps += 1
    assert steps == slots and truncated
    vec = gym.make_vec(
        "maup_mj/MAUP-v0", num_envs=2, vectorization_mode="vector_entry_point", config=config
    )
    assert vec.unwrapped.max_episode_steps == slots and vec.spec.max_episode_steps == slots
    # An explicit cap still applies.
    capped = gym.make("maup_mj/MAUP-v0", config=config, max_episode_steps=2)
    capped.reset(seed=0)
    capped.step(np.zeros(6, dtype=np.float32))
    assert capped.step(np.zeros(6, dtype=np.float32))[3]


@pytest.mark.parametrize(
    ("env_id", "backend", "suggested"),
    [
        ("maup_mj/MAUP-v0", "mujoco", "MAUP-MuJoCo-v1"),
        ("maup_mj/MAUP-MuJoCo-v1", "kinematic", "MAUP-v0"),
    ],
)
def test_an_id_refuses_the_other_backend(env_id, backend, suggested, monkeypatch):
    config = small_config(N_SLOTS)

    def not_built(*args, **kwargs):
        raise AssertionError("the worlds were built before the refusal")

    # The entry points refuse before anything is built (a MuJoCo world takes seconds).
    monkeypatch.setattr(gym_env, "BatchedMAUPEnv", not_built)
    monkeypatch.setattr(vector_env, "BatchedMAUPEnv", not_built)
    with pytest.raises(ValueError, match=suggested):
        gym.make(env_id, config=config, backend=backend)
    with pytest.raises(ValueError, match=suggested):
        gym.make_vec(
            env_id,
            num_envs=1,
            vectorization_mode="vector_entry_point",
            config=config,
            backend=backend,
        )


def test_version_history_lists_every_registered_id_and_version():
    history = gym_env.__doc__.split("Version history:")[1]
    for env_id in maup_mj.GYM_ENV_IDS:
        version = env_id.rsplit("-v", 1)[1]
        assert env_id in history
        own_entry = re.split(r"\n    ``maup_mj/", history.split(f"``{env_id}``", 1)[1])[0]
        assert f"v{version}:" in own_entry, env_id


# ----------------------------------------------------------------------------- config type
@pytest.mark.parametrize("bad", [ScenarioParams(n_uavs=3), {"n_uavs": 3}, {}, "default"])
def test_config_must_be_a_maup_config(bad):
    with pytest.raises(TypeError, match=r"MAUPConfig\(scenario=ScenarioParams"):
        gym.make("maup_mj/MAUP-v0", config=bad)
    with pytest.raises(TypeError, match=r"config must be a maup_mj\.MAUPConfig"):
        BatchedMAUPEnv(bad)
    with pytest.raises(TypeError, match=r"config must be a maup_mj\.MAUPConfig"):
        maup_mj.parallel_env(config=bad)


def test_a_scenario_alone_is_told_to_wrap_it():
    with pytest.raises(TypeError, match="wrap the scenario"):
        BatchedMAUPEnv(ScenarioParams(n_uavs=3))


# ----------------------------------------------------------------------------- actions
RAGGED = [[0.0, 0.0, 0.0], [0.0, 0.0]]


def test_ragged_actions_are_a_type_error_in_every_view():
    config = small_config(N_SLOTS)
    joint = gym.make("maup_mj/MAUP-v0", config=config).unwrapped
    joint.reset(seed=0)
    with pytest.raises(TypeError, match="rectangular"):
        joint.step(RAGGED)
    parallel = maup_mj.parallel_env(config=config)
    parallel.reset(seed=0)
    with pytest.raises(TypeError, match="action of uav_0 must be an array of real numbers"):
        parallel.step({"uav_0": [[0.0, 0.0, 0.0], [0.0]], "uav_1": np.zeros(3)})
    vec = gym.make_vec(
        "maup_mj/MAUP-v0", num_envs=2, vectorization_mode="vector_entry_point", config=config
    )
    vec.reset(seed=0)
    with pytest.raises(TypeError, match="rectangular"):
        vec.step([RAGGED, RAGGED])
    batched = BatchedMAUPEnv(config)
    batched.reset(seed=0)
    with pytest.raises(TypeError, match="rectangular"):
        batched.step([RAGGED])


@pytest.mark.parametrize("bad", [np.zeros((2, 3)), [np.zeros(3), np.zeros(3)], None, "uav_0"])
def test_parallel_step_needs_a_dict_keyed_by_agent(bad):
    parallel = maup_mj.parallel_env(config=small_config(N_SLOTS))
    parallel.reset(seed=0)
    with pytest.raises(TypeError, match=r"actions must be a dict keyed by agent, e\.g\. \{'uav_0'"):
        parallel.step(bad)
    assert parallel.world.slot == 0


# ----------------------------------------------------------------------------- seeds
@pytest.mark.parametrize("bad", ["abc", True, [1, 2], 1.5])
def test_gymnasium_view_rejects_a_non_int_seed_before_recording_it(bad):
    env = gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS)).unwrapped
    env.reset(seed=3)
    state = env.np_random.bit_generator.state
    with pytest.raises(TypeError, match="seed must be a non-negative int or None"):
        env.reset(seed=bad)
    assert env.np_random_seed == 3
    assert env.np_random.bit_generator.state == state


def test_seed_checks_of_the_other_views():
    env = gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS)).unwrapped
    with pytest.raises(ValueError, match="non-negative"):
        env.reset(seed=-1)
    assert env.np_random_seed is None
    parallel = maup_mj.parallel_env(config=small_config(N_SLOTS))
    for bad in ("abc", True, 1.5):
        with pytest.raises(TypeError, match="seed must be a non-negative int or None"):
            parallel.reset(seed=bad)
    assert parallel.agents == []
    vec = gym.make_vec(
        "maup_mj/MAUP-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        config=small_config(N_SLOTS),
    )
    with pytest.raises(TypeError, match="seed must be a non-negative int or None"):
        vec.reset(seed="abc")
    with pytest.raises(ValueError, match="one integer"):
        vec.reset(seed=[1, 2])
    vec.reset(seed=np.int64(5))
    assert vec.unwrapped.np_random_seed == 5


# ----------------------------------------------------------------------------- reset options
def test_gymnasium_view_rejects_unknown_options_and_bad_start_shapes():
    env = gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS)).unwrapped
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['foo'\]"):
        env.reset(seed=1, options={"foo": 1})
    assert env.np_random_seed is None  # nothing recorded before the error
    with pytest.raises(ValueError, match=r"start_xy_m has shape \(3,\), expected \(2, 2\)"):
        env.reset(options={"start_xy_m": [1.0, 2.0, 3.0]})
    observations, _ = env.reset(options={"start_xy_m": [[100.0, 100.0], [300.0, 300.0]]})
    np.testing.assert_allclose(observations[:2], [2 * 100.0 / 400.0 - 1.0] * 2, rtol=1e-6)
    assert env.reset(options={})[0].shape == env.observation_space.shape


def test_pettingzoo_view_tolerates_other_options_but_checks_the_start_shape():
    parallel = maup_mj.parallel_env(config=small_config(N_SLOTS))
    parallel.reset(seed=0, options={"foo": 1})
    with pytest.raises(ValueError, match=r"start_xy_m has shape \(3,\)"):
        parallel.reset(options={"start_xy_m": [1.0, 2.0, 3.0]})


# ----------------------------------------------------------------------------- max_cycles
def test_max_cycles_sets_the_episode_length_of_the_pettingzoo_view():
    parallel = maup_mj.parallel_env(max_cycles=4)
    assert parallel.max_cycles == 4 and parallel.config.scenario.n_slots == 4
    parallel.reset(seed=0)
    steps = 0
    while parallel.agents:
        parallel.step(dict.fromkeys(parallel.agents, np.array([1.0, 0.0, -1.0])))
        steps += 1
    assert steps == 4
    assert MAUPParallelEnv(small_config(5), max_cycles=5).max_cycles == 5
    with pytest.raises(ValueError, match=r"disagrees with config\.scenario\.n_slots = 5"):
        MAUPParallelEnv(small_config(5), max_cycles=6)
    with pytest.raises(ValueError, match=">= 1"):
        MAUPParallelEnv(max_cycles=0)
    with pytest.raises(TypeError, match="max_cycles must be an int"):
        MAUPParallelEnv(max_cycles=4.0)
    assert maup_mj.env(max_cycles=3).unwrapped.max_cycles == 3


def test_pettingzoos_max_cycles_test_passes():
    """PettingZoo's test counts the agents of every step, so it needs the fixed agent set of
    ``done_agents="keep"``: with the default "remove", a UAV its random actions fly out of
    the area leaves ``agents`` and the count drops."""
    from pettingzoo.test import max_cycles_test

    keep = {"done_agents": "keep"}
    module = types.SimpleNamespace(
        parallel_env=functools.partial(maup_mj.parallel_env, **keep),
        env=functools.partial(maup_mj.env, **keep),
    )
    for _ in range(3):  # its actions are random samples
        max_cycles_test(module)


# ----------------------------------------------------------------------------- MUJOCO_GL
def test_physics_does_not_depend_on_a_rendering_setting():
    code = (
        "import os, gymnasium as gym, numpy as np, maup_mj\n"
        "from maup_mj import MAUPConfig, ScenarioParams\n"
        "config = MAUPConfig(scenario=ScenarioParams(n_slots=2))\n"
        "env = gym.make('maup_mj/MAUP-MuJoCo-v1', config=config)\n"
        "env.reset(seed=0)\n"
        "assert env.step(np.zeros(6, dtype=np.float32))[1] > 0\n"
        "parallel = maup_mj.parallel_env(config=config, backend='mujoco')\n"
        "parallel.reset(seed=0)\n"
        "assert os.environ['MUJOCO_GL'] == 'bogus'\n"
        "print('ok')\n"
    )
    result = run_python(code, env={**os.environ, "MUJOCO_GL": "bogus"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip() == "ok"


@pytest.mark.parametrize("setting", [{"MUJOCO_GL": "bogus"}, {"PYOPENGL_PLATFORM": "bogus"}])
def test_a_direct_import_of_the_physics_does_not_fail_on_a_rendering_setting(
    setting: dict[str, str],
) -> None:
    # `import maup_mj.mujoco_backend` imports mujoco itself; MuJoCo's own import would raise
    # RuntimeError on MUJOCO_GL=bogus, and dm_control's ImportError on a PyOpenGL mismatch.
    code = (
        "import os, numpy as np\n"
        "from maup_mj.mujoco_backend import MujocoBackend\n"
        "from maup_mj import MAUPConfig\n"
        "backend = MujocoBackend(MAUPConfig(), 1)\n"
        "assert backend.n_worlds == 1\n"
        f"assert os.environ[{next(iter(setting))!r}] == 'bogus'\n"
        "print('ok')\n"
    )
    result = run_python(code, env={**os.environ, **setting})
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip() == "ok"


# ----------------------------------------------------------------------------- examples
BLOCKED_RUN = (
    "import importlib.abc, runpy, sys\n"
    "blocked = set(sys.argv[1].split(','))\n"
    "class Block(importlib.abc.MetaPathFinder):\n"
    "    def find_spec(self, name, path, target=None):\n"
    "        if name.split('.')[0] in blocked:\n"
    "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
    "sys.meta_path.insert(0, Block())\n"
    "sys.argv = sys.argv[2:]\n"
    "runpy.run_path(sys.argv[0], run_name='__main__')\n"
)


@pytest.mark.parametrize(
    ("script", "blocked", "named"),
    [
        ("sb3_ppo_parameter_sharing.py", "supersuit", "supersuit"),
        ("sb3_ppo_parameter_sharing.py", "stable_baselines3", "stable_baselines3"),
        ("torchrl_mappo.py", "torchrl", "torchrl"),
        ("torchrl_mappo.py", "tensordict,torchrl", "tensordict"),
    ],
)
def test_examples_without_their_optional_packages_say_what_to_install(script, blocked, named):
    path = str(EXAMPLES / script)
    run = [sys.executable, "-c", BLOCKED_RUN, blocked, path]
    helped = subprocess.run([*run, "--help"], capture_output=True, text=True, timeout=300)
    assert helped.returncode == 0, helped.stderr[-2000:]
    assert "usage:" in helped.stdout
    failed = subprocess.run(run, capture_output=True, text=True, timeout=300)
    assert failed.returncode == 1
    lines = failed.stderr.strip().splitlines()
    assert len(lines) == 1, failed.stderr[-2000:]
    assert repr(named) in lines[0] and 'pip install -e ".[dev]"' in lines[0]


@pytest.mark.parametrize("part", ["scenario", "power", "comm", "reward"])
def test_a_config_part_of_the_wrong_type_is_refused(part: str) -> None:
    with pytest.raises(TypeError, match=rf"MAUPConfig\.{part} must be a"):
        MAUPConfig(**{part: {"n_uavs": 3}})
