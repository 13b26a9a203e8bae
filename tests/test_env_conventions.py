"""Gymnasium and PettingZoo conventions of the environment views: registration,
module factories, spaces dicts, action validation, seeding generators, rendering, the
native vector environment and the parameter-sharing mode ``done_agents="keep"``."""

from __future__ import annotations

import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import run_python, small_config
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test

import maup_mj
from maup_mj.actions import encode_actions
from maup_mj.env import MAUPParallelEnv
from maup_mj.task import BatchedMAUPEnv
from maup_mj.vector_env import MAUPVectorEnv

N_SLOTS = 6
"""Episode length of the small configurations [slots]."""


# ----------------------------------------------------------------------------- registration
def test_import_registers_every_id_without_importing_the_environments():
    code = (
        "import sys, gymnasium as gym, maup_mj\n"
        "gym.register_envs(maup_mj)\n"
        "assert set(maup_mj.GYM_ENV_IDS) <= set(gym.registry), list(gym.registry)\n"
        "heavy = [m for m in ('mujoco', 'maup_mj.env', 'maup_mj.gym_env', 'maup_mj.rendering',"
        " 'maup_mj.env_render', 'matplotlib', 'OpenGL', 'torch') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "env = gym.make('maup_mj/MAUP-v0')\n"
        "assert env.spec.max_episode_steps == maup_mj.ScenarioParams().n_slots\n"
        "print('ok')\n"
    )
    # With a rendering setting in the environment `import maup_mj` imports MuJoCo on purpose
    # (maup_mj.mujoco_import.import_early_if_rendering_is_configured).
    rendering = ("MUJOCO_GL", "PYOPENGL_PLATFORM")
    result = run_python(code, env={k: v for k, v in os.environ.items() if k not in rendering})
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_import_leaves_the_warning_filters_alone_and_the_scene_imports_quietly():
    # No X display: dm_control's first import probes glfw, which warns unless maup-mj
    # silences it around that import (and only there).
    code = (
        "import warnings\n"
        "def display_filters():\n"
        "    return [f for f in warnings.filters if f[1] and 'DISPLAY' in f[1].pattern]\n"
        "import maup_mj\n"
        "assert not display_filters(), display_filters()\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    import maup_mj.scene\n"
        "    assert not display_filters(), display_filters()\n"
        "display = [str(w.message) for w in caught if 'DISPLAY' in str(w.message)]\n"
        "assert not display, display\n"
        "print('ok')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MUJOCO_GL")}
    result = run_python(code, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_module_prefixed_id_imports_the_package():
    code = (
        "import gymnasium as gym\nenv = gym.make('maup_mj:maup_mj/MAUP-v0')\nprint(env.spec.id)\n"
    )
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "maup_mj/MAUP-v0"


def test_spec_max_episode_steps_truncates_at_t():
    env = gym.make("maup_mj/MAUP-v0")
    assert env.spec.max_episode_steps == 200
    config = small_config(N_SLOTS, boundary="hover")
    env = gym.make("maup_mj/MAUP-v0", config=config, max_episode_steps=config.scenario.n_slots)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        steps += 1
    assert steps == config.scenario.n_slots


# ----------------------------------------------------------------------------- PettingZoo
def test_pettingzoo_module_factories_and_spaces_dicts():
    parallel = maup_mj.parallel_env(config=small_config(N_SLOTS, n_uavs=3))
    assert isinstance(parallel, MAUPParallelEnv)
    assert parallel.max_cycles == N_SLOTS
    assert set(parallel.observation_spaces) == set(parallel.possible_agents)
    assert set(parallel.action_spaces) == set(parallel.possible_agents)
    for agent in parallel.possible_agents:
        assert parallel.observation_spaces[agent] is parallel.observation_space(agent)
        assert parallel.action_spaces[agent] is parallel.action_space(agent)
    aec = maup_mj.env(config=small_config(N_SLOTS, n_uavs=3))
    assert aec.unwrapped.max_cycles == N_SLOTS
    api_test(aec, num_cycles=20)
    from maup_mj import env as env_module

    assert env_module.MAUPParallelEnv is MAUPParallelEnv  # still the module as well


def test_keep_mode_parallel_api_and_zeroed_departed_agent():
    config = small_config(12, n_uavs=3, area_side_m=100.0)
    parallel_api_test(MAUPParallelEnv(config, done_agents="keep"), num_cycles=50)
    env = MAUPParallelEnv(config, done_agents="keep")
    env.reset(seed=0, options={"start_xy_m": [[2.0, 50.0], [50.0, 50.0], [60.0, 50.0]]})
    west = np.array([-1.0, 0.0, 1.0])  # 40 m west: uav_0 leaves the 100 m area
    hover = np.array([1.0, 0.0, -1.0])
    obs, rewards, terms, truncs, infos = env.step({"uav_0": west, "uav_1": hover, "uav_2": hover})
    assert env.agents == env.possible_agents
    assert rewards["uav_0"] == config.scenario.out_of_area_penalty
    assert not terms["uav_0"] and infos["uav_0"]["active"] is False
    for _ in range(config.scenario.n_slots - 1):
        obs, rewards, terms, truncs, infos = env.step(dict.fromkeys(env.agents, hover))
        assert np.all(obs["uav_0"] == 0.0) and rewards["uav_0"] == 0.0
        assert rewards["uav_1"] > 0.0
    assert env.agents == []
    assert terms == {"uav_0": True, "uav_1": False, "uav_2": False}
    assert truncs == {"uav_0": False, "uav_1": True, "uav_2": True}


@pytest.mark.parametrize(
    "scenario",
    [{}, {"n_uavs": 3, "area_side_m": 100.0}],  # 3 UAVs in 100 m: random actions leave early
    ids=["two-uavs", "three-uavs-with-departures"],
)
def test_mujoco_view_passes_the_parallel_api_test(scenario):
    env = maup_mj.parallel_env(config=small_config(N_SLOTS, **scenario), backend="mujoco")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=3 * N_SLOTS)
    # parallel_api_test reports some contract breaches (a dead agent given a reward, a
    # live one given none) only as warnings.
    from_pettingzoo = [str(w.message) for w in caught if "pettingzoo" in w.filename]
    assert not from_pettingzoo, from_pettingzoo
    env.close()


def test_mujoco_view_passes_the_parallel_seed_test():
    def make():
        return maup_mj.parallel_env(config=small_config(N_SLOTS), backend="mujoco")

    parallel_seed_test(make, num_cycles=N_SLOTS)
    # The seed is what makes two runs equal: another seed starts the UAVs elsewhere.
    first, _ = make().reset(seed=42)
    other, _ = make().reset(seed=43)
    assert not np.array_equal(first["uav_0"], other["uav_0"])


def test_np_random_is_the_generator_the_environment_uses():
    parallel = MAUPParallelEnv(small_config(N_SLOTS))
    joint = gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS)).unwrapped
    scenario = small_config(N_SLOTS).scenario
    for env in (parallel, joint):
        env.reset(seed=3)
        assert env.np_random is env.world.rng
        env.np_random = np.random.default_rng(11)
        env.reset()
        expected = np.random.default_rng(11).uniform(
            scenario.start_margin_m,
            scenario.area_side_m - scenario.start_margin_m,
            size=(1, scenario.n_uavs, 2),
        )
        np.testing.assert_array_equal(env.world.positions_m[..., :2], expected)


# ----------------------------------------------------------------------------- actions
def test_actions_out_of_range_clipped_by_default_or_raise():
    start = {"start_xy_m": [[200.0, 200.0], [100.0, 100.0]]}
    clipped = MAUPParallelEnv(small_config(N_SLOTS))
    exact = MAUPParallelEnv(small_config(N_SLOTS))
    clipped.reset(seed=0, options=start)
    exact.reset(seed=0, options=start)
    _, r1, *_ = clipped.step({"uav_0": np.array([1.7, 0.0, 1.01]), "uav_1": np.zeros(3)})
    _, r2, *_ = exact.step({"uav_0": np.array([1.0, 0.0, 1.0]), "uav_1": np.zeros(3)})
    assert r1 == r2
    strict = MAUPParallelEnv(small_config(N_SLOTS), out_of_range_actions="raise")
    strict.reset(seed=0)
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        strict.step({a: np.array([1.01, 0.0, 0.0]) for a in strict.agents})
    with pytest.raises(ValueError, match="out_of_range_actions"):
        MAUPParallelEnv(small_config(N_SLOTS), out_of_range_actions="wrap")


@pytest.mark.parametrize("bad", [np.array([np.inf, 0.0, 0.0]), np.array([0.0, np.nan, 0.0])])
def test_non_finite_actions_raise(bad):
    env = gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS)).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.concatenate([bad, np.zeros(3)]))


@pytest.mark.parametrize("bad", ["abc", None, np.array(["1", "0", "0"]), np.array([1j, 0, 0])])
def test_non_numeric_actions_raise_type_error(bad):
    parallel = MAUPParallelEnv(small_config(N_SLOTS))
    parallel.reset(seed=0)
    with pytest.raises(TypeError, match="real numbers"):
        parallel.step({"uav_0": bad, "uav_1": np.zeros(3)})
    joint = gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS)).unwrapped
    joint.reset(seed=0)
    with pytest.raises(TypeError, match="real numbers"):
        joint.step(bad)


# ----------------------------------------------------------------------------- rendering
def test_render_mode_other_than_rgb_array_is_a_clear_error():
    with pytest.raises(ValueError, match="rgb_array"):
        MAUPParallelEnv(small_config(N_SLOTS), render_mode="human")
    with pytest.raises(ValueError, match="rgb_array"):
        gym.make("maup_mj/MAUP-v0", render_mode="ansi")
    assert MAUPParallelEnv.metadata["render_fps"] > 0
    assert gym.make("maup_mj/MAUP-v0").metadata["render_fps"] > 0


def test_kinematic_render_gymnasium():
    env = gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS), render_mode="rgb_array")
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0
    # A UAV's marker moves when the UAV moves: the frame changes.
    env.step(np.tile([1.0, 0.0, 1.0], 2))
    assert np.any(env.render() != frame)


def test_record_video_wrapper(tmp_path):
    pytest.importorskip("moviepy")  # RecordVideo's encoder (dev extra)
    video = gym.wrappers.RecordVideo(
        gym.make("maup_mj/MAUP-v0", config=small_config(N_SLOTS), render_mode="rgb_array"),
        str(tmp_path / "videos"),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    video.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = video.step(video.action_space.sample())
        done = terminated or truncated
    video.close()
    assert list((tmp_path / "videos").glob("*.mp4"))


def test_pettingzoo_render_test():

    # render_test's first call only reads the metadata with render_mode="human", which
    # maup-mj rejects by design; it then renders every mode in metadata["render_modes"].
    def env_fn(render_mode=None):
        return maup_mj.env(
            config=small_config(N_SLOTS),
            render_mode=None if render_mode == "human" else render_mode,
        )

    render_test(env_fn)


@pytest.mark.render
def test_mujoco_render_default_arguments_is_the_video_grid(gl_backend):
    from maup_mj.camera_grid import GridLayout
    from maup_mj.env_render import DEFAULT_TILE_SIZE, MujocoFrameRenderer
    from maup_mj.scene import CHASE_CAMERA, OVERVIEW_CAMERA
    from maup_mj.vehicle import CAMERA_NAME

    config = small_config(2)
    env = maup_mj.parallel_env(config=config, backend="mujoco", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    # The video's automatic grid: the overview, each UAV's downward camera and, in the
    # fourth tile of the 2 x 2 grid, the chase camera.
    grid = MujocoFrameRenderer(env.world)
    cameras = [OVERVIEW_CAMERA, *(f"drone_{j}/{CAMERA_NAME}" for j in range(2)), CHASE_CAMERA]
    assert grid.cameras == cameras
    np.testing.assert_array_equal(frame, grid.render())
    grid.close()
    layout = GridLayout.for_cameras(cameras, DEFAULT_TILE_SIZE)
    assert (layout.columns, layout.rows) == (2, 2)
    width, height = layout.frame_size
    assert frame.shape == (height, width, 3) and frame.dtype == np.uint8
    tiles = [_tile(frame, layout, k) for k in range(len(cameras))]
    for camera, tile in zip(cameras, tiles, strict=True):
        assert tile.std() > 0, f"{camera} draws nothing"
    for a in range(len(tiles)):
        for b in range(a + 1, len(tiles)):
            assert not np.array_equal(tiles[a], tiles[b]), (cameras[a], cameras[b])
    # Rendering reads the state: the same state draws the same frame, and once the UAVs
    # have flown a slot their downward cameras see other ground.
    np.testing.assert_array_equal(env.render(), frame)
    env.step(dict.fromkeys(env.agents, np.array([1.0, 0.0, 1.0])))
    moved = env.render()
    for k in (1, 2):
        assert not np.array_equal(_tile(moved, layout, k), tiles[k]), cameras[k]
    # The physics model is untouched: no arena, no overview camera.
    model = env.world.backend.model
    assert OVERVIEW_CAMERA not in [model.camera(k).name for k in range(model.ncam)]
    env.close()

    joint = gym.make("maup_mj/MAUP-MuJoCo-v1", config=config, render_mode="rgb_array")
    joint.reset(seed=0)
    np.testing.assert_array_equal(joint.render(), frame)
    joint.close()


def _tile(frame: np.ndarray, layout, index: int) -> np.ndarray:
    """Tile ``index`` of a composed camera-grid ``frame`` (layout: a camera_grid.GridLayout)."""
    x, y = layout.tile_origin(index)
    width, height = layout.tile_size
    return frame[y : y + height, x : x + width]


# ----------------------------------------------------------------------------- vector env
def test_make_vec_vector_entry_point_steps_b_worlds_in_one_call():
    config = small_config(N_SLOTS, boundary="hover")
    vec = gym.make_vec(
        "maup_mj/MAUP-v0", num_envs=3, vectorization_mode="vector_entry_point", config=config
    )
    assert isinstance(vec.unwrapped, MAUPVectorEnv)
    assert vec.unwrapped.world.n_worlds == 3
    assert vec.observation_space.shape == (3, 10) and vec.action_space.shape == (3, 6)
    obs, _ = vec.reset(seed=4)
    # The same world as the single environment with the same seed (world 0).
    single, _ = gym.make("maup_mj/MAUP-v0", config=config).reset(seed=4)
    np.testing.assert_array_equal(obs[0], single)
    for step in range(config.scenario.n_slots):
        obs, reward, terminated, truncated, _ = vec.step(vec.action_space.sample())
        assert reward.shape == (3,) and np.all(reward > 0)
        assert not terminated.any()
        assert truncated.all() == (step == config.scenario.n_slots - 1)
    # Next-step autoreset: actions ignored, first observations of new episodes.
    obs, reward, terminated, truncated, _ = vec.step(vec.action_space.sample())
    assert np.all(reward == 0.0) and not (terminated.any() or truncated.any())
    assert np.all(obs[:, 4] == 0.0)  # time fraction of uav_0 back at 0
    vec.close()


def test_vector_env_terminates_worlds_whose_uavs_all_left_in_lockstep():
    config = small_config(4, n_uavs=1, area_side_m=100.0)
    vec = MAUPVectorEnv(2, config=config, max_episode_steps=3)
    vec.reset(seed=0, options={"start_xy_m": np.array([[[2.0, 50.0]], [[50.0, 50.0]]])})
    west, hover = [-1.0, 0.0, 1.0], [1.0, 0.0, -1.0]
    _, reward, terminated, truncated, _ = vec.step(np.array([west, hover]))
    assert reward[0] == config.scenario.out_of_area_penalty
    assert not (terminated.any() or truncated.any())
    vec.step(np.array([hover, hover]))
    _, reward, terminated, truncated, _ = vec.step(np.array([hover, hover]))
    assert reward[0] == 0.0 and reward[1] > 0.0
    assert terminated.tolist() == [True, False] and truncated.tolist() == [False, True]
    with pytest.raises(ValueError, match="one integer"):
        vec.reset(seed=[1, 2])


@pytest.mark.render
def test_mujoco_render_is_the_same_when_the_world_is_split_over_models(gl_backend):
    """split_worlds keeps world 0's drones in several MuJoCo models; render() reads every
    drone through the backend, so the frames are the same as from one model."""
    frames = []
    for split in (False, True):
        env = maup_mj.parallel_env(
            config=small_config(2),
            backend="mujoco",
            backend_kwargs={"split_worlds": split, "threads": 2},
            render_mode="rgb_array",
        )
        env.reset(seed=0)
        assert env.world.backend.n_physics_models == (2 if split else 1)
        env.step(dict.fromkeys(env.agents, np.array([1.0, 0.0, 1.0])))
        frames.append(env.render())
        env.close()
    np.testing.assert_array_equal(frames[0], frames[1])


# ---------------------------------------------------------------------------------- reward
def test_mujoco_hover_reward_is_the_paper_hover_energy_over_the_measured_one():
    """On physics the reward's reference stays eq. 4's P(0) tau while the energy is measured:
    the default vehicle hovers on less than P(0), so a hover earns more than 1.0."""
    config = small_config(N_SLOTS)
    env = BatchedMAUPEnv(config, backend="mujoco")
    env.reset(seed=0)
    hover = encode_actions(np.zeros((1, 2)), np.zeros((1, 2)), config.scenario.max_distance_m)
    _, _, reward, _, _, info = env.step(hover)
    hover_slot_j = config.power.hover_power_w * config.scenario.slot_s
    np.testing.assert_allclose(reward, hover_slot_j / info["energy_j"])
    assert np.all(reward > 1.5), reward
    env.close()
