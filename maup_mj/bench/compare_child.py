"""The measuring side of ``maup-mj bench compare``, run in a fresh interpreter against one
checkout (the current one, or a baseline revision's put first on ``PYTHONPATH``).

:mod:`maup_mj.bench.compare` runs this file by its path (``runpy.run_path``), so that
whichever ``maup_mj`` the interpreter finds is the one measured; the file therefore uses only
interfaces that revisions since the compiled slot loop share (``MujocoBackend`` and the
physics benchmark's ``reset_inside``, ``_stack_rate`` and ``_loop_rate``).

Three commands, each printing one JSON object:

* ``where``: the files ``maup_mj``, ``maup_mj.controllers`` and ``maup_mj.train`` come from;
* ``time MODE WORLDS UAVS SECONDS``: the cost of the slot loop in microseconds per
  drone-step on one thread, ``MODE`` ``stack`` (the full stack: loop and ``mj_step``) or
  ``loop`` (``mj_step`` a no-op); the best of two rounds after a warm-up slot;
* ``fingerprint``: a SHA-256 per case of :data:`FINGERPRINT_CASES` over everything three
  slots of random hops return (energies, positions, every extra, the rotor speeds), or the
  error the case raised.
"""

from __future__ import annotations

import hashlib
import json
import sys
from typing import Any

import numpy as np

import maup_mj
import maup_mj.controllers
import maup_mj.train
from maup_mj.params import MAUPConfig

FINGERPRINT_CASES: dict[str, tuple[float, dict[str, Any]]] = {
    "bemt_stop_10mps": (10.0, {}),
    "bemt_stop_30mps": (30.0, {}),
    "bemt_through_20mps": (20.0, {"waypoint_mode": "through"}),
    "momentum_fixed_pitch": (20.0, {"rotor_model": "momentum-fixed-pitch"}),
    "momentum_constant_speed": (20.0, {"rotor_model": "momentum-constant-speed"}),
    "wind": (20.0, {"wind_mps": (3.0, -2.0, 0.5)}),
    "two_threads": (20.0, {"threads": 2}),
    "power_every_step": (20.0, {"rotor_model": "momentum-fixed-pitch",
                                "power_every_physics_step": True}),
}  # fmt: skip
"""Case name -> (flight speed V [m/s], ``MujocoBackend`` keyword arguments); 4 worlds of 2
drones, one thread unless the case says otherwise."""


def fingerprint_case(speed_mps: float, backend_kwargs: dict[str, Any], slots: int = 3) -> str:
    """SHA-256 (hex) of ``slots`` slots of seeded random hops of up to 60 m."""
    # deferred: imports mujoco and numba (the `where` command needs neither)
    from maup_mj.bench import physics
    from maup_mj.mujoco_backend import MujocoBackend

    config = MAUPConfig().with_scenario(speed_mps=speed_mps)
    backend = MujocoBackend(config, 4, **{"threads": 1, **backend_kwargs})
    digest = hashlib.sha256()
    try:
        rng = np.random.default_rng(1)
        physics.reset_inside(backend, rng)
        shape = (backend.n_worlds, backend.n_uavs)
        for _ in range(slots):
            start = backend.positions_m()[..., :2]
            angle = rng.uniform(0.0, 2.0 * np.pi, shape)
            hop = rng.uniform(0.0, 60.0, shape)[..., None]
            target = start + hop * np.stack([np.cos(angle), np.sin(angle)], -1)
            result = backend.fly_slot(target, np.ones(shape, dtype=bool))
            digest.update(np.ascontiguousarray(result.energy_j).tobytes())
            digest.update(np.ascontiguousarray(result.position_m).tobytes())
            for key in sorted(result.extras):
                digest.update(key.encode())
                digest.update(np.ascontiguousarray(result.extras[key]).tobytes())
        digest.update(np.ascontiguousarray(backend.rotor_speed_radps).tobytes())
    finally:
        backend.close()
    return digest.hexdigest()


def fingerprints() -> dict[str, str]:
    """:func:`fingerprint_case` of every case; a case that raises gives ``"error: ..."``."""
    found = {}
    for name, (speed, kwargs) in FINGERPRINT_CASES.items():
        try:
            found[name] = fingerprint_case(speed, kwargs)
        except Exception as error:  # an older revision may lack an option
            found[name] = f"error: {type(error).__name__}: {error}"
    return found


def time_per_drone_step_us(mode: str, n_worlds: int, n_uavs: int, seconds: float) -> float:
    """Microseconds per drone-step of the slot loop on one thread (best of two rounds)."""
    # deferred: imports mujoco and numba (the `where` command needs neither)
    from maup_mj.bench import physics
    from maup_mj.mujoco_backend import MujocoBackend

    if mode not in ("stack", "loop"):
        raise ValueError(f"mode must be 'stack' or 'loop', got {mode!r}")
    config = MAUPConfig().with_scenario(n_uavs=n_uavs)
    backend = MujocoBackend(config, n_worlds, threads=1)
    try:
        rng = np.random.default_rng(0)
        physics.reset_inside(backend, rng)
        physics._stack_rate(backend, rng, 0.0)  # one unmeasured slot: caches, first-touch
        rates = []
        for _ in range(2):
            if mode == "loop":
                rates.append(physics._loop_rate(backend, rng, seconds / 2.0))
            else:
                rates.append(physics._stack_rate(backend, rng, seconds / 2.0)[0])
        return 1e6 / max(rates)
    finally:
        backend.close()


def package_files() -> dict[str, str]:
    """Where ``maup_mj`` and the subpackages the installed layout maps into it come from."""
    return {
        module.__name__: str(module.__file__)
        for module in (maup_mj, maup_mj.controllers, maup_mj.train)
    }


def main(argv: list[str]) -> None:
    if argv[:1] == ["where"]:
        print(json.dumps(package_files()))
    elif argv[:1] == ["fingerprint"]:
        print(json.dumps(fingerprints()))
    elif argv[:1] == ["time"] and len(argv) == 5:
        us = time_per_drone_step_us(argv[1], int(argv[2]), int(argv[3]), float(argv[4]))
        print(json.dumps({"us_per_drone_step": us}))
    else:
        raise SystemExit("usage: where | fingerprint | time MODE WORLDS UAVS SECONDS")


if __name__ == "__main__":
    main(sys.argv[1:])
