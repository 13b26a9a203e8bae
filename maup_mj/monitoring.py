"""Traffic-monitoring metrics from the downward cameras' ground footprints.

Each UAV's downward camera is idealised as pointing straight down (nadir) with the image
axes aligned with world axes (the attitude controller holds yaw at 0). From altitude h,
vertical field of view fovy and aspect ratio a = width / height, it sees the ground
rectangle centred under the UAV with half extents

    half_height = h tan(fovy / 2),   half_width = a * half_height,

the image width lying along world ``width_axis`` ("y" for ``assets/quadrotor.xml``, whose
camera has image up = body +x) and the height along the other axis.

Metrics (per world b and UAV j, at simulated time t):

* ``vehicles_seen[b, j]`` -- vehicles whose centre lies in UAV j's footprint.
* ``road_coverage[b]`` -- fraction of the road's lane length inside the area that the
  union of all footprints covers: for each lane centre line (a line along x), the union of
  the x-intervals of the footprints that contain that line, clipped to ``[0, S]``, divided
  by S; averaged over lanes. 1.0 means every lane is seen along the whole area.
"""

from __future__ import annotations

import math
from typing import Literal

import mujoco
import numpy as np

from maup_mj.params import ScenarioParams
from maup_mj.traffic import HighwayLayout, TrafficModel

WidthAxis = Literal["x", "y"]
DEFAULT_WIDTH_AXIS: WidthAxis = "y"
"""World axis along the image width of ``assets/quadrotor.xml``'s ``down`` camera at yaw 0."""


def footprint_half_extents_m(
    altitude_m: np.ndarray, fovy_deg: float, aspect: float
) -> tuple[np.ndarray, np.ndarray]:
    """(half_width, half_height) of a nadir camera's ground footprint [m].

    Args:
        altitude_m: Camera height above the ground, any shape [m]; negative is treated as 0.
        fovy_deg: Vertical field of view [deg].
        aspect: Image width / height [-].
    """
    half_height = np.maximum(np.asarray(altitude_m, dtype=float), 0.0) * math.tan(
        math.radians(fovy_deg) / 2.0
    )
    return aspect * half_height, half_height


def union_length(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Length of the union of intervals ``[start, end]`` along the last axis.

    Empty intervals (``end <= start``) contribute nothing. Vectorised over leading axes.
    """
    start = np.asarray(start, dtype=float)
    end = np.maximum(np.asarray(end, dtype=float), start)
    order = np.argsort(start, axis=-1)
    start = np.take_along_axis(start, order, axis=-1)
    end = np.take_along_axis(end, order, axis=-1)
    reach = np.maximum.accumulate(end, axis=-1)
    previous_reach = np.concatenate(
        [np.full((*start.shape[:-1], 1), -np.inf), reach[..., :-1]], axis=-1
    )
    return np.sum(np.maximum(end - np.maximum(start, previous_reach), 0.0), axis=-1)


def camera_width_axis(model: mujoco.MjModel, camera_name: str) -> WidthAxis:
    """World axis ("x" or "y") along a body-fixed camera's image width at zero yaw.

    Raises:
        ValueError: if the camera is unknown or its image width is not horizontal along x
            or y in its body frame.
    """
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
    if index < 0:
        raise ValueError(f"unknown camera {camera_name!r}")
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, model.cam_quat[index])
    image_right = rotation.reshape(3, 3)[:, 0]  # first column: camera x in the body frame
    axis = int(np.argmax(np.abs(image_right)))
    if axis == 2 or abs(image_right[axis]) < 0.99:
        raise ValueError(
            f"camera {camera_name!r} image width {image_right.round(3)} is not along body x or y"
        )
    return "x" if axis == 0 else "y"


class TrafficMonitor:
    """Vehicles in view and road coverage from the downward-camera footprints.

    Args:
        scenario: Area side S [m] (the road's lanes are measured inside [0, S]).
        traffic: Vehicles to count; ``None`` counts none (coverage still works).
        fovy_deg: Vertical field of view of the downward camera [deg], in (0, 180).
        aspect: Image width / height of the downward camera [-], > 0.
        width_axis: World axis along the image width (see module docstring).
        layout: Road cross-section; default the traffic's, else :class:`HighwayLayout()`.

    Raises:
        ValueError: for a field of view, aspect ratio or axis outside its range.
    """

    def __init__(
        self,
        scenario: ScenarioParams,
        traffic: TrafficModel | None,
        fovy_deg: float,
        aspect: float,
        *,
        width_axis: WidthAxis = DEFAULT_WIDTH_AXIS,
        layout: HighwayLayout | None = None,
    ) -> None:
        if not (math.isfinite(fovy_deg) and 0.0 < fovy_deg < 180.0):
            raise ValueError(f"fovy_deg = {fovy_deg!r} must lie in (0, 180) deg")
        if not (math.isfinite(aspect) and aspect > 0.0):
            raise ValueError(f"aspect = {aspect!r} (width / height) must be > 0")
        if width_axis not in ("x", "y"):
            raise ValueError(f"width_axis = {width_axis!r}; expected 'x' or 'y'")
        self.scenario = scenario
        self.traffic = traffic
        self.fovy_deg = float(fovy_deg)
        self.aspect = float(aspect)
        self.width_axis = width_axis
        self.layout = layout or (traffic.layout if traffic is not None else HighwayLayout())
        side = scenario.area_side_m
        self._lane_y_m = self.layout.center_y_m(side) + self.layout.lane_offsets_m()

    @classmethod
    def from_camera(
        cls,
        scenario: ScenarioParams,
        traffic: TrafficModel | None,
        model: mujoco.MjModel,
        camera_name: str = "drone_0/nadir",
        aspect: float = 4.0 / 3.0,
    ) -> TrafficMonitor:
        """Monitor whose footprint is that of camera ``camera_name`` of a compiled model
        (its fovy and image-width axis), for images of ``aspect`` = width / height.

        Raises:
            ValueError: if the camera is unknown or not a nadir camera along x / y.
        """
        width_axis = camera_width_axis(model, camera_name)
        fovy = float(model.cam_fovy[model.camera(camera_name).id])
        return cls(scenario, traffic, fovy, aspect, width_axis=width_axis)

    def half_extents_m(self, positions_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(half_x, half_y) of each footprint along world x and y, each (B, M) [m]."""
        half_width, half_height = footprint_half_extents_m(
            positions_m[..., 2], self.fovy_deg, self.aspect
        )
        if self.width_axis == "x":
            return half_width, half_height
        return half_height, half_width

    def footprints_m(self, positions_m: np.ndarray) -> np.ndarray:
        """(B, M, 4) ground rectangles (x_min, y_min, x_max, y_max) [m]."""
        positions_m = np.asarray(positions_m, dtype=float)
        half_x, half_y = self.half_extents_m(positions_m)
        x, y = positions_m[..., 0], positions_m[..., 1]
        return np.stack([x - half_x, y - half_y, x + half_x, y + half_y], axis=-1)

    def vehicles_in_view(self, positions_m: np.ndarray, t_s: float) -> np.ndarray:
        """(B, M) number of vehicle centres inside each footprint at ``t_s`` [-]."""
        footprint = self.footprints_m(positions_m)
        if self.traffic is None or self.traffic.n_vehicles == 0:
            return np.zeros(footprint.shape[:-1])
        vehicles = self.traffic.positions(t_s)
        vx, vy = vehicles[:, 0], vehicles[:, 1]
        box = footprint[..., None, :]  # (B, M, 1, 4) against (K,)
        inside = (
            (vx >= box[..., 0]) & (vx <= box[..., 2]) & (vy >= box[..., 1]) & (vy <= box[..., 3])
        )
        return inside.sum(axis=-1).astype(float)

    def road_coverage(self, positions_m: np.ndarray) -> np.ndarray:
        """(B,) fraction of lane length inside the area covered by any footprint [-]."""
        footprint = self.footprints_m(positions_m)  # (B, M, 4)
        side = self.scenario.area_side_m
        lane_y = self._lane_y_m[None, :, None]  # (1, L, 1)
        box = footprint[:, None, :, :]  # (B, 1, M, 4)
        crosses = (box[..., 1] <= lane_y) & (lane_y <= box[..., 3])  # (B, L, M)
        start = np.broadcast_to(np.clip(box[..., 0], 0.0, side), crosses.shape)
        end = np.where(crosses, np.clip(box[..., 2], 0.0, side), start)
        covered = union_length(start, end)  # (B, L)
        return covered.mean(axis=-1) / side

    def measure(self, positions_m: np.ndarray, t_s: float) -> dict[str, np.ndarray]:
        """Metrics for UAV positions (B, M, 3) [m] at simulated time ``t_s`` [s].

        Returns:
            ``vehicles_seen`` (B, M) float and ``road_coverage`` (B,) float in [0, 1].

        Raises:
            ValueError: if ``positions_m`` is not shaped (B, M, 3).
        """
        positions_m = np.asarray(positions_m, dtype=float)
        if positions_m.ndim != 3 or positions_m.shape[-1] != 3:
            raise ValueError(f"positions_m must be shaped (B, M, 3) [m], got {positions_m.shape}")
        return {
            "vehicles_seen": self.vehicles_in_view(positions_m, t_s),
            "road_coverage": self.road_coverage(positions_m),
        }
