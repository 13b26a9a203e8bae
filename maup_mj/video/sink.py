"""The video file: H.264 MP4 frames written atomically, optionally every frame as PNG too."""

from __future__ import annotations

import contextlib
from pathlib import Path

import cv2
import numpy as np

from maup_mj.atomic import atomic_path, write_with


class VideoSink:
    """H.264 MP4 writer (imageio-ffmpeg, yuv420p) that can also save every frame as PNG.

    The video is encoded into a temporary file beside ``path`` and renamed onto it by
    :meth:`close` (:mod:`maup_mj.atomic`); :meth:`abort`, or leaving a ``with`` block by
    an exception, removes the temporary file, so a failed or interrupted render never
    replaces an existing video.
    """

    def __init__(
        self,
        path: Path,
        frame_size: tuple[int, int],
        fps: float,
        *,
        crf: int = 23,
        preset: str = "veryfast",
        frames_dir: Path | None = None,
    ) -> None:
        import imageio_ffmpeg

        width, height = frame_size
        if width % 2 or height % 2:
            raise ValueError(f"frame size {frame_size} must be even for yuv420p")
        self.path = Path(path)
        self.frame_size = frame_size
        self.frames_dir = frames_dir
        self.count = 0
        self._output = atomic_path(self.path)
        self._temporary = self._output.__enter__()
        self._writer = imageio_ffmpeg.write_frames(
            str(self._temporary),
            frame_size,
            fps=fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=2,
            ffmpeg_log_level="error",
            output_params=["-preset", preset, "-crf", str(crf), "-movflags", "+faststart"],
        )
        try:
            self._writer.send(None)
        except BaseException as error:
            self._output.__exit__(type(error), error, error.__traceback__)
            raise

    def write(self, frame: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 RGB frame."""
        self._writer.send(np.ascontiguousarray(frame))
        if self.frames_dir is not None:
            image = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
            write_with(
                self.frames_dir / f"frame_{self.count:06d}.png",
                lambda temporary: cv2.imwrite(str(temporary), image),
            )
        self.count += 1

    def close(self) -> None:
        """Finish the file (waits for ffmpeg) and rename it onto :attr:`path`."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except BaseException as error:
            self._output.__exit__(type(error), error, error.__traceback__)
            raise
        self._output.__exit__(None, None, None)

    def abort(self) -> None:
        """Stop ffmpeg and delete the unfinished file; :attr:`path` keeps its old content."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        error = RuntimeError("video aborted")
        try:
            writer.close()
        except BaseException:  # ffmpeg may already have failed; the file goes anyway
            pass
        finally:
            with contextlib.suppress(RuntimeError):
                self._output.__exit__(RuntimeError, error, None)

    def __enter__(self) -> VideoSink:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc_info: object) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()
