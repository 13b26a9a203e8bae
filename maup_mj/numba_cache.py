"""How the hot path's numba kernels are compiled, and their on-disk cache kept in step.

:data:`KERNEL_OPTIONS` are the options of every kernel the slot loop runs, and
:data:`INLINED_OPTIONS` those of the functions it inlines.

numba keys a cached kernel on its own source file only. A kernel that calls (or inlines) a
numba function of another module embeds that function's compiled code, so after an edit (or
a pull) of the other module the cached kernel would keep running the old code.
:func:`drop_stale_cache` keeps a hash of those other sources next to the cache and removes
the module's cache entries when it no longer matches. Call it at import, before any kernel of
the module runs (numba loads cached code on a kernel's first call).

:func:`compile_notice` says on stderr that a kernel is being compiled, which the first run on
a machine would otherwise spend in silence.
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TextIO

KERNEL_OPTIONS: dict[str, Any] = {
    "cache": True,
    "nogil": True,
    "error_model": "numpy",
    "_nrt": False,
    "fastmath": {"nsz", "arcp", "contract", "afn", "reassoc"},
}
"""numba options of the slot loop's kernels: ``njit(**KERNEL_OPTIONS)``.

* ``cache``: compiled once per machine, then loaded from disk (see :func:`drop_stale_cache`);
* ``nogil``: worker threads step the physics chunks in parallel;
* ``error_model="numpy"``: a float division by zero gives inf/nan as in NumPy instead of
  raising, so the callers check no exception status after each call;
* ``_nrt=False``: without numba's runtime, no reference counting. These kernels allocate
  nothing (numba refuses to compile an allocation without its runtime) and every array they
  touch belongs to their caller for the whole call, so the atomic increment and decrement
  numba would otherwise emit for every array taken out of a tuple, bound to a name or passed
  to a call buy nothing. They took 28 % of the loop's time with one drone per model and 18 %
  with eight (perf, the loop alone, ``mj_step`` a no-op); docs/scaling.md has the figures;
* ``fastmath``: LLVM may reassociate, contract to fused multiply-adds, use reciprocals and
  faster approximations of libm functions, and ignore the sign of zero: the loop alone ran
  0.79 times as long (docs/scaling.md). Not the two flags that assume no NaNs and no
  infinities (``nnan``, ``ninf``), under which the loop's finiteness checks
  (:mod:`maup_mj.finite`) could be compiled away. Results then depend on the order LLVM
  chooses, so they are reproducible on one build of numba and llvmlite on one CPU family,
  not bit-identical to an unoptimised evaluation of the same formulas.

numba keys its cache on a kernel's source, not on its options, so every module that compiles
with these lists this module among its cache dependencies (:func:`drop_stale_cache`).
"""

INLINED_OPTIONS: dict[str, Any] = {**KERNEL_OPTIONS, "inline": "always"}
"""numba options of the per-drone and per-rotor functions the loop kernels call (the governor,
cascade and mixer steps, the motor step, the rotor table lookup): numba inlines their IR into
every numba caller, where a plain ``njit`` function stays a separate compiled function behind
a call. Called from Python they compile on their own as usual.

Inlining the governor, cascade and motor functions made the slot loop alone (``mj_step`` a
no-op, one thread, 32 worlds x 2 drones) 18 % faster, 0.323 -> 0.264 us per drone-step, with
bit-identical results; docs/scaling.md has the figures.
"""


def drop_stale_cache(module_file: str, dependency_files: Iterable[str]) -> None:
    """Delete the numba cache entries of ``module_file`` if a dependency's source changed.

    Args:
        module_file: ``__file__`` of the kernel module.
        dependency_files: ``__file__`` of every module whose numba functions its kernels call.
    """
    digest = hashlib.sha256()
    for path in dependency_files:
        digest.update(Path(path).read_bytes())
    source = Path(module_file).resolve()
    cache = source.parent / "__pycache__"
    stamp = cache / f"{source.stem}.dependencies.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        for entry in cache.glob(f"{source.stem}.*.nb[ic]"):
            entry.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        pass  # a read-only install: numba then does not cache there either


COMPILE_NOTICE_AFTER_S = 3.0
"""How long a kernel's first call may take before :func:`compile_notice` speaks [s]; a load
from numba's cache takes well under a second."""


@contextlib.contextmanager
def compile_notice(
    kernel: Any,
    what: str,
    *,
    after_s: float = COMPILE_NOTICE_AFTER_S,
    stream: TextIO | None = None,
) -> Iterator[None]:
    """Say that ``what`` is being compiled if the block has not got ``kernel`` compiled or
    loaded from numba's cache within ``after_s`` seconds.

    Args:
        kernel: A numba dispatcher whose first call in this process the block makes (it is
            compiled or loaded once it lists an overload; nothing is said if it already does).
        what: What the kernel is, for the message.
        after_s: Grace period [s].
        stream: Where to say it (default: ``sys.stderr`` at that moment).
    """
    if getattr(kernel, "overloads", True):  # compiled already, or plain Python (no JIT)
        yield
        return

    def say() -> None:
        if not kernel.overloads:
            print(
                f"Compiling {what} for this machine (numba, once: about a minute; cached "
                "afterwards)...",
                file=sys.stderr if stream is None else stream,
                flush=True,
            )

    timer = threading.Timer(after_s, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
