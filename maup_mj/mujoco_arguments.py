"""Argument checks of :class:`~maup_mj.mujoco_backend.MujocoBackend`: numbers, clocks, layout.

Every check raises ValueError with the argument's name, the expected value and the one given.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from maup_mj.momentum_rotor import ROTOR_SPEED_MODES
from maup_mj.params import DEFAULT_ROTOR_MODEL, ROTOR_MODELS, WAYPOINT_MODES, MAUPConfig


def available_cores() -> int:
    """CPU cores this process may use: its affinity mask, capped by a cgroup CPU quota."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            cores = min(cores, max(1, math.floor(int(quota) / int(period))))
    except (OSError, ValueError):
        pass  # no cgroup v2 quota visible
    return max(1, cores)


def integer_ratio(numerator: float, denominator: float) -> int | None:
    """``numerator / denominator`` if it is a positive integer (to 1e-9 relative), else None."""
    ratio = numerator / denominator
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * max(ratio, 1.0):
        return None
    return int(count)


def _is_count(value: object) -> bool:
    """Whether ``value`` is an int >= 1 (bool excluded; NumPy integers allowed)."""
    return not isinstance(value, bool) and isinstance(value, int | np.integer) and value >= 1


def check_positive(name: str, value: object, unit: str) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ValueError(f"{name} must be a finite number > 0 {unit}, got {value!r}")


def check_problem(config: object, n_worlds: object) -> None:
    """``config`` must be a MAUPConfig and ``n_worlds`` an int >= 1."""
    if not isinstance(config, MAUPConfig):
        raise ValueError(f"config must be a MAUPConfig, got {type(config).__name__}")
    if not _is_count(n_worlds):
        raise ValueError(f"n_worlds must be an int >= 1, got {n_worlds!r}")


def resolve_rotor_model(rotor_model: str | None, rotor_speed_mode: str | None) -> tuple[str, str]:
    """(rotor model name, momentum rotor-speed mode) from either argument."""
    if rotor_speed_mode is not None:
        if rotor_model is not None:
            raise ValueError("give rotor_model or rotor_speed_mode, not both")
        if rotor_speed_mode not in ROTOR_SPEED_MODES:
            raise ValueError(
                f"rotor_speed_mode {rotor_speed_mode!r} is not one of {ROTOR_SPEED_MODES}"
            )
        name = {"constant": "momentum-constant-speed", "fixed-pitch": "momentum-fixed-pitch"}
        return name[rotor_speed_mode], rotor_speed_mode
    rotor_model = DEFAULT_ROTOR_MODEL if rotor_model is None else rotor_model
    if rotor_model not in ROTOR_MODELS:
        raise ValueError(f"rotor_model {rotor_model!r} is not one of {ROTOR_MODELS}")
    mode = "fixed-pitch" if rotor_model == "momentum-fixed-pitch" else "constant"
    return rotor_model, mode


def checked_wind(wind_mps: Sequence[float]) -> np.ndarray:
    """The wind velocity as a float64 (3,) array [m/s]."""
    wind = np.asarray(wind_mps, dtype=np.float64)
    if wind.shape != (3,) or not np.all(np.isfinite(wind)):
        raise ValueError(f"wind_mps must be 3 finite numbers (x, y, z) in m/s, got {wind_mps!r}")
    return wind


def check_drones_per_model(drones_per_model: object) -> None:
    if drones_per_model is not None and not _is_count(drones_per_model):
        raise ValueError(f"drones_per_model must be an int >= 1 or None, got {drones_per_model!r}")


PHYSICS_THREADS_VARIABLE = "MAUP_MJ_PHYSICS_THREADS"
"""Environment variable that caps the default physics threads (a sweep trial sets it to the
cores it reserves, so that trials side by side do not oversubscribe the machine)."""


def default_threads() -> int:
    """Physics threads when none are given: :func:`available_cores`, capped by
    ``$MAUP_MJ_PHYSICS_THREADS`` when set.

    Raises:
        ValueError: If the variable is set to anything but an integer >= 1.
    """
    text = os.environ.get(PHYSICS_THREADS_VARIABLE, "").strip()
    if not text:
        return available_cores()
    if not text.isdigit() or int(text) < 1:
        raise ValueError(f"{PHYSICS_THREADS_VARIABLE} = {text!r} must be an integer >= 1")
    return min(available_cores(), int(text))


@contextmanager
def physics_threads_cap(threads: int | None) -> Iterator[None]:
    """Cap the default physics threads at ``threads`` inside the block (None: no change).

    For commands that build many backends without a ``threads`` argument (``maup-mj
    validate-energy``): it sets ``$MAUP_MJ_PHYSICS_THREADS`` for the block and restores it.

    Raises:
        ValueError: If ``threads`` is not an integer >= 1.
    """
    if threads is None:
        yield
        return
    if not _is_count(threads):
        raise ValueError(f"threads must be an int >= 1, got {threads!r}")
    before = os.environ.get(PHYSICS_THREADS_VARIABLE)
    os.environ[PHYSICS_THREADS_VARIABLE] = str(int(threads))
    try:
        yield
    finally:
        if before is None:
            del os.environ[PHYSICS_THREADS_VARIABLE]
        else:
            os.environ[PHYSICS_THREADS_VARIABLE] = before


def resolved_threads(threads: object) -> int:
    """The worker thread count (None: :func:`default_threads`)."""
    if threads is None:
        threads = default_threads()
    if not _is_count(threads):
        raise ValueError(f"threads must be an int >= 1 or None, got {threads!r}")
    return int(threads)


def check_waypoint_mode(waypoint_mode: str) -> None:
    if waypoint_mode not in WAYPOINT_MODES:
        raise ValueError(f"waypoint_mode {waypoint_mode!r} is not one of {WAYPOINT_MODES}")


def worlds_per_chunk(
    n_worlds: int, n_uavs: int, drones_per_model: int | None, with_arena: bool
) -> int:
    """Whole worlds per physics chunk (at least one; all of them with ``drones_per_model=None``).

    Raises:
        ValueError: If an arena is given but the worlds do not fit one chunk.
    """
    if drones_per_model is None:
        worlds = n_worlds
    else:
        worlds = max(1, min(n_worlds, int(drones_per_model) // n_uavs))
    if with_arena and worlds < n_worlds:
        raise ValueError(
            f"an arena needs every drone in one physics model, but {n_worlds} worlds x "
            f"{n_uavs} drones exceed drones_per_model = {drones_per_model}; pass "
            "drones_per_model=None"
        )
    return worlds


def parts_per_world(
    split: bool, n_worlds: int, n_uavs: int, threads: int, drones_per_model: int | None
) -> int:
    """Models per world: 1, or with ``split`` (``split_worlds`` without an arena) and fewer
    worlds than threads, one per thread and at most ``drones_per_model`` drones each."""
    if not split or n_worlds >= threads:
        return 1
    return max(threads, -(-n_uavs // (drones_per_model or n_uavs)))


def clock_ratios(timestep_s: float, control_hz: float, slot_s: float) -> tuple[int, int]:
    """(physics steps per control period, control periods per slot).

    Raises:
        ValueError: Unless the control period is an integer multiple of the physics timestep
            and the slot an integer multiple of the control period.
    """
    control_period = 1.0 / float(control_hz)
    steps = integer_ratio(control_period, timestep_s)
    if steps is None:
        raise ValueError(
            f"the control period 1 / control_hz = {control_period:g} s must be an integer "
            f"multiple of the physics timestep {timestep_s:g} s"
        )
    periods = integer_ratio(slot_s, steps * timestep_s)
    if periods is None:
        raise ValueError(
            f"the slot duration {slot_s:g} s must be an integer multiple of "
            f"the control period {steps * timestep_s:g} s"
        )
    return steps, periods


def checked_slot_inputs(
    target_xy_m: np.ndarray, active: np.ndarray, bm: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """The waypoints as a finite float64 (B, M, 2) array [m] and the (B, M) bool activity
    mask, flattened to (N,)."""
    target = np.asarray(target_xy_m, dtype=np.float64)
    if target.shape != (*bm, 2) or not np.all(np.isfinite(target)):
        raise ValueError(
            f"target_xy_m must be a finite array of shape {(*bm, 2)}, got {target.shape}"
        )
    mask = np.asarray(active)
    if mask.shape != bm or mask.dtype != np.bool_:
        raise ValueError(
            f"active must be a bool array of shape {bm}, got {mask.dtype} {mask.shape}"
        )
    return target, mask.ravel()


def observer_steps(
    observer: Callable[[float], None] | None, period_s: float | None, timestep_s: float
) -> int:
    """Physics steps between observer calls (0 without an observer)."""
    if observer is None:
        if period_s is not None:
            raise ValueError("observer_period_s was given without an observer")
        return 0
    if not callable(observer):
        raise ValueError(f"observer must be callable, got {type(observer).__name__}")
    if period_s is None:
        raise ValueError("observer_period_s is required with an observer")
    if not (isinstance(period_s, int | float) and math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"observer_period_s must be a finite number > 0 s, got {period_s!r}")
    steps = integer_ratio(float(period_s), timestep_s)
    if steps is None:
        raise ValueError(
            f"observer_period_s = {period_s:g} s must be an integer multiple of the physics "
            f"timestep {timestep_s:g} s"
        )
    return steps
