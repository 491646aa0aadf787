"""360-degree scans from inside a scene: scanmesh's spherical path against Open3D's Poisson and ball pivoting.

Run: ``./dev python -m benchmarks.bench_spherical [--repeats 3] [--quick | --large] [--scenes room street tunnel]
[--noise 0.005] [--dropout 0.01] [--max-range 30] [--no-open3d]``.

Scenes (:mod:`scanmesh.synthetic.scenes`, exact truth): a 6 x 4 x 3 m room with furniture,
40 m of street between facades under open sky, 60 m of round tunnel of radius 3 m. Each is
scanned from its own ``sensor_pose`` by three sensors (:mod:`scanmesh.synthetic.sensors`):
a terrestrial scanner at 1 x 1 degrees (1:1) and at 2 x 0.5 (1:4), and a rotating line
scanner with lines 2.25 degrees apart and points 0.15 apart along them (1:15), all over
elevations -60..+90, with 5 mm range noise, 1% dropouts and no return beyond 30 m (53k,
53k and 160k points in the room; about 10 minutes on 2 cores, most of it Open3D's).
``--large``: 0.6 x 0.6, 1.2 x 0.3 and the issue's line scanner, 1.5 x 0.1 (150k, 150k and
356k points; ball pivoting alone takes over a minute a scan there). Each scan comes organized (its row/column grid) and
unorganized (no grid, shuffled): the same points.

Per scene and sensor, in the same run and interleaved (one of each per repeat), median
seconds of ``--repeats``:

- scanmesh, ``reconstruct(cloud, method="spherical")`` on each of the two inputs; while
  the tree has no ``spherical`` method, ``method="surface"`` stands in and the heading says so;
- Open3D Poisson: normals estimated (KNN 30) and oriented towards the sensor
  (``orient_normals_towards_camera_location``), depth 10, the 5% lowest-density vertices
  trimmed, all inside the timing;
- Open3D ball pivoting: the same normals, radii 1, 2, 4, 8 x the mean nearest-neighbour
  distance.

Open3D sees the points without their grid, so it runs once per scan, not per input. The
figures (:class:`scanmesh.synthetic.ScanTruth`): coverage of the visible surface within
1 cm, the share of the rest within half a line step of a silhouette, faces off the truth
(centroid beyond 2% of its range from the scene), non-manifold edges and vertices,
boundary edges, boundary edges along the azimuth seam, vertices no face uses. The first
call of ours (numba compile or cache load) is made on a small scan first and reported
apart. ``--quick``: coarser sensors (13k to 40k points), one repeat.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from benchmarks.harness import fmt_time, importable, interleaved, versions

# (az step, el step) of the two terrestrial scanners, (line step, point step) of the line scanner
SIZES = {
    "quick": ((2.0, 2.0), (4.0, 1.0), (4.5, 0.3)),  # 13k, 13k, 40k points in the room
    "default": ((1.0, 1.0), (2.0, 0.5), (2.25, 0.15)),  # 53k, 53k, 160k
    "large": ((0.6, 0.6), (1.2, 0.3), (1.5, 0.1)),  # 150k, 150k, 356k: the line scan
}


def _sensors(size: str) -> dict:
    from scanmesh.synthetic import LineScanner, SphericalScanner

    one, four, line = SIZES[size]
    return {"TLS 1:1": SphericalScanner(*one), "TLS 1:4": SphericalScanner(*four), "line 1:15": LineScanner(*line)}


def _ours_method() -> str:
    from scanmesh.reconstruction import METHODS

    return "spherical" if "spherical" in METHODS else "surface"


def _open3d_cloud(cloud):
    """The points with KNN-30 normals turned towards the sensor, as Open3D wants them."""
    import open3d as o3d

    pcd = cloud.to_open3d()
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
    pcd.orient_normals_towards_camera_location(cloud.viewpoint[:3, 3])
    return pcd


def _poisson(cloud):
    import open3d as o3d

    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(_open3d_cloud(cloud), depth=10)
    density = np.asarray(density)
    mesh.remove_vertices_by_mask(density < np.quantile(density, 0.05))
    return mesh


def _ball_pivoting(cloud):
    import open3d as o3d

    pcd = _open3d_cloud(cloud)
    spacing = float(np.mean(pcd.compute_nearest_neighbor_distance()))
    radii = o3d.utility.DoubleVector([spacing * k for k in (1, 2, 4, 8)])
    return o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pcd, radii)


def _runners(organized, unorganized, method, with_open3d) -> dict:
    import scanmesh

    runs = {
        ("organized", f"scanmesh {method}"): lambda: scanmesh.reconstruct(organized, method=method, quiet=True),
        ("unorganized", f"scanmesh {method}"): lambda: scanmesh.reconstruct(unorganized, method=method, quiet=True),
    }
    if with_open3d:
        runs["either", "Open3D Poisson"] = lambda: _poisson(unorganized)
        runs["either", "Open3D ball pivoting"] = lambda: _ball_pivoting(unorganized)
    return runs


def _first_call(method: str) -> float:
    import scanmesh
    from scanmesh.synthetic import SphericalScanner, room, scan_scene

    small = scan_scene(room(), SphericalScanner(4.0, 4.0), noise=0.005, seed=0)
    t = time.perf_counter()
    scanmesh.reconstruct(small, method=method, quiet=True)
    scanmesh.reconstruct(small.with_(grid=None), method=method, quiet=True)
    return time.perf_counter() - t


def _rows(scene, label, sensor, args, method, with_open3d) -> list[str]:
    from scanmesh.geometry import Mesh
    from scanmesh.synthetic import ScanTruth, scan_scene

    options = dict(noise=args.noise, dropout=args.dropout, max_range=args.max_range, seed=0)
    organized = scan_scene(scene, sensor, **options)
    unorganized = scan_scene(scene, sensor, organized=False, **options)
    truth = ScanTruth(scene, sensor, max_range=args.max_range)
    times, meshes = interleaved(_runners(organized, unorganized, method, with_open3d), args.repeats)
    poisson = times.get(("either", "Open3D Poisson"))
    rows = []
    for (given, name), seconds in times.items():
        mesh = meshes[given, name]
        s = truth.score(mesh if isinstance(mesh, Mesh) else Mesh.from_open3d(mesh))
        ratio = "—" if poisson is None else f"{seconds / poisson:.2f}x"
        rows.append(
            f"| {scene.name} | {label} | {given} | {name} | {len(organized):,} | {s.faces:,} | {100 * s.coverage:.1f}% "
            f"| {100 * s.misses_at_silhouettes:.0f}% | {100 * s.off_truth:.2f}% | {s.nonmanifold_edges:,} / {s.nonmanifold_vertices:,} "
            f"| {s.boundary_edges:,} | {s.seam_boundary_edges:,} "
            f"| {s.unreferenced:,} | {fmt_time(seconds)} | {ratio} |"
        )
        print(f"  {scene.name} {label} {given} {name}: {fmt_time(seconds)}, coverage {100 * s.coverage:.1f}%", file=sys.stderr, flush=True)
    return rows


def main(argv=None):
    from scanmesh.synthetic import SCENES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="coarse sensors (13k-40k points), one repeat")
    size.add_argument("--large", action="store_true", help="the issue's sizes (150k-356k points; about 30 minutes)")
    parser.add_argument("--scenes", nargs="+", choices=sorted(SCENES), default=["room", "street", "tunnel"])
    parser.add_argument("--noise", type=float, default=0.005, help="range noise, metres (default 0.005)")
    parser.add_argument("--dropout", type=float, default=0.01, help="share of returns missing (default 0.01)")
    parser.add_argument("--max-range", type=float, default=30.0, help="no return beyond, metres (default 30)")
    parser.add_argument("--no-open3d", action="store_true")
    args = parser.parse_args(argv)
    if args.quick:
        args.repeats = 1
    size = "quick" if args.quick else "large" if args.large else "default"
    with_open3d = not args.no_open3d and importable("open3d")
    if with_open3d:
        import open3d as o3d

        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    method = _ours_method()
    stand_in = "" if method == "spherical" else " (no `spherical` method in this tree: `surface` stands in)"
    first = _first_call(method)
    load = os.getloadavg()[0]
    rows = [row for name in args.scenes for label, sensor in _sensors(size).items()
            for row in _rows(SCENES[name](), label, sensor, args, method, with_open3d)]
    # the table after every run: Open3D's Poisson prints its warnings on standard output
    print(f"# 360-degree scans from inside, median of {args.repeats}, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs; "
          f"{versions('scipy', 'open3d')}; load average {load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end\n")
    print(f"scanmesh `reconstruct(cloud, method=\"{method}\")`{stand_in}; noise {1000 * args.noise:g} mm, dropouts "
          f"{100 * args.dropout:g}%, max range {args.max_range:g} m; first calls of ours (both inputs, small scan): {first:.2f} s\n")
    print("| scene | sensor | input | method | points | faces | coverage ≤ 1 cm | misses at silhouettes | faces off truth | non-manifold edges / vertices "
          "| boundary edges | seam boundary edges | unreferenced | time (median) | time / Poisson |")
    print("|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
