"""SIGINT / SIGTERM: stop a long command cleanly and exit with status 130.

Two ways a command reacts to a signal:

* by default (:func:`install_terminate_handler`, set up by ``maup-mj``'s ``main()``)
  SIGTERM raises :class:`Interrupted` like Ctrl-C raises ``KeyboardInterrupt``; the
  exception unwinds the command, :mod:`maup_mj.atomic` removes any half-written file,
  and the CLI prints one line and exits 130;
* inside :class:`StopRequest` (``maup-mj train``) the first signal only sets a flag, which
  the training loop polls between environment steps, so it can write a final checkpoint
  before raising :class:`Interrupted`; a second signal raises at once.

Python runs signal handlers between bytecodes, so a compiled kernel (numba, MuJoCo)
finishes its current chunk first; the slot loops return between chunks.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType

EXIT_INTERRUPTED = 130
"""Exit status of an interrupted command (128 + SIGINT, the shell convention)."""


class Interrupted(KeyboardInterrupt):
    """A command stopped by SIGINT or SIGTERM.

    Attributes:
        signal_name: "SIGINT" or "SIGTERM".
        detail: what was kept and how to continue (printed by the CLI), or "".
    """

    def __init__(self, signal_name: str, detail: str = "") -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name
        self.detail = detail


def _raise_interrupted(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signal.Signals(signum).name)


def install_terminate_handler() -> None:
    """Make SIGTERM raise :class:`Interrupted` (SIGINT already raises KeyboardInterrupt)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise_interrupted)


class StopRequest:
    """Context manager: SIGINT / SIGTERM set :attr:`signal_name` instead of raising.

    Poll :meth:`requested` at safe points; a second signal raises :class:`Interrupted`
    immediately. Outside the main thread (where Python cannot install handlers) it does
    nothing and :meth:`requested` stays False.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self._previous: dict[int, object] = {}

    def requested(self) -> bool:
        """Whether a signal arrived."""
        return self.signal_name is not None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        if self.signal_name is not None:
            raise Interrupted(name)
        self.signal_name = name

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        self._previous.clear()
