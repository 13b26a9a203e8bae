"""The video's heads-up display, drawn with OpenCV into the camera tiles in place.

The overview tile shows the slot, the simulated time and the total energy, the area outline,
every UAV's camera footprint and a marker per UAV; each downward tile shows its UAV's power
[W], cumulative energy [kJ], speed [m/s] and vehicles in view; any other tile its camera name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from maup_mj.camera_grid import UAV_COLOURS_RGB
from maup_mj.monitoring import TrafficMonitor
from maup_mj.params import ScenarioParams
from maup_mj.rendering import project_to_pixels
from maup_mj.scene import OVERVIEW_CAMERA


def _font_scale(tile_height: int) -> float:
    return max(0.3, tile_height / 600.0)


def draw_text_lines(
    image: np.ndarray,
    lines: Sequence[str],
    origin: tuple[int, int],
    scale: float,
    colour: tuple[int, int, int] = (255, 255, 255),
) -> None:
    """Draw ``lines`` on a dark translucent box at ``origin`` (top-left, px), in place."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    thickness = 1
    sizes = [cv2.getTextSize(line, font, scale, thickness)[0] for line in lines]
    line_height = max(h for _, h in sizes) + int(8 * scale) + 2
    width = max(w for w, _ in sizes) + 8
    x, y = origin
    box_height = line_height * len(lines) + 4
    x1, y1 = min(x + width, image.shape[1]), min(y + box_height, image.shape[0])
    region = image[y:y1, x:x1]
    region[...] = (region * 0.45).astype(np.uint8)
    for k, line in enumerate(lines):
        baseline = y + line_height * (k + 1) - int(4 * scale)
        cv2.putText(image, line, (x + 4, baseline), font, scale, colour, thickness, cv2.LINE_AA)


@dataclass
class Telemetry:
    """HUD values of one frame, per UAV (M,) arrays.

    Attributes:
        slot: Slots completed [-] (the HUD shows the slot in progress, slot + 1).
        time_s: Simulated time [s].
        power_w: Propulsion power [W].
        energy_j: Energy used since the episode start [J].
        speed_mps: Ground-relative speed [m/s].
        vehicles_seen: Vehicles in the downward camera's footprint [-].
        active: Whether the UAV's episode is still running.
    """

    slot: int
    time_s: float
    power_w: np.ndarray
    energy_j: np.ndarray
    speed_mps: np.ndarray
    vehicles_seen: np.ndarray
    active: np.ndarray


def draw_overview_overlay(
    tile: np.ndarray,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: str,
    uav_positions_m: np.ndarray,
    footprints_m: np.ndarray,
    side_m: float,
) -> None:
    """Draw the area outline, camera footprints and UAV markers into an overview tile."""
    height, width = tile.shape[:2]
    corners = np.array([[0, 0, 0], [side_m, 0, 0], [side_m, side_m, 0], [0, side_m, 0]], float)
    pixels, _ = project_to_pixels(model, data, camera, corners, width, height)
    cv2.polylines(tile, [pixels.round().astype(np.int32)], True, (255, 150, 40), 1, cv2.LINE_AA)
    for j, (position, box) in enumerate(zip(uav_positions_m, footprints_m, strict=True)):
        colour = UAV_COLOURS_RGB[j % len(UAV_COLOURS_RGB)]
        x0, y0, x1, y1 = box
        rectangle = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])
        pixels, _ = project_to_pixels(model, data, camera, rectangle, width, height)
        cv2.polylines(tile, [pixels.round().astype(np.int32)], True, colour, 1, cv2.LINE_AA)
        centre, in_front = project_to_pixels(model, data, camera, position[None], width, height)
        if in_front[0]:
            u, v = centre[0].round().astype(int)
            cv2.circle(tile, (u, v), max(3, height // 60), colour, -1, cv2.LINE_AA)
            cv2.putText(
                tile, f"{j}", (u + 5, v - 5), cv2.FONT_HERSHEY_SIMPLEX,
                _font_scale(height), colour, 1, cv2.LINE_AA,
            )  # fmt: skip


def annotate_tiles(
    tiles: list[np.ndarray],
    cameras: Sequence[str],
    down: Sequence[str],
    telemetry: Telemetry,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    monitor: TrafficMonitor,
    positions: np.ndarray,
    scenario: ScenarioParams,
) -> None:
    """Draw the HUD into the tiles (one per camera of ``cameras``), in place.

    Args:
        down: The downward cameras, in UAV order.
        positions: (M, 3) UAV positions [m] at the frame's instant.
    """
    for camera, tile in zip(cameras, tiles, strict=True):
        scale = _font_scale(tile.shape[0])
        if camera == OVERVIEW_CAMERA:
            footprints = monitor.footprints_m(positions[None])[0]
            draw_overview_overlay(
                tile, model, data, camera, positions, footprints, scenario.area_side_m
            )
            lines = [
                f"slot {min(telemetry.slot + 1, scenario.n_slots)}/{scenario.n_slots}"
                f"  t = {telemetry.time_s:6.1f} s",
                f"total {telemetry.energy_j.sum() / 1e3:8.2f} kJ",
            ]
            draw_text_lines(tile, lines, (4, 4), scale)
        elif camera in down:
            j = list(down).index(camera)
            state = "" if telemetry.active[j] else "  (ended)"
            lines = [
                f"UAV {j}{state}",
                f"P {telemetry.power_w[j]:6.1f} W   E {telemetry.energy_j[j] / 1e3:7.2f} kJ",
                f"v {telemetry.speed_mps[j]:5.1f} m/s  cars {int(telemetry.vehicles_seen[j])}",
            ]
            colour = UAV_COLOURS_RGB[j % len(UAV_COLOURS_RGB)]
            draw_text_lines(tile, lines, (4, 4), scale, colour)
        else:
            draw_text_lines(tile, [camera], (4, 4), scale)
