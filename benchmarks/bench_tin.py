"""``scanmesh tin`` (tiled, on a 2-worker LocalCluster) against Triangle and scipy in memory.

Run: ``./dev python -m benchmarks.bench_tin [--points 1e7] [--repeats 3] [--check]``.

A synthetic survey (``scanmesh synth terrain``, LAZ, cached under ``--cache``) is
triangulated by the whole command ``scanmesh tin big.laz -o out/ --merge big.ply
--workers 2`` (start-up, cluster, decoding, bucketing, triangulation, writing, merging,
exit) and, in the same rounds, by Triangle (``triangle.triangulate``) and scipy's Qhull on the
same float64 points already in memory (read by laspy outside the timing, as the tools
cannot stream). Each tool runs in its own process (interleaved, median of
``--repeats``); the peak resident memory of each process is read from ``wait4`` (ours:
the client's, and each worker's from the command's summary line). One more run through
``scanmesh.tin``, untimed, gives the time of each stage. ``--check`` also compares the
merged triangles with ``scanmesh.delaunay`` in memory. ``--workers 1`` measures strong
scaling. Prints one markdown table with the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from benchmarks.harness import fmt_time, versions

_PEER = r"""
import sys, time, numpy as np, laspy
las = laspy.read(sys.argv[2])
xy = np.column_stack([las.x, las.y])
del las
t = time.perf_counter()
if sys.argv[1] == "triangle":
    import triangle
    out = triangle.triangulate({"vertices": xy}, "Q")["triangles"]
else:
    from scipy.spatial import Delaunay
    out = Delaunay(xy).simplices
print(time.perf_counter() - t, len(out))
"""


def _run(cmd: list[str]) -> tuple[float, int, str]:
    """(wall seconds, peak RSS bytes of the process, stdout)."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - start
    out = proc.stdout.read()
    if status != 0:
        raise RuntimeError(f"{cmd[:4]} failed: {proc.stderr.read()[-2000:]}")
    return seconds, usage.ru_maxrss * 1024, out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=float, default=1e7)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", default=tempfile.gettempdir())
    parser.add_argument("--peers", default="triangle,scipy", help="comma-separated peers to run (empty: none)")
    parser.add_argument("--check", action="store_true", help="compare the merged triangles with scanmesh.delaunay in memory")
    args = parser.parse_args(argv)
    n = int(args.points)
    survey = os.path.join(args.cache, f"scanmesh-bench-survey-{n}.laz")
    if not os.path.exists(survey):
        subprocess.run([sys.executable, "-m", "scanmesh.cli.main", "synth", "terrain", "--points", str(n), "-o", survey, "--quiet"], check=True)
    print(f"{versions('dask', 'distributed', 'lazrs', 'triangle', 'scipy')}; {n:,} survey points, {args.workers} workers\n")
    with tempfile.TemporaryDirectory(prefix="scanmesh-bench-tin-") as work:  # about 1 GB of outputs at 1e7
        _compare(args, n, survey, work)
    return 0


def _compare(args, n: int, survey: str, work: str) -> None:
    """Run ours and the peers in rounds on ``survey``, writing into ``work``; print the table."""
    out_dir, merged = os.path.join(work, "out"), os.path.join(work, "big.ply")
    ours_cmd = [sys.executable, "-m", "scanmesh.cli.main", "tin", survey, "-o", out_dir, "--merge", merged, "--workers", str(args.workers)]
    peers = [p for p in args.peers.split(",") if p]
    times: dict[str, list[float]] = {"scanmesh tin": [], **{p: [] for p in peers}}
    peaks: dict[str, list[int]] = {k: [] for k in times}
    for _ in range(args.repeats):
        seconds, rss, line = _run(ours_cmd)
        workers = line.rsplit("workers", 1)[1].replace(",", " ").split()  # the summary line ends "workers 390, 364"
        times["scanmesh tin"].append(seconds)
        peaks["scanmesh tin"].append(max([rss, *(float(w) * 2**20 for w in workers)]))
        for peer in peers:
            seconds, rss, _ = _run([sys.executable, "-c", _PEER, peer, survey])
            times[peer].append(seconds)
            peaks[peer].append(rss)
    base = float(np.median(times["scanmesh tin"]))
    print("| tool | median time | ratio to ours | peak memory per process | ratio |")
    print("|---|---:|---:|---:|---:|")
    ours_peak = float(np.median(peaks["scanmesh tin"]))
    for name in times:
        t, p = float(np.median(times[name])), float(np.median(peaks[name]))
        print(f"| {name} | {fmt_time(t)} | {t / base:.2f} | {p / 2**20:.0f} MB | {p / ours_peak:.2f} |")
    print("\nruns in order, seconds: " + "; ".join(f"{name} {' '.join(f'{t:.2f}' for t in ts)}" for name, ts in times.items()))
    summary = json.loads(_run([sys.executable, "-c", _OURS, survey, out_dir, merged, str(args.workers)])[2])
    print(f"\nours, one more run through scanmesh.tin: stages {summary['stages']}; tiles {summary['tiles']}; loaded {summary['loaded'] / n:.2f} x the points; "
          f"peaks MB client {summary['peak_client'] / 2**20:.0f}, workers {[round(p / 2**20) for p in summary['peak_workers']]}; "
          f"{n / base / args.workers / 1e3:.0f}k points/s per worker, whole command")  # fmt: skip
    if args.check:
        import laspy

        import scanmesh
        from scanmesh.tiled_tin.tile_files import read_index

        las = laspy.read(survey)
        ref = scanmesh.delaunay(np.column_stack([las.x, las.y])).triangles
        got = scanmesh.read(merged).faces
        same = _canonical(ref).tobytes() == _canonical(got).tobytes()
        print(f"\nexact: {len(got):,} tiled triangles {'equal' if same else 'DIFFER FROM'} the in-core {len(ref):,} "
              f"({read_index(out_dir)['triangles']:,} in the index)")  # fmt: skip


_OURS = r"""
import json, sys
import scanmesh
if __name__ == "__main__":
    s = scanmesh.tin(sys.argv[1], sys.argv[2], merge=sys.argv[3], workers=int(sys.argv[4]))
    print(json.dumps(s))
"""


def _canonical(T) -> np.ndarray:
    T = np.asarray(T, np.int64)
    low = np.argmin(T, axis=1)
    T = np.take_along_axis(T, (np.arange(3)[None, :] + low[:, None]) % 3, axis=1)
    return T[np.lexsort((T[:, 2], T[:, 1], T[:, 0]))]


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
