"""Run many trials on this machine or on a Ray cluster: :func:`run_trials`.

Two executors share one driver loop:

* ``local``: every trial runs in its own fresh Python process (forked from a clean fork
  server that has imported the heavy modules once; ``spawn`` on Windows), at most
  ``max_concurrent`` at a time (default: the number of CPU cores), through
  :class:`concurrent.futures.ProcessPoolExecutor`.
* ``ray``: every trial is a Ray task reserving ``trial.num_cpus`` cores (1 for the built-in
  kinds) and running in a fresh worker process (``max_calls=1``), on a Ray instance started
  for the sweep or on a running cluster at ``address``. Ray is imported only here, and only
  when this executor is chosen.

A fresh process per trial makes the result of a trial depend on its options alone (no
state left behind by an earlier trial), makes a crash (segfault, out-of-memory kill) cost
only that trial, and makes the peak memory reported per trial that trial's own.

The driver alone writes the output folder: ``<out_dir>/<trial_id>/`` receives the files the
trial wrote (shipped back by the worker) and ``result.json`` last, so a folder with a
``result.json`` is a finished trial, which later runs skip. A failed attempt writes
``failure.json`` instead and is retried ``retries`` times (once by default); a trial that
still fails is reported, and the other trials go on.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import shutil
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from maup_mj import __version__, atomic
from maup_mj.distributed.trial import (
    Trial,
    TrialOutcome,
    TrialResult,
    execute_trial,
    thread_environment,
)

EXECUTORS = ("local", "ray")
"""Names accepted by ``run_trials(executor=...)`` and ``--executor``."""
RESULT_FILE = "result.json"
FAILURE_FILE = "failure.json"
DISTRIBUTED_EXTRA = 'pip install -e ".[distributed]"'


class MissingExtraError(ValueError):
    """An executor needs a package that is not installed (raised before anything runs)."""


def import_ray() -> Any:
    """Import Ray, or raise :class:`MissingExtraError` telling how to install it."""
    try:
        import ray
    except ImportError as error:
        raise MissingExtraError(
            f"--executor ray needs Ray, which is not installed ({error}); "
            f"install the distributed extra: {DISTRIBUTED_EXTRA}"
        ) from None
    return ray


def run_trials(
    trials: Sequence[Trial],
    executor: str = "local",
    max_concurrent: int | None = None,
    address: str | None = None,
    out_dir: str | Path = "runs/sweep",
    *,
    retries: int = 1,
    skip_finished: bool = True,
    log: Callable[[str], None] | None = None,
) -> list[TrialResult]:
    """Run ``trials`` (skipping finished ones) and return their results in the same order.

    Args:
        trials: Trials from :func:`maup_mj.distributed.kinds.make_trial` (unique keys).
        executor: "local" (process pool on this machine) or "ray".
        max_concurrent: Most trials running at once. Default: the CPU count (local); for
            Ray, all trials are handed to Ray, which runs as many as the cluster has cores.
        address: Ray cluster address ("auto", "HOST:6379" or "ray://HOST:10001"); None
            starts a local Ray instance for this call (ray only).
        out_dir: Folder receiving one sub-folder per trial.
        retries: Extra attempts of a failed trial.
        skip_finished: Load trials that have a ``result.json`` under ``out_dir`` instead of
            running them again.
        log: Receives one line per event (default: standard error).

    Returns:
        One :class:`TrialResult` per trial; ``cached`` marks those loaded from disk.

    Raises:
        ValueError: bad arguments or duplicate trials (before anything runs).
        MissingExtraError: ``executor="ray"`` without Ray installed.
    """
    _check_run_arguments(executor, max_concurrent, address, retries)
    _check_unique(trials)
    if executor == "ray":
        import_ray()
    log = log or _log_to_stderr
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    results = _finished_results(trials, out) if skip_finished else {}
    pending = [trial for trial in trials if trial.key not in results]
    if results:
        log(f"{len(results)} of {len(trials)} trials already finished in {out}: skipped")
    if pending:
        backend: _Backend = (
            _LocalBackend(max_concurrent)
            if executor == "local"
            else _RayBackend(max_concurrent, address)
        )
        try:
            for result in _drive(backend, pending, out, retries, log):
                results[result.key] = result
        finally:
            backend.close()
    return [results[trial.key] for trial in trials]


def _check_run_arguments(
    executor: str, max_concurrent: int | None, address: str | None, retries: int
) -> None:
    """Raise ValueError for a bad argument of :func:`run_trials` (naming it)."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor = {executor!r}; expected one of {list(EXECUTORS)}")
    if max_concurrent is not None and (not isinstance(max_concurrent, int) or max_concurrent < 1):
        raise ValueError(f"max_concurrent = {max_concurrent!r} must be an integer >= 1")
    if not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries = {retries!r} must be an integer >= 0")
    if address is not None and executor != "ray":
        raise ValueError(f"address = {address!r} is only used by the ray executor")


def _check_unique(trials: Sequence[Trial]) -> None:
    """Raise ValueError naming two trials that are the same run (the same key)."""
    seen: dict[str, str] = {}
    for trial in trials:
        if trial.key in seen:
            raise ValueError(
                f"trials {seen[trial.key]!r} and {trial.trial_id!r} are the same run (key {trial.key})"
            )
        seen[trial.key] = trial.trial_id


def _finished_results(trials: Sequence[Trial], out: Path) -> dict[str, TrialResult]:
    """The stored results of the trials finished under ``out``, by key."""
    results: dict[str, TrialResult] = {}
    for trial in trials:
        cached = find_finished(out, trial)
        if cached is not None:
            results[trial.key] = cached
    return results


def find_finished(out_dir: Path, trial: Trial) -> TrialResult | None:
    """The stored result of ``trial`` under ``out_dir`` (found by key), or None."""
    for path in sorted(out_dir.glob(f"*{trial.key}/{RESULT_FILE}")):
        if path.parent.name.endswith(trial.key):
            result = TrialResult.from_json(path.read_text())
            if result.ok and result.key == trial.key:
                return replace(result, folder=str(path.parent))
    return None


# --------------------------------------------------------------------- driver loop
class _Backend:
    """Where attempts run: submit one, wait for some, release everything."""

    capacity: int

    def submit(self, trial: Trial) -> Any:
        raise NotImplementedError

    def wait(self, handles: list[Any]) -> list[tuple[Any, TrialOutcome | BaseException]]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


def _drive(
    backend: _Backend, trials: Sequence[Trial], out: Path, retries: int, log: Callable[[str], None]
) -> Iterator[TrialResult]:
    """Keep up to ``backend.capacity`` attempts running; retry failures; persist results."""
    queue = deque(trials)
    attempts = dict.fromkeys((trial.key for trial in trials), 0)
    running: dict[Any, tuple[Trial, float]] = {}
    finished = 0
    versions_checked: set[str] = set()
    while queue or running:
        while queue and len(running) < backend.capacity:
            trial = queue.popleft()
            attempts[trial.key] += 1
            running[backend.submit(trial)] = (trial, time.perf_counter())
        for handle, outcome in backend.wait(list(running)):
            trial, submitted = running.pop(handle)
            if isinstance(outcome, BaseException):
                outcome = _engine_failure(outcome)
            # Seen from the driver: includes process start-up, imports and queueing.
            outcome.resources["attempt_wall_s"] = time.perf_counter() - submitted
            _check_version(outcome, versions_checked, log)
            result = _persist(out, trial, outcome, attempts[trial.key])
            if not result.ok and attempts[trial.key] <= retries:
                log(
                    f"failed  {trial.trial_id} (attempt {attempts[trial.key]}): {_last_line(result.error)}; retrying"
                )
                queue.append(trial)
                continue
            finished += 1
            log(_progress_line(result, finished, len(trials)))
            yield result


def _check_version(outcome: TrialOutcome, seen: set[str], log: Callable[[str], None]) -> None:
    """Warn (once per host) when a worker runs another maup-mj version than the driver."""
    host = str(outcome.resources.get("host", "?"))
    version = outcome.resources.get("maup_mj_version")
    if version is not None and version != __version__ and host not in seen:
        seen.add(host)
        log(f"warning: host {host} runs maup-mj {version}, this driver {__version__}")


def _engine_failure(error: BaseException) -> TrialOutcome:
    """Outcome of an attempt whose worker died or that the engine could not run."""
    return TrialOutcome(
        status="failed",
        metrics={},
        error=f"{type(error).__name__}: {error}",
        resources={},
    )


def _persist(out: Path, trial: Trial, outcome: TrialOutcome, attempts: int) -> TrialResult:
    """Write the trial's folder (its files, then result.json or failure.json)."""
    folder = out / trial.trial_id
    if folder.exists():
        shutil.rmtree(folder)  # an earlier failed attempt: start the folder afresh
    folder.mkdir(parents=True)
    for relative, contents in outcome.files.items():
        path = folder / relative
        atomic.write_bytes(path, contents)
    result = TrialResult(
        trial_id=trial.trial_id,
        key=trial.key,
        kind=trial.kind,
        options=dict(trial.options),
        status=outcome.status,
        metrics=outcome.metrics,
        resources=outcome.resources,
        attempts=attempts,
        error=outcome.error,
        folder=str(folder),
        files_left_out=outcome.files_left_out,
    )
    target = folder / (RESULT_FILE if result.ok else FAILURE_FILE)
    atomic.write_text(target, result.to_json())  # result.json appears complete or not at all
    return result


def _last_line(text: str | None) -> str:
    lines = [line for line in (text or "").strip().splitlines() if line.strip()]
    return lines[-1].strip() if lines else "unknown error"


def _progress_line(result: TrialResult, done: int, total: int) -> str:
    width = len(str(total))
    head = f"[{done:>{width}}/{total}] {'ok' if result.ok else 'FAILED':<6} {result.trial_id}"
    if not result.ok:
        return f"{head}  {_last_line(result.error)}"
    resources = result.resources
    ratio = result.metrics.get("ratio")
    ratio_text = f"  ratio {ratio:.4f}" if isinstance(ratio, float) else ""
    return (
        f"{head}{ratio_text}  {resources.get('wall_s', float('nan')):.1f} s"
        f"  cpu {resources.get('cpu_s', float('nan')):.1f} s"
        f"  peak {resources.get('peak_rss_mib', float('nan')):.0f} MiB  {resources.get('host', '')}"
    )


def _log_to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# --------------------------------------------------------------------- local executor
@contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """Temporarily set environment variables (inherited by processes spawned inside)."""
    saved = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


PRELOAD_MODULES = (
    "maup_mj.distributed.runners",
    "maup_mj.evaluation",
    "maup_mj.train.checkpoint",
    "maup_mj.train.trainer",
)
"""Modules the fork server imports once, so a trial's fresh process starts in milliseconds."""


def process_context() -> multiprocessing.context.BaseContext:
    """Start method of trial processes: ``forkserver`` where available, else ``spawn``.

    Both give each trial a new process that shares no state with the driver (no threads
    inherited, unlike ``fork``). The fork server imports :data:`PRELOAD_MODULES` once and
    forks every trial from that clean process, which saves the seconds it takes to import
    torch and MuJoCo per trial; Windows has only ``spawn``.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(PRELOAD_MODULES))
    return context


ORPHAN_CHECK_S = 2.0
"""Seconds between a local trial process's checks that its parent is still alive."""


def _execute_local(trial: Trial, driver_pid: int) -> TrialOutcome:
    """:func:`execute_trial` in a local pool process that exits if the driver goes away.

    The driver is not this process's parent (the fork server is, and it stays alive while
    its children run), so the check is on the driver's process id.
    """

    def watch() -> None:
        while True:
            time.sleep(ORPHAN_CHECK_S)
            try:
                os.kill(driver_pid, 0)  # signal 0: only checks that the process exists
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass  # exists, owned by someone else (cannot happen for our own driver)

    threading.Thread(target=watch, name="maup-mj-orphan-check", daemon=True).start()
    return execute_trial(trial)


class _LocalBackend(_Backend):
    """One single-worker process pool per attempt, so each trial gets a fresh process."""

    def __init__(self, max_concurrent: int | None) -> None:
        self.capacity = max_concurrent or os.cpu_count() or 1
        self._context = process_context()
        self._pools: dict[concurrent.futures.Future, concurrent.futures.ProcessPoolExecutor] = {}

    def submit(self, trial: Trial) -> concurrent.futures.Future:
        pool = concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=self._context)
        # The worker process (and the fork server, on first use) starts inside submit(): it
        # inherits the thread limits before it imports NumPy or torch.
        with _environment(thread_environment(trial.num_cpus)):
            future = pool.submit(_execute_local, trial, os.getpid())
        self._pools[future] = pool
        return future

    def wait(self, handles: list[Any]) -> list[tuple[Any, TrialOutcome | BaseException]]:
        done, _ = concurrent.futures.wait(handles, return_when=concurrent.futures.FIRST_COMPLETED)
        outcomes: list[tuple[Any, TrialOutcome | BaseException]] = []
        for future in done:
            self._pools.pop(future).shutdown(wait=True)
            error = future.exception()
            if isinstance(error, concurrent.futures.process.BrokenProcessPool):
                error = RuntimeError(
                    "the trial's process died (a crash, or killed, e.g. for lack of memory)"
                )
            outcomes.append((future, error if error is not None else future.result()))
        return outcomes

    def close(self) -> None:
        for future, pool in self._pools.items():
            future.cancel()
            # Interrupted sweep: stop the trials still running (no public API before 3.14).
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
        self._pools.clear()


# --------------------------------------------------------------------- ray executor
class _RayBackend(_Backend):
    """Trials as Ray tasks on a local instance (started here) or on a running cluster."""

    def __init__(self, max_concurrent: int | None, address: str | None) -> None:
        ray = import_ray()
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            started = time.perf_counter()
            if address is None:
                ray.init(num_cpus=max_concurrent, include_dashboard=False)
            else:
                try:
                    ray.init(address=address)
                except ConnectionError as error:
                    raise ValueError(
                        f"no Ray cluster at --address {address!r} ({error}); start one with "
                        "`ray start --head` and check it with `ray status`"
                    ) from None
            self.startup_s = time.perf_counter() - started
        else:
            self.startup_s = 0.0
        # Ray retries nothing itself (max_retries=0): failures follow the retries of
        # run_trials, the same for both executors.
        self._task = ray.remote(max_calls=1, max_retries=0)(execute_trial)
        self.capacity = max_concurrent or sys.maxsize

    def submit(self, trial: Trial) -> Any:
        return self._task.options(
            num_cpus=trial.num_cpus, name=f"maup-mj trial {trial.trial_id}"
        ).remote(trial)

    def wait(self, handles: list[Any]) -> list[tuple[Any, TrialOutcome | BaseException]]:
        ready, _ = self._ray.wait(handles, num_returns=1)
        outcomes: list[tuple[Any, TrialOutcome | BaseException]] = []
        for handle in ready:
            try:
                outcomes.append((handle, self._ray.get(handle)))
            except self._ray.exceptions.RayError as error:  # worker died, OOM-killed, ...
                outcomes.append((handle, error))
        return outcomes

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()
