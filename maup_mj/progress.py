"""Whether progress bars are shown: the one rule every command and library function uses.

Progress bars (tqdm, on stderr) redraw themselves with carriage returns, which turn a log
file or a CI log into a wall of partial lines. So unless the caller says otherwise, a bar is
shown only when stderr is a terminal and the ``CI`` environment variable is unset (or
empty, ``0``, ``false`` or ``no``); an explicit True or False (``--progress`` /
``--no-progress``) always wins.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import TextIO

PROGRESS_HELP = (
    "show progress bars on stderr (default: on when stderr is a terminal and the CI "
    "environment variable is unset)"
)
"""Help text of ``--progress / --no-progress`` on every command that shows progress bars."""

_CI_OFF = frozenset({"", "0", "false", "no"})
"""Values of ``CI`` that do not mean a CI run."""


def progress_by_default(
    stream: TextIO | None = None, environ: Mapping[str, str] | None = None
) -> bool:
    """The automatic rule: True when ``stream`` (default ``sys.stderr``) is a terminal and
    ``environ`` (default ``os.environ``) does not set ``CI``."""
    stream = sys.stderr if stream is None else stream
    environ = os.environ if environ is None else environ
    if environ.get("CI", "").strip().lower() not in _CI_OFF:
        return False
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except (OSError, ValueError):  # a closed or detached stream
        return False


def show_progress(progress: bool | None = None) -> bool:
    """Whether to show a progress bar: ``progress`` when given (True or False), otherwise
    :func:`progress_by_default`."""
    return progress_by_default() if progress is None else bool(progress)
