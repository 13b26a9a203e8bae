"""``maup-mj bench kinematic``: throughput of the kinematic backend, PettingZoo steps per
second and batched UAV-slots per second (printed figures, never asserted)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from maup_mj.env import MAUPParallelEnv
from maup_mj.params import MAUPConfig, ScenarioParams
from maup_mj.task import BatchedMAUPEnv


def _pettingzoo_steps_per_s(n_uavs: int, seconds: float) -> float:
    env = MAUPParallelEnv(MAUPConfig(scenario=ScenarioParams(n_uavs=n_uavs, boundary="hover")))
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (256, n_uavs, 3)).astype(np.float32)
    env.reset(seed=0)
    steps = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        if not env.agents:
            env.reset()
        row = actions[steps % 256]
        env.step({agent: row[i] for i, agent in enumerate(env.agents)})
        steps += 1
    return steps / (time.perf_counter() - started)


def _batched_uav_slots_per_s(n_worlds: int, n_uavs: int, seconds: float) -> float:
    env = BatchedMAUPEnv(
        MAUPConfig(scenario=ScenarioParams(n_uavs=n_uavs, boundary="hover")), n_worlds
    )
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (8, n_worlds, n_uavs, 3))
    env.reset(seed=0)
    slots = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        if env.done:
            env.reset()
        env.step(actions[slots % 8])
        slots += 1
    return slots * n_worlds * n_uavs / (time.perf_counter() - started)


def bench_kinematic(seconds: float = 2.0) -> dict[str, Any]:
    """Measure the kinematic backend; returns a dict of figures (per second)."""
    return {
        "pettingzoo_steps_per_s_m2": _pettingzoo_steps_per_s(2, seconds),
        "batched_uav_slots_per_s_b1024_m2": _batched_uav_slots_per_s(1024, 2, seconds),
        "batched_uav_slots_per_s_b16_m2": _batched_uav_slots_per_s(16, 2, seconds),
    }


def print_kinematic(figures: dict[str, Any]) -> None:
    """Print the figures of :func:`bench_kinematic` as a small table."""
    print("kinematic backend")
    print(f"  PettingZoo API, M = 2:        {figures['pettingzoo_steps_per_s_m2']:>12,.0f} steps/s")
    print(
        f"  batched, B = 16,   M = 2:     {figures['batched_uav_slots_per_s_b16_m2']:>12,.0f} UAV-slots/s"
    )
    print(
        f"  batched, B = 1024, M = 2:     {figures['batched_uav_slots_per_s_b1024_m2']:>12,.0f} UAV-slots/s"
    )


if __name__ == "__main__":
    print_kinematic(bench_kinematic())
