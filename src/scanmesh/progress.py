"""Progress on long work: a line on stderr that updates in place, only on a TTY."""

from __future__ import annotations

import sys
import threading
import time


class Progress:
    """Report progress of a named stage; silent when ``quiet`` or stderr is not a TTY.

    Use as ``with Progress("reading", total=n) as p: ... p.advance(k)``. Updates are
    throttled to 10 per second so they cost nothing in hot loops that report in chunks.
    """

    enabled_default: bool | None = None  # set by the CLI's --quiet; None = decide by TTY

    def __init__(self, stage: str, total: int | None = None, *, quiet: bool = False) -> None:
        self.stage = stage
        self.total = total
        self.done = 0
        enabled = Progress.enabled_default
        if enabled is None:
            enabled = sys.stderr.isatty()
        self.enabled = enabled and not quiet
        self._start = time.perf_counter()
        self._last = 0.0

    def __enter__(self) -> Progress:
        self._show(force=True)
        if self.enabled:
            # a stage that reports nothing for a while (one long kernel, a JIT compile)
            # still shows its elapsed time ticking
            self._stop = threading.Event()
            self._ticker = threading.Thread(target=self._tick, daemon=True)
            self._ticker.start()
        return self

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            self._show()

    def advance(self, k: int = 1) -> None:
        self.done += k
        self._show()

    def _show(self, *, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.1:
            return
        self._last = now
        elapsed = now - self._start
        if self.total:
            frac = min(self.done / self.total, 1.0)
            eta = f", {elapsed / frac - elapsed:.0f} s left" if 0 < frac < 1 and elapsed > 1 else ""
            text = f"{self.stage}: {100 * frac:5.1f}%{eta}"
        else:
            text = f"{self.stage}: {elapsed:.1f} s"
        sys.stderr.write("\r\x1b[K" + text)
        sys.stderr.flush()

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self._stop.set()
            self._ticker.join()
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()
