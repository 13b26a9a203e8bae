"""Fixtures shared by the test modules (plain builders are in tests/helpers.py)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def gl_backend() -> str:
    """The name of the off-screen OpenGL backend; skips the test where there is none."""
    # Imported here: maup_mj.rendering loads OpenGL, which most tests do not need.
    from maup_mj.rendering import GLBackendError, select_gl_backend

    try:
        return select_gl_backend()
    except GLBackendError as error:
        pytest.skip(f"no off-screen OpenGL backend: {error}")
