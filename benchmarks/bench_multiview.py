"""Multi-view alignment of the ten Stanford bunny scans from no poses: scanmesh against Open3D.

Run: ``./dev bench`` or ``./dev python -m benchmarks.bench_multiview [--repeats 5]``.

Both pipelines start from no poses at all and are judged against ``bun.conf`` (poses
relative to bun000; rotation in degrees, translation in mm) and by how tightly the
aligned scans fit: the mean nearest-neighbour distance between overlapping scans, both
ways (matches within 2 mm), and the RMS point-to-plane distance of the same matches (PCA
normals of the full scans, k = 16: unlike the nearest-neighbour distance it does not
mix in the point spacing), next to the same figures for the ``bun.conf`` poses.

- scanmesh: :func:`scanmesh.alignment.multiview.align_scans` with its defaults (every
  pair by FPFH + RANSAC + ICP, pose graph, two coarse-to-fine re-linearizations); its
  per-stage times are printed too.
- Open3D's multiway pipeline (the "multiway registration" tutorial, given FPFH global
  registration since there are no poses): 5 mm voxels + FPFH per scan, RANSAC on every
  pair, point-to-plane ICP at 1 mm voxels (4 mm then 1 mm correspondence distance), pairs
  kept with fitness >= 0.2 and point-to-plane RMSE <= 1 mm at 4 mm (scanmesh's test), a pose graph of
  them (all edges "uncertain", line-process pruning 0.25) solved by Open3D's
  Levenberg–Marquardt with node 0 fixed.

A last row, outside the timing comparison, starts scanmesh AT ``bun.conf``
(``init=``, same defaults) and says where it settles: the conf is not a fixed point of
point-to-plane alignment, and the scans fit tighter where it settles.

The two run interleaved in one process, median of ``--repeats``; the first scanmesh call
(numba compile or cache load) is timed apart on a small synthetic problem.

A "self-consistency" section (after the table; ``--repeats 1`` is enough for it, the
timing is not its point) checks the issue's goals in the same run:

- every scan's pose from no poses against the pose from the ``bun.conf`` start (both map
  the scan into bun000's frame): rotation (degrees) and translation (mm) of
  ``inv(from no poses) @ from conf``, per scan and the largest; goal 0.02 deg / 0.02 mm.
- the overlap residual: for every ordered pair ``(i, j)`` of scans that overlap (at
  least 5 % of scan ``i``'s points have a point of scan ``j`` within 1 mm under the
  poses, the rule of :func:`overlap_distance`; the 10 % rule is printed too), each
  point of ``i`` matched to its nearest point of ``j`` within 1 mm, the point-to-plane
  distance along the PCA normal (16 neighbours, full scans) of the matched point of
  ``j``, RMS over all matches of all these pairs, and the mean nearest-neighbour
  distance of the same matches. For scanmesh from no poses, scanmesh from the conf,
  ``bun.conf``, and Open3D's multiway optimum started at the conf: point-to-plane
  ``registration_icp`` on the full scans at 1 mm (default criteria) from the conf's
  relative pose for every pair overlapping under the conf (either direction, the rule
  above), ``get_information_matrix_from_point_clouds`` at 1 mm, odometry edges
  (certain) for consecutive scans and loop closures (uncertain) for the others, nodes at
  the conf, Levenberg–Marquardt with ``max_correspondence_distance=0.001``,
  ``edge_prune_threshold=0.25``, ``reference_node=0``. Goal: scanmesh's residual at most
  the conf's and Open3D's.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import importable, timed, versions

DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


def _load():
    import scanmesh

    folder = DATA / "bunny" / "scans"
    conf = scanmesh.read_conf(folder / "bun.conf")
    names = list(conf.scans)
    return names, [scanmesh.read(folder / n) for n in names], np.array([conf.scans[n] for n in names])


def _errors(poses, truth):
    from scanmesh.transforms import invert_rigid, rotation_angle_deg

    base = invert_rigid(truth[0])
    rows = []
    for X, T in zip(poses, truth):
        D = invert_rigid(base @ T) @ X
        rows.append((rotation_angle_deg(D), 1000.0 * float(np.linalg.norm(D[:3, 3]))))
    return np.array(rows)


def _ours(scans):
    from scanmesh.alignment.multiview import align_scans

    result = align_scans(scans, quiet=True)
    return result.poses, dict(result.stage_seconds)


def _open3d(scans):
    import open3d as o3d
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

    reg = o3d.pipelines.registration
    coarse_voxel, fine_voxel, coarse, fine = 0.005, 0.001, 0.004, 0.001
    down, feats, fine_pcs = [], [], []
    for s in scans:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(s.points)))
        d = pc.voxel_down_sample(coarse_voxel)
        d.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * coarse_voxel, max_nn=30))
        feats.append(reg.compute_fpfh_feature(d, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * coarse_voxel, max_nn=100)))
        down.append(d)
        f = pc.voxel_down_sample(fine_voxel)
        f.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
        fine_pcs.append(f)
    n = len(scans)
    edges = []
    for i in range(n):
        for j in range(i + 1, n):
            r = reg.registration_ransac_based_on_feature_matching(
                down[i], down[j], feats[i], feats[j], True, 1.5 * coarse_voxel,
                reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * coarse_voxel)],
                reg.RANSACConvergenceCriteria(100000, 0.999),
            )
            T = r.transformation
            for dist in (coarse, fine):
                T = reg.registration_icp(fine_pcs[i], fine_pcs[j], dist, T, reg.TransformationEstimationPointToPlane()).transformation
            check = reg.evaluate_registration(fine_pcs[i], fine_pcs[j], coarse, T)
            corr = np.asarray(check.correspondence_set)
            if check.fitness < 0.2 or len(corr) < 6:
                continue
            src = np.asarray(fine_pcs[i].points)[corr[:, 0]] @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]
            tgt = np.asarray(fine_pcs[j].points)[corr[:, 1]]
            normals = np.asarray(fine_pcs[j].normals)[corr[:, 1]]
            if np.sqrt(np.mean(np.einsum("ij,ij->i", src - tgt, normals) ** 2)) > 0.25 * coarse:
                continue  # the same point-to-plane RMSE test as scanmesh's
            info = reg.get_information_matrix_from_point_clouds(fine_pcs[i], fine_pcs[j], fine, T)
            edges.append((i, j, np.asarray(T), info, check.fitness))
    # initial node poses: chain the pairs along the spanning tree of the best overlaps
    from scipy.sparse import coo_matrix

    w = coo_matrix(([-e[4] for e in edges], ([e[0] for e in edges], [e[1] for e in edges])), shape=(n, n))
    tree = minimum_spanning_tree(w)
    tree = (tree + tree.T).tocsr()
    order, parent = breadth_first_order(tree, 0, directed=False)
    rel = {(e[0], e[1]): e[2] for e in edges}
    if len(order) < n:
        return None, {}  # some scan is linked to no other by a kept pair
    poses = np.zeros((n, 4, 4))
    poses[0] = np.eye(4)
    for k in order[1:]:
        p = parent[k]
        poses[k] = poses[p] @ (np.linalg.inv(rel[(p, k)]) if (p, k) in rel else rel[(k, p)])
    graph = reg.PoseGraph()
    for k in range(n):
        graph.nodes.append(reg.PoseGraphNode(poses[k]))
    for i, j, T, info, _ in edges:
        graph.edges.append(reg.PoseGraphEdge(i, j, T, info, uncertain=True))
    option = reg.GlobalOptimizationOption(max_correspondence_distance=fine, edge_prune_threshold=0.25, reference_node=0)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(), reg.GlobalOptimizationConvergenceCriteria(), option)
    # Open3D's node pose maps the node's frame to the world frame, like ours
    return np.array([np.asarray(node.pose) for node in graph.nodes]), {}


def _from_conf(scans, truth):
    from scanmesh.alignment.multiview import align_scans

    return align_scans(scans, init=truth, quiet=True).poses


def _pair_residuals(points, normals, poses, threshold):
    """Per ordered pair ``(i, j)``, ``i != j``, of scans moved by ``poses``: each point of
    ``i`` matched to its nearest point of ``j`` within ``threshold``. Returns ``(n, n, 4)``:
    share of ``i``'s points matched, number of matches, sum of their point-to-plane
    squared distances (along the matched ``j`` point's normal), sum of their distances."""
    from scipy.spatial import cKDTree

    from scanmesh.transforms import apply_transform

    world = [apply_transform(p, X) for p, X in zip(points, poses)]
    turned = [n @ X[:3, :3].T for n, X in zip(normals, poses)]
    trees = [cKDTree(w) for w in world]
    n = len(world)
    out = np.zeros((n, n, 4))
    for i, a in enumerate(world):
        for j, tree in enumerate(trees):
            if i == j:
                continue
            d, near = tree.query(a, distance_upper_bound=threshold, workers=-1)
            hit = np.isfinite(d)
            offset = np.einsum("ij,ij->i", a[hit] - world[j][near[hit]], turned[j][near[hit]])
            out[i, j] = hit.mean(), hit.sum(), offset @ offset, d[hit].sum()
    return out


def _residual(pairs, min_overlap=0.05):
    """``(point-to-plane RMS, mean nearest-neighbour distance, ordered pairs)`` over the
    ordered pairs of :func:`_pair_residuals` whose share matched is at least
    ``min_overlap`` (NaN when none is)."""
    use = (pairs[..., 0] >= min_overlap) & (pairs[..., 1] > 0)
    count = pairs[..., 1][use].sum()
    if not count:
        return float("nan"), float("nan"), 0
    return float(np.sqrt(pairs[..., 2][use].sum() / count)), float(pairs[..., 3][use].sum() / count), int(use.sum())


def _plane_rms(points, normals, poses, threshold):
    """RMS point-to-plane distance of the matches within ``threshold`` between every ordered
    pair of scans that overlap by 5 % (as :func:`overlap_distance` pairs them), metres; NaN
    when no pair overlaps."""
    return _residual(_pair_residuals(points, normals, poses, threshold))[0]


def _open3d_at(scans, start, distance=0.001, min_overlap=0.05):
    """Open3D's multiway optimum started at the poses ``start`` (scan -> reference frame):
    point-to-plane ICP on the full scans at ``distance`` from ``start``'s relative pose for
    every pair overlapping under ``start``, odometry edges (certain) for consecutive scans,
    loop closures (uncertain) for the others, Levenberg–Marquardt with node 0 fixed.
    Returns ``(poses, edges)``, ``edges`` a list of ``(i, j, kind, fitness)``."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    from scanmesh.transforms import apply_transform, invert_rigid

    reg = o3d.pipelines.registration
    start = invert_rigid(start[0])[None] @ np.asarray(start)
    points = [np.asarray(s.points, dtype=np.float64) for s in scans]
    world = [apply_transform(p, X) for p, X in zip(points, start)]
    trees = [cKDTree(w) for w in world]
    pcs = []
    for p in points:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(p)))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
        pcs.append(pc)
    n = len(scans)
    graph = reg.PoseGraph()
    for k in range(n):
        graph.nodes.append(reg.PoseGraphNode(start[k]))
    edges = []
    for i in range(n):
        for j in range(i + 1, n):
            share = max(
                np.isfinite(trees[j].query(world[i], distance_upper_bound=distance, workers=-1)[0]).mean(),
                np.isfinite(trees[i].query(world[j], distance_upper_bound=distance, workers=-1)[0]).mean(),
            )
            if share < min_overlap:
                continue
            T0 = invert_rigid(start[j]) @ start[i]  # scan i -> scan j
            r = reg.registration_icp(pcs[i], pcs[j], distance, T0, reg.TransformationEstimationPointToPlane())
            info = reg.get_information_matrix_from_point_clouds(pcs[i], pcs[j], distance, r.transformation)
            odometry = j == i + 1
            graph.edges.append(reg.PoseGraphEdge(i, j, r.transformation, info, uncertain=not odometry))
            edges.append((i, j, "odometry" if odometry else "loop", r.fitness))
    option = reg.GlobalOptimizationOption(max_correspondence_distance=distance, edge_prune_threshold=0.25, reference_node=0)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(), reg.GlobalOptimizationConvergenceCriteria(), option)
    return np.array([np.asarray(node.pose) for node in graph.nodes]), edges


def _differences(a, b):
    """Rotation (degrees) and translation (mm) of ``inv(a_k) @ b_k`` per scan, both pose
    sets taken relative to scan 0 first."""
    from scanmesh.transforms import invert_rigid, rotation_angle_deg

    a = invert_rigid(a[0])[None] @ np.asarray(a)
    b = invert_rigid(b[0])[None] @ np.asarray(b)
    D = [invert_rigid(x) @ y for x, y in zip(a, b)]
    return np.array([(rotation_angle_deg(d), 1000.0 * float(np.linalg.norm(d[:3, 3]))) for d in D])


def _consistency(names, scans, points, normals, truth, no_pose, from_conf, *, tol_deg=0.02, tol_mm=0.02, distance=0.001):
    """Print the self-consistency section (see the module doc)."""
    print(f"## self-consistency (scanmesh from no poses vs started at bun.conf; goal {tol_deg} deg / {tol_mm} mm)\n")
    diff = _differences(no_pose, from_conf)
    print("| scan | rotation | translation |")
    print("|---|---:|---:|")
    for name, (r, t) in zip(names, diff):
        print(f"| {name} | {r:.5f} deg | {t:.5f} mm |")
    ok = diff[:, 0].max() <= tol_deg and diff[:, 1].max() <= tol_mm
    print(f"| **max** | **{diff[:, 0].max():.5f} deg** | **{diff[:, 1].max():.5f} mm** |\n")
    print(f"self-consistency: {'PASS' if ok else 'FAIL'} (max {diff[:, 0].max():.5f} deg, {diff[:, 1].max():.5f} mm)\n")

    o3d_time, (o3d_poses, edges) = timed(_open3d_at, scans, truth, distance)
    kinds = {k: sum(e[2] == k for e in edges) for k in ("odometry", "loop")}
    missing = [f"{names[i]}-{names[i + 1]}" for i in range(len(names) - 1) if not any(e[:2] == (i, i + 1) for e in edges)]
    print(f"Open3D multiway at bun.conf: {o3d_time:.2f} s; {len(edges)} pairs overlapping under the conf "
          f"({kinds['odometry']} odometry, {kinds['loop']} loop closure; consecutive pairs not overlapping: "
          f"{', '.join(missing) or 'none'}); full scans, ICP at {1000 * distance:g} mm")
    err = _errors(o3d_poses, truth)
    print(f"Open3D multiway at bun.conf vs bun.conf: max {err[:, 0].max():.4f} deg, {err[:, 1].max():.4f} mm; per scan (deg, mm): "
          + ", ".join(f"{n} {e[0]:.4f}/{e[1]:.4f}" for n, e in zip(names, err)) + "\n")

    rows = {
        "scanmesh from no poses": no_pose,
        "scanmesh started at bun.conf": from_conf,
        "bun.conf": truth,
        "Open3D multiway started at bun.conf": o3d_poses,
    }
    t = time.perf_counter()
    pairs = {k: _pair_residuals(points, normals, X, distance) for k, X in rows.items()}
    residual_time = time.perf_counter() - t
    print(f"## overlap residual (matches within {1000 * distance:g} mm, PCA normals k = 16 of the full scans; "
          f"ordered pairs with >= 5 % of the points matched, and >= 10 %), {residual_time:.2f} s\n")
    print("| poses | point-to-plane RMS | mean NN distance | ordered pairs | RMS (10 % rule) | mean NN (10 % rule) | pairs (10 %) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    res = {}
    for k, p in pairs.items():
        res[k] = _residual(p, 0.05)
        rms10, nn10, n10 = _residual(p, 0.10)
        print(f"| {k} | {1000 * res[k][0]:.4f} mm | {1000 * res[k][1]:.4f} mm | {res[k][2]} | {1000 * rms10:.4f} mm | {1000 * nn10:.4f} mm | {n10} |")
    print()
    bound = min(res["bun.conf"][0], res["Open3D multiway started at bun.conf"][0])
    for k in ("scanmesh from no poses", "scanmesh started at bun.conf"):
        ok = res[k][0] <= bound
        print(f"residual of {k} <= bun.conf's and Open3D's at the conf: {'PASS' if ok else 'FAIL'} "
              f"({1000 * res[k][0]:.4f} mm vs {1000 * res['bun.conf'][0]:.4f} and {1000 * res['Open3D multiway started at bun.conf'][0]:.4f})")


def _warm_up() -> float:
    from scanmesh import synthetic
    from scanmesh.alignment.multiview import align_scans

    scans = synthetic.scan_around(synthetic.Blob(), 3, resolution=(60, 60), noise=1e-3, seed=0)
    t = time.perf_counter()
    align_scans([s.cloud for s in scans], quiet=True)
    return time.perf_counter() - t


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-consistency", action="store_true", help="skip the self-consistency and 1 mm overlap residual section")
    args = parser.parse_args(argv)
    if not (DATA / "bunny" / "scans" / "bun.conf").is_file():
        print(f"bunny scans not found under {DATA}; skipped")
        return 0
    from scanmesh.alignment.multiview import overlap_distance
    from scanmesh.normals import estimate_normals

    load = os.getloadavg()[0]
    print(f"# Multi-view alignment, 10 bunny scans from no poses, median of {args.repeats}, {time.strftime('%Y-%m-%d')}, "
          f"{os.cpu_count()} CPUs, load {load:.1f}; {versions('scipy', 'open3d')}\n")
    print(f"first scanmesh call (numba compile / cache load, 3 small synthetic scans): {_warm_up():.2f} s\n")
    names, scans, truth = _load()
    tools = {"scanmesh": _ours}
    if importable("open3d"):
        tools["Open3D multiway"] = _open3d
    times = {k: [] for k in tools}
    stages: list[dict] = []
    last = {}
    for _ in range(args.repeats):
        for name, fn in tools.items():
            t = time.perf_counter()
            poses, stage = fn(scans)
            times[name].append(time.perf_counter() - t)
            last[name] = poses
            if stage:
                stages.append(stage)
    from_conf_time, from_conf = timed(_from_conf, scans, truth)
    points = [np.asarray(s.points, dtype=np.float64) for s in scans]
    normals = [estimate_normals(p) for p in points]

    def fit(poses):
        nn, _ = overlap_distance(scans, poses, threshold=0.002)
        return f"{1000 * nn:.4f} mm | {1000 * _plane_rms(points, normals, poses, 0.002):.4f} mm"

    best = min(float(np.median(v)) for v in times.values())
    print("| pipeline | time (median) | vs fastest | max rot err | max trans err | mean rot err | mean trans err "
          "| overlap NN distance | point-to-plane RMS |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, poses in last.items():
        if poses is None:
            print(f"| {name} | {float(np.median(times[name])):.2f} s | | failed: a scan was linked to no other | | | | | |")
            continue
        err = _errors(poses, truth)
        med = float(np.median(times[name]))
        print(f"| {name} | {med:.2f} s | {med / best:.2f}x | {err[:, 0].max():.3f} deg | {err[:, 1].max():.3f} mm | "
              f"{err[:, 0].mean():.3f} deg | {err[:, 1].mean():.3f} mm | {fit(poses)} |")
    print(f"| bun.conf | | | | | | | {fit(truth)} |")
    err = _errors(from_conf, truth)
    print(f"| scanmesh started at bun.conf (not timed against the others) | {from_conf_time:.2f} s | | {err[:, 0].max():.3f} deg | "
          f"{err[:, 1].max():.3f} mm | {err[:, 0].mean():.3f} deg | {err[:, 1].mean():.3f} mm | {fit(from_conf)} |\n")
    if stages:
        keys = list(stages[0])
        print("scanmesh stages (median s): " + ", ".join(f"{k} {np.median([s.get(k, 0.0) for s in stages]):.2f}" for k in keys))
    for label, poses in (("scanmesh", last["scanmesh"]), ("scanmesh started at bun.conf", from_conf)):
        err = _errors(poses, truth)
        print(f"{label} per scan (deg, mm): " + ", ".join(f"{n} {e[0]:.3f}/{e[1]:.3f}" for n, e in zip(names, err)))
    print()
    if not args.no_consistency:
        _consistency(names, scans, points, normals, truth, last["scanmesh"], from_conf)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
