"""The lowest episode energy on the physics stack, and the oracle that flies it.

The kinematic bound (:func:`maup_mj.energy.energy_lower_bound_j`) is the optimum of eq. 5; on
the MuJoCo stack the slot energy is not eq. 5. This module measures the slot energy as a
function of the commanded hop distance d on the MuJoCo backend (the one slot loop, the chosen
rotor model and waypoint mode) and takes the best stationary policy: the same hop every slot.

For each d on a grid, two slot energies per UAV are measured in one batched run:

* ``rest``: one slot from hover (hop d, then hover or carry on, as the waypoint mode says);
* ``steady``: the mean over the last slots of :data:`STEADY_SLOTS` consecutive straight hops
  of d, which is what a UAV flying d every slot pays once the start has faded.

The bound per UAV and episode is T min_d min(rest(d), steady(d)), at the minimising distance
d*. Why this bounds the energy: a slot that starts and ends at rest costs rest(d) whatever the
direction (the vehicle is symmetric), so when every hop finishes within its slot any policy
pays at least T min rest(d); a UAV that keeps moving between slots pays the steady cost of its
hop pattern, and among patterns the straight line is the cheapest (turns add braking and
accelerating). Turns at the area boundary, the start from rest and mixed patterns are not in
the bound, so it is optimistic by them; :class:`PhysicsOraclePolicy` flies d* every slot on a
billiard path, and ``maup-mj eval --policy physics-oracle --backend mujoco`` measures how close
it gets (the check the bound needs). The area constraint does not bind: d* <= d_max <= S / 2.

Curves are cached in memory and on disk (:func:`maup_mj.propulsion.cache_dir`), keyed by the
scenario, power set, rotor model, waypoint mode, the source of the physics modules (with the
kernels' compile options) and the packaged data files.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from maup_mj import atomic
from maup_mj.actions import encode_actions
from maup_mj.baselines import OraclePolicy
from maup_mj.params import DEFAULT_ROTOR_MODEL, DEFAULT_WAYPOINT_MODE, MAUPConfig

DISTANCES_M = tuple(float(d) for d in np.arange(0.0, 40.01, 2.5))
"""Hop distances of the slot-energy curve [m] (scaled to d_max if it is not 40 m)."""

STEADY_SLOTS = 5
"""Consecutive straight hops flown for the steady slot energy; the last 2 are averaged."""


@dataclass(frozen=True)
class SlotEnergyCurve:
    """Slot energy per UAV against the hop distance, on the physics stack.

    Attributes:
        distances_m: Hop distances d [m].
        rest_j: One slot from hover [J].
        steady_j: One slot of a straight line of equal hops, after the start [J].
        rotor_model: Rotor model of the runs.
        waypoint_mode: Waypoint mode of the runs.
    """

    distances_m: tuple[float, ...]
    rest_j: tuple[float, ...]
    steady_j: tuple[float, ...]
    rotor_model: str
    waypoint_mode: str

    @property
    def best(self) -> tuple[float, float]:
        """(d* [m], slot energy at d* [J]) of the cheapest stationary policy."""
        energies = np.minimum(self.rest_j, self.steady_j)
        k = int(np.argmin(energies))
        return self.distances_m[k], float(energies[k])


def physics_sources() -> list[Path]:
    """The files whose content a measured slot-energy curve depends on: the physics, controller
    and backend modules (with :mod:`maup_mj.numba_cache`, the kernels' compile options,
    :mod:`maup_mj.propulsion`, the mixer's k_m, and :mod:`maup_mj.params`, the bemt airframe's
    drag and the physics constants) and the packaged data (propeller, motor)."""
    # deferred: imports mujoco, numba (only the source files of these modules are hashed)
    from maup_mj import (
        bemt,
        bemt_step,
        compiled,
        fused_state,
        induced_velocity,
        momentum_rotor,
        motor,
        mujoco_arguments,
        mujoco_backend,
        mujoco_chunks,
        mujoco_divergence,
        mujoco_pickling,
        mujoco_slot,
        numba_cache,
        params,
        propeller,
        propulsion,
        rotor_power,
        rotor_table,
    )
    from maup_mj.controllers import cascade, cascade_data, governor

    modules = (
        *(bemt, bemt_step, compiled, fused_state, motor, mujoco_backend, rotor_power),
        *(cascade, cascade_data, governor),
        *(induced_velocity, momentum_rotor, numba_cache, propeller, propulsion, rotor_table),
        params,  # the bemt airframe's drag and the PHYSICS constants
        *(mujoco_arguments, mujoco_chunks, mujoco_divergence, mujoco_pickling, mujoco_slot),
    )
    data = sorted((Path(bemt.__file__).parent / "data").glob("*.json"))
    return [Path(module.__file__) for module in modules] + data


@functools.cache
def _physics_source_hash() -> str:
    digest = hashlib.sha256()
    for path in physics_sources():
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _key(config: MAUPConfig, rotor_model: str, waypoint_mode: str) -> str:
    scenario = asdict(config.scenario)
    payload = json.dumps(
        {
            "speed": scenario["speed_mps"],
            "slot": scenario["slot_s"],
            "d_max": scenario["max_distance_m"],
            "altitude": scenario["altitude_m"],
            "power": asdict(config.power),
            "rotor": rotor_model,
            "mode": waypoint_mode,
            "source": _physics_source_hash(),
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _measure(config: MAUPConfig, rotor_model: str, waypoint_mode: str) -> SlotEnergyCurve:
    from maup_mj.mujoco_backend import MujocoBackend

    scenario = config.scenario
    distances = np.array(DISTANCES_M) * scenario.max_distance_m / 40.0
    one = config.with_scenario(n_uavs=1)
    backend = MujocoBackend(
        one, len(distances), rotor_model=rotor_model, waypoint_mode=waypoint_mode
    )
    start = np.zeros((len(distances), 1, 2))
    start[..., 0] = 0.5 * scenario.area_side_m
    start[..., 1] = 0.5 * scenario.area_side_m
    position = backend.reset(start)
    active = np.ones((len(distances), 1), dtype=bool)
    energies = []
    for _ in range(STEADY_SLOTS):
        target = position[..., :2] + np.stack([distances, np.zeros_like(distances)], -1)[:, None]
        result = backend.fly_slot(target, active)
        energies.append(result.energy_j[:, 0])
        position = result.position_m
    backend.close()
    return SlotEnergyCurve(
        distances_m=tuple(float(d) for d in distances),
        rest_j=tuple(float(e) for e in energies[0]),
        steady_j=tuple(float(e) for e in np.mean(energies[-2:], axis=0)),
        rotor_model=rotor_model,
        waypoint_mode=waypoint_mode,
    )


@functools.cache
def _cached_curve(config: MAUPConfig, rotor_model: str, waypoint_mode: str) -> SlotEnergyCurve:
    from maup_mj.propulsion import cache_dir

    path = cache_dir() / f"slot_energy_{_key(config, rotor_model, waypoint_mode)}.json"
    if path.exists():
        try:
            stored = json.loads(path.read_text())
            return SlotEnergyCurve(
                **{k: tuple(v) if isinstance(v, list) else v for k, v in stored.items()}
            )
        except (OSError, ValueError, TypeError):
            pass  # rebuild below
    curve = _measure(config, rotor_model, waypoint_mode)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic.write_json(path, asdict(curve))
    except OSError:
        pass  # no writable cache: measured again next time
    return curve


def slot_energy_curve(
    config: MAUPConfig,
    rotor_model: str = DEFAULT_ROTOR_MODEL,
    waypoint_mode: str = DEFAULT_WAYPOINT_MODE,
) -> SlotEnergyCurve:
    """The measured slot-energy curve for ``config``'s speed, slot and power set."""
    return _cached_curve(config, rotor_model, waypoint_mode)


def physics_bound_j(
    config: MAUPConfig,
    rotor_model: str = DEFAULT_ROTOR_MODEL,
    waypoint_mode: str = DEFAULT_WAYPOINT_MODE,
) -> float:
    """Lowest episode energy of all UAVs of one world on the physics stack [J] (see above)."""
    _, energy = slot_energy_curve(config, rotor_model, waypoint_mode).best
    return config.scenario.n_uavs * config.scenario.n_slots * energy


class PhysicsOraclePolicy:
    """Flies the physics bound's best hop d* every slot (hovers if d* = 0) on a billiard path.

    The distance comes from :func:`slot_energy_curve` for the environment's backend (rotor
    model and waypoint mode of a MuJoCo backend; the default physics otherwise). The path is
    the kinematic oracle's billiard (diagonal legs, a heading component reversed at the
    boundary): long straight legs with a 90 deg turn every 14 slots or so. Gentler paths cost
    more here: a circle of 40 m chords turns the velocity by 10-25 deg at every slot boundary
    and costs 10-15 % more per slot on the bemt vehicle (measured in through mode at
    V = 10 m/s), while one 90 deg turn costs about one extra hover slot.
    """

    name = "physics-oracle"

    def __init__(self) -> None:
        self._path = OraclePolicy()
        self._distance_m: float | None = None

    def reset(self, seed: int | None = None) -> None:
        self._path.reset(seed)
        self._distance_m = None

    def __call__(self, observations: np.ndarray, env) -> np.ndarray:
        if self._distance_m is None:
            backend = env.backend
            curve = slot_energy_curve(
                env.config,
                getattr(backend, "rotor_model", "bemt"),
                getattr(backend, "waypoint_mode", "stop"),
            )
            self._distance_m = curve.best[0]
        d_max = env.config.scenario.max_distance_m
        if self._distance_m <= 0.0:
            zeros = np.zeros(observations.shape[:-1])
            return encode_actions(zeros, zeros, d_max)
        return self._path.billiard(env, self._distance_m)
