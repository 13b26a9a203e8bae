"""One trial of a sweep: what it is, how a worker runs it, and what it gives back.

A :class:`Trial` is plain data (a kind, a dict of options, the import path of the function
that runs it), so it pickles to a process pool or a Ray worker on another machine.
:func:`execute_trial` is the function every executor calls in the worker. It runs the trial
in a private scratch folder and returns every file the trial wrote together with its
metrics, so the driver is the only process that writes the sweep folder and no shared
filesystem is needed between machines.

This module imports only the standard library: a worker unpickles it before it has limited
its thread count, so it must not pull in NumPy or torch.
"""

from __future__ import annotations

import importlib
import json
import os
import resource
import shutil
import socket
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from maup_mj import __version__

MAX_RETURNED_BYTES = 256 * 2**20
"""Most bytes of trial output shipped back to the driver; larger files stay behind (listed)."""
INPUTS_FOLDER = "_inputs"
"""Scratch sub-folder holding the files a trial was given (removed before shipping back)."""
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "MAUP_MJ_PHYSICS_THREADS",
)
"""Environment variables that cap the thread pools of torch, NumPy's BLAS, numba and the
MuJoCo backend's physics threads (:func:`maup_mj.mujoco_arguments.default_threads`)."""


@dataclass(frozen=True)
class Trial:
    """One run of a sweep, as plain picklable data.

    Attributes:
        trial_id: Folder name of the trial, ``<kind>-<label>-<key>``.
        key: Stable hash of the kind and the options that differ from their defaults (and
            of the contents of input files); identifies a finished trial on re-runs.
        kind: Trial kind ("train", "eval", or one added with ``register_trial_kind``).
        options: Every option of the trial, defaults filled in (JSON-compatible values).
        runner: Import path ``"package.module:function"`` of ``runner(options, work_dir)
            -> dict`` that the worker calls.
        inputs: Files the trial reads, shipped with it: (option name, file name, contents).
            In the worker the option is replaced by the path of the shipped copy.
        num_cpus: CPU cores the trial uses (Ray reserves this many).
        label: Readable part of ``trial_id`` (the swept options).
    """

    trial_id: str
    key: str
    kind: str
    options: Mapping[str, Any]
    runner: str
    inputs: tuple[tuple[str, str, bytes], ...] = ()
    num_cpus: int = 1
    label: str = ""


@dataclass(frozen=True)
class TrialOutcome:
    """What a worker returns for one attempt: the result and the files the trial wrote.

    Attributes:
        status: "ok" or "failed".
        metrics: The runner's result (JSON-compatible); empty if it failed.
        error: Traceback of the failure, or None.
        resources: wall_s (in the worker) [s], cpu_s (user + system) [s], peak_rss_mib (peak
            resident memory of the worker process, shared pages included) [MiB], pss_mib
            (proportional set size at the end, Linux) [MiB], host, pid, maup_mj_version,
            torch_threads; the driver adds attempt_wall_s [s] (submit to result: process
            start-up, imports and queueing included).
        files: Relative path -> contents of every file the trial wrote.
        files_left_out: Relative paths not shipped back (over :data:`MAX_RETURNED_BYTES`).
    """

    status: str
    metrics: dict[str, Any]
    error: str | None
    resources: dict[str, Any]
    files: dict[str, bytes] = field(default_factory=dict)
    files_left_out: tuple[str, ...] = ()


@dataclass(frozen=True)
class TrialResult:
    """The record of a trial after all its attempts, as written to ``result.json``.

    Attributes:
        trial_id, key, kind, options: As in :class:`Trial`.
        status: "ok" or "failed".
        metrics: The runner's result (for train and eval trials: energy_j [J], bound_j [J],
            ratio, out_of_area, episodes, ...).
        resources: Resource use of the last attempt (see :class:`TrialOutcome`).
        attempts: Attempts the trial took (for a cached result: in the run that made it).
        error: Traceback or engine error of the last failed attempt, or None.
        folder: The trial's folder on the driver machine.
        cached: True if the result was loaded from an earlier run instead of computed.
        files_left_out: Files the trial wrote that stayed on the worker.
    """

    trial_id: str
    key: str
    kind: str
    options: dict[str, Any]
    status: str
    metrics: dict[str, Any]
    resources: dict[str, Any]
    attempts: int
    error: str | None
    folder: str
    cached: bool = False
    files_left_out: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """Whether the trial finished without error."""
        return self.status == "ok"

    def to_json(self) -> str:
        """The JSON text of ``result.json`` / ``failure.json``."""
        data = asdict(self)
        data.pop("cached")
        data["files_left_out"] = list(self.files_left_out)
        return json.dumps(data, indent=2, default=_json_default) + "\n"

    @classmethod
    def from_json(cls, text: str) -> TrialResult:
        """Read a result written by :meth:`to_json` (marked as cached)."""
        data = json.loads(text)
        data["files_left_out"] = tuple(data.get("files_left_out", ()))
        known = set(cls.__dataclass_fields__)
        return replace(cls(**{k: v for k, v in data.items() if k in known}), cached=True)


def _json_default(value: Any) -> Any:
    """JSON encoding of NumPy scalars and arrays and of paths that runners may return."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def resolve_runner(path: str) -> Callable[[dict[str, Any], Path], dict[str, Any]]:
    """Import the runner named ``"package.module:function"``.

    Raises:
        ValueError: if the path is malformed or names nothing callable.
    """
    module_name, _, function_name = path.partition(":")
    if not module_name or not function_name:
        raise ValueError(f"runner {path!r} must look like 'package.module:function'")
    function = getattr(importlib.import_module(module_name), function_name, None)
    if not callable(function):
        raise ValueError(f"runner {path!r}: {module_name} has no function {function_name!r}")
    return function


def thread_environment(num_cpus: int) -> dict[str, str]:
    """Environment variables that limit a trial's thread pools to ``num_cpus`` threads."""
    return dict.fromkeys(THREAD_VARIABLES, str(num_cpus))


def execute_trial(trial: Trial) -> TrialOutcome:
    """Run one attempt of ``trial`` in this (worker) process; never raises for trial errors.

    The trial runs in a fresh scratch folder (its input files copied in), with torch limited
    to ``trial.num_cpus`` threads. Any exception of the runner becomes a "failed" outcome
    carrying the traceback; the files written so far are shipped back either way.
    """
    for name, value in thread_environment(trial.num_cpus).items():
        # Set, not defaulted: a local trial's process is forked from a fork server that kept
        # the first trial's values, and the physics cap is read when a backend is built.
        os.environ[name] = value
    _limit_torch_threads(trial.num_cpus)
    started = time.perf_counter()
    usage_before = resource.getrusage(resource.RUSAGE_SELF)
    with tempfile.TemporaryDirectory(prefix=f"maup-mj-{trial.key}-") as scratch:
        work_dir = Path(scratch)
        options = dict(trial.options)
        for option, filename, contents in trial.inputs:
            path = work_dir / INPUTS_FOLDER / filename
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(contents)
            options[option] = str(path)
        try:
            metrics = resolve_runner(trial.runner)(options, work_dir)
            error = None
        except Exception:
            metrics, error = {}, traceback.format_exc()
        shutil.rmtree(work_dir / INPUTS_FOLDER, ignore_errors=True)
        files, left_out = _collect_files(work_dir)
    usage_after = resource.getrusage(resource.RUSAGE_SELF)
    resources = {
        "wall_s": time.perf_counter() - started,
        "cpu_s": (usage_after.ru_utime - usage_before.ru_utime)
        + (usage_after.ru_stime - usage_before.ru_stime),
        "peak_rss_mib": _peak_rss_mib(usage_after),
        "pss_mib": _proportional_set_size_mib(),
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "maup_mj_version": _package_version(),
        "torch_threads": _limit_torch_threads(None),
    }
    return TrialOutcome(
        status="ok" if error is None else "failed",
        metrics=metrics,
        error=error,
        resources=resources,
        files=files,
        files_left_out=left_out,
    )


def _package_version() -> str:
    return __version__


def _limit_torch_threads(num_cpus: int | None) -> int | None:
    """Set torch's intra-op threads to ``num_cpus`` if torch is already imported (else the
    environment variables apply when it is); returns the count in force, None without torch."""
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    if num_cpus is not None:
        torch.set_num_threads(num_cpus)
    return torch.get_num_threads()


def _proportional_set_size_mib() -> float | None:
    """Current proportional set size of this process [MiB]: its resident memory with pages
    shared with other processes (e.g. modules preloaded by the fork server) divided among
    them; None where /proc is not available."""
    try:
        text = Path("/proc/self/smaps_rollup").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("Pss:"):
            return int(line.split()[1]) / 1024.0  # kB
    return None


def _peak_rss_mib(usage: resource.struct_rusage) -> float:
    """Peak resident set size of this process [MiB] (ru_maxrss is KiB on Linux, B on macOS)."""
    scale = 1.0 if sys.platform == "darwin" else 1024.0
    return usage.ru_maxrss * scale / 2**20


def _collect_files(root: Path) -> tuple[dict[str, bytes], tuple[str, ...]]:
    """Every file under ``root`` (relative path -> bytes), smallest first, up to the limit."""
    paths = sorted(
        (path for path in root.rglob("*") if path.is_file()), key=lambda p: p.stat().st_size
    )
    files: dict[str, bytes] = {}
    left_out: list[str] = []
    total = 0
    for path in paths:
        size = path.stat().st_size
        relative = path.relative_to(root).as_posix()
        if total + size > MAX_RETURNED_BYTES:
            left_out.append(relative)
            continue
        files[relative] = path.read_bytes()
        total += size
    return files, tuple(left_out)
