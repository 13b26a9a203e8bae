"""One MuJoCo evaluation episode rendered to a video: :func:`render_episode`.

The episode runs on :class:`maup_mj.task.BatchedMAUPEnv` (one world, MuJoCo backend) in the
highway arena with seeded traffic. The backend's frame observer (:class:`_EpisodeRecorder`)
snapshots the physics every frame period and hands the snapshot to the frame worker
(:mod:`maup_mj.video.frames`); the exact slot energies come from the step info. A JSON
summary is written beside the MP4.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from tqdm.auto import tqdm

from maup_mj.atomic import write_json
from maup_mj.camera_grid import GridLayout, resolve_cameras
from maup_mj.controllers.rotation import quaternion_to_matrix
from maup_mj.energy import slot_energy_j
from maup_mj.monitoring import TrafficMonitor
from maup_mj.params import MAUPConfig, ScenarioParams
from maup_mj.progress import show_progress
from maup_mj.registry import load_policy
from maup_mj.rendering import camera_names, select_gl_backend
from maup_mj.scene import build_highway_arena
from maup_mj.task import BatchedMAUPEnv
from maup_mj.traffic import HighwayLayout, TrafficModel
from maup_mj.vehicle import CAMERA_NAME
from maup_mj.video.frames import FrameJob, FrameWorker
from maup_mj.video.hud import Telemetry
from maup_mj.video.settings import (
    START_MODES,
    VideoSettings,
    check_writable_file,
    check_writable_folder,
    snap_frame_period_s,
)
from maup_mj.video.sink import VideoSink

if TYPE_CHECKING:
    from maup_mj.baselines import Policy


def road_start_xy_m(scenario: ScenarioParams, layout: HighwayLayout) -> np.ndarray:
    """(M, 2) start positions evenly spaced along the road centre line [m]."""
    m = scenario.n_uavs
    x = scenario.area_side_m * (np.arange(m) + 1.0) / (m + 1.0)
    return np.stack([x, np.full(m, layout.center_y_m(scenario.area_side_m))], axis=-1)


def down_cameras(model: mujoco.MjModel, n_uavs: int) -> list[str]:
    names = [f"drone_{j}/{CAMERA_NAME}" for j in range(n_uavs)]
    missing = [n for n in names if n not in camera_names(model)]
    if missing:
        raise ValueError(f"model lacks downward camera(s) {missing}; it has {camera_names(model)}")
    return names


def live_power_w(backend: Any) -> np.ndarray:
    """Power of every UAV of world 0 right now, (M,) [W]: what the backend integrates.

    With the bemt rotor the battery power of the latest rotor sample; with the momentum
    models the backend's rotor power model on the latest rotor-thrust and hub-velocity sensor
    readings, wind removed.
    """
    if getattr(backend, "bemt", False):
        return backend.electrical_power_w()[0]
    thrust = backend.rotor_thrusts_n()[0]  # (M, 4)
    hub = backend.rotor_inflow_mps()[0]  # (M, 4, 3), rotor (body) frame
    wind = np.asarray(getattr(backend, "wind_mps", np.zeros(3)), dtype=float)
    if np.any(wind != 0.0):
        rotation = quaternion_to_matrix(backend.orientations_wxyz()[0])  # body -> world
        hub = hub - np.einsum("mji,j->mi", rotation, wind)[:, None, :]
    terms = backend.power_model.evaluate(
        thrust, hub[..., 2], np.hypot(hub[..., 0], hub[..., 1]), check_inputs=False
    )
    return np.asarray(terms.shaft_w, dtype=float)


class _EpisodeRecorder:
    """The backend observer: snapshots the physics state and hands it to the frame worker."""

    def __init__(self, env: Any, monitor: TrafficMonitor, worker: FrameWorker) -> None:
        self.env = env
        self.backend = env.backend
        self.monitor = monitor
        self.worker = worker
        m = env.config.scenario.n_uavs
        self.slot = 0
        self.active = np.ones(m, dtype=bool)
        self.slot_energy_j = np.zeros(m)
        """Energy of the completed slots [J] (exact, from the step info)."""
        self.running_energy_j = np.zeros(m)
        """Live-power integral since the current slot started [J] (HUD only)."""
        self.last_time_s = 0.0
        self.kinematic_energy_j = np.zeros(m)
        """Eq. 5 energy of the distances commanded in the completed slots [J]."""
        self.energy_terms_j: dict[str, np.ndarray] = {}
        """Per-UAV totals of every ``energy_*_j`` term of the step info [J]."""
        self.distance_m = np.zeros(m)
        """Distances commanded in the completed slots, summed per UAV [m]."""
        self.active_slots = np.zeros(m)
        """Completed slots each UAV was active in [-]."""

    def end_slot(self, info: dict[str, np.ndarray]) -> None:
        """Take the exact slot energy from the step info."""
        scenario = self.env.config.scenario
        was_active = info["was_active"][0]
        self.slot_energy_j += np.where(was_active, info["energy_j"][0], 0.0)
        flight, hover = slot_energy_j(
            info["distance_m"][0], scenario.speed_mps, scenario.slot_s, self.env.config.power
        )
        self.kinematic_energy_j += np.where(was_active, flight + hover, 0.0)
        self.distance_m += np.where(was_active, info["distance_m"][0], 0.0)
        self.active_slots += was_active
        for key, value in info.items():
            if key.startswith("energy_") and key.endswith("_j") and key != "energy_j":
                total = self.energy_terms_j.setdefault(key, np.zeros_like(self.slot_energy_j))
                total += np.where(was_active, value[0], 0.0)
        self.running_energy_j[:] = 0.0
        self.active = self.env.active[0]
        self.slot += 1

    def __call__(self, t_s: float) -> None:
        positions = self.backend.positions_m()[0]
        power = np.where(self.active, live_power_w(self.backend), 0.0)
        self.running_energy_j += power * (t_s - self.last_time_s)
        self.last_time_s = t_s
        telemetry = Telemetry(
            slot=self.slot,
            time_s=t_s,
            power_w=power,
            energy_j=self.slot_energy_j + self.running_energy_j,
            speed_mps=np.linalg.norm(self.backend.velocities_mps()[0], axis=-1),
            vehicles_seen=self.monitor.vehicles_in_view(positions[None], t_s)[0],
            active=self.active.copy(),
        )
        job = FrameJob(
            qpos=self.backend.data.qpos.copy(), positions_m=positions, telemetry=telemetry
        )
        self.worker.submit(job)


@dataclass(frozen=True)
class _Request:
    """The checked inputs of one rendered episode."""

    policy: Policy
    traffic: TrafficModel
    config: MAUPConfig
    settings: VideoSettings
    out_path: Path
    summary_path: Path
    frames_path: Path | None
    seed: int
    progress: bool | None
    gl_backend: str
    start: str


@dataclass(frozen=True)
class _FramePlan:
    """Which cameras a video shows, how they are laid out and when frames are taken."""

    down: list[str]
    cameras: list[str]
    layout: GridLayout
    monitor: TrafficMonitor
    period_s: float
    """Simulated time between frames, a whole number of physics steps [s]."""
    n_frames: int


def render_episode(
    policy: str | Policy,
    config: MAUPConfig | None = None,
    out_path: Path | str = Path("videos/eval/eval.mp4"),
    *,
    seed: int = 0,
    settings: VideoSettings | None = None,
    frames_dir: Path | str | None = None,
    progress: bool | None = True,
    start: str = "random",
    backend_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run one MuJoCo episode of ``policy`` and write its video and JSON summary.

    Args:
        policy: A policy object or a name/checkpoint for :func:`maup_mj.registry.load_policy`.
        config: Problem definition (UAVs, slots, speed, ...); default ``MAUPConfig()``.
        out_path: MP4 file to write; the summary goes to the same path with ``.json``.
        seed: Seeds the start positions, the policy and the traffic.
        settings: Video settings; default :class:`VideoSettings()`.
        frames_dir: If given, every frame is also written there as ``frame_NNNNNN.png``.
        progress: Show a tqdm progress bar (None: when stderr is a terminal and CI is unset,
            :func:`maup_mj.progress.show_progress`).
        start: "random" (the task's seeded start positions) or "road" (UAVs evenly spaced
            along the road centre line, so the downward cameras see traffic from the start).
        backend_kwargs: Extra keyword arguments for the MuJoCo backend.

    Returns:
        The summary written to the JSON file (energies [J], metrics, timings [s]).

    Raises:
        ValueError: for bad settings, paths, policy names, checkpoints or camera names, all
            before the episode starts.
        maup_mj.rendering.GLBackendError: if no off-screen OpenGL backend works.
    """
    config = config or MAUPConfig()
    settings = settings or VideoSettings()
    scenario = config.scenario
    if start not in START_MODES:
        raise ValueError(f"start = {start!r}; expected one of {list(START_MODES)}")
    out_path = check_writable_file(Path(out_path), ".mp4")
    summary_path = out_path.with_suffix(".json")
    check_writable_file(summary_path, ".json")
    frames_path = check_writable_folder(Path(frames_dir)) if frames_dir is not None else None
    if isinstance(policy, str):
        policy = load_policy(policy, config)
    gl_backend = select_gl_backend()

    traffic = TrafficModel.from_seed(scenario, seed, n_vehicles=settings.n_vehicles)
    arena = build_highway_arena(scenario, traffic)
    kwargs = dict(backend_kwargs or {})
    kwargs["arena"] = arena
    env = BatchedMAUPEnv(config, n_worlds=1, backend="mujoco", backend_kwargs=kwargs)
    request = _Request(
        policy, traffic, config, settings, out_path, summary_path, frames_path, seed, progress,
        gl_backend, start,
    )  # fmt: skip
    try:
        return _run_episode(env, request)
    finally:
        env.close()


def _run_episode(env: Any, request: _Request) -> dict[str, Any]:
    """Fly and record the episode, then write and return its summary."""
    started = time.perf_counter()
    settings, scenario = request.settings, request.config.scenario
    model = env.backend.model
    plan = _plan_frames(model, scenario, request.traffic, settings)
    env.monitor = plan.monitor
    bar = tqdm(
        total=plan.n_frames,
        desc=f"render {request.policy.name}",
        unit="frame",
        disable=not show_progress(request.progress),
    )
    sink = VideoSink(
        request.out_path, plan.layout.frame_size, settings.fps, crf=settings.crf,
        preset=settings.preset, frames_dir=request.frames_path,
    )  # fmt: skip
    worker = FrameWorker(
        model, request.traffic, plan.monitor, plan.layout, plan.down, scenario, sink, bar,
        threaded=settings.threaded,
    )  # fmt: skip
    recorder = _EpisodeRecorder(env, plan.monitor, worker)
    metrics = _record(env, request, recorder, worker, sink, bar, plan.period_s)
    wall_s = time.perf_counter() - started
    summary = _summary(env, request, plan, recorder, worker, sink, metrics, wall_s)
    write_json(request.summary_path, summary)
    return summary


def _plan_frames(
    model: mujoco.MjModel, scenario: ScenarioParams, traffic: TrafficModel, settings: VideoSettings
) -> _FramePlan:
    """Cameras, grid and footprint monitor of the video, and its frame timing."""
    down = down_cameras(model, scenario.n_uavs)
    cameras = resolve_cameras(settings.cameras, model, down)
    layout = GridLayout.for_cameras(cameras, settings.tile_size)
    tile_w, tile_h = settings.tile_size
    monitor = TrafficMonitor.from_camera(scenario, traffic, model, down[0], tile_w / tile_h)
    period = snap_frame_period_s(settings.frame_period_s, float(model.opt.timestep))
    n_frames = math.floor(scenario.episode_s / period + 1e-9) + 1
    return _FramePlan(down, cameras, layout, monitor, period, n_frames)


def _record(
    env: Any,
    request: _Request,
    recorder: _EpisodeRecorder,
    worker: FrameWorker,
    sink: VideoSink,
    bar: Any,
    period_s: float,
) -> dict[str, list[np.ndarray]]:
    """Fly the episode with ``recorder`` observing; finish the video, or abort it on error.

    Returns:
        Per slot, world 0's ``vehicles_seen`` (M,) and ``road_coverage`` of the step info.
    """
    finished = False
    try:
        metrics = _fly(env, request, recorder, period_s)
        worker.finish()
        finished = True
    finally:
        try:
            worker.finish()
        finally:
            if finished:
                sink.close()
            else:
                sink.abort()
            bar.close()
    return metrics


def _fly(
    env: Any, request: _Request, recorder: _EpisodeRecorder, period_s: float
) -> dict[str, list[np.ndarray]]:
    """Reset the task and the policy with the seed and step the episode to its end."""
    scenario = request.config.scenario
    policy = request.policy
    metrics: dict[str, list[np.ndarray]] = {"vehicles_seen": [], "road_coverage": []}
    options = None
    if request.start == "road":
        options = {"start_xy_m": road_start_xy_m(scenario, request.traffic.layout)}
    observations, _ = env.reset(seed=request.seed, options=options)
    policy.reset(request.seed)
    recorder(0.0)
    while not env.done:
        observations, _, _, _, _, info = env.step(
            policy(observations, env), observer=recorder, observer_period_s=period_s
        )
        recorder.end_slot(info)
        for key in metrics:
            metrics[key].append(np.asarray(info[key][0], dtype=float))
    return metrics


def _summary(
    env: Any,
    request: _Request,
    plan: _FramePlan,
    recorder: _EpisodeRecorder,
    worker: FrameWorker,
    sink: VideoSink,
    metrics: dict[str, list[np.ndarray]],
    wall_s: float,
) -> dict[str, Any]:
    """The JSON summary: outputs, settings, energies [J], monitoring metrics, timings [s]."""
    settings, config = request.settings, request.config
    frame_work_s = worker.render_s + worker.hud_s + worker.encode_s
    energy_j = recorder.slot_energy_j
    bound_j = env.lower_bound_j()
    vehicles = np.stack(metrics["vehicles_seen"]) if metrics["vehicles_seen"] else np.zeros((0,))
    coverage = np.stack(metrics["road_coverage"]) if metrics["road_coverage"] else np.zeros((0,))
    frames_path, period = request.frames_path, plan.period_s
    return {
        "video": str(request.out_path),
        "frames_dir": str(frames_path) if frames_path is not None else None,
        "policy": request.policy.name,
        "backend": "mujoco",
        "rotor_model": env.backend.rotor_model,
        "waypoint_mode": env.backend.waypoint_mode,
        "gl_backend": request.gl_backend,
        "seed": request.seed,
        "start": request.start,
        "frames": sink.count,
        "frame_size": list(plan.layout.frame_size),
        "cameras": list(plan.cameras),
        "fps": settings.fps,
        "speedup": settings.speedup,
        "frame_period_s": period,
        "effective_speedup": period * settings.fps,
        "duration_s": sink.count / settings.fps,
        "slots": recorder.slot,
        "energy_j": float(energy_j.sum()),
        "energy_per_uav_j": [float(e) for e in energy_j],
        "kinematic_energy_j": float(recorder.kinematic_energy_j.sum()),
        "kinematic_energy_per_uav_j": [float(e) for e in recorder.kinematic_energy_j],
        "energy_terms_j": {k: float(v.sum()) for k, v in sorted(recorder.energy_terms_j.items())},
        "mean_distance_m": float(recorder.distance_m.sum() / max(recorder.active_slots.sum(), 1)),
        "bound_j": float(bound_j),
        "ratio": float(energy_j.sum() / bound_j),
        "vehicles_seen_mean": [float(v) for v in vehicles.mean(axis=0)] if vehicles.size else [],
        "road_coverage_mean": float(coverage.mean()) if coverage.size else 0.0,
        "n_vehicles": request.traffic.n_vehicles,
        "wall_s": wall_s,
        "simulation_wall_s": wall_s - frame_work_s if not settings.threaded else None,
        "threaded": settings.threaded,
        "render_wall_s": worker.render_s,
        "hud_wall_s": worker.hud_s,
        "encode_wall_s": worker.encode_s,
        "render_fps_per_camera": sink.count * len(plan.cameras) / max(worker.render_s, 1e-9),
        "settings": {
            "video": asdict(settings),
            "scenario": asdict(config.scenario),
            "power_set": config.power.name,
        },
    }
