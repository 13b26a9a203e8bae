"""``maup-mj bench physics``: bare MuJoCo against the full physics stack, and the training
rate on MuJoCo (printed figures, never asserted by tests).

It measures, for one world of 1, 2 and 8 drones and for 32 worlds of 2 drones, in the same
run and on the same models:

* ``bare``: ``mj_step`` of the backend's physics models with constant (hover) controls, one
  whole slot per call, i.e. MuJoCo alone, at the exact hover equilibrium, with the options
  the models were compiled with (MuJoCo's full pipeline: collision detection, constraint
  solver, sensors, actuation);
* ``bare with motors`` (bemt rotor only): ``mj_step`` of the same worlds in models that keep
  the motor actuators, sensors, geoms, sites and cameras of ``assets/quadrotor.xml``, full
  pipeline: MuJoCo on the swarm as the MJCF describes it. The bemt rotor applies its own
  forces, so the backend flies models without motors
  (:func:`maup_mj.swarm_model.without_motors`) and, with no arena to render, without the
  drones' geoms, sites and cameras (:func:`~maup_mj.swarm_model.without_visuals`), whose
  ``mj_step`` is much cheaper (MuJoCo computes every site transmission's moment arm and
  places every geom, site and camera at every step); ``ratio_with_motors`` compares the
  stack with MuJoCo on the model it was given;
* ``bare flight options``: the same as ``bare`` with the stages the backend skips in flight switched
  off (:func:`maup_mj.swarm_model.flight_disable_flags`: contacts and the constraint solver,
  since no contact is possible; sensors and actuation with the bemt rotor, whose forces the
  slot loop writes itself). The trajectory is bit-identical either way
  (tests/test_mujoco_backend.py), so ``stack / bare`` can exceed what the stack would reach
  on the full pipeline; ``ratio_flight_options`` compares like with like;
* ``stack``: :meth:`maup_mj.mujoco_backend.MujocoBackend.fly_slot` (reference, cascaded PID,
  drag, MuJoCo, rotor power model, energy bookkeeping) flying random hops of up to d_max;
* ``loop`` (one thread): ``stack`` with ``mj_step`` replaced by a C function that does
  nothing (:func:`maup_mj.mj_step_call.no_op_step_address`): the cost of our compiled loop
  alone, the drones held where they are (the governor and the controllers still run, the
  rotors and motors still converge), so ``1 / stack - 1 / loop`` is what MuJoCo adds;
* ``bare state``: ``mj_step`` alone again, but from the state the stack left (commands and
  drag held, state restored before every call). MuJoCo itself is cheaper at the exact
  equilibrium (``mju_mulMatTVec`` skips the exact zeros of hover in the rotor wrenches and
  velocities), so ``stack / bare state`` is about the share of the stack's time that MuJoCo
  takes in the states the stack really flies, and ``stack / bare`` is bounded by MuJoCo's
  cost in mid-hop states against the equilibrium.

All are in drone-physics-steps per second (drones x 500 Hz steps per wall second). Each
figure is the best of several short rounds, each round measuring every figure of the
configuration in turn (one thread and all of them, bare and stack), because the machine is
shared and interference only ever slows a round down. Single runs scatter (another process
taking the core during one round of a figure), so compare medians of several runs, and
compare rows only within one run.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import mujoco
import numpy as np

from maup_mj.bench.training import bench_training, print_training
from maup_mj.params import MAUPConfig

PHYSICS_CONFIGS: tuple[tuple[int, int], ...] = ((1, 1), (1, 2), (1, 8), (32, 2))
"""(worlds, drones per world) of the physics benchmark."""

_ROUNDS = 3
"""Rounds per figure; each figure keeps its best round."""

SCALING_CONFIG: tuple[int, int] = (1024, 2)
"""(worlds, drones per world) of the all-core / single-thread figure at scale."""


def _bare_rate(
    backend: Any, seconds: float, *, from_state: bool = False, flight_options: bool = False
) -> float:
    """Drone-steps/s of mj_step alone on the backend's models with constant controls, the
    models stepped on ``backend.threads`` threads like the stack's chunks.

    Args:
        backend: The backend whose physics chunks to step (copies of their data).
        seconds: Measuring time [s].
        from_state: Start every call from the chunks' current state with their last motor
            commands and drag forces held, instead of the exact hover equilibrium.
        flight_options: Skip what the backend skips in flight: the MuJoCo stages it switches
            off (``backend.flight_disable_flags``) and the bindings' stage timer
            (:func:`~maup_mj.mj_step_call.profiling_timer_off`). False (default) steps the
            models as a user of the bindings gets them: the options they were compiled with,
            MuJoCo's full pipeline, timer on.
    """
    # deferred: imports numba
    from maup_mj.mj_step_call import profiling_timer_off

    models = backend.models
    saved = [model.opt.disableflags for model in models]
    if not flight_options:
        for model in models:
            model.opt.disableflags &= ~backend.flight_disable_flags
    timer = profiling_timer_off() if flight_options else contextlib.nullcontext()
    try:
        with timer:
            return _step_rate(backend, seconds, from_state)
    finally:
        for model, flags in zip(models, saved, strict=True):
            model.opt.disableflags = flags


def _step_rate(backend: Any, seconds: float, from_state: bool) -> float:
    """The measurement of :func:`_bare_rate` with the models' current options."""
    steps = backend.physics_steps_per_control * backend.control_steps_per_slot
    models = backend.models
    datas = _measurement_datas(backend, from_state)
    starts = [mujoco.MjData(model) for model in models] if from_state else []
    for start, data, model in zip(starts, datas, models, strict=False):
        mujoco.mj_copyData(start, model, data)

    def step(index: int) -> None:
        model, data = models[index], datas[index]
        if from_state:
            mujoco.mj_copyData(data, model, starts[index])  # the open loop stays short
        mujoco.mj_step(model, data, steps)  # the bindings release the GIL while stepping

    threads = min(backend.threads, len(models))
    calls, elapsed = _timed_calls(step, len(models), threads, seconds)
    return calls * steps * backend.n_worlds * backend.n_uavs / elapsed


def _measurement_datas(backend: Any, from_state: bool) -> list[mujoco.MjData]:
    """Fresh MjData per physics model: copies of the chunks' current state (``from_state``)
    or every drone level and at rest at its current position with the hover thrust."""
    models = backend.models
    datas = [mujoco.MjData(model) for model in models]
    hover = backend.vehicle.hover_thrust_n
    swarms = [chunk.swarm for chunk in backend._chunks]
    for swarm, data, live, model in zip(swarms, datas, backend.datas, models, strict=True):
        if from_state:
            mujoco.mj_copyData(data, model, live)
            continue
        # Every drone level and at rest at its current position with the hover thrust: an
        # exact equilibrium, so the open-loop run stays finite.
        data.qpos[:] = live.qpos
        data.qpos[swarm.qpos_index[..., 3:]] = (1.0, 0.0, 0.0, 0.0)
        data.ctrl[:] = hover
        data.act[:] = hover
    return datas


def _timed_calls(
    step: Callable[[int], None], n_models: int, threads: int, seconds: float
) -> tuple[int, float]:
    """Call ``step`` on every model index, on ``threads`` threads, until ``seconds`` [s]
    of wall time have passed; returns (rounds of calls, wall time [s])."""
    pool = ThreadPoolExecutor(threads) if threads > 1 else None
    calls = 0
    started = time.perf_counter()
    try:
        while True:
            if pool is None:
                for index in range(n_models):
                    step(index)
            else:
                list(pool.map(step, range(n_models)))
            calls += 1
            elapsed = time.perf_counter() - started
            if elapsed >= seconds:
                return calls, elapsed
    finally:
        if pool is not None:
            pool.shutdown()


def _stack_rate(backend: Any, rng: np.random.Generator, seconds: float) -> tuple[float, float]:
    """Drone-steps/s and simulated s per wall s of fly_slot flying random hops."""
    slots, elapsed = _fly_random_hops(backend, rng, seconds)
    rate = slots * _drone_steps_per_slot(backend) / elapsed
    return rate, slots * backend.config.scenario.slot_s / elapsed


def _drone_steps_per_slot(backend: Any) -> int:
    """Drones x physics steps of one slot of ``backend``."""
    steps = backend.physics_steps_per_control * backend.control_steps_per_slot
    return steps * backend.n_worlds * backend.n_uavs


def _fly_random_hops(backend: Any, rng: np.random.Generator, seconds: float) -> tuple[int, float]:
    """Fly slots of random hops of up to d_max until ``seconds`` [s] have passed (at least
    one slot); the slots flown and the wall time they took [s]."""
    scenario = backend.config.scenario
    shape = (backend.n_worlds, backend.n_uavs)
    active = np.ones(shape, dtype=bool)
    slots = 0
    started = time.perf_counter()
    while True:
        position = backend.positions_m()[..., :2]
        angle = rng.uniform(0.0, 2.0 * np.pi, shape)
        distance = rng.uniform(0.0, scenario.max_distance_m, shape)
        target = position + distance[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)
        backend.fly_slot(np.clip(target, 0.0, scenario.area_side_m), active)
        slots += 1
        elapsed = time.perf_counter() - started
        if elapsed >= seconds:
            return slots, elapsed


def _loop_rate(backend: Any, rng: np.random.Generator, seconds: float) -> float:
    """Drone-steps/s of :func:`_stack_rate` with ``mj_step`` replaced by a no-op: the slot
    loop alone (governor, cascade, rotor and motor, bookkeeping), the drones held still.

    Sets the backend's private step address for the measurement, then resets the drones
    (the frozen flight has wound up the controllers' integrators).
    """
    # deferred: imports numba
    from maup_mj.mj_step_call import no_op_step_address

    real = backend._mj_step_address
    backend._mj_step_address = no_op_step_address()
    try:
        rate, _ = _stack_rate(backend, rng, seconds)
    finally:
        backend._mj_step_address = real
        reset_inside(backend, rng)
    return rate


def independent_backends(config: MAUPConfig, n_worlds: int, threads: int) -> list[Any]:
    """``threads`` single-thread backends with ``n_worlds / threads`` worlds each, reset
    inside the area; none when one thread is available or the worlds do not split evenly.

    Flown side by side (:func:`independent_rate`) they measure what the machine gives
    ``threads`` runs that share nothing (no slot barrier, no common arrays, each its own
    Python between slots): the bound against which the all-core stack's scaling is read.
    """
    # deferred: imports numba
    from maup_mj.mujoco_backend import MujocoBackend

    if threads < 2 or n_worlds % threads:
        return []
    backends = [MujocoBackend(config, n_worlds // threads, threads=1) for _ in range(threads)]
    for seed, backend in enumerate(backends):
        reset_inside(backend, np.random.default_rng(seed))
    return backends


def independent_rate(backends: list[Any], seconds: float) -> float:
    """Drone-steps/s of ``backends`` flying random hops at the same time, one thread each:
    all the drone-steps they took over the wall time from the first start to the last end
    (each flies for ``seconds`` [s], or one slot with 0)."""
    rngs = [np.random.default_rng(seed) for seed in range(len(backends))]
    started = time.perf_counter()
    with ThreadPoolExecutor(len(backends)) as pool:
        flown = list(
            pool.map(
                lambda k: _fly_random_hops(backends[k], rngs[k], seconds)[0], range(len(backends))
            )
        )
    elapsed = time.perf_counter() - started
    work = sum(slots * _drone_steps_per_slot(b) for slots, b in zip(flown, backends, strict=True))
    return work / elapsed


def _layouts(config: MAUPConfig, n_worlds: int) -> dict[str, Any]:
    """The default backend ("") and, when it has several models (chunks of worlds, or one
    world split over the threads), the same worlds in one model ("_one_model")."""
    # deferred: imports numba
    from maup_mj.mujoco_backend import MujocoBackend

    backend = MujocoBackend(config, n_worlds)
    layouts = {"": backend}
    if backend.n_physics_models > 1:
        layouts["_one_model"] = MujocoBackend(
            config, n_worlds, drones_per_model=None, split_worlds=False
        )
    return layouts


def _layout_entries(layouts: dict[str, Any], best: dict[str, float]) -> dict[str, Any]:
    """The bare and stack figures of the one-model layout, when there is one."""
    if "_one_model" not in layouts:
        return {}
    return {
        "bare_one_model_steps_per_s": best["bare_one_model"],
        "stack_one_model_steps_per_s": best["stack_one_model"],
    }


def reset_inside(backend: Any, rng: np.random.Generator) -> None:
    """Reset every drone at a random position in the middle of the area (hops stay inside)."""
    side = backend.config.scenario.area_side_m
    backend.reset(rng.uniform(0.3 * side, 0.7 * side, (backend.n_worlds, backend.n_uavs, 2)))


def stack_rate(n_worlds: int, n_uavs: int, seconds: float) -> tuple[float, int]:
    """Best of ``_ROUNDS`` rounds of the full stack on every core [drone-steps/s], and the
    threads it ran on (a fresh default backend, random hops as in :func:`bench_physics`)."""
    # deferred: imports numba
    from maup_mj.mujoco_backend import MujocoBackend

    backend = MujocoBackend(MAUPConfig().with_scenario(n_uavs=n_uavs), n_worlds)
    try:
        rng = np.random.default_rng(0)
        reset_inside(backend, rng)
        best = 0.0
        for _ in range(_ROUNDS):
            rate, _ = _stack_rate(backend, rng, seconds / _ROUNDS)
            best = max(best, rate)
        return best, backend.threads
    finally:
        backend.close()


def _measure_config(n_worlds: int, n_uavs: int, seconds: float) -> dict[str, Any]:
    """Every figure of one (worlds, drones per world) configuration; the backends are closed
    afterwards (their worker threads stopped)."""
    config = MAUPConfig().with_scenario(n_uavs=n_uavs)
    layouts = _layouts(config, n_worlds)
    with_motors = _with_motors(layouts[""])
    independent = independent_backends(config, n_worlds, layouts[""].threads)
    try:
        return _measure_layouts(layouts, with_motors, independent, (n_worlds, n_uavs), seconds)
    finally:
        extra = [with_motors] if with_motors else []
        for backend in (*layouts.values(), *extra, *independent):
            backend.close()


def _measure_layouts(
    layouts: dict[str, Any],
    with_motors: Any | None,
    independent: list[Any],
    shape: tuple[int, int],
    seconds: float,
) -> dict[str, Any]:
    n_worlds, n_uavs = shape
    rng = np.random.default_rng(0)
    backend = layouts[""]
    for candidate in layouts.values():
        reset_inside(candidate, rng)
    per_round = seconds / _ROUNDS
    cores = backend.threads
    best: dict[str, float] = {}
    # Every round measures every figure, the single-thread ones (same backend) included, so
    # that a burst of load elsewhere on the machine hits all of them and the ratios between
    # figures hold; each figure keeps its best round.
    for _ in range(_ROUNDS):
        backend.threads = 1
        _keep_best(best, "single_bare", _bare_rate(backend, per_round))
        _keep_best(best, "single_stack", _stack_rate(backend, rng, per_round)[0])
        _keep_best(best, "single_loop", _loop_rate(backend, rng, per_round))
        backend.threads = cores
        for suffix, candidate in layouts.items():
            _keep_best(best, "bare" + suffix, _bare_rate(candidate, per_round))
            if not suffix:
                _measure_bare_variants(candidate, with_motors, per_round, best)
            stack, sim_per_wall = _stack_rate(candidate, rng, per_round)
            if stack > best.get("stack" + suffix, 0.0):
                best["stack" + suffix] = stack
                best["factor" + suffix] = sim_per_wall
        if independent:
            _keep_best(best, "independent", independent_rate(independent, per_round))
    entry: dict[str, Any] = {
        "worlds": n_worlds,
        "drones_per_world": n_uavs,
        "bare_steps_per_s": best["bare"],
        "stack_steps_per_s": best["stack"],
        "ratio": best["stack"] / best["bare"],
        "bare_flight_options_steps_per_s": best["bare_flight"],
        "ratio_flight_options": best["stack"] / best["bare_flight"],
        "flight_disable_flags": int(backend.flight_disable_flags),
        "bare_state_steps_per_s": best["bare_state"],
        "ratio_state": best["stack"] / best["bare_state"],
        "real_time_factor": best["factor"],
        "physics_models": backend.n_physics_models,
        "control_hz": backend.control_hz,
        "rotor_model": backend.rotor_model,
        "threads": cores,
        "single_thread_bare_steps_per_s": best["single_bare"],
        "single_thread_stack_steps_per_s": best["single_stack"],
        "single_thread_loop_steps_per_s": best["single_loop"],
        "controller_us_per_call": _controller_us(backend, per_round),
    }
    if with_motors is not None:
        entry["bare_with_motors_steps_per_s"] = best["bare_with_motors"]
        entry["ratio_with_motors"] = best["stack"] / best["bare_with_motors"]
    if independent:
        entry["independent_steps_per_s"] = best["independent"]
        entry["parallel_efficiency"] = best["stack"] / best["independent"]
    entry.update(_layout_entries(layouts, best))
    return entry


def _keep_best(best: dict[str, float], key: str, value: float) -> None:
    """Keep the larger of ``value`` and ``best[key]`` (0 when absent) in ``best[key]``."""
    best[key] = max(best.get(key, 0.0), value)


def _measure_bare_variants(
    backend: Any, with_motors: Any | None, seconds: float, best: dict[str, float]
) -> None:
    """One round of the bare figures beside plain ``bare``: from the stack's state, with
    the flight options, and on the MJCF as written (bemt rotor only)."""
    state = _bare_rate(backend, seconds, from_state=True, flight_options=True)
    _keep_best(best, "bare_state", state)
    _keep_best(best, "bare_flight", _bare_rate(backend, seconds, flight_options=True))
    if with_motors is not None:
        _keep_best(best, "bare_with_motors", _bare_rate(with_motors, seconds))


def _with_motors(backend: Any) -> Any | None:
    """The backend's worlds in models as the MJCF describes them (``skip_unused_physics=False``:
    motors, sensors, geoms, sites, cameras), for ``bare with motors``; None when the backend's
    models have their motors."""
    if backend.swarm.has_motors:
        return None
    # deferred: imports numba
    from maup_mj.mujoco_backend import MujocoBackend

    reference = MujocoBackend(backend.config, backend.n_worlds, skip_unused_physics=False)
    reference.reset(backend.positions_m()[..., :2])
    return reference


def _controller_us(backend: Any, seconds: float) -> float:
    """Wall time of one cascaded-PID call for all the backend's drones [us] (best of runs)."""
    from maup_mj.controllers import DroneState, ReferenceSample

    qpos, qvel = backend._state()
    state = DroneState(
        np.array(qpos[:, :3]), np.array(qvel[:, :3]), np.array(qpos[:, 3:7]), np.array(qvel[:, 3:])
    )
    reference = ReferenceSample.hover(np.array(qpos[:, :3]))
    backend.controller(state, reference)  # compiles on the first call
    best = float("inf")
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        started = time.perf_counter()
        for _ in range(20):
            backend.controller(state, reference)
        best = min(best, (time.perf_counter() - started) / 20)
    backend.controller.reset()
    return best * 1e6


def bench_physics(
    seconds: float = 3.0,
    *,
    configs: tuple[tuple[int, int], ...] = PHYSICS_CONFIGS,
    scaling: tuple[int, int] = SCALING_CONFIG,
    training: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Bare MuJoCo vs the full physics stack, and the training rate on MuJoCo.

    Args:
        seconds: Measuring time per figure and configuration [s].
        configs: (worlds, drones per world) to measure (default :data:`PHYSICS_CONFIGS`).
        scaling: (worlds, drones per world) of the all-core scaling figure
            (:func:`bench_scaling`).
        training: Keyword arguments of :func:`~maup_mj.bench.training.bench_training` for the two training figures
            (default: its defaults).
    """
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds!r}")
    return {
        "configs": [_measure_config(b, m, seconds) for b, m in configs],
        "unit": "drone-physics-steps per second (drones x physics steps / wall s)",
        "scaling": bench_scaling(*scaling),
        "training": bench_training(**(training or {})),
        "training_overlapped": bench_training(**(training or {}), overlap_updates=True),
    }


def bench_scaling(n_worlds: int, n_uavs: int, rounds: int = 3) -> dict[str, Any]:
    """The stack on one thread and on all of them, alternating, at ``n_worlds`` x ``n_uavs``
    (default :data:`SCALING_CONFIG`), and, where the worlds split evenly over the threads,
    the same worlds as independent single-thread backends side by side
    (:func:`independent_backends`); each figure is the best of ``rounds`` rounds of one
    slot, after one unmeasured slot on all of them (it starts the worker threads)."""
    # deferred: imports numba
    from maup_mj.mujoco_backend import MujocoBackend

    config = MAUPConfig().with_scenario(n_uavs=n_uavs)
    backend = MujocoBackend(config, n_worlds)
    rng = np.random.default_rng(0)
    reset_inside(backend, rng)
    cores = backend.threads
    independent = independent_backends(config, n_worlds, cores)
    best = {1: 0.0, cores: 0.0, "independent": 0.0}
    try:
        _stack_rate(backend, rng, 0.0)
        for _ in range(rounds):
            for threads in (1, cores):
                backend.threads = threads
                best[threads] = max(best[threads], _stack_rate(backend, rng, 0.0)[0])
            if independent:
                alone = independent_rate(independent, 0.0)
                best["independent"] = max(best["independent"], alone)
    finally:
        for run in (backend, *independent):
            run.close()
    entry = {
        "worlds": n_worlds,
        "drones_per_world": n_uavs,
        "physics_models": backend.n_physics_models,
        "threads": cores,
        "single_thread_stack_steps_per_s": best[1],
        "stack_steps_per_s": best[cores],
        "all_core_speedup": best[cores] / best[1],
    }
    if independent:
        entry["independent_steps_per_s"] = best["independent"]
        entry["independent_speedup"] = best["independent"] / best[1]
        entry["parallel_efficiency"] = best[cores] / best["independent"]
    return entry


def print_physics(figures: dict[str, Any]) -> None:
    """Print the figures of :func:`bench_physics` as a table."""
    print("physics: drone-physics-steps per second (500 Hz physics, 250 Hz control)")
    header = (
        f"{'worlds':>6} {'drones':>6} {'models':>6} {'bare':>12} {'stack':>12} {'ratio':>7} "
        f"{'bare state':>12} {'ratio':>7} {'x real time':>11} {'PID call us':>11}"
    )
    print(header)
    print("-" * len(header))
    for row in figures["configs"]:
        print(
            f"{row['worlds']:>6} {row['drones_per_world']:>6} {row['physics_models']:>6} "
            f"{row['bare_steps_per_s']:>12,.0f} {row['stack_steps_per_s']:>12,.0f} "
            f"{row['ratio']:>7.1%} {row['bare_state_steps_per_s']:>12,.0f} "
            f"{row['ratio_state']:>7.1%} {row['real_time_factor']:>11.1f} "
            f"{row['controller_us_per_call']:>11.0f}"
        )
        print(
            f"{'':>6} {'':>6} {'':>6} {row['bare_flight_options_steps_per_s']:>12,.0f} "
            f"{'':>12} {row['ratio_flight_options']:>7.1%}   (bare with the stack's MuJoCo "
            "options: stages that cannot change a flight skipped)"
        )
        print(
            f"{'':>6} {'':>6} {'':>6} {row['single_thread_bare_steps_per_s']:>12,.0f} "
            f"{row['single_thread_stack_steps_per_s']:>12,.0f}   (one thread; above: "
            f"{row['threads']} threads)"
        )
        loop_us = 1e6 / row["single_thread_loop_steps_per_s"]
        stack_us = 1e6 / row["single_thread_stack_steps_per_s"]
        print(
            f"{'':>6} {'':>6} {'':>6} {'':>12} {row['single_thread_loop_steps_per_s']:>12,.0f}"
            f"   (one thread, mj_step a no-op: the loop alone, {loop_us:.3f} us per drone-step "
            f"of the stack's {stack_us:.3f})"
        )
        if "bare_with_motors_steps_per_s" in row:
            print(
                f"{'':>6} {'':>6} {'':>6} {row['bare_with_motors_steps_per_s']:>12,.0f} "
                f"{'':>12} {row['ratio_with_motors']:>7.1%}   (bare on the MJCF as written: "
                "motors, sensors, geoms, sites, cameras; full pipeline)"
            )
        if "independent_steps_per_s" in row:
            print(f"{'':>6} {'':>6} {'':>6} {'':>12} " + _independent_line(row))
        if "bare_one_model_steps_per_s" in row:
            bare, stack = row["bare_one_model_steps_per_s"], row["stack_one_model_steps_per_s"]
            print(
                f"{'':>6} {'':>6} {1:>6} {bare:>12,.0f} {stack:>12,.0f} {stack / bare:>7.1%}"
                "  (the same worlds in one model)"
            )
    if "scaling" in figures:
        scaling = figures["scaling"]
        print(
            f"all cores at {scaling['worlds']} x {scaling['drones_per_world']} "
            f"({scaling['physics_models']} models): {scaling['stack_steps_per_s']:,.0f} "
            f"drone-steps/s on {scaling['threads']} threads, "
            f"{scaling['single_thread_stack_steps_per_s']:,.0f} on one: "
            f"{scaling['all_core_speedup']:.2f}x"
        )
        if "independent_steps_per_s" in scaling:
            print(_independent_line(scaling))
    for key in ("training", "training_overlapped"):
        if key in figures:
            print_training(figures[key])


def _independent_line(row: dict[str, Any]) -> str:
    """The independent-backends figure of a configuration or the scaling entry."""
    return (
        f"{row['independent_steps_per_s']:>12,.0f}   ({row['threads']} independent "
        f"single-thread backends side by side, what the machine gives runs that share "
        f"nothing; the stack reaches {row['parallel_efficiency']:.1%} of it)"
    )


if __name__ == "__main__":
    print_physics(bench_physics())
