"""Deterministic policy evaluation on either backend, summarised as one JSON-ready dict."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from maup_mj.baselines import Policy
from maup_mj.energy import slot_energy_j
from maup_mj.finite import check_result
from maup_mj.params import DEFAULT_ROTOR_MODEL, MAUPConfig, ScenarioParams
from maup_mj.physics_bound import physics_bound_j
from maup_mj.progress import show_progress
from maup_mj.task import BatchedMAUPEnv, Monitor

MAX_WORLDS = {"kinematic": 256, "mujoco": 8}
"""Episodes evaluated side by side (as parallel worlds) per batch, by backend."""


@dataclass
class _Tally:
    """Running sums of an evaluation, over all batches and slots."""

    energies: list[np.ndarray] = field(default_factory=list)
    """Per batch, the (worlds,) energy of each episode, all UAVs [J]."""
    kinematic: list[np.ndarray] = field(default_factory=list)
    """Per batch, eq. 5 applied to the distances commanded, (worlds,) [J]."""
    totals: dict[str, float] = field(default_factory=dict)
    """Sum of every ``energy_*_j`` term of the step info [J]."""
    monitor_sums: dict[str, float] = field(default_factory=dict)
    monitor_count: int = 0
    quality: dict[str, float] = field(default_factory=dict)
    out_of_area: int = 0
    slots_flown: float = 0.0


def evaluate(
    policy: Policy,
    config: MAUPConfig,
    backend: str = "kinematic",
    episodes: int = 1,
    seed: int = 0,
    *,
    n_worlds: int | None = None,
    backend_kwargs: dict[str, Any] | None = None,
    monitor: Monitor | None = None,
    progress: bool | None = False,
) -> dict[str, Any]:
    """Run ``episodes`` episodes of ``policy`` and summarise energy against the lower bound.

    Episodes run as parallel worlds in batches of ``n_worlds`` (default: all episodes, at
    most :data:`MAX_WORLDS` for the backend); batch k is reset with seed ``seed + k`` and the
    policy is reset with the same seed, so the result is a function of the arguments.

    Returns:
        A dict with ``energy_j`` (all UAVs, mean over episodes) [J], ``energy_std_j``,
        ``bound_j`` (lower bound for the same setting, all UAVs) [J], ``ratio``,
        ``kinematic_energy_j`` (eq. 5 applied to the distances actually commanded) [J],
        ``episodes``, ``out_of_area`` (count over all episodes), ``slots_flown`` (mean per
        UAV), ``ratio_per_slot`` (energy per UAV-slot flown over the best slot energy, which
        departures cannot flatter), energy terms, monitoring metrics when a monitor is given, and ``settings``.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r} must be an integer >= 1")
    batch = n_worlds or min(episodes, MAX_WORLDS.get(backend, 8))
    tally = _Tally()
    bar = tqdm(
        total=episodes * config.scenario.n_slots,
        desc=f"eval {policy.name}",
        unit="slot",
        disable=not show_progress(progress),
    )
    env = None
    remaining = episodes
    for batch_index in range((episodes + batch - 1) // batch):
        worlds = min(batch, remaining)
        remaining -= worlds
        if env is None or env.n_worlds != worlds:
            if env is not None:
                env.close()
            env = BatchedMAUPEnv(config, worlds, backend, backend_kwargs, monitor)
        _run_batch(env, policy, config, seed + batch_index, tally, bar)
    bar.close()
    if env is not None:
        env.close()
    bound = env.lower_bound_j() if env is not None else float("nan")
    result = _summarise(tally, policy, config, backend, episodes, seed, bound)
    if backend == "mujoco":
        result.update(_physics_bound_entries(config, backend_kwargs, result["energy_j"]))
    check_result(result, "evaluation result")  # no NaN / inf leaves an evaluation
    return result


def _run_batch(
    env: BatchedMAUPEnv, policy: Policy, config: MAUPConfig, seed: int, tally: _Tally, bar: Any
) -> None:
    """Run one batch of episodes (one per world) from ``seed`` to its end."""
    scenario = config.scenario
    observations, _ = env.reset(seed=seed)
    policy.reset(seed)
    energy = np.zeros(env.n_worlds)
    predicted = np.zeros(env.n_worlds)
    while not env.done:
        observations, _, _, _, _, info = env.step(policy(observations, env))
        active = info["was_active"]
        energy += info["energy_j"].sum(axis=1)
        flight, hover = slot_energy_j(
            info["distance_m"], scenario.speed_mps, scenario.slot_s, config.power
        )
        predicted += np.where(active, flight + hover, 0.0).sum(axis=1)
        _add_slot(tally, info, active)
        bar.update(env.n_worlds)
    tally.energies.append(energy)
    tally.kinematic.append(predicted)


def _add_slot(tally: _Tally, info: dict[str, Any], active: np.ndarray) -> None:
    """Add one slot's departures, flown UAV-slots, energy terms and metrics to the tally."""
    tally.out_of_area += int(info["out_of_area"].sum())
    tally.slots_flown += float(active.sum())
    for key, value in info.items():
        if key.startswith("energy_") and key != "energy_j" and key.endswith("_j"):
            tally.totals[key] = tally.totals.get(key, 0.0) + float(np.sum(value))
    _add_flight_quality(tally.quality, info, active)
    for key in ("vehicles_seen", "road_coverage"):
        if key in info:
            tally.monitor_sums[key] = tally.monitor_sums.get(key, 0.0) + float(np.mean(info[key]))
    tally.monitor_count += 1


def _summarise(
    tally: _Tally,
    policy: Policy,
    config: MAUPConfig,
    backend: str,
    episodes: int,
    seed: int,
    bound: float,
) -> dict[str, Any]:
    """The result of :func:`evaluate` without the physics bound."""
    scenario = config.scenario
    all_energy = np.concatenate(tally.energies)
    result: dict[str, Any] = {
        "policy": policy.name,
        "backend": backend,
        "energy_j": float(all_energy.mean()),
        "energy_std_j": float(all_energy.std()),
        "bound_j": float(bound),
        "ratio": float(all_energy.mean() / bound),
        "kinematic_energy_j": float(np.concatenate(tally.kinematic).mean()),
        "episodes": episodes,
        "out_of_area": tally.out_of_area,
        "slots_flown": tally.slots_flown / (episodes * scenario.n_uavs),
        # Energy per UAV-slot actually flown over the best slot energy: unlike ``ratio`` it
        # does not drop when UAVs leave the area early (and stop spending energy).
        "ratio_per_slot": float(
            all_energy.sum()
            / max(tally.slots_flown, 1.0)
            / (bound / (scenario.n_uavs * scenario.n_slots))
        ),
        "energy_terms_j": {k: v / episodes for k, v in sorted(tally.totals.items())},
        "per_episode_energy_j": [float(e) for e in all_energy],
        "seed": seed,
        "settings": {
            "scenario": asdict(scenario),
            "power_set": config.power.name,
            "power": asdict(config.power),
            "comm": asdict(config.comm),
        },
    }
    for key, value in tally.monitor_sums.items():
        result[key] = value / max(tally.monitor_count, 1)
    result.update(_flight_quality_summary(tally.quality, tally.totals, episodes))
    return result


def _physics_bound_entries(
    config: MAUPConfig, backend_kwargs: dict[str, Any] | None, energy_j: float
) -> dict[str, float]:
    """``physics_bound_j`` [J], the physics lower bound of the same setting, and the mean
    episode energy ``energy_j`` [J] over it (``physics_ratio``)."""
    kwargs = backend_kwargs or {}
    physics_bound = physics_bound_j(
        config,
        kwargs.get("rotor_model") or DEFAULT_ROTOR_MODEL,
        kwargs.get("waypoint_mode", "stop"),
    )
    return {"physics_bound_j": physics_bound, "physics_ratio": float(energy_j / physics_bound)}


def _add_flight_quality(quality: dict[str, float], info: dict, active: np.ndarray) -> None:
    """Accumulate the physics backend's waypoint-following diagnostics of one slot."""
    if "waypoint_reached" not in info:
        return
    flown = float(active.sum())
    quality["slots"] = quality.get("slots", 0.0) + flown
    quality["reached"] = quality.get("reached", 0.0) + float(info["waypoint_reached"][active].sum())
    for key in ("max_tracking_error_m", "reference_speed_jump_mps"):
        if np.any(active):
            quality[key] = max(quality.get(key, 0.0), float(info[key][active].max()))


def _flight_quality_summary(
    quality: dict[str, float], totals: dict[str, float], episodes: int
) -> dict[str, Any]:
    """Physics-backend summary keys: waypoint following and shaft / electrical energy."""
    if not quality:
        return {}
    summary: dict[str, Any] = {
        "waypoint_reached_fraction": quality["reached"] / max(quality["slots"], 1.0),
        "max_tracking_error_m": quality.get("max_tracking_error_m", 0.0),
        "reference_speed_jump_mps": quality.get("reference_speed_jump_mps", 0.0),
    }
    if "energy_shaft_j" in totals:
        summary["shaft_energy_j"] = totals["energy_shaft_j"] / episodes
    if totals.get("energy_electrical_j", 0.0) > 0.0:
        summary["electrical_energy_j"] = totals["energy_electrical_j"] / episodes
    return summary


def traffic_monitor(scenario: ScenarioParams, seed: int) -> Monitor:
    """Footprint monitoring of the seeded highway traffic with the quadrotor's downward
    camera (fovy read from ``assets/quadrotor.xml``), for ``vehicles_seen`` and
    ``road_coverage`` in the step info and the evaluation summary."""
    import mujoco

    # deferred: imports mujoco
    from maup_mj.monitoring import TrafficMonitor
    from maup_mj.traffic import TrafficModel
    from maup_mj.vehicle import CAMERA_NAME, QUADROTOR_XML

    model = mujoco.MjModel.from_xml_path(str(QUADROTOR_XML))
    traffic = TrafficModel.from_seed(scenario, seed)
    return TrafficMonitor.from_camera(scenario, traffic, model, CAMERA_NAME)
