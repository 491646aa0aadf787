"""Progress lines: only when enabled, updated in place, ticking through a silent stage."""

from __future__ import annotations

import io
import sys
import time

from scanmesh.progress import Progress


def test_a_silent_stage_keeps_ticking(monkeypatch):
    monkeypatch.setattr(Progress, "enabled_default", True)
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    line = "\r\x1b[Kcompiling: "
    with Progress("compiling"):
        deadline = time.monotonic() + 60  # waits for the ticks, however loaded the machine
        while stream.getvalue().count(line) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
    err = stream.getvalue()
    assert err.count(line) >= 3  # the first line and at least two ticks
    assert err.endswith("\r\x1b[K")  # the line is cleared at the end


def test_quiet_or_disabled_writes_nothing(monkeypatch, capsys):
    monkeypatch.setattr(Progress, "enabled_default", False)
    with Progress("stage", total=10) as progress:
        progress.advance(5)
    monkeypatch.setattr(Progress, "enabled_default", True)
    with Progress("stage", total=10, quiet=True) as progress:
        progress.advance(5)
    assert capsys.readouterr().err == ""


def test_a_counted_stage_shows_its_share(monkeypatch, capsys):
    monkeypatch.setattr(Progress, "enabled_default", True)
    with Progress("reading", total=4) as progress:
        progress.advance(2)
        time.sleep(0.15)
        progress.advance(1)
    assert " 75.0%" in capsys.readouterr().err
