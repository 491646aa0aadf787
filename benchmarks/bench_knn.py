"""k nearest neighbours: scanmesh ``PointIndex`` (voxel grid) against scipy's ``cKDTree``.

Run: ``./dev python -m benchmarks.bench_knn [--repeats 7] [--quick]``.

Inputs: the vertices used by the faces of the bunny, horse and dragon (loaded as
``bench_reconstruct`` does), the ISPRS LiDAR sample (``samp11-utm.pcd``, all returns) and
a Kinect frame (``capture0001.pcd``, its finite points) from ``../shared/data``. Cases:
build + query of every point with k = 17 (the reconstruction's neighbour table), and,
on the index built once, queries of 5,000 of the points with k = 33 and 65 (the ring
recomputation). Peers in the same run, interleaved per repeat, median of ``--repeats``:
cKDTree with its defaults, and cKDTree(leafsize=32, balanced_tree=False,
compact_nodes=False); each on 1 and 2 threads (``workers``). Every answer's distances are
checked equal to the default tree's. Reported apart: numba compile time (first call with
an empty cache) and the first call of a fresh process with the cache warm.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from scipy.spatial import cKDTree

from benchmarks.bench_reconstruct import DATA, _load
from benchmarks.harness import first_call_seconds, fmt_time, interleaved, versions

SUBSET = 5000
SCANS = {
    "lidar": "lidar_terrain/samp11-utm.pcd",
    "kinect": "kinect_pairwise/capture0001.pcd",
}
TUNED = {"leafsize": 32, "balanced_tree": False, "compact_nodes": False}


def _points(name):
    """``(n, 3) float64`` points of an input, or None when its file is absent."""
    if name in SCANS:
        path = DATA / SCANS[name]
        if not path.is_file():
            return None
        from scanmesh import read

        pts = np.asarray(read(path).points, dtype=np.float64)
        pts = pts[np.isfinite(pts).all(axis=1)]
        return np.ascontiguousarray(pts - pts.min(axis=0))  # UTM: a local origin
    try:
        return _load(name)[0]
    except FileNotFoundError:
        return None


def _cases(pts, workers):
    """name -> zero-argument callable returning the distances, for one input."""
    from scanmesh.grid_neighbours import PointIndex

    rows = np.random.default_rng(0).choice(len(pts), min(SUBSET, len(pts)), replace=False)
    sub = pts[rows]
    kdw = -1 if workers > 1 else 1
    ours = PointIndex(pts)
    tree, tuned = cKDTree(pts), cKDTree(pts, **TUNED)
    return {
        ("k=17 all, build + query", "scanmesh grid"): lambda: PointIndex(pts).query(pts, k=17, workers=workers)[0],
        ("k=17 all, build + query", "cKDTree"): lambda: cKDTree(pts).query(pts, k=17, workers=kdw)[0],
        ("k=17 all, build + query", "cKDTree tuned"): lambda: cKDTree(pts, **TUNED).query(pts, k=17, workers=kdw)[0],
        ("k=33, 5,000 queries", "scanmesh grid"): lambda: ours.query(sub, k=33, workers=workers)[0],
        ("k=33, 5,000 queries", "cKDTree"): lambda: tree.query(sub, k=33, workers=kdw)[0],
        ("k=33, 5,000 queries", "cKDTree tuned"): lambda: tuned.query(sub, k=33, workers=kdw)[0],
        ("k=65, 5,000 queries", "scanmesh grid"): lambda: ours.query(sub, k=65, workers=workers)[0],
        ("k=65, 5,000 queries", "cKDTree"): lambda: tree.query(sub, k=65, workers=kdw)[0],
        ("k=65, 5,000 queries", "cKDTree tuned"): lambda: tuned.query(sub, k=65, workers=kdw)[0],
    }


def _table(names, repeats):
    from scanmesh.grid_neighbours import PointIndex

    head = "| input | n | case | threads | scanmesh grid | cKDTree | cKDTree tuned | grid / best tree | build (grid, tree) |"
    lines = [head, "|" + "---|" * 9]
    for name in names:
        pts = _points(name)
        if pts is None:
            print(f"  {name}: data not found under {DATA}, skipped", file=sys.stderr)
            continue
        index = PointIndex(pts)
        index.query(pts[:100], k=17, workers=2)  # compile / load the cache outside the timings
        build, _ = interleaved({"grid": lambda p=pts: PointIndex(p), "tree": lambda p=pts: cKDTree(p)}, repeats)
        for workers in (1, 2):
            cases = _cases(pts, workers)
            seconds, last = interleaved(cases, repeats)
            for case in dict.fromkeys(c for c, _ in cases):
                np.testing.assert_array_equal(last[case, "scanmesh grid"], last[case, "cKDTree"])
                ours, kd, tuned = (seconds[case, peer] for peer in ("scanmesh grid", "cKDTree", "cKDTree tuned"))
                lines.append(
                    f"| {name} ({index.backend}) | {len(pts):,} | {case} | {workers} | {fmt_time(ours)} | {fmt_time(kd)} "
                    f"| {fmt_time(tuned)} | {ours / min(kd, tuned):.2f}x | {fmt_time(build['grid'])}, {fmt_time(build['tree'])} |"
                )
            print(f"  {name} workers={workers} done", file=sys.stderr, flush=True)
    return "\n".join(lines)


_FIRST_CALL = """
import time, numpy as np
t = time.perf_counter()
from scanmesh.grid_neighbours import PointIndex
p = np.random.default_rng(0).normal(size=(10**4, 3))
p /= np.linalg.norm(p, axis=1, keepdims=True)
PointIndex(p).query(p, k=17)
print(time.perf_counter() - t)
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--quick", action="store_true", help="bunny and dragon only, 3 repeats")
    args = parser.parse_args(argv)
    names = ["bunny", "dragon"] if args.quick else ["bunny", "horse", "dragon", "lidar", "kinect"]
    repeats = 3 if args.quick else args.repeats
    load = os.getloadavg()[0]
    print(
        f"# k nearest neighbours, median of {repeats}, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs, "
        f"load {load:.2f}; {versions('scipy')}\n"
    )
    print(_table(names, repeats))
    cold, warm = first_call_seconds(_FIRST_CALL, runs=4)
    print(f"\nnumba: first build + query (10^4 points, k = 17) with an empty cache (compile) {cold:.2f} s;")
    print(f"first call in a fresh process reusing the on-disk cache {warm:.2f} s\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
