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

The first ``import dm_control.mjcf`` with ``MUJOCO_GL`` unset also probes glfw, which warns
when no X display exists; :func:`no_display_warning` silences that one warning around such an
import (this package renders off-screen only), without changing the process's warning filters.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

NO_DISPLAY_WARNING = r".*DISPLAY environment variable is missing"
"""Message pattern of glfw's warning when it finds no X display."""


@contextmanager
def no_display_warning() -> Iterator[None]:
    """Ignore glfw's missing-display warning (:data:`NO_DISPLAY_WARNING`) inside the block."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=NO_DISPLAY_WARNING)
        yield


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


def import_early_if_rendering_is_configured() -> None:
    """Run :func:`import_mujoco` now when ``MUJOCO_GL`` or ``PYOPENGL_PLATFORM`` is set.

    ``import maup_mj`` calls this, so that a module of this package which imports ``mujoco``
    directly (``import maup_mj.mujoco_backend``) cannot be the first import and fail on a
    rendering setting. With neither variable set, ``import mujoco`` cannot fail on them, and
    ``import maup_mj`` stays free of MuJoCo for kinematic-only use.
    """
    if "mujoco" in sys.modules:
        return
    if os.environ.get("MUJOCO_GL") is None and os.environ.get("PYOPENGL_PLATFORM") is None:
        return
    try:
        import_mujoco()
    except ImportError:
        pass  # MuJoCo is not installed: kinematic-only use, nothing to guard
