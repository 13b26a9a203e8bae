"""Drone-steps/s of Crazyflow, the peer CPU drone simulator, for ``maup-mj bench peer``.

Run by the peer's own interpreter (``make bench-peer`` builds it in ``.venv-peer`` from
``peer-requirements.txt``), never imported by maup_mj: it needs JAX and Crazyflow, which the
project does not depend on. Usage::

    python peer_crazyflow.py SECONDS WORLDS,DRONES [WORLDS,DRONES ...]

prints one JSON object: the versions and, per configuration, the best of three rounds of
drones x physics steps per wall second.

What is timed: Crazyflow's default drone and dynamics (first-principles rigid body, its own
ODE, float32) at 500 Hz with its position ("state") controller at its default 100 Hz over
its attitude controller at 500 Hz, every drone commanded to hold a point 1 m up; each call
runs 1,000 physics steps inside one jitted ``lax.scan`` (``Sim.step(n)``), so no Python runs
between steps.
"""

from __future__ import annotations

import json
import sys
import time
from importlib.metadata import version

import jax
import numpy as np
from crazyflow.control import Control
from crazyflow.sim import Sim

STEPS_PER_CALL = 1000
"""Physics steps per jitted call."""
ROUNDS = 3
"""Timed rounds per configuration; the best is kept."""


def _hold_command(n_worlds: int, n_drones: int) -> np.ndarray:
    """State commands (x, y, z, v, a, quaternion x y z w, body rates): hover 1 m up."""
    command = np.zeros((n_worlds, n_drones, 16))
    command[..., 0] = np.random.default_rng(0).uniform(-1.0, 1.0, (n_worlds, n_drones))
    command[..., 2] = 1.0
    command[..., 12] = 1.0  # level attitude: quaternion w
    return command


def measure(n_worlds: int, n_drones: int, seconds: float) -> dict:
    """Best drone-steps/s of ``ROUNDS`` rounds of ``seconds / ROUNDS`` each."""
    sim = Sim(n_worlds=n_worlds, n_drones=n_drones, control=Control.state, freq=500)
    try:
        sim.reset()
        sim.state_control(_hold_command(n_worlds, n_drones))
        sim.step(STEPS_PER_CALL)  # compiles
        jax.block_until_ready(sim.data.states.pos)
        best = 0.0
        for _ in range(ROUNDS):
            calls = 0
            started = time.perf_counter()
            while time.perf_counter() - started < seconds / ROUNDS:
                sim.step(STEPS_PER_CALL)
                jax.block_until_ready(sim.data.states.pos)
                calls += 1
            elapsed = time.perf_counter() - started
            best = max(best, calls * STEPS_PER_CALL * n_worlds * n_drones / elapsed)
        position = np.asarray(sim.data.states.pos)
    finally:
        sim.close()
    return {
        "worlds": n_worlds,
        "drones_per_world": n_drones,
        "steps_per_s": best,
        # A flight that blew up would time NaN arithmetic, not a simulation.
        "finite": bool(np.isfinite(position).all()),
        "mean_altitude_m": float(position[..., 2].mean()),
    }


def main(argv: list[str]) -> int:
    seconds = float(argv[0])
    configs = [tuple(int(part) for part in text.split(",")) for text in argv[1:]]
    result = {
        "simulator": "crazyflow",
        "versions": {name: version(name) for name in ("crazyflow", "jax", "jaxlib", "mujoco")},
        "devices": [str(device) for device in jax.devices()],
        "steps_per_call": STEPS_PER_CALL,
        "configs": [measure(worlds, drones, seconds) for worlds, drones in configs],
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
