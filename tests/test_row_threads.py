"""split_rows: two halves on two threads, the same result as one call; safe from its own thread and after fork."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from scanmesh import row_threads


def _record(out, lo, hi):
    out[lo:hi] = np.arange(lo, hi) * 2 + 1


def test_halves_cover_every_row_once():
    out = np.zeros(5000, np.int64)
    row_threads.split_rows(_record, len(out), out, minimum=2)
    np.testing.assert_array_equal(out, np.arange(5000) * 2 + 1)


def test_small_batches_stay_on_the_calling_thread():
    seen = []
    row_threads.split_rows(lambda lo, hi: seen.append(threading.current_thread().name), 10)
    assert seen == [threading.current_thread().name]


def test_wider_rows_split_from_fewer_rows():
    assert row_threads.rows_worth_splitting(row_threads.SPLIT_WIDTH) == row_threads.SPLIT_MIN
    assert row_threads.rows_worth_splitting(4 * row_threads.SPLIT_WIDTH) == row_threads.SPLIT_MIN // 4
    widths = [1, 5, 17, 33, 65, 10**9]
    minima = [row_threads.rows_worth_splitting(w) for w in widths]
    assert minima == sorted(minima, reverse=True) and min(minima) == 2


def test_a_call_from_the_worker_thread_runs_serially():
    # the second half runs on the pool's thread; a nested split there must not wait on itself
    out = np.zeros(64, np.int64)

    def nested(lo, hi):
        row_threads.split_rows(lambda a, b: _record(out[lo:hi], a, b), hi - lo, minimum=2)

    row_threads.split_rows(nested, 64, minimum=2)
    assert np.all(out > 0)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")
def test_a_forked_child_starts_its_own_thread():
    out = np.zeros(8, np.int64)
    row_threads.split_rows(_record, 8, out, minimum=2)  # the parent's pool exists
    pid = os.fork()
    if pid == 0:  # child: would hang on the parent's vanished thread without the fork hook
        code = 1
        try:
            child = np.zeros(8, np.int64)
            row_threads.split_rows(_record, 8, child, minimum=2)
            code = 0 if np.array_equal(child, out) else 1
        finally:
            os._exit(code)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
            return
        time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    pytest.fail("split_rows hung in a forked child")
