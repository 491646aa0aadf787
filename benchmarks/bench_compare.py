"""Point-to-mesh distance on the bunny: scanmesh's BVH against Open3D and trimesh.

Run: ``./dev python -m benchmarks.bench_compare [--repeats 5] [--points 200000]``.

Query points: ``--points`` area-weighted samples of bun_zipper.ply moved off the surface
by Gaussian noise of 0.1% of the bbox diagonal. scanmesh ``point_to_mesh_distance``
(float64, one thread, BVH built inside the call) against Open3D
``RaycastingScene.compute_distance`` (float32, Embree; scene built inside the timing; one
thread and all threads) and trimesh ``proximity.closest_point`` (on a 10,000-point subset,
it is slow). Interleaved, median of ``--repeats``; agreement with each peer as the largest
absolute difference in % of the diagonal. Also one whole ``compare(bunny, bunny)``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from .bench_smooth import BUNNY
from .harness import fmt_time, timed

TRIMESH_POINTS = 10_000


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--points", type=int, default=200_000)
    args = parser.parse_args(argv)
    import scanmesh
    from scanmesh.metrics import compare, point_to_mesh_distance
    from scanmesh.metrics.sampling import sample_surface

    if not BUNNY.is_file():
        print(f"bench_compare: {BUNNY} not found; skipped")
        return 0
    mesh = scanmesh.read(BUNNY)
    V, F = np.array(mesh.vertices), np.array(mesh.faces)
    diagonal = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    rng = np.random.default_rng(0)
    P = sample_surface(V, F, args.points, seed=1) + rng.normal(scale=1e-3 * diagonal, size=(args.points, 3))
    first, _ = timed(lambda: point_to_mesh_distance(P[:100], mesh))

    runs = {"scanmesh point_to_mesh_distance": (lambda: point_to_mesh_distance(P, mesh)[0], len(P))}
    peer_versions = []
    try:
        import open3d as o3d

        def o3d_run(threads):
            def run():
                scene = o3d.t.geometry.RaycastingScene()
                scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
                return scene.compute_distance(o3d.core.Tensor(P.astype(np.float32)), nthreads=threads).numpy()

            return run

        runs["Open3D compute_distance, 1 thread"] = (o3d_run(1), len(P))
        runs[f"Open3D compute_distance, {os.cpu_count()} threads"] = (o3d_run(0), len(P))
        peer_versions.append(f"open3d {o3d.__version__}")
    except ImportError:
        peer_versions.append("open3d not available")
    try:
        import trimesh

        tm = trimesh.Trimesh(V, F, process=False)
        trimesh.proximity.closest_point(tm, P[:10])  # needs rtree
        runs[f"trimesh closest_point ({TRIMESH_POINTS:,} points)"] = (
            lambda: trimesh.proximity.closest_point(tm, P[:TRIMESH_POINTS])[1],
            TRIMESH_POINTS,
        )
        peer_versions.append(f"trimesh {trimesh.__version__}")
    except ImportError as exc:
        peer_versions.append(f"trimesh proximity unavailable ({exc})")

    times = {name: [] for name in runs}
    result = {}
    for _ in range(args.repeats):
        for name, (fn, _n) in runs.items():
            t, result[name] = timed(fn)
            times[name].append(t)
    ours = result["scanmesh point_to_mesh_distance"]
    median = {name: float(np.median(ts)) for name, ts in times.items()}
    per_point = {name: median[name] / runs[name][1] for name in runs}
    base = per_point["scanmesh point_to_mesh_distance"]
    import numba

    print(
        f"# Point-to-mesh distance, bunny {len(F):,} faces, {len(P):,} points, median of {args.repeats}, "
        f"{time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; "
        f"numpy {np.__version__}, numba {numba.__version__}, {', '.join(peer_versions)}\n"
    )
    print("| run | points | time | µs / point | this / scanmesh per point | max abs diff vs scanmesh (% diag) |")
    print("|---|---|---|---|---|---|")
    for name in runs:
        n = runs[name][1]
        diff = np.abs(np.asarray(result[name], dtype=np.float64) - ours[:n]).max() / diagonal * 100
        print(
            f"| {name} | {n:,} | {fmt_time(median[name])} | {per_point[name] * 1e6:.2f} | {per_point[name] / base:.2f}x | {diff:.2e} |"
        )
    whole = [timed(lambda: compare(mesh, mesh))[0] for _ in range(3)]
    print(f"\nfirst scanmesh call (numba compile or on-disk cache load): {fmt_time(first)}")
    print(f"compare(bunny, bunny), 200,000 samples each way + vertices: {fmt_time(float(np.median(whole)))} (median of 3)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
