"""Timing helpers the benchmarks share."""

from __future__ import annotations

import time


def timed(fn, *args):
    """``(seconds, result)`` of one call ``fn(*args)``, wall clock."""
    start = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - start, out


def fmt_time(seconds: float | None) -> str:
    """``"12.3 ms"`` below a second, ``"1.23 s"`` above, ``"—"`` for None."""
    if seconds is None:
        return "—"
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"
