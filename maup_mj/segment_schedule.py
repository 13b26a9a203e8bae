"""How the threads share a segment of the slot loop: chunks cut in time, taken in order.

A segment runs every physics chunk through the same range of physics steps. Giving each
thread whole chunks leaves the threads waiting for the slowest at the segment's end: up to
one chunk's whole segment when the cores run at different speeds (as the cores of a shared
VM do). So each chunk's range is cut into pieces that halve towards the end
(:func:`piece_bounds`), and the threads take (piece, chunk) tasks from one list in order,
earliest pieces first (:func:`run_pieces`): the segment ends with short pieces, and a
thread that runs faster takes more of them. A chunk's pieces still run one after another,
in order (a piece waits for the chunk's previous piece), so the results are bit-identical
however the work is shared: the slot loop may be split anywhere
(:func:`maup_mj.compiled.fused_slot_kernel`).

The calling thread works too, beside ``threads - 1`` pool threads: it would otherwise sleep
until they finish.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

PIECES = 3
"""Pieces per chunk and segment when the chunks outnumber the threads: half the segment,
then a quarter, then the last quarter. Each piece is one more kernel call (about 20 us of
argument conversion, holding the GIL, against about 6 ms for a chunk of 8 drones' slot).
At 32 x 2 (8 chunks, 2 threads) 3 and 4 pieces measured alike, 1-2 % faster than whole
chunks, within the noise (docs/scaling.md (a)); 3 makes fewer calls."""

CHUNKS_PER_THREAD_FOR_PIECES = 32
"""Above this many chunks per thread, pieces are not used. A judgment, not a measurement:
whole chunks then end a segment within 1/32 of it of each other at worst, and the pieces'
two extra calls per chunk cost about 0.7 % of its time."""

PieceRunner = Callable[[int, int, int, bool], int]
"""``run(chunk, begin, end, finish) -> status code`` of one piece (0: it went well)."""


def pieces_for(n_chunks: int, threads: int) -> int:
    """Pieces per chunk and segment: :data:`PIECES` when the chunks outnumber the threads,
    by up to :data:`CHUNKS_PER_THREAD_FOR_PIECES` per thread; else 1 (with a chunk per
    thread or fewer, or one thread, there is nothing to share out)."""
    if 1 < threads < n_chunks <= CHUNKS_PER_THREAD_FOR_PIECES * threads:
        return PIECES
    return 1


def piece_bounds(begin: int, end: int, pieces: int) -> list[int]:
    """Boundaries of ``[begin, end)`` cut into ``pieces`` pieces, each half as long as the
    one before but the last, as long as the one before it; fewer pieces if the range is too
    short for them (every piece holds at least one step).

    >>> piece_bounds(0, 2000, 3)
    [0, 1000, 1500, 2000]
    """
    if pieces < 1:
        raise ValueError(f"pieces must be at least 1, got {pieces}")
    bounds = [begin]
    remaining = end - begin
    for _ in range(pieces - 1):
        size = remaining // 2  # the rest, remaining - size >= size, is never empty
        if size < 1:
            break
        bounds.append(bounds[-1] + size)
        remaining -= size
    bounds.append(end)
    return bounds


def run_pieces(
    run: PieceRunner,
    n_chunks: int,
    bounds: list[int],
    finish: bool,
    pool: ThreadPoolExecutor | None,
    threads: int,
) -> list[int]:
    """Run every chunk's pieces ``bounds[k]..bounds[k + 1]`` on ``threads`` threads (the
    calling thread and ``threads - 1`` of ``pool``); each chunk's status code.

    A chunk whose piece fails (non-zero code) runs no later piece; ``finish`` goes to each
    chunk's last piece only. With ``pool`` None or one thread, the chunks run one after
    another in the calling thread. An exception in a piece stops every thread from taking
    further tasks and is raised once the running pieces have returned.
    """
    if pool is None or threads < 2:
        return _run_in_order(run, n_chunks, bounds, finish)
    shared = _SharedPieces(run, n_chunks, bounds, finish)
    helpers = [pool.submit(shared.work) for _ in range(min(threads, n_chunks) - 1)]
    try:
        shared.work()
    finally:
        for helper in helpers:
            helper.result()
    return shared.codes


def _run_in_order(run: PieceRunner, n_chunks: int, bounds: list[int], finish: bool) -> list[int]:
    """:func:`run_pieces` on the calling thread alone: chunk after chunk."""
    n_pieces = len(bounds) - 1
    codes = [0] * n_chunks
    for chunk in range(n_chunks):
        for k in range(n_pieces):
            codes[chunk] = run(chunk, bounds[k], bounds[k + 1], finish and k == n_pieces - 1)
            if codes[chunk]:
                break
    return codes


class _SharedPieces:
    """The (piece, chunk) tasks of one segment, which every thread takes in list order."""

    def __init__(self, run: PieceRunner, n_chunks: int, bounds: list[int], finish: bool) -> None:
        self.run = run
        self.bounds = bounds
        self.finish = finish
        self.n_pieces = len(bounds) - 1
        self.codes = [0] * n_chunks
        self.tasks = [(chunk, k) for k in range(self.n_pieces) for chunk in range(n_chunks)]
        self.done = [[threading.Event() for _ in range(self.n_pieces)] for _ in range(n_chunks)]
        self.taken = iter(range(len(self.tasks)))
        self.lock = threading.Lock()
        self.failed = threading.Event()  # a piece raised: every thread stops taking tasks

    def next_task(self) -> tuple[int, int] | None:
        """The next (chunk, piece) not yet taken, or None when all are (or a piece raised)."""
        with self.lock:
            task = None if self.failed.is_set() else next(self.taken, None)
        return None if task is None else self.tasks[task]

    def work(self) -> None:
        """Run tasks until none is left. Tasks are taken in list order, so the piece a task
        waits for was taken earlier by a thread that waits for nothing later: no deadlock."""
        while (task := self.next_task()) is not None:
            chunk, k = task
            try:
                if k:
                    self.done[chunk][k - 1].wait()
                if not self.codes[chunk] and not self.failed.is_set():
                    last = k == self.n_pieces - 1
                    begin, end = self.bounds[k], self.bounds[k + 1]
                    self.codes[chunk] = self.run(chunk, begin, end, self.finish and last)
            except BaseException:
                self.failed.set()
                raise
            finally:
                self.done[chunk][k].set()
