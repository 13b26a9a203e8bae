"""How threads share a segment (maup_mj.segment_schedule): pieces, order, failures.

The pieces are checked on a recording runner (no physics): every chunk covers its range once,
in order, with ``finish`` on its last piece only, whatever the threads; a failed piece stops
its chunk; an exception reaches the caller. That the slot loop gives bit-identical results
when cut this way is checked on MuJoCo in tests/test_fused_slot.py (threads 1 and 2 over
three chunks).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from maup_mj.segment_schedule import piece_bounds, pieces_for, run_pieces


@pytest.mark.parametrize(
    ("begin", "end", "pieces", "expected"),
    [
        (0, 2000, 1, [0, 2000]),
        (0, 2000, 2, [0, 1000, 2000]),
        (0, 2000, 3, [0, 1000, 1500, 2000]),
        (0, 2000, 4, [0, 1000, 1500, 1750, 2000]),
        (50, 61, 3, [50, 55, 58, 61]),
        (7, 8, 3, [7, 8]),  # one step: one piece
        (7, 9, 3, [7, 8, 9]),
    ],
)
def test_piece_bounds_halve_towards_the_end(
    begin: int, end: int, pieces: int, expected: list[int]
) -> None:
    assert piece_bounds(begin, end, pieces) == expected


def test_piece_bounds_refuse_zero_pieces() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        piece_bounds(0, 10, 0)


class Recorder:
    """A piece runner that records what it ran, with a little sleep so threads interleave.

    With ``threads``, each thread's first piece waits until that many threads have one: the
    run fails (broken barrier) unless every thread works.
    """

    def __init__(self, failing: dict[int, int] | None = None, threads: int = 1) -> None:
        self.calls: list[tuple[int, int, int, bool, str]] = []
        self.failing = failing or {}
        self.lock = threading.Lock()
        self.barrier = threading.Barrier(threads, timeout=30.0)
        self.started: set[str] = set()

    def __call__(self, chunk: int, begin: int, end: int, finish: bool) -> int:
        name = threading.current_thread().name
        with self.lock:
            first = name not in self.started
            self.started.add(name)
        if first:
            self.barrier.wait()
        time.sleep(0.001 * (1 + chunk % 3))
        with self.lock:
            self.calls.append((chunk, begin, end, finish, threading.current_thread().name))
        return self.failing.get(chunk, 0) if begin >= 1000 else 0


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_every_chunk_runs_its_pieces_once_in_order(threads: int) -> None:
    bounds = piece_bounds(0, 2000, 3)
    recorder = Recorder(threads=threads)
    with ThreadPoolExecutor(max(threads - 1, 1)) as pool:
        codes = run_pieces(recorder, 5, bounds, True, pool, threads)
    assert codes == [0] * 5
    for chunk in range(5):
        mine = [(b, e, f) for c, b, e, f, _ in recorder.calls if c == chunk]
        assert mine == [(0, 1000, False), (1000, 1500, False), (1500, 2000, True)]
    names = {name for *_, name in recorder.calls}
    assert len(names) == threads  # the calling thread works too
    assert threading.current_thread().name in names


def test_finish_is_passed_only_when_the_segment_ends_the_slot() -> None:
    recorder = Recorder()
    with ThreadPoolExecutor(1) as pool:
        run_pieces(recorder, 3, piece_bounds(0, 2000, 3), False, pool, 2)
    assert not any(finish for _, _, _, finish, _ in recorder.calls)


def test_a_failed_piece_stops_its_chunk_only() -> None:
    recorder = Recorder(failing={1: 2})  # chunk 1's second piece reports code 2
    with ThreadPoolExecutor(1) as pool:
        codes = run_pieces(recorder, 4, piece_bounds(0, 2000, 3), True, pool, 2)
    assert codes == [0, 2, 0, 0]
    assert [(b, e) for c, b, e, _, _ in recorder.calls if c == 1] == [(0, 1000), (1000, 1500)]
    for chunk in (0, 2, 3):
        assert len([c for c, *_ in recorder.calls if c == chunk]) == 3


def test_an_exception_in_a_piece_reaches_the_caller() -> None:
    def run(chunk: int, begin: int, end: int, finish: bool) -> int:
        if chunk == 2 and begin == 0:
            raise RuntimeError("piece failed")
        time.sleep(0.001)
        return 0

    with ThreadPoolExecutor(1) as pool, pytest.raises(RuntimeError, match="piece failed"):
        run_pieces(run, 4, piece_bounds(0, 2000, 3), True, pool, 2)


@pytest.mark.parametrize(
    ("n_chunks", "threads", "expected"),
    [(1, 2, 1), (2, 2, 1), (3, 2, 3), (8, 2, 3), (64, 2, 3), (65, 2, 1), (256, 2, 1), (8, 1, 1)],
)
def test_pieces_only_where_chunks_outnumber_threads(
    n_chunks: int, threads: int, expected: int
) -> None:
    assert pieces_for(n_chunks, threads) == expected


def test_no_piece_starts_after_another_raised() -> None:
    """Chunk 0's first piece raises while the other thread waits to run chunk 0's second."""
    started: list[tuple[int, int]] = []
    raised = threading.Event()

    def run(chunk: int, begin: int, end: int, finish: bool) -> int:
        started.append((chunk, begin))
        if (chunk, begin) == (0, 0):
            time.sleep(0.05)  # the other thread takes chunk 1, then waits on chunk 0
            raised.set()
            raise RuntimeError("piece failed")
        return 0

    with ThreadPoolExecutor(1) as pool, pytest.raises(RuntimeError, match="piece failed"):
        run_pieces(run, 2, piece_bounds(0, 2000, 3), True, pool, 2)
    assert raised.is_set()
    assert (0, 1000) not in started  # chunk 0's later pieces never ran
