"""Closed-object reconstruction: scanmesh ``reconstruct_surface`` against Open3D ball pivoting.

Run: ``./dev python -m benchmarks.bench_reconstruct [--repeats 5] [--poisson] [--quick] [--inputs NAME ...]``.

Inputs: the vertices used by the faces of Stanford's bunny (``bun_zipper.ply``), the
Georgia Tech horse, the Igea head scan and the dragon (``dragon_small.obj``) from
``../shared/data``, the issue's four (``--inputs dragon`` runs ``dragon_vrip_res4.obj``;
``--inputs`` also takes paths of other meshes, e.g. models the project has not seen);
each reference mesh is the quality yardstick. Timed, interleaved per repeat, median of
``--repeats``:

- *given normals*: ours (tangent Delaunay + repair + holes, ``reconstruct_surface`` on a
  cloud with normals) against Open3D ball pivoting (radii 1, 2, 4 x mean spacing), both
  given the same oriented normals (ours, estimated and oriented once beforehand);
- *whole job* from bare points: ours against Open3D normals (KNN 30) +
  ``orient_normals_consistent_tangent_plane`` + ball pivoting.

Reported apart: numba compile time (first call with an empty cache) and the first call
of a fresh process with the cache warm. Quality (``scanmesh.metrics``): faces against
the reference, boundary edges, non-manifold edges / vertices, the share of the reference's
Delaunay-recoverable faces recovered exactly, Hausdorff and mean distance (% of the
reference diagonal). ``--poisson`` adds Open3D screened Poisson (depth 8, the 1% lowest
density vertices trimmed), timed once.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import first_call_seconds, fmt_time, timed, versions

DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))
INPUTS = {
    "bunny": "bunny/reconstruction/bun_zipper.ply",
    "horse": "horse/horse.ply",
    "dragon": "dragon/dragon_vrip_res4.obj",
    "dragon_small": "dragon/dragon_small.obj",
    "igea": "igea/igea.ply",
}
GOAL_INPUTS = ("bunny", "horse", "igea", "dragon_small")  # the ones the issue sets goals on, the default


def _load(name):
    """Used vertices ``(n, 3)`` of the reference and the reference re-indexed on them."""
    from scanmesh import read
    from scanmesh.geometry import Mesh

    ref = read(DATA / INPUTS[name] if name in INPUTS else Path(name))
    used = np.unique(ref.faces)
    remap = np.full(len(ref.vertices), -1)
    remap[used] = np.arange(len(used))
    pts = np.ascontiguousarray(ref.vertices[used])
    return pts, Mesh(pts, remap[ref.faces])


def _open3d():
    try:
        import open3d as o3d
    except ImportError:
        return None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def _o3d_cloud(o3d, pts, normals=None):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(normals)
    return pc


def _bpa(o3d, pc):
    spacing = float(np.mean(pc.compute_nearest_neighbor_distance()))
    radii = o3d.utility.DoubleVector([spacing, 2 * spacing, 4 * spacing])
    return o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pc, radii)


def _o3d_whole(o3d, pts):
    pc = _o3d_cloud(o3d, pts)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
    pc.orient_normals_consistent_tangent_plane(30)
    return _bpa(o3d, pc)


def _as_mesh(o3d_mesh):
    from scanmesh.geometry import Mesh

    return Mesh(np.asarray(o3d_mesh.vertices), np.asarray(o3d_mesh.triangles))


def _quality(mesh, ref):
    from scanmesh.metrics import compare, quality

    q, c = quality(mesh), compare(mesh, ref).as_dict()
    return {
        "unused": len(ref.vertices) - int(np.count_nonzero(np.bincount(mesh.faces.ravel(), minlength=len(ref.vertices)))),
        "components": q.components,
        "euler": q.euler_characteristic,
        "faces": q.faces,
        "faces_vs_ref": q.faces / len(ref.faces) - 1,
        "boundary": q.boundary_edges,
        "nm_edges": q.nonmanifold_edges,
        "nm_vertices": q.nonmanifold_vertices,
        "recovered": c["recovered_delaunay_share"],
        "recovered_all": c["recovered_share"],
        "hausdorff": c["hausdorff_pct"],
        "mean_to": c["mean_to_reference_pct"],
        "mean_from": c["mean_from_reference_pct"],
    }


def _median(ts):
    return float(np.median(ts)) if ts else None


_FIRST_CALL = """
import time, numpy as np
from scanmesh.synthetic import Sphere
pts, _ = Sphere().sample_surface(5000, seed=0)
t = time.perf_counter()
from scanmesh.reconstruction.surface import reconstruct_surface
reconstruct_surface(pts, quiet=True)
print(time.perf_counter() - t)
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--poisson", action="store_true", help="also Open3D screened Poisson (depth 8), once")
    parser.add_argument("--quick", action="store_true", help="bunny only, 3 repeats")
    parser.add_argument("--inputs", nargs="*", default=None, help=f"names ({', '.join(INPUTS)}) or mesh paths; default: {' '.join(GOAL_INPUTS)}")
    args = parser.parse_args(argv)
    names = args.inputs or (["bunny"] if args.quick else list(GOAL_INPUTS))
    repeats = 3 if args.quick else args.repeats
    if not (DATA / "MANIFEST.md").is_file():
        print(f"bench_reconstruct: shared data not found at {DATA}; skipped")
        return 0
    from scanmesh.geometry import PointCloud
    from scanmesh.normals import estimate_normals, orient_normals
    from scanmesh.reconstruction.surface import reconstruct_surface

    o3d = _open3d()
    load = os.getloadavg()[0]
    print(f"# Closed-object reconstruction, median of {repeats}, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs, "
          f"load {load:.1f}; {versions('scipy', 'triangle', 'open3d')}\n")
    reconstruct_surface(_load("bunny")[0][:3000], quiet=True)  # compile outside the timings
    speed, quality = [], []
    for name in names:
        pts, ref = _load(name)
        normals = orient_normals(pts, estimate_normals(pts))
        cloud = PointCloud(pts, normals=normals)
        t_ours_n, t_ours, t_bpa, t_o3d = [], [], [], []
        for _ in range(repeats):
            t, ours_n = timed(reconstruct_surface, cloud)
            t_ours_n.append(t)
            if o3d:
                t, bpa = timed(_bpa, o3d, _o3d_cloud(o3d, pts, normals))
                t_bpa.append(t)
            t, ours = timed(reconstruct_surface, pts)
            t_ours.append(t)
            if o3d:
                t, whole = timed(_o3d_whole, o3d, pts)
                t_o3d.append(t)
        row = (name, len(pts), _median(t_ours_n), _median(t_bpa), _median(t_ours), _median(t_o3d))
        speed.append(row)
        stages = {k: f"{v * 1e3:.0f}" for k, v in ours.metadata["seconds"].items()}
        print(f"{name}: our stages (ms, last run) {stages}", flush=True)
        quality.append((name, "scanmesh (own normals)", _quality(ours, ref)))
        quality.append((name, "scanmesh (given normals)", _quality(ours_n, ref)))
        if o3d:
            quality.append((name, "Open3D BPA (given normals)", _quality(_as_mesh(bpa), ref)))
            quality.append((name, "Open3D normals+orient+BPA", _quality(_as_mesh(whole), ref)))
            if args.poisson:
                pc = _o3d_cloud(o3d, pts, normals)
                t0 = time.perf_counter()
                mesh, dens = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pc, depth=8)
                dens = np.asarray(dens)
                mesh.remove_vertices_by_mask(dens < np.quantile(dens, 0.01))
                tp = time.perf_counter() - t0
                quality.append((name, f"Open3D Poisson d8 trimmed ({fmt_time(tp)}, once)", _quality(_as_mesh(mesh), ref)))
        print(f"  ref faces {len(ref.faces)}", flush=True)

    print("\n| input | points | ours, given normals | BPA, given normals | ratio | ours, whole job | Open3D normals+orient+BPA | ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for name, n, a, b, c, d in speed:
        r1 = f"{a / b:.2f}x" if b else "—"
        r2 = f"{c / d:.2f}x" if d else "—"
        print(f"| {Path(name).stem} | {n:,} | {fmt_time(a)} | {fmt_time(b)} | {r1} | {fmt_time(c)} | {fmt_time(d)} | {r2} |")
    print(
        "\n| input | method | faces (vs ref) | points unused | components | Euler characteristic | boundary edges | non-manifold edges / vertices "
        "| Delaunay-recoverable recovered | all reference faces recovered | Hausdorff | mean to / from ref |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, method, q in quality:
        rec, rec_all = ("—" if x is None else f"{100 * x:.2f}%" for x in (q["recovered"], q["recovered_all"]))
        print(f"| {Path(name).stem} | {method} | {q['faces']:,} ({100 * q['faces_vs_ref']:+.2f}%) | {q['unused']} | {q['components']} | {q['euler']} | "
              f"{q['boundary']} | {q['nm_edges']} / {q['nm_vertices']} | "
              f"{rec} | {rec_all} | {q['hausdorff']:.3f}% | {q['mean_to']:.5f}% / {q['mean_from']:.5f}% |")
    cold, warm = first_call_seconds(_FIRST_CALL, runs=3)
    print(f"\nnumba: first call (5k-point sphere) with an empty cache (compile) {cold:.1f} s; fresh process, warm cache {warm:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
