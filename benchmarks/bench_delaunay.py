"""2-D Delaunay: scanmesh ``delaunay`` (dnc) against Triangle and scipy.spatial.Delaunay (Qhull).

Run: ``./dev python -m benchmarks.bench_delaunay [--repeats 5] [--quick]``.

Every distribution is timed with all tools in the same run, interleaved (ours, Triangle,
scipy per repeat), median of ``--repeats``. scipy runs in a subprocess with a timeout
where it may not finish (points on a circle). Separately reported: numba compile time of
the first call (empty cache), the first call of a fresh process that loads the on-disk
cache (goal < 1 s at 10^4 points), and the peak memory growth (VmHWM) of one call at
10^6 points in a fresh process (after a warm-up call; the mark is reset first),
ours against Triangle's. Prints markdown tables.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from benchmarks.harness import first_call_seconds, fmt_time, importable, timed, versions

SCIPY_TIMEOUT = 60.0


def _uniform(n):
    return np.random.default_rng(0).random((n, 2))


def _clusters(n):
    rng = np.random.default_rng(1)
    centres = rng.random((100, 2))
    return centres[rng.integers(0, 100, n)] + rng.normal(scale=0.01, size=(n, 2))


def _grid(n):
    w = round(np.sqrt(n))
    x, y = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(w, dtype=np.float64))
    return np.column_stack([x.ravel(), y.ravel()])


def _circle(n):
    t = np.random.default_rng(2).random(n) * 2 * np.pi
    return np.vstack([np.column_stack([np.cos(t), np.sin(t)]), [[0.0, 0.0]]])


GENERATORS = {"uniform": _uniform, "clusters": _clusters, "grid": _grid, "circle+centre": _circle}
CASES = [
    ("uniform", 10**4),
    ("uniform", 10**5),
    ("uniform", 10**6),
    ("clusters", 10**6),
    ("grid", 10**6),
    ("circle+centre", 10**5),
]


def _run_ours(P):
    from scanmesh.delaunay2d import delaunay

    return delaunay(P)


def _run_triangle(P):
    import triangle

    return triangle.triangulate({"vertices": P}, "Q")  # plain Delaunay, quiet, no refinement


def _run_scipy(P):
    from scipy.spatial import Delaunay

    return Delaunay(P)


_SUBPROCESS_SCIPY = """
import sys, time, numpy as np
from scipy.spatial import Delaunay
P = np.load(sys.argv[1])
t = time.perf_counter(); Delaunay(P); print(time.perf_counter() - t)
"""


def _timed_scipy_subprocess(P, timeout):
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "p.npy")
        np.save(path, P)
        try:
            out = subprocess.run(
                [sys.executable, "-c", _SUBPROCESS_SCIPY, path], capture_output=True, text=True, timeout=timeout, check=True
            )
        except subprocess.TimeoutExpired:
            return None
        return float(out.stdout.strip())


def _speed_table(repeats, cases):
    rows = []
    has_tri = importable("triangle")
    for dist, n in cases:
        P = GENERATORS[dist](n)
        _run_ours(_uniform(1000))  # compile / load the cache outside the timings
        ours, tri, sci = [], [], []
        scipy_note = ""
        for _ in range(repeats):
            ours.append(timed(_run_ours, P)[0])
            if has_tri:
                tri.append(timed(_run_triangle, P)[0])
            if dist == "circle+centre":
                if scipy_note:
                    continue
                t = _timed_scipy_subprocess(P, SCIPY_TIMEOUT)
                if t is None:
                    scipy_note = f"no answer in {SCIPY_TIMEOUT:.0f} s"
                else:
                    sci.append(t)
            else:
                sci.append(timed(_run_scipy, P)[0])
        mo = float(np.median(ours))
        mt = float(np.median(tri)) if tri else None
        ms = float(np.median(sci)) if sci else None
        rows.append(
            (
                dist,
                f"{len(P):,}",
                fmt_time(mo),
                fmt_time(mt),
                fmt_time(ms) if ms is not None else scipy_note or "—",
                f"{mo / mt:.2f}x" if mt else "—",
                f"{ms / mo:.1f}x" if ms else "—",
                f"{len(P) / mo / 1e6:.2f}",
            )
        )
        print(f"  {dist} {len(P)}: ours {fmt_time(mo)}, triangle {fmt_time(mt)}, scipy {fmt_time(ms)}", file=sys.stderr, flush=True)
    head = "| points | n | scanmesh dnc | Triangle | scipy (Qhull) | dnc / Triangle | scipy / dnc | Mpts/s |"
    lines = [head, "|" + "---|" * 8]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


_FIRST_CALL = """
import time, numpy as np
t = time.perf_counter()
from scanmesh.delaunay2d import delaunay
delaunay(np.random.default_rng(0).random((10**4, 2)))
print(time.perf_counter() - t)
"""


_MEMORY = """
import sys, numpy as np
def status(key):
    for line in open('/proc/self/status'):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
tool = sys.argv[1]
P = np.random.default_rng(0).random((10**6, 2))
if tool == 'ours':
    from scanmesh.delaunay2d import delaunay as run
    run(P[:1000])
else:
    import triangle
    run = lambda P: triangle.triangulate({'vertices': P}, 'Q')
    run(P[:1000])
with open('/proc/self/clear_refs', 'w') as f:
    f.write('5')  # reset the high-water mark to the current resident size
before = status('VmRSS')
r = run(P)
print(status('VmHWM') - before)
"""


def _memory_growth(tool):
    out = subprocess.run([sys.executable, "-c", _MEMORY, tool], capture_output=True, text=True, check=True)
    return int(out.stdout) / 2**20


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="only the 10^4 and 10^5 cases, 3 repeats")
    args = parser.parse_args(argv)
    cases = CASES[:2] + CASES[-1:] if args.quick else CASES
    repeats = 3 if args.quick else args.repeats

    print(f"# Delaunay 2-D, median of {repeats}, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs; {versions('scipy', 'triangle')}\n")
    print(_speed_table(repeats, cases))
    cold, warm = first_call_seconds(_FIRST_CALL, runs=4)
    print(f"\nnumba: first call at 10^4 points with an empty cache (compile) {cold:.2f} s; ")
    print(f"first call in a fresh process reusing the on-disk cache {warm:.2f} s (goal < 1 s)\n")
    if importable("triangle"):
        ours, tri = _memory_growth("ours"), _memory_growth("triangle")
        print("| peak memory growth, 10^6 uniform | scanmesh dnc | Triangle | ratio |")
        print("|---|---|---|---|")
        print(f"| VmHWM | {ours:.0f} MiB | {tri:.0f} MiB | {ours / tri:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
