"""Import MuJoCo and ``dm_control.mjcf`` whatever the OpenGL settings say, so physics and
the command line never fail because of a rendering setting.

``import mujoco`` and ``import dm_control.mjcf`` (which builds the scenes) read ``MUJOCO_GL``
when first imported: an unknown value (``MUJOCO_GL=bogus``) raises ``RuntimeError``, and
dm_control raises ``ImportError`` when ``PYOPENGL_PLATFORM`` disagrees with it, although
simulation needs no OpenGL at all and this package renders through MuJoCo's own context
classes (:mod:`maup_mj.rendering`), never through ``mujoco.GLContext`` or dm_control's
renderer. :func:`import_mujoco` therefore imports both with GL context selection disabled
and then restores the user's value: rendering
(:func:`maup_mj.rendering.select_gl_backend`) still reads it and reports an unusable backend
as a one-line error naming the fix.
"""

from __future__ import annotations

import os
import sys
from types import ModuleType


def import_mujoco() -> ModuleType:
    """``import mujoco`` and ``dm_control.mjcf`` with ``MUJOCO_GL=disable`` for the import
    only; returns the ``mujoco`` module."""
    requested = os.environ.get("MUJOCO_GL")
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco

        if "dm_control.mjcf" not in sys.modules:
            try:
                import dm_control.mjcf  # noqa: F401  (reads MUJOCO_GL when first imported)
            except ImportError:
                pass
    finally:
        if requested is None:
            os.environ.pop("MUJOCO_GL", None)
        else:
            os.environ["MUJOCO_GL"] = requested
    return mujoco
