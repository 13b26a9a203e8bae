"""Drawing the video's frames from physics snapshots, in the caller's thread or in a
background thread while the physics runs on."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from maup_mj.camera_grid import GridLayout
from maup_mj.monitoring import TrafficMonitor
from maup_mj.params import ScenarioParams
from maup_mj.rendering import OffscreenRenderer
from maup_mj.scene import point_chase_camera
from maup_mj.traffic import TrafficModel
from maup_mj.video.hud import Telemetry, annotate_tiles
from maup_mj.video.sink import VideoSink


@dataclass
class FrameJob:
    """Everything a frame needs, copied out of the physics data at one instant."""

    qpos: np.ndarray
    positions_m: np.ndarray
    telemetry: Telemetry


class FrameWorker:
    """Draws frames from snapshots: its own MjData, renderer, HUD and encoder.

    With ``threaded=True`` the frames are drawn in a background thread (MuJoCo releases the
    GIL while rendering), so the physics of the next frame period runs meanwhile; the GL
    context is created, used and freed in that thread only. A bounded queue keeps at most
    ``MAX_QUEUED_FRAMES`` snapshots waiting.
    """

    MAX_QUEUED_FRAMES = 8

    def __init__(
        self,
        model: mujoco.MjModel,
        traffic: TrafficModel,
        monitor: TrafficMonitor,
        layout: GridLayout,
        down: Sequence[str],
        scenario: ScenarioParams,
        sink: VideoSink,
        bar: Any,
        *,
        threaded: bool,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.traffic = traffic
        self.monitor = monitor
        self.layout = layout
        self.down = list(down)
        self.scenario = scenario
        self.sink = sink
        self.bar = bar
        self.renderer = OffscreenRenderer(model, *layout.tile_size)
        self.render_s = 0.0
        self.hud_s = 0.0
        self.encode_s = 0.0
        self._error: BaseException | None = None
        self._queue: queue.Queue[FrameJob | None] | None = None
        self._thread: threading.Thread | None = None
        if threaded:
            self._queue = queue.Queue(maxsize=self.MAX_QUEUED_FRAMES)
            self._thread = threading.Thread(target=self._run, name="maup-video", daemon=True)
            self._thread.start()

    def submit(self, job: FrameJob) -> None:
        """Draw ``job`` now, or queue it for the drawing thread."""
        if self._queue is None:
            self.draw(job)
            return
        while True:
            self._raise_worker_error()
            try:
                self._queue.put(job, timeout=0.5)
                return
            except queue.Full:
                continue

    def finish(self) -> None:
        """Draw every queued frame, stop the thread and free the renderer."""
        if self._thread is not None:
            while self._thread.is_alive():
                try:
                    self._queue.put(None, timeout=0.5)
                    break
                except queue.Full:
                    continue
            self._thread.join()
            self._thread = None
        else:
            self.renderer.close()
        self._raise_worker_error()

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise RuntimeError(f"drawing a video frame failed: {error}") from error

    def _run(self) -> None:
        try:
            while (job := self._queue.get()) is not None:
                self.draw(job)
        except BaseException as error:  # re-raised in the main thread by submit/finish
            self._error = error
            # Drain so the main thread never blocks on a full queue.
            while True:
                try:
                    self._queue.get_nowait()
                except queue.Empty:
                    break
        finally:
            self.renderer.close()

    def draw(self, job: FrameJob) -> None:
        """Render the cameras at the snapshot, draw the HUD and encode the frame."""
        model, data = self.model, self.data
        started = time.perf_counter()
        data.qpos[:] = job.qpos
        t_s = job.telemetry.time_s
        self.traffic.apply(model, data, t_s)
        active = job.telemetry.active
        followed = int(np.argmax(active)) if active.any() else 0
        point_chase_camera(model, data, job.positions_m[followed])
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        tiles = self.renderer.render_cameras(data, self.layout.cameras)
        rendered = time.perf_counter()
        annotate_tiles(tiles, self.layout.cameras, self.down, job.telemetry, model, data,
                       self.monitor, job.positions_m, self.scenario)  # fmt: skip
        frame = self.layout.compose(tiles)
        annotated = time.perf_counter()
        self.sink.write(frame)
        self.render_s += rendered - started
        self.hud_s += annotated - rendered
        self.encode_s += time.perf_counter() - annotated
        self.bar.update(1)
