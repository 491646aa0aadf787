"""Row-parallel kernels on two threads: half the rows each, the same result as on one.

Threads, not numba's ``prange``: OpenMP's workers spin after each parallel region, which
on a loaded machine measured slower than serial; a thread that is not scheduled here
only makes the call as slow as serial.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

# rows (or tree queries) below which a second thread costs more than it saves (273
# points, 33 neighbours from a cKDTree: 1.3 ms on one thread, 2.6 ms on two). The surface
# reconstruction given normals, interleaved medians of 9 at load 1.3, at 4096 / 2048 /
# 1024 / 512: dragon_res4 67.3 / 69.8 / 64.0 / 69.5 ms, bunny 208 / 198 / 196 / 204 ms
SPLIT_MIN = 1024
# the neighbours per row SPLIT_MIN was measured at: a row of more costs about in proportion
SPLIT_WIDTH = 17
_WORKER = "scanmesh-rows"
_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _forget_pool() -> None:
    """In a forked child the pool's thread does not exist: start a new one there."""
    global _POOL, _POOL_LOCK
    _POOL, _POOL_LOCK = None, threading.Lock()


os.register_at_fork(after_in_child=_forget_pool)


def split_rows(kernel, s: int, *args, minimum: int = SPLIT_MIN) -> None:
    """``kernel(*args, lo, hi)`` over rows ``0 .. s - 1``, the second half on a second thread
    (a second core, when one is free; ``kernel`` must release the GIL, e.g. an
    ``njit(nogil=True)`` function) when there are at least ``minimum`` rows. Rows must be
    independent: each call writes only the outputs of rows ``lo .. hi - 1``, so the result
    does not depend on the split."""
    if s < minimum or threading.current_thread().name.startswith(_WORKER):
        kernel(*args, 0, s)
        return
    pending = _pool().submit(kernel, *args, s // 2, s)
    kernel(*args, 0, s // 2)
    pending.result()


def rows_worth_splitting(width: int) -> int:
    """The ``minimum`` of :func:`split_rows` for rows of ``width`` neighbours each (a k-nearest
    query, a Delaunay ring): SPLIT_MIN rows of SPLIT_WIDTH, fewer of more (a width below 1
    counts as 1). Measured on the dragon_res4 rings recomputed with 33 and 65 neighbours
    (569 and 395 rows): 1.13 and 1.38 ms on one thread, 0.97 and 0.96 ms on two."""
    return max(2, SPLIT_MIN * SPLIT_WIDTH // max(width, 1))


def _pool() -> ThreadPoolExecutor:
    """The second thread, started on first use and kept: starting one per call cost 100 us
    against 24 us for a call on a running one (measured), and a reconstruction makes a
    dozen calls. A call from that thread itself runs serially (it would wait on itself)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(1, thread_name_prefix=_WORKER)
        return _POOL


def query_workers(queries: int, minimum: int = SPLIT_MIN) -> int:
    """cKDTree ``workers`` for a batch of ``queries`` points: all cores from ``minimum``
    queries on, else one (scipy starts its threads on every call)."""
    return -1 if queries >= minimum else 1
