"""Where and how a report was made: machine, date, library versions and the command."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

PACKAGES = ("scanmesh", "numpy", "scipy", "numba", "open3d")


def cpu_model() -> str:
    """The processor's model name (from ``/proc/cpuinfo`` on Linux), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def package_versions() -> dict[str, str]:
    """Installed version of each of :data:`PACKAGES` (``"not installed"`` when absent)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def source_revision() -> str | None:
    """The git commit of the scanmesh sources (with ``+changes`` when the tree is edited), if they are a checkout."""
    here = Path(__file__).resolve().parents[1]  # the whole package, not only the report's folder
    try:
        commit = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True, timeout=5, check=False)
        if commit.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "."], capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return commit.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def environment(argv: list[str] | None = None) -> dict[str, object]:
    """Facts for the report's header, JSON-ready.

    ``argv``: the command's arguments after the program name (default ``sys.argv[1:]``);
    the command is written as ``scanmesh`` followed by them, shell-quoted, so it can be
    pasted to rerun the report.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        load = "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        load = "unknown"
    return {
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{cpu_model()}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.release()}",
        "load": load,
        "versions": package_versions(),
        "revision": source_revision(),
        "command": shlex.join(["scanmesh", *args]),
        "cwd": os.getcwd(),
    }
