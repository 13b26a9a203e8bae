"""Import MuJoCo whatever ``MUJOCO_GL`` says, so physics and the command line never fail
because of a rendering setting.

``import mujoco`` (and ``dm_control.mjcf``, which builds the scenes) check ``MUJOCO_GL`` and
raise ``RuntimeError`` for a value they do not know (``MUJOCO_GL=bogus``), although
simulation needs no OpenGL at all. :func:`import_mujoco` imports both once with GL context
selection disabled when the value is not one MuJoCo accepts, then restores the user's value: rendering (:func:`maup_mj.rendering.select_gl_backend`)
still reads it and reports an unusable backend as a one-line error naming the fix.
"""

from __future__ import annotations

import os
import platform
import sys
from types import ModuleType

_ACCEPTED = {
    "",
    "disable",
    "disabled",
    "off",
    "false",
    "0",
    "enable",
    "enabled",
    "on",
    "true",
    "1",
    "glfw",
}
_ACCEPTED |= {
    "Linux": {"glx", "egl", "osmesa"},
    "Windows": {"wgl"},
    "Darwin": {"cgl"},
}.get(platform.system(), set())


def mujoco_accepts_gl(value: str | None) -> bool:
    """Whether ``import mujoco`` accepts ``MUJOCO_GL=value`` (None: unset)."""
    return (value or "").strip().lower() in _ACCEPTED


def import_mujoco() -> ModuleType:
    """``import mujoco`` (and ``dm_control.mjcf``), hiding an unknown ``MUJOCO_GL`` from
    their import-time checks; returns the ``mujoco`` module."""
    if "mujoco" in sys.modules:
        return sys.modules["mujoco"]
    requested = os.environ.get("MUJOCO_GL")
    if mujoco_accepts_gl(requested):
        import mujoco

        return mujoco
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco

        try:
            import dm_control.mjcf  # noqa: F401  (checks MUJOCO_GL when first imported)
        except ImportError:
            pass
    finally:
        assert requested is not None
        os.environ["MUJOCO_GL"] = requested
    return mujoco
