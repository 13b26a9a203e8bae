"""Off-screen rendering of named MuJoCo cameras to uint8 RGB frames.

The OpenGL backend is chosen once per process by :func:`select_gl_backend`: ``MUJOCO_GL``
is respected when set; otherwise EGL and then OSMesa are probed in a subprocess each (a
failing GL driver can abort a process, so the probe never runs in this one) and the first
that renders sets ``MUJOCO_GL`` and ``PYOPENGL_PLATFORM``. The renderer then imports that
backend's context class directly (``mujoco.egl``, ``mujoco.osmesa`` or ``mujoco.glfw``),
so it does not matter that ``import mujoco`` happened before the choice; only PyOpenGL,
whose platform is fixed when it is first imported, must not have been imported for
another platform (that case raises :class:`GLBackendError` saying so).

Cost on software OpenGL (Mesa llvmpipe on 2 shared cores, measured with
:func:`maup_mj.bench.render.bench_render` in the highway arena at 320x240): the default settings
render a downward camera at 210-420 frames/s; shadow maps (a depth pass per light and frame)
divide that by 6-12, 4x multisampling by 1.2-4. Both are off in the default :data:`FAST`
settings, as are haze and reflections (an extra pass
per reflective plane). Vertex work matters as much as pixels: the arena uses coarse
tessellation and coarse plane grids (see :mod:`maup_mj.scene`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

SUPPORTED_GL_BACKENDS = ("egl", "osmesa", "glfw", "glx")
"""Values of ``MUJOCO_GL`` this module can render with (glx uses the GLFW context)."""
AUTO_GL_ORDER = ("egl", "osmesa")
"""Backends tried, in order, when ``MUJOCO_GL`` is not set."""
MIN_SIZE_PX = 16
MAX_SIZE_PX = 8192
PROBE_TIMEOUT_S = 60.0

INSTALL_HINT = (
    "Install an off-screen OpenGL driver, e.g. `apt-get install libegl1 libgl1` "
    "(EGL; with Mesa, software rendering needs no GPU) or `apt-get install libosmesa6` "
    "(OSMesa), plus the `PyOpenGL` Python package; then set MUJOCO_GL=egl or "
    "MUJOCO_GL=osmesa."
)

_PROBE_SCRIPT = textwrap.dedent(
    """
    import sys
    import mujoco
    name = sys.argv[1]
    if name == "egl":
        from mujoco.egl import GLContext
    elif name == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom size='1'/><camera name='c' pos='0 0 5'/></worldbody></mujoco>"
    )
    context = GLContext(32, 32)
    context.make_current()
    mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, mjr)
    mjr.free()
    context.free()
    print("ok")
    """
)


class GLBackendError(RuntimeError):
    """No usable off-screen OpenGL backend (the message says what was tried and the fix)."""


_selected_backend: str | None = None


def _probe_backend(name: str) -> str | None:
    """Try rendering with backend ``name`` in a subprocess; ``None`` on success, else why not."""
    env = dict(os.environ, MUJOCO_GL=name)
    if name in ("egl", "osmesa"):
        env["PYOPENGL_PLATFORM"] = name
    else:
        env.pop("PYOPENGL_PLATFORM", None)
    try:
        result = subprocess.run(
            [sys.executable, "-c", _PROBE_SCRIPT, name],
            env=env,
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT_S,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return f"timed out after {PROBE_TIMEOUT_S:g} s"
    if result.returncode == 0 and result.stdout.strip().endswith("ok"):
        return None
    lines = (result.stderr or result.stdout).strip().splitlines()
    return lines[-1] if lines else f"exit status {result.returncode}"


def select_gl_backend() -> str:
    """Choose the OpenGL backend for this process (see module docstring) and return its name.

    Call it before anything imports PyOpenGL (``maup_mj.cli`` does for the render command).

    Raises:
        GLBackendError: if ``MUJOCO_GL`` names an unsupported backend, or it is unset and
            neither EGL nor OSMesa works.
    """
    global _selected_backend
    if _selected_backend is not None:
        return _selected_backend
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if requested:
        if requested not in SUPPORTED_GL_BACKENDS:
            raise GLBackendError(
                f"MUJOCO_GL={requested!r} is not an off-screen backend this renderer supports; "
                f"expected one of {list(SUPPORTED_GL_BACKENDS)}. {INSTALL_HINT}"
            )
        _selected_backend = requested
        return requested
    failures = []
    for name in AUTO_GL_ORDER:
        reason = _probe_backend(name)
        if reason is None:
            os.environ["MUJOCO_GL"] = name
            if "OpenGL" not in sys.modules:
                os.environ["PYOPENGL_PLATFORM"] = name
            _selected_backend = name
            return name
        failures.append(f"{name}: {reason}")
    raise GLBackendError(
        "no off-screen OpenGL backend works (MUJOCO_GL is unset; tried "
        + "; ".join(failures)
        + f"). {INSTALL_HINT}"
    )


def _new_context(context_class: Any, width: int, height: int) -> Any:
    """``context_class(width, height)``, with ``_context`` set before ``__init__`` runs, so
    that when it fails (OSMesa missing) MuJoCo's ``__del__`` of the half-built context does
    not print a second traceback after the one-line error."""
    context = context_class.__new__(context_class)
    context._context = None
    context.__init__(width, height)
    return context


def _context_class(backend: str) -> Any:
    """The MuJoCo GL context class of ``backend``, checking PyOpenGL's platform."""
    platform = {"egl": "egl", "osmesa": "osmesa"}.get(backend)
    current = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if platform is not None:
        if "OpenGL" in sys.modules and current != platform:
            raise GLBackendError(
                f"PyOpenGL was already imported for platform {current or 'default'!r} but "
                f"MUJOCO_GL={backend!r} needs PYOPENGL_PLATFORM={platform!r}. Set "
                f"MUJOCO_GL={backend} (and PYOPENGL_PLATFORM={platform}) before starting "
                "Python, or call maup_mj.rendering.select_gl_backend() before anything "
                "imports OpenGL."
            )
        os.environ.setdefault("PYOPENGL_PLATFORM", platform)
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.glfw import GLContext
    except Exception as error:  # ImportError, OSError or AttributeError from ctypes
        raise GLBackendError(
            f"cannot load the {backend!r} OpenGL backend ({error}). {INSTALL_HINT}"
        ) from error
    return GLContext


@dataclass(frozen=True)
class RenderSettings:
    """Render features; each costs time on software OpenGL (see module docstring).

    Attributes:
        shadows: Shadow mapping for lights that cast shadows.
        reflections: Planar reflections of reflective materials.
        skybox: Draw the skybox (else the clear colour shows where no geom is).
        haze: Horizon haze.
        multisamples: Off-screen multisample anti-aliasing samples (0 = off).
    """

    shadows: bool = False
    reflections: bool = False
    skybox: bool = True
    haze: bool = False
    multisamples: int = 0

    def __post_init__(self) -> None:
        if self.multisamples not in (0, 2, 4, 8, 16):
            raise ValueError(
                f"RenderSettings.multisamples = {self.multisamples!r}; expected 0, 2, 4, 8 or 16"
            )


FAST = RenderSettings()
"""Default: shadows, reflections, haze and multisampling off; the skybox stays on (it costs
about 10 % in the chase view, nothing in the downward views)."""
QUALITY = RenderSettings(shadows=True, reflections=True, skybox=True, haze=True, multisamples=4)
"""Everything on (8-18x slower than :data:`FAST` on llvmpipe, measured)."""


def validate_size(width: int, height: int) -> tuple[int, int]:
    """Check an image size in pixels; returns ``(width, height)``.

    Raises:
        ValueError: if a side is not an integer in [MIN_SIZE_PX, MAX_SIZE_PX].
    """
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, int | np.integer) or isinstance(value, bool):
            raise ValueError(f"image {name} = {value!r} must be an integer number of pixels")
        if not MIN_SIZE_PX <= value <= MAX_SIZE_PX:
            raise ValueError(
                f"image {name} = {value} px is outside [{MIN_SIZE_PX}, {MAX_SIZE_PX}] px"
            )
    return int(width), int(height)


def camera_names(model: mujoco.MjModel) -> list[str]:
    """Names of all cameras of ``model``, in id order."""
    return [model.camera(k).name for k in range(model.ncam)]


def camera_id(model: mujoco.MjModel, name: str) -> int:
    """Id of the camera ``name``.

    Raises:
        ValueError: naming the available cameras if there is none called ``name``.
    """
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if index < 0:
        raise ValueError(f"unknown camera {name!r}; the model has {camera_names(model)}")
    return index


class OffscreenRenderer:
    """Renders named cameras of one model to (H, W, 3) uint8 RGB arrays, off screen.

    The GL context is created on the first :meth:`render` call. The renderer enlarges the
    model's off-screen buffer (``model.vis.global_.offwidth/offheight``) when it is smaller
    than the image and sets ``model.vis.quality.offsamples``; both only affect rendering.
    Before rendering, the data's kinematics must be current (``mujoco.mj_kinematics`` and
    ``mujoco.mj_camlight`` after moving mocap bodies; ``mj_step`` leaves them current).

    Args:
        model: Compiled model.
        width: Image width [px].
        height: Image height [px].
        settings: Render features (default :data:`FAST`).
        max_geom: Capacity of the abstract scene; default the model's geoms plus 500.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 320,
        height: int = 240,
        *,
        settings: RenderSettings = FAST,
        max_geom: int | None = None,
    ) -> None:
        self.width, self.height = validate_size(width, height)
        self.model = model
        self.settings = settings
        self._max_geom = max_geom if max_geom is not None else model.ngeom + 500
        self._gl_context: Any = None
        self._mjr_context: mujoco.MjrContext | None = None
        self._scene: mujoco.MjvScene | None = None
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buffer = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self.backend: str | None = None

    # ----------------------------------------------------------------- lifecycle
    def _ensure_context(self) -> None:
        if self._mjr_context is not None:
            return
        self.backend = select_gl_backend()
        context_class = _context_class(self.backend)
        visual = self.model.vis
        visual.global_.offwidth = max(int(visual.global_.offwidth), self.width)
        visual.global_.offheight = max(int(visual.global_.offheight), self.height)
        visual.quality.offsamples = self.settings.multisamples
        try:
            self._gl_context = _new_context(
                context_class, visual.global_.offwidth, visual.global_.offheight
            )
            self._gl_context.make_current()
            self._mjr_context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except Exception as error:
            self.close()
            raise GLBackendError(
                f"creating an off-screen {self.backend!r} OpenGL context failed ({error}). "
                f"{INSTALL_HINT}"
            ) from error
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr_context)
        self._scene = mujoco.MjvScene(self.model, maxgeom=self._max_geom)
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.settings.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.settings.reflections
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = self.settings.skybox
        flags[mujoco.mjtRndFlag.mjRND_HAZE] = self.settings.haze

    def close(self) -> None:
        """Free the GL resources (the renderer can be used again; it re-creates them)."""
        if self._mjr_context is not None:
            if self._gl_context is not None:
                self._gl_context.make_current()
            self._mjr_context.free()
            self._mjr_context = None
        if self._gl_context is not None:
            self._gl_context.free()
            self._gl_context = None
        self._scene = None

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: GL libraries may already be gone
            pass

    # ----------------------------------------------------------------- rendering
    @property
    def camera_names(self) -> list[str]:
        """Cameras this renderer can draw."""
        return camera_names(self.model)

    def render(self, data: mujoco.MjData, camera: str) -> np.ndarray:
        """One frame (H, W, 3) uint8 RGB of camera ``camera``.

        Raises:
            ValueError: for an unknown camera (the message lists the available ones).
        """
        return self.render_cameras(data, [camera])[0]

    def render_cameras(self, data: mujoco.MjData, cameras: Sequence[str]) -> list[np.ndarray]:
        """Frames of several cameras of the same instant; the scene is built once.

        Raises:
            ValueError: for an unknown camera (the message lists the available ones).
        """
        ids = [camera_id(self.model, name) for name in cameras]
        self._ensure_context()
        assert self._scene is not None and self._mjr_context is not None
        self._gl_context.make_current()
        frames = []
        for k, index in enumerate(ids):
            self._camera.fixedcamid = index
            if k == 0:
                mujoco.mjv_updateScene(
                    self.model,
                    data,
                    self._option,
                    self._perturb,
                    self._camera,
                    mujoco.mjtCatBit.mjCAT_ALL,
                    self._scene,
                )
            else:
                # Geoms are in world coordinates: only the camera and headlight change.
                mujoco.mjv_updateCamera(self.model, data, self._camera, self._scene)
                mujoco.mjv_makeLights(self.model, data, self._scene)
            mujoco.mjr_render(self._rect, self._scene, self._mjr_context)
            mujoco.mjr_readPixels(self._buffer, None, self._rect, self._mjr_context)
            frames.append(np.flipud(self._buffer).copy())
        return frames


def project_to_pixels(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: str,
    points_m: np.ndarray,
    width: int,
    height: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection of world points into a camera image of ``width`` x ``height``.

    Uses the camera pose in ``data`` (``cam_xpos``/``cam_xmat``, current after
    ``mj_kinematics``/``mj_camlight``) and its vertical field of view.

    Args:
        points_m: (N, 3) world points [m].

    Returns:
        (N, 2) float pixel coordinates (column, row; origin top-left) and (N,) bool, True
        where the point is in front of the camera.
    """
    index = camera_id(model, camera)
    rotation = data.cam_xmat[index].reshape(3, 3)
    in_camera = (np.asarray(points_m, dtype=float) - data.cam_xpos[index]) @ rotation
    depth = -in_camera[:, 2]  # MuJoCo cameras look along their -z axis
    focal_px = 0.5 * height / np.tan(np.radians(model.cam_fovy[index]) / 2.0)
    safe = np.where(depth > 1e-6, depth, 1e-6)
    column = 0.5 * width + focal_px * in_camera[:, 0] / safe
    row = 0.5 * height - focal_px * in_camera[:, 1] / safe
    return np.stack([column, row], axis=-1), depth > 1e-6
