"""``render()`` of the environment views (``render_mode="rgb_array"``), on either backend.

Imported on the first ``render()`` call only, so building an environment loads neither
OpenGL nor matplotlib.

* MuJoCo backend (:class:`MujocoFrameRenderer`): the camera grid of ``maup-mj render``
  (:mod:`maup_mj.video`): the ``overview`` camera, each UAV's downward camera and, where the
  grid has a free tile, the ``chase`` camera following the first UAV still flying. No HUD.
  When the backend's model has no ``overview`` camera (the default: drones above a bare
  ground plane), a render-only copy of world 0 is composed once inside the highway arena
  (:func:`maup_mj.scene.build_highway_arena`, seeded traffic), and every frame copies the
  drones' poses into it; the physics model is never changed. When the backend was given an
  arena with an ``overview`` camera, its own world 0 is drawn.
* Kinematic backend (:class:`KinematicFrameRenderer`): a top-down plot of world 0 drawn
  with matplotlib's Agg canvas (no pyplot, no global backend change): the area, the base
  station, each UAV's camera footprint and position (a cross once it has left).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from maup_mj.task import BatchedMAUPEnv

DEFAULT_TILE_SIZE = (320, 240)
"""(width, height) of one MuJoCo camera tile [px] (the video's default)."""
KINEMATIC_FRAME_PX = 480
"""Side of the square kinematic frame [px]."""
TRAFFIC_SEED = 0
"""Seed of the traffic drawn in the render-only arena."""
FOOTPRINT_FOVY_DEG = 40.0
"""Vertical field of view of the kinematic plot's footprints [deg] (the MJCF cameras' value)."""


class FrameRenderer:
    """Interface of the renderers: :meth:`render` one frame, :meth:`close`."""

    def render(self) -> np.ndarray:
        """The current frame of world 0, (H, W, 3) uint8 RGB."""
        raise NotImplementedError

    def close(self) -> None:
        """Release GL or figure resources."""


def make_frame_renderer(world: BatchedMAUPEnv) -> FrameRenderer:
    """The renderer of ``world``'s backend (see the module docstring)."""
    if world.backend_name == "mujoco":
        return MujocoFrameRenderer(world)
    return KinematicFrameRenderer(world)


class RendersWorld:
    """``render()`` and ``close()`` of an environment view over one task world.

    Mixed into the PettingZoo and Gymnasium views (listed before their base class, whose
    ``render`` it replaces). The view sets ``world`` and ``render_mode``; the renderer is
    built on the first ``render()``.
    """

    world: BatchedMAUPEnv
    render_mode: str | None
    _renderer: FrameRenderer | None = None

    def __getstate__(self) -> dict[str, Any]:
        # Pickling and deep copies (SuperSuit's concat_vec_envs_v1) leave the renderer out:
        # its GL context or figure is rebuilt by the next render().
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    def render(self) -> np.ndarray | None:
        """The current frame, (H, W, 3) uint8, or None when ``render_mode`` is None."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = make_frame_renderer(self.world)
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer, if any, and the world's backend."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.world.close()


class MujocoFrameRenderer(FrameRenderer):
    """The video's camera grid of world 0 (see the module docstring).

    Args:
        world: The task on the MuJoCo backend.
        tile_size: (width, height) of one camera tile [px].
    """

    def __init__(
        self, world: BatchedMAUPEnv, tile_size: tuple[int, int] = DEFAULT_TILE_SIZE
    ) -> None:
        import mujoco

        # deferred: imports mujoco, dm_control
        from maup_mj.camera_grid import GridLayout, resolve_cameras
        from maup_mj.rendering import OffscreenRenderer, camera_names
        from maup_mj.scene import OVERVIEW_CAMERA
        from maup_mj.swarm_model import build_swarm
        from maup_mj.vehicle import CAMERA_NAME

        self.world = world
        backend = world.backend
        source = backend.swarm
        self.traffic: Any = None
        if OVERVIEW_CAMERA in camera_names(backend.model):
            self.model, self.data, prefixes = backend.model, backend.data, source.prefixes[0]
            self._target_qpos = None
        else:
            from maup_mj.scene import build_highway_arena
            from maup_mj.traffic import DEFAULT_N_VEHICLES, TrafficModel

            scenario = world.config.scenario
            self.traffic = TrafficModel.from_seed(
                scenario, TRAFFIC_SEED, n_vehicles=DEFAULT_N_VEHICLES
            )
            swarm = build_swarm(
                1,
                world.n_uavs,
                world.config.power,
                arena=build_highway_arena(scenario, self.traffic),
                camera_fovy_deg=source.camera_fovy_deg,
            )
            self.model, self.data, prefixes = (
                swarm.model,
                mujoco.MjData(swarm.model),
                swarm.prefixes[0],
            )
            self._target_qpos = np.asarray(swarm.qpos_index[0]).reshape(-1)
        down = [prefix + CAMERA_NAME for prefix in prefixes]
        self.cameras = resolve_cameras(None, self.model, down)
        self.layout = GridLayout.for_cameras(self.cameras, tile_size)
        self.renderer = OffscreenRenderer(self.model, *tile_size)

    def render(self) -> np.ndarray:
        import mujoco

        from maup_mj.scene import CHASE_CAMERA, point_chase_camera

        if self._target_qpos is not None:
            backend = self.world.backend
            world_0 = np.concatenate(
                [backend.positions_m()[0], backend.orientations_wxyz()[0]], axis=-1
            )
            self.data.qpos[self._target_qpos] = world_0.reshape(-1)
            mujoco.mj_kinematics(self.model, self.data)
        if self.traffic is not None:
            self.traffic.apply(self.model, self.data, self.world.time_s)
        if CHASE_CAMERA in self.cameras:
            active = self.world.active[0]
            followed = int(np.argmax(active)) if active.any() else 0
            point_chase_camera(self.model, self.data, self.world.positions_m[0, followed])
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        tiles = self.renderer.render_cameras(self.data, self.cameras)
        return self.layout.compose(tiles)

    def close(self) -> None:
        self.renderer.close()


class KinematicFrameRenderer(FrameRenderer):
    """Top-down matplotlib plot of world 0 (see the module docstring).

    Args:
        world: The task (any backend).
        size_px: Side of the square frame [px].
    """

    def __init__(self, world: BatchedMAUPEnv, size_px: int = KINEMATIC_FRAME_PX) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.world = world
        # Not maup_mj.reporting.new_figure: a frame needs an exact pixel size (fixed dpi, no
        # layout engine, axes placed by hand) read back from the canvas, not a saved figure.
        dpi = 100
        self.figure = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self.axes = self.figure.add_axes((0.15, 0.11, 0.8, 0.8))

    def render(self) -> np.ndarray:
        from matplotlib.patches import Rectangle

        from maup_mj.camera_grid import UAV_COLOURS_RGB
        from maup_mj.monitoring import footprint_half_extents_m

        world, axes = self.world, self.axes
        scenario = world.config.scenario
        side = scenario.area_side_m
        axes.clear()
        axes.add_patch(Rectangle((0.0, 0.0), side, side, fill=False, edgecolor="tab:orange"))
        station = scenario.base_station
        axes.plot([station[0]], [station[1]], marker="^", color="black", markersize=8)
        # Image width along world y at yaw 0 (maup_mj.monitoring.DEFAULT_WIDTH_AXIS).
        aspect = DEFAULT_TILE_SIZE[0] / DEFAULT_TILE_SIZE[1]
        half_y, half_x = footprint_half_extents_m(scenario.altitude_m, FOOTPRINT_FOVY_DEG, aspect)
        half_x, half_y = float(half_x), float(half_y)
        positions = world.positions_m[0]
        active = world.active[0]
        for j, (x, y, _z) in enumerate(positions):
            colour = np.asarray(UAV_COLOURS_RGB[j % len(UAV_COLOURS_RGB)]) / 255.0
            axes.add_patch(
                Rectangle((x - half_x, y - half_y), 2 * half_x, 2 * half_y, color=colour, alpha=0.2)
            )
            axes.plot([x], [y], marker="o" if active[j] else "x", color=colour, markersize=8)
        margin = 0.1 * side
        axes.set_xlim(-margin, side + margin)
        axes.set_ylim(-margin, side + margin)
        axes.set_aspect("equal")
        axes.set_xlabel("x [m]")
        axes.set_ylabel("y [m]")
        axes.set_title(f"slot {world.slot} / {scenario.n_slots}")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.figure.clear()
