"""Registration from no pose on synthetic partial views of real models: scanmesh
``register_global`` against Open3D's FPFH + RANSAC + ICP pipeline, errors against the exact truth.

Run: ``.venv/bin/python -m benchmarks.bench_align_views [--trials 200] [--models bunny blob ...]
[--noise-kind axis|rms] [--quick] [--json PATH]``.

Models: the Stanford bunny (``bun_zipper``), the Georgia Tech horse, Igea and the Stanford
dragon (``dragon_small``) from ``../shared/data``, and models no tuning of the registration used
("unseen", from :mod:`scanmesh.synthetic`): the default :class:`~scanmesh.synthetic.Blob`, a thin
elongated blob (other bumps, stretched 2.5 x 1 x 0.4), a warped torus (genus 1, its rotational
symmetry broken by a smooth displacement) and a "rock" (a blob with 24 random lobes and dents).
Vertex normals: area-weighted, from the faces.

Trial ``k`` (seed ``k``, requested overlap ``0.3, 0.4, 0.5, 0.6, 0.7`` in turn) makes one
:func:`scanmesh.synthetic.view_pair` with ``np.random.default_rng(k)``: two views of the model
(vertices facing two directions), noise 0.5 spacing (``--noise-kind``), 2% outliers in each
view's bounding box, the source moved by a rotation uniform on SO(3) and a translation up to
30% of the diagonal; bare arrays, no viewpoint. Both pipelines then register source onto
target, interleaved trial by trial (the order alternates), each timed from the arrays in
memory to the 4x4 transform:

- ours: ``scanmesh.register_global(source, target)`` with its defaults.
- Open3D (``open3d.pipelines.registration``), its tutorial's global pipeline: voxel
  down-sampling at ``v = diagonal of the target's bounding box / 50`` (register_global's default
  voxel), normals by ``KDTreeSearchParamHybrid(radius=2v, max_nn=30)``, FPFH with
  ``KDTreeSearchParamHybrid(radius=5v, max_nn=100)``, ``registration_ransac_based_on_feature_matching``
  (mutual_filter=True, distance 1.5v, ``TransformationEstimationPointToPoint(False)``, ransac_n=3,
  ``CorrespondenceCheckerBasedOnEdgeLength(0.9)`` and ``CorrespondenceCheckerBasedOnDistance(1.5v)``,
  ``RANSACConvergenceCriteria(100000, 0.999)``; ``open3d.utility.random.seed(k)``), then
  point-to-plane ICP on the down-sampled clouds at distance v, then point-to-plane ICP on the
  full clouds at 2 x the target's spacing (median of ``compute_nearest_neighbor_distance``), the
  full target's normals by ``KDTreeSearchParamKNN(30)``; both ICPs with the default
  ``ICPConvergenceCriteria`` (30 iterations).

Errors (:func:`scanmesh.synthetic.registration_error`): rotation angle of ``truth^-1 T``,
distance between where ``T`` and the truth put the source's centroid. Success: rotation under
0.1 degrees and translation under 1e-3 x the model's bounding-box diagonal. The oracle floor
(:func:`scanmesh.synthetic.oracle_floor`) is Kabsch on the true correspondences with their noise;
"ICP from truth" is ``scanmesh.alignment.align(source, target, init=truth)`` (its defaults,
point-to-plane), where a local refinement settles when started at the answer: what the
refinement stage itself can reach, whatever the global stage does. Neither is timed.
Failures are "near" (rotation under ``NEAR_DEGREES``: the right pose, not precise enough) or
"wrong" poses; a wrong pose "out-fits the truth" when the share of its transformed source points
within ``FIT_SPACINGS`` model spacings of a target point is at least the truth's: the views are
then ambiguous (another pose explains them as well as the truth), not a search miss.
The first call of each pipeline (numba cache load or compile; Open3D's import) is timed on
its own before the trials and left out of them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import fmt_time, importable, timed, versions

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", ROOT.parent / "shared" / "data"))
OVERLAPS = (0.3, 0.4, 0.5, 0.6, 0.7)
#: Success: rotation error under this many degrees and translation under this share of the diagonal.
GOAL_DEGREES = 0.1
GOAL_DIAGONAL = 1e-3
#: The issue's bar: this success rate at overlap >= GOAL_OVERLAP, and a median rotation error under GOAL_MEDIAN.
GOAL_RATE = 0.99
GOAL_OVERLAP = 0.4
GOAL_MEDIAN = 0.02
#: register_global's default voxel (VOXEL_FRACTION) as a share of the target's diagonal; Open3D gets the same.
VOXEL_FRACTION = 1.0 / 50.0
FAILING_SEEDS_SHOWN = 10
#: Fitness for telling ambiguous views from search misses: share of source points within this many model spacings.
FIT_SPACINGS = 2.0
#: A failure with a rotation error under this many degrees is "near" the truth; above, a wrong pose.
NEAR_DEGREES = 1.0


# --- models: name -> (vertices, faces) ------------------------------------------------------


def _shared(rel):
    def load():
        import scanmesh

        mesh = scanmesh.read(DATA / rel)
        return mesh.vertices, mesh.faces

    return load


def _blob():
    from scanmesh import synthetic

    mesh = synthetic.Blob().truth_mesh(200)
    return mesh.vertices, mesh.faces


# other lobes and dents than the default blob's, then stretched: thin and elongated
_LONG_BUMPS = (
    ((1.0, 0.3, 0.0), 0.45, 5.0),
    ((-1.0, -0.4, 0.3), 0.35, 6.0),
    ((0.2, 1.0, 0.5), 0.30, 8.0),
    ((0.0, -0.3, -1.0), -0.25, 12.0),
    ((0.6, -1.0, 0.2), -0.20, 10.0),
)


def _long_blob():
    from scanmesh import synthetic

    mesh = synthetic.Blob(bumps=_LONG_BUMPS).truth_mesh(200)
    return mesh.vertices * np.array([2.5, 1.0, 0.4]), mesh.faces


def _rock():
    from scanmesh import synthetic

    g = np.random.default_rng(2024)  # a fixed shape, not a trial seed
    bumps = [(tuple(g.normal(size=3)), float(g.uniform(0.10, 0.35)), float(g.uniform(8.0, 40.0))) for _ in range(16)]
    bumps += [(tuple(g.normal(size=3)), float(g.uniform(-0.11, -0.05)), float(g.uniform(8.0, 40.0))) for _ in range(8)]
    mesh = synthetic.Blob(bumps=bumps).truth_mesh(200)
    return mesh.vertices, mesh.faces


def _warped_torus():
    from scanmesh import synthetic

    mesh = synthetic.Torus(1.0, 0.35).truth_mesh(360)
    x, y, _ = mesh.vertices.T
    # a smooth displacement (gradient well under 1, so the surface stays embedded) that leaves no symmetry
    shift = np.stack([0.20 * np.sin(1.3 * y + 0.4), 0.15 * np.sin(1.7 * x), 0.12 * np.cos(2.1 * x + 0.9 * y) + 0.1 * x * x], axis=1)
    return mesh.vertices + shift, mesh.faces


# name -> (loader, seen by the tuning)
MODELS = {
    "bunny": (_shared("bunny/reconstruction/bun_zipper.ply"), True),
    "horse": (_shared("horse/horse.ply"), True),
    "igea": (_shared("igea/igea.ply"), True),
    "dragon": (_shared("dragon/dragon_small.obj"), True),
    "blob": (_blob, False),
    "long_blob": (_long_blob, False),
    "warped_torus": (_warped_torus, False),
    "rock": (_rock, False),
}


# --- pipelines: (source, target, seed) -> 4x4 ------------------------------------------------


def ours(source, target, seed):
    import scanmesh

    return scanmesh.register_global(source, target).transform


def open3d_global(source, target, seed):
    import open3d as o3d

    reg, search = o3d.pipelines.registration, o3d.geometry
    o3d.utility.random.seed(seed)
    v = VOXEL_FRACTION * float(np.linalg.norm(target.max(axis=0) - target.min(axis=0)))
    full = [search.PointCloud(o3d.utility.Vector3dVector(np.array(p))) for p in (source, target)]
    down, feats = [], []
    for cloud in full:
        d = cloud.voxel_down_sample(v)
        d.estimate_normals(search.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
        feats.append(reg.compute_fpfh_feature(d, search.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100)))
        down.append(d)
    checkers = [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * v)]
    ransac = reg.registration_ransac_based_on_feature_matching(
        down[0], down[1], feats[0], feats[1], True, 1.5 * v,
        reg.TransformationEstimationPointToPoint(False), 3, checkers, reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    plane = reg.TransformationEstimationPointToPlane()
    coarse = reg.registration_icp(down[0], down[1], v, ransac.transformation, plane)
    full[1].estimate_normals(search.KDTreeSearchParamKNN(30))
    spacing = float(np.median(np.asarray(full[1].compute_nearest_neighbor_distance())))
    return reg.registration_icp(full[0], full[1], 2 * spacing, coarse.transformation, plane).transformation


# --- running ---------------------------------------------------------------------------------


def _git(*args) -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def _alignment_state() -> dict:
    """The commit, whether src/scanmesh/alignment differs from it, and a hash of its .py files."""
    folder = ROOT / "src" / "scanmesh" / "alignment"
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    dirty = _git("status", "--porcelain", "--", str(folder))
    return {"commit": _git("log", "-1", "--format=%h"), "alignment_modified": dirty.splitlines() if dirty else [], "alignment_sha256": digest.hexdigest()[:12]}


def _prepare(name):
    from scanmesh import synthetic
    from scanmesh.rendering import vertex_normals

    vertices, faces = MODELS[name][0]()
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    return vertices, vertex_normals(vertices, faces), synthetic.model_spacing(vertices)


def _trial(model, seen, vertices, normals, spacing, k, noise_kind, pipelines):
    from scipy.spatial import cKDTree

    from scanmesh import synthetic
    from scanmesh.alignment import align

    request = OVERLAPS[k % len(OVERLAPS)]
    pair = synthetic.view_pair(vertices, normals, request, np.random.default_rng(k), noise_kind=noise_kind, spacing=spacing)
    floor_rot, floor_shift = synthetic.oracle_floor(pair)
    icp_rot, icp_shift = synthetic.registration_error(align(pair.source, pair.target, init=pair.truth).transform, pair.truth, pair.source)
    tree = cKDTree(pair.target)

    def fitness(T):
        d, _ = tree.query(pair.source @ T[:3, :3].T + T[:3, 3], distance_upper_bound=FIT_SPACINGS * spacing)
        return float(np.isfinite(d).mean())

    truth_fit = fitness(pair.truth)
    order = list(pipelines.items()) if k % 2 == 0 else list(pipelines.items())[::-1]
    rows = []
    for method, fn in order:
        seconds, T = timed(fn, pair.source, pair.target, k)
        rot, shift = synthetic.registration_error(T, pair.truth, pair.source)
        rows.append({
            "model": model, "seen": seen, "seed": k, "noise_kind": noise_kind, "overlap_requested": request,
            "overlap": pair.overlap, "source_points": len(pair.source), "target_points": len(pair.target),
            "method": method, "rotation_deg": rot, "translation": shift, "translation_per_diagonal": shift / pair.diagonal,
            "success": bool(rot < GOAL_DEGREES and shift < GOAL_DIAGONAL * pair.diagonal), "seconds": seconds,
            "fitness": fitness(T), "truth_fitness": truth_fit,
            "floor_rotation_deg": floor_rot, "floor_translation_per_diagonal": floor_shift / pair.diagonal,
            "truth_icp_rotation_deg": icp_rot, "truth_icp_translation_per_diagonal": icp_shift / pair.diagonal,
            "truth_icp_success": bool(icp_rot < GOAL_DEGREES and icp_shift < GOAL_DIAGONAL * pair.diagonal),
        })
    return rows


def _first_calls(pipelines, noise_kind) -> str:
    """Each pipeline's first and second call on a small blob pair (the first loads numba's
    cache, or compiles when the sources changed)."""
    from scanmesh import synthetic
    from scanmesh.rendering import vertex_normals

    mesh = synthetic.Blob().truth_mesh(64)
    pair = synthetic.view_pair(mesh.vertices, vertex_normals(mesh.vertices, mesh.faces), 0.5, np.random.default_rng(0), noise_kind=noise_kind)
    seconds, _ = timed(synthetic.oracle_floor, pair)
    parts = [f"oracle (Kabsch) {fmt_time(seconds)}"]
    for method, fn in pipelines.items():
        first, _ = timed(fn, pair.source, pair.target, 0)
        second, _ = timed(fn, pair.source, pair.target, 0)
        parts.append(f"{method} {fmt_time(first)} (second call {fmt_time(second)})")
    return f"first calls, before the trials (blob, {len(mesh.vertices)} vertices): " + ", ".join(parts)


# --- tables ----------------------------------------------------------------------------------


def _median(values):
    return float(np.median(values)) if len(values) else math.nan


def _cells(rows):
    if not rows:
        return ["—"] * 4
    rate = sum(r["success"] for r in rows) / len(rows)
    return [
        f"{rate:.1%}",
        f"{_median([r['rotation_deg'] for r in rows]):.4f}",
        f"{_median([r['translation_per_diagonal'] for r in rows]):.1e}",
        fmt_time(_median([r["seconds"] for r in rows])),
    ]


def _table(rows, methods) -> str:
    head = ["overlap", "trials", "achieved"]
    for m in methods:
        head += [f"{m} success", f"{m} median rot (deg)", f"{m} median trans / diag", f"{m} median time"]
    head += ["floor median rot (deg)", "ICP from truth success", "ICP from truth median rot (deg)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    groups = [(f"{o:.1f}", lambda r, o=o: r["overlap_requested"] == o) for o in OVERLAPS]
    groups += [(f"**>= {GOAL_OVERLAP}**", lambda r: r["overlap_requested"] >= GOAL_OVERLAP - 1e-9), ("all", lambda r: True)]
    for label, keep in groups:
        sel = [r for r in rows if keep(r)]
        by = {m: [r for r in sel if r["method"] == m] for m in methods}
        first = by[methods[0]]
        if not first:
            continue
        got = [r["overlap"] for r in first]
        cells = [label, str(len(first)), f"{min(got):.3f}-{max(got):.3f}"]
        for m in methods:
            cells += _cells(by[m])
        cells.append(f"{_median([r['floor_rotation_deg'] for r in first]):.4f}")
        cells.append(f"{sum(r['truth_icp_success'] for r in first) / len(first):.1%}")
        cells.append(f"{_median([r['truth_icp_rotation_deg'] for r in first]):.4f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _failing(rows, methods) -> str:
    out = []
    for m in methods:
        bad = [r for r in rows if r["method"] == m and not r["success"]]
        shown = ", ".join(f"{r['seed']} ({r['overlap_requested']:.1f}: {r['rotation_deg']:.3g} deg)" for r in bad[:FAILING_SEEDS_SHOWN])
        more = f", … {len(bad) - FAILING_SEEDS_SHOWN} more" if len(bad) > FAILING_SEEDS_SHOWN else ""
        wrong = [r for r in bad if r["rotation_deg"] >= NEAR_DEGREES]
        ambiguous = sum(r["fitness"] >= r["truth_fitness"] for r in wrong)
        split = f" ({len(bad) - len(wrong)} near, {len(wrong)} wrong poses of which {ambiguous} out-fit the truth)"
        out.append(f"- {m}: {len(bad)} failing seeds" + (f"{split}: {shown}{more}" if bad else ""))
    return "\n".join(out)


def _summary(rows, methods, models) -> str:
    head = ["models", "trials at >= 0.4"]
    for m in methods:
        head += [f"{m} success", f"{m} median rot (deg)"]
    head += [f"{m} failures: near / wrong / wrong out-fitting the truth" for m in methods]
    head += ["floor median rot (deg)", "ICP from truth success", "ICP from truth median rot (deg)", "goal (>= 99%, median < 0.02 deg) met by"]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    seen = [n for n in models if MODELS[n][1]]
    unseen = [n for n in models if not MODELS[n][1]]
    groups = [(n, [n]) for n in models] + [("all seen", seen), ("all unseen", unseen), ("all", list(models))]
    for label, names in groups:
        sel = [r for r in rows if r["model"] in names and r["overlap_requested"] >= GOAL_OVERLAP - 1e-9]
        by = {m: [r for r in sel if r["method"] == m] for m in methods}
        if not names or not by[methods[0]]:
            continue
        cells = [label, str(len(by[methods[0]]))]
        met = []
        for m in methods:
            rate = sum(r["success"] for r in by[m]) / len(by[m])
            median = _median([r["rotation_deg"] for r in by[m]])
            cells += [f"{rate:.1%}", f"{median:.4f}"]
            if rate >= GOAL_RATE and median < GOAL_MEDIAN:
                met.append(m)
        for m in methods:
            bad = [r for r in by[m] if not r["success"]]
            wrong = [r for r in bad if r["rotation_deg"] >= NEAR_DEGREES]
            cells.append(f"{len(bad) - len(wrong)} / {len(wrong)} / {sum(r['fitness'] >= r['truth_fitness'] for r in wrong)}")
        first = by[methods[0]]
        cells += [f"{_median([r['floor_rotation_deg'] for r in first]):.4f}", f"{sum(r['truth_icp_success'] for r in first) / len(first):.1%}"]
        cells += [f"{_median([r['truth_icp_rotation_deg'] for r in first]):.4f}", ", ".join(met) or "none"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, help="seeded trials per model (seed = trial index); default 200, 20 with --quick")
    parser.add_argument("--models", nargs="+", choices=list(MODELS), help="default: all, bunny and blob with --quick")
    parser.add_argument("--noise-kind", choices=("axis", "rms"), default="axis",
                        help="axis: each coordinate N(0, (0.5 spacing)^2); rms: displacement RMS 0.5 spacing")
    parser.add_argument("--quick", action="store_true", help="20 trials of bunny and blob (unless --trials / --models say otherwise)")
    parser.add_argument("--no-open3d", action="store_true", help="ours only")
    parser.add_argument("--json", type=Path, help="write every trial's row (and the run's header) here")
    args = parser.parse_args(argv)
    if args.trials is None:
        args.trials = 20 if args.quick else 200
    if args.models is None:
        args.models = ["bunny", "blob"] if args.quick else list(MODELS)
    missing = [n for n in args.models if MODELS[n][1] and not DATA.is_dir()]
    if missing:
        print(f"shared data not found under {DATA}: leaving out {', '.join(missing)}", file=sys.stderr)
        args.models = [n for n in args.models if n not in missing]

    state = _alignment_state()  # just before scanmesh.alignment is imported: the code this run uses
    imports = {}
    imports["scanmesh"], _ = timed(importable, "scanmesh.alignment")
    pipelines = {"ours": ours}
    if not args.no_open3d:
        imports["open3d"], have = timed(importable, "open3d")
        if have:
            import open3d as o3d

            o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
            pipelines["open3d"] = open3d_global
        else:
            print("open3d does not import here (not installed, or libusb missing): its column is left out", file=sys.stderr)
    methods = list(pipelines)
    from scanmesh.alignment import global_registration

    if getattr(global_registration, "VOXEL_FRACTION", VOXEL_FRACTION) != VOXEL_FRACTION:
        print(f"note: register_global's VOXEL_FRACTION is now {global_registration.VOXEL_FRACTION}, Open3D keeps {VOXEL_FRACTION}", file=sys.stderr)

    load = os.getloadavg()
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    print(f"# Registration from no pose on partial views, {args.trials} trials per model, noise {args.noise_kind}, {started}")
    print(f"{os.cpu_count()} CPUs; {versions('scipy', 'open3d')}")
    modified = ", ".join(state["alignment_modified"]) or "none"
    print(f"commit {state['commit']}; src/scanmesh/alignment modified against it: {modified} (sha256 of its .py {state['alignment_sha256']})")
    print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"success: rotation < {GOAL_DEGREES} deg and translation < {GOAL_DIAGONAL:g} x diagonal\n", flush=True)
    print("imports: " + ", ".join(f"{name} {fmt_time(seconds)}" for name, seconds in imports.items()))
    print(_first_calls(pipelines, args.noise_kind) + "\n", flush=True)

    all_rows = []
    wall = time.perf_counter()
    for name in args.models:
        t0 = time.perf_counter()
        vertices, normals, spacing = _prepare(name)
        diagonal = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
        rows = []
        for k in range(args.trials):
            rows += _trial(name, MODELS[name][1], vertices, normals, spacing, k, args.noise_kind, pipelines)
            if (k + 1) % 20 == 0:
                print(f"  {name}: {k + 1}/{args.trials} trials, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        all_rows += rows
        kind = "seen" if MODELS[name][1] else "unseen"
        print(f"## {name} ({kind}): {len(vertices):,} vertices, spacing {spacing:.3g}, diagonal {diagonal:.3g}; {time.perf_counter() - t0:.0f} s\n")
        print(_table(rows, methods) + "\n")
        print(_failing(rows, methods) + "\n", flush=True)

    print(f"## At overlap >= {GOAL_OVERLAP}, every model\n")
    print(_summary(all_rows, methods, args.models) + "\n")
    end_state = _alignment_state()
    changed = "" if end_state["alignment_sha256"] == state["alignment_sha256"] else " (CHANGED during the run; this run used the code as imported at its start)"
    load = os.getloadavg()
    print(f"total {time.perf_counter() - wall:.0f} s; load average at end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"at end: commit {end_state['commit']}, alignment sha256 {end_state['alignment_sha256']}{changed}")
    if args.json:
        header = {"started": started, "trials": args.trials, "noise_kind": args.noise_kind, "models": args.models, "versions": versions("scipy", "open3d"),
                  "start": state, "end": end_state}
        tmp = args.json.with_name(args.json.name + ".tmp")
        tmp.write_text(json.dumps({"run": header, "rows": all_rows}, indent=1))
        tmp.replace(args.json)
        print(f"rows written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
