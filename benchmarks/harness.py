"""What the benchmarks share: timing one call or interleaved rounds of several, formatting
times, which peers import, the versions heading."""

from __future__ import annotations

import time

import numpy as np


def timed(fn, *args):
    """``(seconds, result)`` of one call ``fn(*args)``, wall clock."""
    start = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - start, out


def interleaved(cases: dict, repeats: int) -> tuple[dict, dict]:
    """``(median seconds, last result)`` per case of ``cases`` (name -> zero-argument callable),
    over ``repeats`` rounds that each run every case once, in turn (so the load of a shared
    machine falls on all of them alike)."""
    seconds: dict = {name: [] for name in cases}
    last = {}
    for _ in range(repeats):
        for name, fn in cases.items():
            start = time.perf_counter()
            last[name] = fn()
            seconds[name].append(time.perf_counter() - start)
    return {name: float(np.median(s)) for name, s in seconds.items()}, last


def fmt_time(seconds: float | None) -> str:
    """``"12.3 ms"`` below a second, ``"1.23 s"`` above, ``"—"`` for None."""
    if seconds is None:
        return "—"
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def versions(*peers: str) -> str:
    """``"numpy 2.4.6, numba 0.68.1, scipy 1.17.1, ..."``: numpy, numba and ``peers`` (distribution
    names), ``"NAME not installed"`` for missing ones. Read from the package metadata, so no
    peer is imported (Open3D's import alone takes seconds, and fails without libusb)."""
    from importlib.metadata import PackageNotFoundError, version

    parts = []
    for name in ("numpy", "numba", *peers):
        try:
            parts.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            parts.append(f"{name} not installed")
    return ", ".join(parts)


def importable(name: str) -> bool:
    """Whether the peer module ``name`` imports here (Open3D raises OSError without libusb)."""
    import importlib

    try:
        importlib.import_module(name)
    except (ImportError, OSError):
        return False
    return True


def fresh_runs(script: str, *args: str, runs: int = 2) -> list[str]:
    """Standard output of ``runs`` fresh Python processes, one after the other, each running
    ``python -c script args...`` with one new numba cache directory between them: the first
    compiles into the empty cache, the later ones load what it wrote."""
    import os
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        command = [sys.executable, "-c", script, *args]
        return [subprocess.run(command, env=env, capture_output=True, text=True, check=True).stdout for _ in range(runs)]


def first_call_seconds(script: str, *args: str, runs: int = 3) -> tuple[float, float]:
    """``(cold, warm)`` seconds that ``script`` prints (its own timing of a first call) in
    :func:`fresh_runs`: the first run's (numba compiles into the empty cache), and the
    fastest of the ``runs - 1`` later ones (the cache loaded)."""
    cold, *warm = map(float, fresh_runs(script, *args, runs=runs))
    return cold, min(warm)
