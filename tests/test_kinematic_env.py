"""The kinematic MAUP environment: PettingZoo and Gymnasium API contracts, rewards, rules."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import small_config
from pettingzoo.test import parallel_api_test, parallel_seed_test

from maup_mj.actions import encode_actions
from maup_mj.energy import slot_energy_j
from maup_mj.env import MAUPParallelEnv
from maup_mj.gym_env import MAUPJointEnv
from maup_mj.params import PAPER_POWER
from maup_mj.task import BatchedMAUPEnv

N_SLOTS = 20
"""Episode length of the small configurations [slots]."""


def test_parallel_api():
    parallel_api_test(MAUPParallelEnv(small_config(N_SLOTS)), num_cycles=100)


def test_parallel_api_three_uavs_with_departures():
    parallel_api_test(
        MAUPParallelEnv(small_config(N_SLOTS, n_uavs=3, area_side_m=100.0)), num_cycles=100
    )


def test_parallel_seed():
    parallel_seed_test(lambda: MAUPParallelEnv(small_config(N_SLOTS)))


def test_gymnasium_check_env_and_registration():
    check_env(MAUPJointEnv(small_config(N_SLOTS)), skip_render_check=True)
    env = gym.make("maup_mj/MAUP-v0")
    obs, _ = env.reset(seed=1)
    assert obs.shape == (2 * 5,)
    env.close()


def test_same_seed_same_trajectory():
    def rollout(seed):
        env = BatchedMAUPEnv(small_config(N_SLOTS), n_worlds=3)
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        trace = []
        while not env.done:
            _, _, r, _, _, info = env.step(rng.uniform(-1, 1, (3, 2, 3)))
            trace.append(np.concatenate([r.ravel(), info["position_m"].ravel()]))
        return np.array(trace)

    np.testing.assert_array_equal(rollout(7), rollout(7))
    assert not np.array_equal(rollout(7), rollout(8))


def test_observations_do_not_alias_internal_state():
    env = MAUPParallelEnv(small_config(N_SLOTS))
    obs, _ = env.reset(seed=0)
    state = env.state()
    obs["uav_0"][:] = 99.0
    state[:] = 99.0
    obs2, *_ = env.step({a: np.array([1.0, 0.0, -1.0]) for a in env.agents})
    assert np.all(np.abs(obs2["uav_0"]) <= 3.0)
    assert np.all(np.abs(env.state()) <= 3.0)
    batched = BatchedMAUPEnv(small_config(N_SLOTS))
    o, _ = batched.reset(seed=0)
    o[:] = 5.0
    assert not np.shares_memory(o, batched.positions_m)


def test_reward_equals_sum_of_terms_and_matches_eq13():
    env = BatchedMAUPEnv(small_config(N_SLOTS, area_side_m=100.0), n_worlds=8)
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    saw_penalty = False
    while not env.done:
        _, _, reward, terminated, _, info = env.step(rng.uniform(-1, 1, (8, 2, 3)))
        np.testing.assert_allclose(reward, info["reward_energy"] + info["reward_boundary"])
        live = info["was_active"] & ~terminated
        hover_slot = PAPER_POWER.hover_power_w * 4.0
        np.testing.assert_allclose(reward[live], hover_slot / info["energy_j"][live])
        if terminated.any():
            saw_penalty = True
            assert np.all(reward[terminated] == -10.0)
    assert saw_penalty


def test_hover_reward_is_one_and_energy_terms_in_info():
    env = BatchedMAUPEnv(small_config(N_SLOTS))
    env.reset(seed=0)
    actions = encode_actions(np.zeros((1, 2)), np.zeros((1, 2)), 40.0)
    _, _, reward, _, _, info = env.step(actions)
    np.testing.assert_allclose(reward, 1.0)
    for key in (
        "energy_flight_j",
        "energy_hover_j",
        "flight_time_s",
        "hover_time_s",
        "rate_bps",
        "sinr_db",
    ):
        assert info[key].shape == (1, 2)
    assert np.all(info["rate_bps"] > 0)


def test_flight_energy_and_position_follow_the_action():
    env = BatchedMAUPEnv(small_config(N_SLOTS))
    env.reset(options={"start_xy_m": [[100.0, 100.0], [300.0, 300.0]]})
    actions = encode_actions(np.array([[0.0, np.pi / 2]]), np.array([[40.0, 20.0]]), 40.0)
    _, _, _, _, _, info = env.step(actions)
    np.testing.assert_allclose(
        info["position_m"][0, :, :2], [[140.0, 100.0], [300.0, 320.0]], atol=1e-9
    )
    flight, hover = slot_energy_j(np.array([40.0, 20.0]), 20.0, 4.0, PAPER_POWER)
    np.testing.assert_allclose(info["energy_flight_j"][0], flight)
    np.testing.assert_allclose(info["energy_hover_j"][0], hover)
    np.testing.assert_allclose(info["flight_time_s"][0], [2.0, 1.0])


def test_leaving_terminates_with_penalty_and_hover_rule_cancels_move():
    start = {"start_xy_m": [[395.0, 200.0], [200.0, 200.0]]}
    east = encode_actions(np.zeros((1, 2)), np.full((1, 2), 40.0), 40.0)
    env = BatchedMAUPEnv(small_config(N_SLOTS))
    env.reset(options=start)
    _, _, reward, terminated, truncated, info = env.step(east)
    assert terminated.tolist() == [[True, False]] and not truncated.any()
    assert reward[0, 0] == -10.0 and info["out_of_area"][0, 0]
    assert env.active.tolist() == [[False, True]]
    hover_env = BatchedMAUPEnv(small_config(N_SLOTS, boundary="hover"))
    hover_env.reset(options=start)
    _, _, reward, terminated, _, info = hover_env.step(east)
    assert not terminated.any() and info["boundary_hover"][0, 0]
    assert reward[0, 0] == pytest.approx(1.0)
    np.testing.assert_allclose(info["position_m"][0, 0, :2], [395.0, 200.0])


def test_truncation_after_t_slots_and_step_after_done_raises():
    env = BatchedMAUPEnv(small_config(3))
    env.reset(seed=0)
    hover = encode_actions(np.zeros((1, 2)), np.zeros((1, 2)), 40.0)
    for _ in range(2):
        _, _, _, _, truncated, _ = env.step(hover)
        assert not truncated.any()
    _, _, _, _, truncated, _ = env.step(hover)
    assert truncated.all() and env.done
    with pytest.raises(RuntimeError, match="reset"):
        env.step(hover)


def test_bad_actions_and_options_raise_value_error():
    env = MAUPParallelEnv(small_config(N_SLOTS))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step({a: np.array([np.nan, 0.0, 0.0]) for a in env.agents})
    with pytest.raises(ValueError, match="shape"):
        env.step({a: np.zeros(2) for a in env.agents})
    with pytest.raises(ValueError, match="missing"):
        env.step({"uav_0": np.zeros(3)})
    with pytest.raises(ValueError, match="start_xy_m"):
        BatchedMAUPEnv(small_config(N_SLOTS)).reset(
            options={"start_xy_m": [[-5.0, 0.0], [1.0, 1.0]]}
        )
    with pytest.raises(ValueError, match="unknown backend"):
        BatchedMAUPEnv(small_config(N_SLOTS), backend="bullet")


def test_distance_beyond_reach_is_shortened_to_v_tau():
    env = BatchedMAUPEnv(small_config(N_SLOTS, speed_mps=5.0))
    env.reset(options={"start_xy_m": [[100.0, 100.0], [200.0, 200.0]]})
    _, _, _, _, _, info = env.step(encode_actions(np.zeros((1, 2)), np.full((1, 2), 40.0), 40.0))
    np.testing.assert_allclose(info["distance_m"], 20.0)
