"""Headless evaluation videos: one episode on the MuJoCo backend, rendered as a camera grid.

:func:`render_episode` builds the highway arena with seeded traffic, runs one episode of a
policy on :class:`maup_mj.task.BatchedMAUPEnv` (one world, MuJoCo backend) and, through the
backend's frame observer, grabs ``fps / speedup`` frames per simulated second. Each frame
is a grid of camera tiles -- the ``overview`` camera, every UAV's downward camera and (if
a tile is free) the ``chase`` camera -- with a HUD drawn by OpenCV: slot and simulated
time; per UAV its power [W], cumulative energy [kJ], speed [m/s] and vehicles in view;
UAV markers and camera footprints projected into the overview. Frames stream into an H.264
MP4 (yuv420p, through imageio-ffmpeg) beside which a JSON summary is written; optionally
every frame is also saved as a PNG.

Every input is checked before the episode starts: sizes, frame rates, the output paths, the
policy (a missing checkpoint fails at once), the GL backend and the camera names.

Modules: :mod:`~maup_mj.video.settings` (what the video looks like, input checks),
:mod:`~maup_mj.video.hud` (the HUD), :mod:`~maup_mj.video.sink` (the MP4 / PNG writer),
:mod:`~maup_mj.video.frames` (drawing frames, optionally in a background thread),
:mod:`~maup_mj.video.episode` (the episode and its summary), :mod:`~maup_mj.video.command`
(``maup-mj render``).
"""

from maup_mj.video.command import add_render_command
from maup_mj.video.episode import down_cameras, live_power_w, render_episode, road_start_xy_m
from maup_mj.video.hud import Telemetry, draw_overview_overlay, draw_text_lines
from maup_mj.video.settings import (
    MAX_FPS,
    MAX_TILE_PX,
    MIN_TILE_PX,
    START_MODES,
    X264_PRESETS,
    VideoSettings,
    check_writable_file,
    check_writable_folder,
    parse_size,
    snap_frame_period_s,
)
from maup_mj.video.sink import VideoSink

__all__ = [
    "MAX_FPS",
    "MAX_TILE_PX",
    "MIN_TILE_PX",
    "START_MODES",
    "X264_PRESETS",
    "Telemetry",
    "VideoSettings",
    "VideoSink",
    "add_render_command",
    "check_writable_file",
    "check_writable_folder",
    "down_cameras",
    "draw_overview_overlay",
    "draw_text_lines",
    "live_power_w",
    "parse_size",
    "render_episode",
    "road_start_xy_m",
    "snap_frame_period_s",
]
