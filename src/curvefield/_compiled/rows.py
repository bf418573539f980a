"""Batches over threads: the compiled kernels compute a run of rows, Python spreads the runs.

Every row of a batch is independent (one query point), and the kernels release the GIL
(``nogil=True``), so a batch is split into runs of consecutive rows computed at once on a
pool of Python threads. This replaces numba's ``parallel=True``: its parallel lowering
cost ~20 s of compiling per entry point on a cold cache, and a thread pool gives the same
speed on batches of hundreds of points or more. A row's values do not depend on how the
rows were split (bit for bit: each row is computed by the same code on its own scratch).

The threads: ``NUMBA_NUM_THREADS`` (numba's own setting, all cores by default), or
:func:`set_threads`.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["PARALLEL_MIN_POINTS", "MIN_ROWS_PER_RUN", "threads", "set_threads", "runs_for", "run_rows"]

#: Batches smaller than this run on the calling thread (no thread hop).
PARALLEL_MIN_POINTS = 64
#: The smallest run handed to a thread (a hop costs ~20-50 us, ~10 points of work).
MIN_ROWS_PER_RUN = 128
#: Runs per thread in a large batch (load balance: points near a curve's centre of
#: curvature cost more than others).
RUNS_PER_THREAD = 4

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_threads: int | None = None


def threads() -> int:
    """The threads a batch is spread over: :func:`set_threads`, else ``NUMBA_NUM_THREADS``
    (default: the machine's cores)."""
    if _threads is not None:
        return _threads
    try:
        from numba import config

        return max(1, int(config.NUMBA_NUM_THREADS))
    except Exception:  # numba missing: no kernel runs anyway
        return max(1, os.cpu_count() or 1)


def set_threads(n: int | None) -> None:
    """Spread batches over ``n`` threads (``None``: back to ``NUMBA_NUM_THREADS``)."""
    global _threads, _pool, _pool_size
    if n is not None and (not isinstance(n, int) or isinstance(n, bool) or n < 1):
        raise ValueError(f"n must be a positive int or None, got {n!r}")
    with _lock:
        _threads = n
        if _pool is not None:
            _pool.shutdown(wait=False)
            _pool, _pool_size = None, 0


def _get_pool(workers: int) -> ThreadPoolExecutor:
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < workers:
            if _pool is not None:
                _pool.shutdown(wait=False)  # its queued work still runs
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="curvefield")
            _pool_size = workers
        return _pool


def runs_for(N: int) -> int:
    """How many runs a batch of ``N`` rows is split into (1: on the calling thread)."""
    if N < PARALLEL_MIN_POINTS:
        return 1
    n = threads()
    if n <= 1:
        return 1
    return max(1, min(RUNS_PER_THREAD * n, N // MIN_ROWS_PER_RUN))


def run_rows(fn, args: tuple, N: int) -> int:
    """``fn(*args, lo, hi)`` over the rows ``0:N`` in runs; the OR of the returned ints.

    ``fn`` returns an int status (or None, counted as 0). The calling thread and
    ``threads() - 1`` pool threads take the runs in turn from one queue (whoever is free
    takes the next), so a slow run does not hold the others up.
    """
    runs = runs_for(N)
    if runs <= 1:
        return fn(*args, 0, N) or 0
    todo = iter([(c * N // runs, (c + 1) * N // runs) for c in range(runs)])
    take = threading.Lock()

    def work() -> int:
        status = 0
        while True:
            with take:
                run = next(todo, None)
            if run is None:
                return status
            status |= fn(*args, *run) or 0

    helpers = min(threads(), runs) - 1
    pool = _get_pool(helpers)
    futures = [pool.submit(work) for _ in range(helpers)]
    status = work()
    for f in futures:
        status |= f.result()
    return status
