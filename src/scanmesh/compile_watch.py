"""Notice numba compiling: say so on a terminal, and count what was compiled.

Kernels compile on their first call in a process whose on-disk cache lacks them (a fresh
install, an upgrade, edited sources); later processes load the cache. numba fires its
``numba:compile`` event only for a real compile, never for a cache load, so a listener
on it tells a first run from a warm one without guessing.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

NOTICE = "compiling (first run only; later runs load the cache; 'scanmesh precompile' does every verb at once)"


@dataclass
class CompileLog:
    """What numba compiled since :func:`watch`: ``names`` (module.qualname, one per
    specialisation compiled, nested ones included) and whether the notice was shown."""

    announce: bool
    names: list[str] = field(default_factory=list)
    noticed: bool = False

    def started(self, name: str) -> None:
        self.names.append(name)
        if self.announce and not self.noticed:
            self.noticed = True
            sys.stderr.write(f"\r\x1b[K{NOTICE}\n")
            sys.stderr.flush()

    def summary(self) -> str:
        """``"compiled 12 specialisations of 9 kernels"`` (``"compiled nothing"`` when warm)."""
        if not self.names:
            return "compiled nothing"
        return f"compiled {len(self.names)} specialisations of {len(set(self.names))} kernels"


@contextmanager
def watch(*, announce: bool) -> Iterator[CompileLog]:
    """Record numba's compiles in this process while the block runs; ``announce`` writes
    :data:`NOTICE` to stderr once, at the first compile (for terminals: the caller decides)."""
    from numba.core import event

    log = CompileLog(announce)

    class _Listener(event.Listener):
        def on_start(self, ev):
            func = ev.data["dispatcher"].py_func
            log.started(f"{func.__module__}.{func.__qualname__}")

        def on_end(self, ev):
            pass

    listener = _Listener()
    event.register("numba:compile", listener)
    try:
        yield log
    finally:
        event.unregister("numba:compile", listener)
