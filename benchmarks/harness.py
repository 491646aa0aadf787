"""What the benchmarks share: timing one call, formatting times, which peers import, the versions heading."""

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
