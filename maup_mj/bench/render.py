"""``maup-mj bench render``: rendering and video throughput (printed figures, never asserted).

:func:`bench_render` measures, in the highway arena with seeded traffic:

1. frames per second of single cameras (``overview``, ``chase``, ``drone_0/down``) and of
   the whole camera grid at each tile size, with the default render settings
   (:data:`maup_mj.rendering.FAST`);
2. at the first size, the downward and overview cameras with shadows, with 4x multisampling
   and with everything on (:data:`maup_mj.rendering.QUALITY`), interleaved with the default
   so that machine load affects all alike (median of 3 rounds);
3. the wall time of a short evaluation video (:func:`maup_mj.video.render_episode`: random
   policy, boundary rule "hover", UAVs starting on the road, 10 frames per simulated second)
   and its extrapolation to 200 slots.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from maup_mj.camera_grid import resolve_cameras
from maup_mj.mujoco_backend import MujocoBackend
from maup_mj.params import MAUPConfig, ScenarioParams
from maup_mj.rendering import QUALITY, OffscreenRenderer, RenderSettings, select_gl_backend
from maup_mj.scene import CHASE_CAMERA, OVERVIEW_CAMERA, build_highway_arena, point_chase_camera
from maup_mj.traffic import TrafficModel
from maup_mj.video import VideoSettings, down_cameras, render_episode, road_start_xy_m

RENDER_VARIANTS: dict[str, RenderSettings] = {
    "default (FAST)": RenderSettings(),
    "shadows": RenderSettings(shadows=True),
    "4x multisampling": RenderSettings(multisamples=4),
    "QUALITY (all on)": QUALITY,
}
"""Render settings compared at the first tile size, by the name the table shows."""

VIDEO_KEYS = (
    "frames", "frame_size", "cameras", "slots", "wall_s", "render_wall_s", "hud_wall_s",
    "encode_wall_s", "render_fps_per_camera",
)  # fmt: skip
"""Entries of the video's summary that the benchmark reports."""


@dataclass(frozen=True)
class _Scene:
    """The arena posed for rendering: UAVs on the road, traffic at t = 0, chase camera aimed."""

    config: MAUPConfig
    backend: MujocoBackend
    grid: list[str]
    """The video's automatic camera grid."""
    singles: tuple[str, str, str]
    """Overview, chase and the first downward camera."""

    @property
    def model(self) -> mujoco.MjModel:
        return self.backend.model

    @property
    def data(self) -> mujoco.MjData:
        return self.backend.data


def bench_render(
    *,
    sizes: Sequence[tuple[int, int]] = ((320, 240), (640, 480)),
    frames: int = 60,
    video_slots: int = 20,
    n_uavs: int = 2,
    seed: int = 0,
    out_dir: Path | str | None = None,
    verbose: bool = True,
) -> dict[str, Any]:
    """Measure rendering and video throughput on this machine (see the module docstring).

    Args:
        sizes: (width, height) tile sizes of the camera figures [px].
        frames: Frames timed per single camera (half that for the grid, a third per round
            of the settings comparison).
        video_slots: Slots of the timed video [-].
        n_uavs: UAVs of the scene and the video [-].
        seed: Seed of the traffic, the start positions and the video's policy.
        out_dir: Folder to keep the video in (default: a temporary folder).
        verbose: Print the table (:func:`print_render`).

    Returns:
        ``{"gl_backend", "lp_num_threads", "camera_fps": {...}, "settings_fps": {...},
        "video": {...}}`` (fps in 1/s, times in s).
    """
    gl_backend = select_gl_backend()
    scene = _pose_scene(n_uavs, video_slots, seed)
    camera_fps = {f"{w}x{h}": _camera_fps(scene, w, h, frames) for w, h in sizes}
    width, height = sizes[0]
    settings_fps = _settings_fps(scene, width, height, frames)
    result = {
        "gl_backend": gl_backend,
        "lp_num_threads": os.environ.get("LP_NUM_THREADS"),
        "camera_fps": camera_fps,
        "settings_fps": {f"{width}x{height}": settings_fps},
        "video": _video_figures(scene.config, seed, out_dir),
    }
    if verbose:
        print_render(result)
    return result


def _pose_scene(n_uavs: int, video_slots: int, seed: int) -> _Scene:
    """The highway arena with seeded traffic and the UAVs spaced along the road."""
    scenario = ScenarioParams(n_uavs=n_uavs, n_slots=video_slots, boundary="hover")
    config = MAUPConfig(scenario=scenario)
    traffic = TrafficModel.from_seed(scenario, seed)
    backend = MujocoBackend(config, 1, arena=build_highway_arena(scenario, traffic))
    model, data = backend.model, backend.data
    backend.reset(road_start_xy_m(scenario, traffic.layout)[None])
    traffic.apply(model, data, 0.0)
    point_chase_camera(model, data, backend.positions_m()[0, 0])
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    down = down_cameras(model, n_uavs)
    grid = resolve_cameras(None, model, down)
    return _Scene(config, backend, grid, (OVERVIEW_CAMERA, CHASE_CAMERA, down[0]))


def _time_renders(
    renderer: OffscreenRenderer, data: mujoco.MjData, cameras: Sequence[str], frames: int
) -> float:
    """Frames per second of ``render_cameras(cameras)`` calls (after two warm-up calls)."""
    for _ in range(2):
        renderer.render_cameras(data, cameras)
    started = time.perf_counter()
    for _ in range(frames):
        renderer.render_cameras(data, cameras)
    return frames / (time.perf_counter() - started)


def _camera_fps(scene: _Scene, width: int, height: int, frames: int) -> dict[str, float]:
    """Frames per second of each single camera and of the whole grid at one tile size."""
    with OffscreenRenderer(scene.model, width, height) as renderer:
        row = {name: _time_renders(renderer, scene.data, [name], frames) for name in scene.singles}
        grid = f"grid ({len(scene.grid)} cameras)"
        row[grid] = _time_renders(renderer, scene.data, scene.grid, frames // 2)
    return row


def _settings_fps(scene: _Scene, width: int, height: int, frames: int) -> dict[str, dict]:
    """Median frames per second of the overview and downward cameras per render setting,
    the settings interleaved over 3 rounds."""
    renderers = {
        key: OffscreenRenderer(scene.model, width, height, settings=settings)
        for key, settings in RENDER_VARIANTS.items()
    }
    cameras = scene.singles[::2]
    samples: dict[str, dict[str, list[float]]] = {
        key: {camera: [] for camera in cameras} for key in RENDER_VARIANTS
    }
    for _ in range(3):
        for key, renderer in renderers.items():
            for name in cameras:
                samples[key][name].append(_time_renders(renderer, scene.data, [name], frames // 3))
    for renderer in renderers.values():
        renderer.close()
    return {
        key: {name: float(np.median(values)) for name, values in per_camera.items()}
        for key, per_camera in samples.items()
    }


def _video_figures(config: MAUPConfig, seed: int, out_dir: Path | str | None) -> dict[str, Any]:
    """Wall times of one evaluation video and its extrapolation to 200 slots [s]."""
    with tempfile.TemporaryDirectory() as scratch:
        target = Path(out_dir) if out_dir is not None else Path(scratch)
        summary = render_episode(
            "random",
            config,
            target / "bench.mp4",
            seed=seed,
            settings=VideoSettings(fps=30.0, speedup=3.0),
            progress=False,
            start="road",
        )
    per_slot_s = summary["wall_s"] / max(summary["slots"], 1)
    video = {key: summary[key] for key in VIDEO_KEYS}
    video["frames_per_wall_s"] = summary["frames"] / summary["wall_s"]
    video["extrapolated_200_slot_wall_s"] = per_slot_s * 200
    return video


def print_render(result: dict[str, Any]) -> None:
    """Print the figures of :func:`bench_render` as a table."""
    print(f"render benchmark (GL backend {result['gl_backend']})")
    print("frames per second, default settings:")
    for size, row in result["camera_fps"].items():
        cells = "  ".join(f"{name} {fps:7.1f}" for name, fps in row.items())
        print(f"  {size:>8}: {cells}")
    for size, table in result["settings_fps"].items():
        print(f"frames per second by render settings at {size} (median of 3, interleaved):")
        for key, row in table.items():
            cells = "  ".join(f"{name} {fps:7.1f}" for name, fps in row.items())
            print(f"  {key:>18}: {cells}")
    video = result["video"]
    print(
        f"video: {video['slots']} slots, {video['frames']} frames of "
        f"{video['frame_size'][0]}x{video['frame_size'][1]} ({len(video['cameras'])} cameras) "
        f"in {video['wall_s']:.1f} s = {video['frames_per_wall_s']:.1f} frames/s; drawing "
        f"thread: render {video['render_wall_s']:.1f} s, HUD {video['hud_wall_s']:.1f} s, "
        f"encode {video['encode_wall_s']:.1f} s; "
        f"200 slots extrapolated: {video['extrapolated_200_slot_wall_s']:.0f} s"
    )


def bench_render_target(seconds: float) -> dict[str, Any]:
    """``maup-mj bench render``: :func:`bench_render` with about 60 frames timed per camera
    per second of ``seconds`` (at least 30); the table is printed by :func:`print_render`."""
    return bench_render(frames=max(30, int(60 * seconds)), verbose=False)
