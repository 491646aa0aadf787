"""Pairwise alignment: scanmesh ``register_global`` / ``align`` against Open3D, on the Stanford
bunny scans (errors against ``bun.conf``) and on synthetic scans.

Run: ``./dev python -m benchmarks.bench_align [--repeats 5] [--quick]``.

1. bun045 -> bun000 from no initial pose: ours (FPFH + RANSAC + ICP; ICP from the identity
   with the voxel pyramid) against Open3D 0.x (point-to-plane ICP from the identity on the
   full clouds and on 2 mm voxels; FPFH + RANSAC at 5 mm voxels, then point-to-plane ICP
   on 2 mm voxels). Every pipeline starts from the points in memory (down-sampling,
   normals and trees included), all interleaved per repeat, medians of ``--repeats``.
   Errors: rotation angle and translation of ``T_conf^-1 T``. Then the split of our
   global registration into its stages (features, matching + RANSAC, ICP).
2. Every overlapping pair of the ten scans (share of points within 2 mm under the conf
   >= 0.3), ours against Open3D's global pipeline, plus the *floor*: our final ICP stage
   started at the conf pose, i.e. how close to the conf a pairwise optimum can be.
3. Synthetic (two noisy Blob scans 50 degrees apart): success rate (rotation error
   < 1 degree) of ICP from an initial rotation error of 0 to 180 degrees, ours against
   Open3D, and of our global registration with the source in the same poses.
The numba compile time of the first call (empty cache) is reported separately.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import fmt_time, fresh_runs, importable, timed, versions

DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))
SCANS = DATA / "bunny" / "scans"
THRESHOLD = 0.005  # Open3D's correspondence distance, as in issue 6
OVERLAP_MIN = 0.3


def _errors(T, truth):
    from scanmesh.transforms import invert_rigid, rotation_angle_deg

    return rotation_angle_deg(invert_rigid(truth) @ T), float(np.linalg.norm(T[:3, 3] - truth[:3, 3])) * 1e3


# --- pipelines: each takes (source points, target points), returns a 4x4 -----------------


def ours_global(s, t):
    from scanmesh.alignment import register_global

    return register_global(s, t).transform


def ours_icp_identity(s, t):
    from scanmesh.alignment import align

    return align(s, t, voxel_sizes="auto").transform


def _o3d_cloud(p, voxel=None):
    import open3d as o3d

    c = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(p)))
    return c.voxel_down_sample(voxel) if voxel else c


def _o3d_normals(c, radius=None):
    """Normals: Open3D's default (30 nearest) for ICP, radius-limited (as its tutorial) for FPFH."""
    import open3d as o3d

    if radius is None:
        c.estimate_normals()
    else:
        c.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    return c


def _o3d_icp(src, tgt, init, threshold=THRESHOLD, iterations=30):
    reg = __import__("open3d").pipelines.registration
    criteria = reg.ICPConvergenceCriteria(max_iteration=iterations)
    return reg.registration_icp(src, tgt, threshold, init, reg.TransformationEstimationPointToPlane(), criteria).transformation


def o3d_icp_full(s, t):
    tgt = _o3d_normals(_o3d_cloud(t))
    return _o3d_icp(_o3d_cloud(s), tgt, np.eye(4), iterations=100)


def o3d_icp_2mm(s, t):
    tgt = _o3d_normals(_o3d_cloud(t, 0.002))
    return _o3d_icp(_o3d_cloud(s, 0.002), tgt, np.eye(4), iterations=100)


def o3d_global(s, t, voxel=0.005):
    import open3d as o3d

    reg = o3d.pipelines.registration
    o3d.utility.random.seed(0)
    feats = []
    for p in (s, t):
        d = _o3d_normals(_o3d_cloud(p, voxel), 2 * voxel)
        f = reg.compute_fpfh_feature(d, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        feats.append((d, f))
    (ds, fs), (dt, ft) = feats
    ransac = reg.registration_ransac_based_on_feature_matching(
        ds,
        dt,
        fs,
        ft,
        True,
        1.5 * voxel,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    fine_t = _o3d_normals(_o3d_cloud(t, 0.002))
    return _o3d_icp(_o3d_cloud(s, 0.002), fine_t, ransac.transformation)


PIPELINES = [
    ("scanmesh register_global (FPFH+RANSAC+ICP)", ours_global),
    ("scanmesh align, identity, voxel pyramid", ours_icp_identity),
    ("Open3D ICP point-to-plane, identity, full", o3d_icp_full),
    ("Open3D ICP point-to-plane, identity, 2 mm voxels", o3d_icp_2mm),
    ("Open3D FPFH+RANSAC 5 mm + ICP 2 mm voxels", o3d_global),
]


def _load():
    import scanmesh

    conf = scanmesh.read_conf(SCANS / "bun.conf")
    clouds = {name[:-4]: np.array(scanmesh.read(SCANS / name).points) for name in conf.scans}
    poses = {name[:-4]: T for name, T in conf.scans.items()}
    return clouds, poses


def _relative(poses, a, b):
    from scanmesh.transforms import invert_rigid

    return invert_rigid(poses[b]) @ poses[a]


def _bun045_table(clouds, poses, repeats, have_o3d):
    s, t = clouds["bun045"], clouds["bun000"]
    truth = _relative(poses, "bun045", "bun000")
    rows = [(name, fn) for name, fn in PIPELINES if have_o3d or "Open3D" not in name]
    for _, fn in rows:
        fn(s, t)  # warm-up: compile / load caches
    times = {name: [] for name, _ in rows}
    result = {}
    for _ in range(repeats):
        for name, fn in rows:
            dt, T = timed(fn, s, t)
            times[name].append(dt)
            result[name] = T
    medians = {name: float(np.median(v)) for name, v in times.items()}
    errs = {name: _errors(result[name], truth) for name in medians}
    good = [n for n in medians if "Open3D" in n and errs[n][0] < 0.1 and errs[n][1] < 0.1]
    best = min(good, key=medians.get) if good else None
    lines = [
        "| pipeline (bun045 -> bun000, no initial pose) | time | rotation error | translation error | time / best Open3D within goal |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, median in medians.items():
        ratio = f"{median / medians[best]:.2f}x" if best else "—"
        rot, shift = errs[name]
        lines.append(f"| {name} | {fmt_time(median)} | {rot:.3f} deg | {shift:.3f} mm | {ratio} |")
    note = f"best Open3D pipeline within 0.1 deg / 0.1 mm: {best or 'none'}"
    return "\n".join(lines) + "\n\n" + note


def _ours_stages(clouds, repeats):
    """One line: medians of ``register_global``'s stages on bun045 -> bun000 (features of both
    clouds; descriptor matching + RANSAC; the ICP refinement), through the public API."""
    from scanmesh.alignment import register_global
    from scanmesh.alignment.global_registration import VOXEL_FRACTION, describe
    from scanmesh.alignment.voxel import box_diagonal

    s, t = clouds["bun045"], clouds["bun000"]
    voxel = VOXEL_FRACTION * box_diagonal(t)
    stages = {"features": [], "matching + RANSAC": [], "ICP refinement": []}
    for _ in range(repeats + 1):  # the first round warms up
        t0, source_d = timed(describe, s, voxel)
        t1, target_d = timed(describe, t, voxel)
        given = functools.partial(register_global, source_descriptors=source_d, target_descriptors=target_d)
        coarse, _ = timed(functools.partial(given, refine=None), s, t)
        whole, _ = timed(given, s, t)
        for name, seconds in zip(stages, (t0 + t1, coarse, whole - coarse)):
            stages[name].append(seconds)
    medians = {name: float(np.median(v[1:])) for name, v in stages.items()}
    split = ", ".join(f"{name} {fmt_time(m)}" for name, m in medians.items())
    return f"scanmesh register_global, each stage timed alone (the features of both clouds one after the other): {split}"


def _pairs_table(clouds, poses, repeats, have_o3d):
    from scanmesh.alignment import align
    from scanmesh.alignment.icp import evaluate

    lines = [
        "| pair | overlap | floor (ICP from conf) | scanmesh | time | Open3D global | time |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    tally = {"ours": [0, 0, 0.0], "o3d": [0, 0, 0.0]}  # within goal of conf, within goal of floor, total time
    n_pairs = 0
    for a, b in itertools.combinations(clouds, 2):
        truth = _relative(poses, a, b)
        overlap, _ = evaluate(clouds[a], clouds[b], truth, 0.002)
        if overlap < OVERLAP_MIN:
            continue
        n_pairs += 1
        s, t = clouds[a], clouds[b]
        floor = align(s[np.random.default_rng(0).choice(len(s), min(len(s), 6000), replace=False)], t, init=truth).transform
        ours_t, o3d_t = [], []
        for _ in range(repeats):
            dt, T_ours = timed(ours_global, s, t)
            ours_t.append(dt)
            if have_o3d:
                dt, T_o3d = timed(o3d_global, s, t)
                o3d_t.append(dt)
        cells = []
        for key, T, ts in (("ours", T_ours, ours_t), ("o3d", T_o3d if have_o3d else None, o3d_t)):
            if T is None:
                cells += ["—", "—"]
                continue
            rot, shift = _errors(T, truth)
            frot, fshift = _errors(T, floor)
            tally[key][0] += rot < 0.1 and shift < 0.1
            tally[key][1] += frot < 0.1 and fshift < 0.1
            tally[key][2] += float(np.median(ts))
            cells += [f"{rot:.3f} deg / {shift:.3f} mm (floor +{frot:.3f} deg / {fshift:.3f} mm)", fmt_time(float(np.median(ts)))]
        frot, fshift = _errors(floor, truth)
        lines.append(f"| {a} -> {b} | {overlap:.2f} | {frot:.3f} deg / {fshift:.3f} mm | " + " | ".join(cells) + " |")
        print(f"  {a} -> {b} done", file=sys.stderr, flush=True)
    summary = [f"{n_pairs} pairs with overlap >= {OVERLAP_MIN}."]
    for key, label in (("ours", "scanmesh"), ("o3d", "Open3D")):
        if key == "o3d" and not have_o3d:
            continue
        within, near_floor, total = tally[key]
        summary.append(
            f"{label}: {within}/{n_pairs} within 0.1 deg and 0.1 mm of the conf, "
            f"{near_floor}/{n_pairs} within 0.1 deg and 0.1 mm of the floor; total time {total:.2f} s"
        )
    if have_o3d:
        summary.append(f"time ratio scanmesh / Open3D over all pairs: {tally['ours'][2] / tally['o3d'][2]:.2f}x")
    return "\n".join(lines) + "\n\n" + "\n".join(f"- {s}" for s in summary)


def _synthetic_sweep(trials, have_o3d):
    from scanmesh import synthetic
    from scanmesh.alignment import align, register_global
    from scanmesh.geometry import PointCloud
    from scanmesh.transforms import apply_transform, invert_rigid, rigid

    shape = synthetic.Blob()
    camera = synthetic.OrthographicCamera(150, 150, 4.0 / 150)
    c = shape.bounding_sphere[0]
    views = [synthetic.look_at(c + 4.0 * np.array([math.cos(a), math.sin(a), 0.4]), c) for a in (0.0, math.radians(50))]
    scans = [synthetic.scan(shape, p, camera, noise=2e-3, outliers=0.01, seed=k) for k, p in enumerate(views)]
    source, target = scans[0].cloud, scans[1].cloud
    truth = invert_rigid(scans[1].pose) @ scans[0].pose
    if have_o3d:
        tgt_o3d = _o3d_normals(_o3d_cloud(target.points))
        src_o3d = _o3d_cloud(source.points)
    lines = ["| initial rotation error | scanmesh align (pyramid) | Open3D ICP point-to-plane | scanmesh register_global |", "|---:|---:|---:|---:|"]
    for angle in (0, 15, 30, 45, 60, 90, 120, 150, 180):
        ok = {"ours": 0, "o3d": 0, "global": 0}
        for k in range(trials):
            rng = np.random.default_rng(1000 * angle + k)
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            a = math.radians(angle)
            kick = rigid(np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K, np.zeros(3))
            init = truth @ kick
            T = align(source, target, init=init, voxel_sizes="auto", max_iterations=100).transform
            ok["ours"] += _errors(T, truth)[0] < 1.0
            if have_o3d:
                T = _o3d_icp(src_o3d, tgt_o3d, init, threshold=0.1, iterations=100)
                ok["o3d"] += _errors(T, truth)[0] < 1.0
            # the same pose problem for global registration: the source moved by the kick
            moved = PointCloud(apply_transform(source.points, invert_rigid(kick)), viewpoint=invert_rigid(kick) @ source.viewpoint)
            T = register_global(moved, target, seed=k).transform
            ok["global"] += _errors(T, init)[0] < 1.0
        cells = [f"{ok['ours'] / trials:.0%}", f"{ok['o3d'] / trials:.0%}" if have_o3d else "—", f"{ok['global'] / trials:.0%}"]
        lines.append(f"| {angle} deg | " + " | ".join(cells) + " |")
        print(f"  sweep {angle} deg done", file=sys.stderr, flush=True)
    return "\n".join(lines)


_FIRST_CALL = """
import sys, time
import scanmesh
from scanmesh.alignment import register_global
s, t = scanmesh.read(sys.argv[1]).points, scanmesh.read(sys.argv[2]).points
t0 = time.perf_counter(); register_global(s, t); t1 = time.perf_counter(); register_global(s, t); t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _compile_time():
    """(first call with an empty numba cache, second call), seconds, in a fresh process."""
    (out,) = fresh_runs(_FIRST_CALL, str(SCANS / "bun045.ply"), str(SCANS / "bun000.ply"), runs=1)
    first, second = map(float, out.split())
    return first, second


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--trials", type=int, default=10, help="random axes per initial angle in the synthetic sweep")
    parser.add_argument("--quick", action="store_true", help="bun045 -> bun000 only, 3 repeats")
    args = parser.parse_args(argv)
    if not (SCANS / "bun.conf").is_file():
        print(f"bunny scans not found under {SCANS}", file=sys.stderr)
        return 1
    have_o3d = importable("open3d")
    repeats = 3 if args.quick else args.repeats
    load = os.getloadavg()
    print(f"# Pairwise alignment, medians of {repeats}, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs; {versions('scipy', 'open3d')}")
    print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}\n")
    clouds, poses = _load()
    print("## bun045 -> bun000\n")
    print(_bun045_table(clouds, poses, repeats, have_o3d) + "\n", flush=True)
    print(_ours_stages(clouds, repeats) + "\n", flush=True)
    if not args.quick:
        print("## Every overlapping pair, from no initial pose\n")
        print(_pairs_table(clouds, poses, repeats, have_o3d) + "\n", flush=True)
        print(f"## Synthetic: success rate (rotation error < 1 deg) against the initial rotation, {args.trials} axes each\n")
        print(_synthetic_sweep(args.trials, have_o3d) + "\n", flush=True)
        cold, warm = _compile_time()
        print(f"numba compile: first register_global call with an empty cache {cold:.1f} s, second call {fmt_time(warm)}")
    load = os.getloadavg()
    print(f"load average at end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
