"""Keep numba's on-disk cache of a kernel module in step with the modules its kernels call.

numba keys a cached kernel on its own source file only. A kernel that calls (or inlines) a
numba function of another module embeds that function's compiled code, so after an edit (or
a pull) of the other module the cached kernel would keep running the old code.
:func:`drop_stale_cache` keeps a hash of those other sources next to the cache and removes
the module's cache entries when it no longer matches. Call it at import, before any kernel of
the module runs (numba loads cached code on a kernel's first call).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path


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
