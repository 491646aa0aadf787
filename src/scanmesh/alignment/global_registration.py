"""Global registration without an initial pose: FPFH features, RANSAC, then ICP.

Both point sets are voxel down-sampled, given normals (PCA, oriented towards the
sensors when both have one, else along their neighbour graph) and FPFH descriptors
(:mod:`.features`). Descriptors are matched in feature space (cKDTree), keeping mutual
nearest neighbours. RANSAC draws three matches, rejects the draw unless the three
pairwise distances agree between the two sides (edge-length pre-check), solves the pose
by Kabsch and counts the matches it brings within the inlier distance with their
oriented normals agreeing; it keeps the best few distinct poses, each re-fitted to its
inliers. Those are refined by ICP on the down-sampled sets and the one that fits the
full clouds best goes on to a two-way ICP of fixed samples of both full clouds
(:mod:`.two_way`). Each cloud's descriptors, distinct points and k-d tree are made on
their own thread (the kernels release the GIL); the result does not depend on it.

The down-sampled points, normals and descriptors of a cloud (:class:`Descriptors`,
from :func:`describe`) can be computed once and given to every registration of that
cloud, as multi-view alignment does.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from ..geometry import PointCloud
from ..interop import coerce
from ..normals import pca_normals
from .features import fpfh, orient_towards, sensor_of, shared_sensors
from .icp import (
    METHODS,
    align,
    cloud_arrays,
    default_threshold,
    distinct_target,
    evaluate,
    fixed_sample,
    kabsch_kernel,
    point_tree,
    pose_change,
    query_workers,
)
from .result import Alignment
from .two_way import refine_two_way
from .voxel import box_diagonal, voxel_down_sample

#: Default voxel size as a fraction of the target's bounding-box diagonal.
VOXEL_FRACTION = 1.0 / 50.0
#: FPFH radius and RANSAC inlier distance, in voxel sizes.
FEATURE_RADIUS = 5.0
INLIER_DISTANCE = 1.5
#: Correspondence threshold of the refinement on the down-sampled sets, in voxel sizes.
COARSE_THRESHOLD = 2.0
#: Edge-length pre-check: the shorter of two corresponding edges must be at least this
#: share of the longer one.
EDGE_RATIO = 0.9
#: RANSAC inliers need oriented normals within this angle (degrees) of each other.
NORMAL_AGREEMENT = 60.0
_COS_AGREEMENT = math.cos(math.radians(NORMAL_AGREEMENT))
#: Descriptor matching: cKDTree ``eps`` (a match may be up to 1 + eps times farther than the nearest).
MATCH_EPS = 1.0
#: Below this many mutual matches, all source-to-target nearest matches are used.
MIN_MUTUAL = 30
#: Points of each cloud used by the final two-way refinement (a fixed-seed sample of each;
#: point-to-point refinement, one way, uses twice as many source points). One way, 2000
#: source points saved ~10% of bun045 -> bun000 but left 15 of the 23 bunny pairs within
#: 0.1 deg / 0.1 mm of the ICP-from-conf floor instead of 21 with 3000 (measured 2026-12-15).
REFINE_SAMPLE = 1500
#: RANSAC keeps the HYPOTHESES best mutually distinct poses (rotations more than
#: DISTINCT_DEGREES apart, or the source's centroid put more than DISTINCT_VOXELS voxels
#: apart); those with at least ALTERNATIVE_SHARE of the best one's inliers are each refined
#: on the down-sampled sets and the best fit wins. Of the wrong poses in 100 seeded trials
#: per model of bare partial views (bench_align_views), none fitted better than the truth
#: on the bunny, horse, Igea and dragon: RANSAC's best was a near-symmetric match.
HYPOTHESES = 4
DISTINCT_DEGREES = 10.0
DISTINCT_VOXELS = 3.0
ALTERNATIVE_SHARE = 0.25
#: ... and judged by the share of a sample of the full source within JUDGE_SHARE x the last
#: stage's threshold (2.5 spacings by default) of the full target.
JUDGE_SHARE = 0.25
#: ICP ``tolerance`` of the refinement on the down-sampled sets (it only has to bring the
#: pose within reach of the last stage: 1% of its threshold, 0.1 mm on the bunny) and of the
#: last stage (0.4% of its threshold: 20 um on the bunny, a fifth of the 0.1 mm to which
#: bun.conf can tell a pose). Over the 23 overlapping bunny pairs the default 1e-3 of
#: both costs twice the iterations of the last stage for no closer poses (measured).
COARSE_TOLERANCE = 1e-2
REFINE_TOLERANCE = 4e-3
#: The last stage's goal: its ``uncertainty`` (the RMS displacement its matches' noise
#: predicts) at most this share of the target's bounding-box diagonal; a sample that
#: misses it is enlarged once by the factor the noise asks for, times SAMPLE_MARGIN.
PRECISION = 1e-4
SAMPLE_MARGIN = 1.25
#: Noisy points (the last stage misses PRECISION) are projected onto the least-squares plane
#: of this many nearest points before the stage is re-run. Measured on partial views of the
#: bunny and the dragon with noise of 0.5 spacing per axis: 8 nearest points halve the
#: median error (dragon 0.136 -> 0.073 degrees); 16 and 32 gain less (curvature).
DENOISE_NEIGHBOURS = 8


@dataclass(frozen=True, eq=False)
class Descriptors:
    """A point set prepared for :func:`register_global` (made by :func:`describe`).

    ``points (m, 3) float64``: voxel centroids of the cloud (its units); ``normals (m, 3)``:
    their unit PCA normals, oriented towards the sensor; ``features (m, 33) float64``:
    their FPFH descriptors; ``feature_tree``: a cKDTree on ``features``; ``voxel_size``:
    the voxel edge they were made with. The arrays are read-only.
    """

    points: np.ndarray
    normals: np.ndarray
    features: np.ndarray
    feature_tree: cKDTree
    voxel_size: float


def describe(cloud, voxel_size: float) -> Descriptors:
    """The :class:`Descriptors` of ``cloud`` (PointCloud, Mesh, ``(n, 3)`` array or a trimesh,
    Open3D or PyVista object) at
    ``voxel_size`` (its units), exactly as :func:`register_global` computes them: voxel
    down-sampling, k=16 PCA normals turned towards the cloud's ``viewpoint`` (else made
    consistent along the neighbour graph and turned outward, :func:`.features.orient_towards`),
    FPFH with a radius of :data:`FEATURE_RADIUS` voxels."""
    cloud = coerce(cloud)
    points, _ = cloud_arrays(cloud, "cloud", caller="describe")
    return _descriptors(points, sensor_of(cloud), _check_voxel_size(voxel_size))


def _descriptors(points, sensor, voxel_size) -> Descriptors:
    """:func:`describe` of checked ``points`` (``sensor``: :func:`.features.sensor_of` or None)."""
    ds, normals, features = _describe(points, sensor, voxel_size)
    for a in (ds, normals, features):
        a.flags.writeable = False
    return Descriptors(ds, normals, features, cKDTree(features), voxel_size)


def register_global(
    source,
    target,
    *,
    voxel_size: float | None = None,
    refine: str | None = "point_to_plane",
    threshold: float | None = None,
    max_ransac_iterations: int = 100_000,
    confidence: float = 0.999,
    min_fitness: float = 0.25,
    seed: int = 0,
    precision: float | None = PRECISION,
    source_descriptors: Descriptors | None = None,
    target_descriptors: Descriptors | None = None,
) -> Alignment:
    """Register ``source`` onto ``target`` from no initial pose; returns an :class:`Alignment`.

    ``source``, ``target``: PointCloud, Mesh, ``(n, 3)`` arrays, or trimesh, Open3D or
    PyVista objects (:func:`scanmesh.interop.coerce`), same units. Both are
    voxel down-sampled at ``voxel_size`` (default :data:`VOXEL_FRACTION` x the target's
    bounding-box diagonal); normals (k=16 PCA) are turned towards the cloud's
    ``viewpoint`` when both clouds have one, else made consistent along their neighbour
    graph and turned outward (a rule that moves with the points); FPFH descriptors use a
    radius of :data:`FEATURE_RADIUS` voxels.
    RANSAC (``seed`` fixes the draws, so the result is deterministic) stops after
    ``max_ransac_iterations`` draws or once ``confidence`` is reached for the best
    inlier ratio so far; inliers lie within :data:`INLIER_DISTANCE` voxels, their
    normals within :data:`NORMAL_AGREEMENT` degrees. It keeps its :data:`HYPOTHESES` best
    distinct poses; with refinement, each with at least :data:`ALTERNATIVE_SHARE` of the
    best one's inliers is refined on the down-sampled sets and the one that brings most of
    a sample of the full source within :data:`JUDGE_SHARE` x ``threshold`` of the full
    target goes on.
    ``refine``: the ICP method for the refinement (None: RANSAC's best pose re-fitted to its
    inliers only). Refinement runs on the down-sampled sets (threshold
    :data:`COARSE_THRESHOLD` voxels, ICP tolerance :data:`COARSE_TOLERANCE`), then against the
    full clouds with ``threshold`` (default: :func:`align`'s, from the spacing of whichever
    cloud gives the smaller), tolerance :data:`REFINE_TOLERANCE`: point-to-plane two ways
    (:func:`.two_way.refine_two_way`, :data:`REFINE_SAMPLE` points of each cloud, so that
    registering B onto A gives the inverse of A onto B), enlarged and denoised once when
    its ``uncertainty`` misses ``precision`` x the larger bounding-box diagonal (None: never,
    for a result that is refined further anyway); point-to-point one way.
    ``fitness``/``inlier_rmse``/``uncertainty`` are those of the last stage;
    ``moved_degrees``/``moved_distance`` measure the result from the identity.
    When the fitness is below ``min_fitness`` the result has ``degenerate=True`` and a
    ``degenerate_reason`` saying the registration failed (no exception is raised).
    ``source_descriptors``, ``target_descriptors``: :func:`describe` of ``source`` /
    ``target``, computed once and reused (the result is the same as without them); their
    ``voxel_size`` is the default one and must equal ``voxel_size`` when both are given.
    Only the refinement against the full target then uses ``source`` and ``target``.
    """
    start = time.perf_counter()
    if refine is not None and refine not in METHODS:
        raise ValueError(f"refine must be None or one of {', '.join(METHODS)}, got {refine!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if int(max_ransac_iterations) < 1:
        raise ValueError(f"max_ransac_iterations must be at least 1, got {max_ransac_iterations}")
    source, target = coerce(source), coerce(target)
    src, _ = cloud_arrays(source, "source", caller="register_global")
    tgt, tgt_normals = cloud_arrays(target, "target", caller="register_global")
    given = [d for d in (target_descriptors, source_descriptors) if d is not None]
    if any(not isinstance(d, Descriptors) for d in given):
        raise ValueError("source_descriptors and target_descriptors must be Descriptors from describe()")
    if voxel_size is None:
        voxel_size = given[0].voxel_size if given else VOXEL_FRACTION * box_diagonal(tgt)
    voxel_size = _check_voxel_size(voxel_size)
    if any(d.voxel_size != voxel_size for d in given):
        raise ValueError(f"descriptors made at voxel_size {[d.voxel_size for d in given]} given for voxel_size {voxel_size}")
    with ThreadPoolExecutor(1) as pool:
        # each cloud's descriptors, distinct points, tree and spacing do not depend on the other
        # cloud's, and their kernels release the GIL: the source's are made on a second thread
        # (a second core, when one is free) while the target's are made on this one
        sensors = shared_sensors([source, target])
        pending = pool.submit(_one_side, src, sensors[0], voxel_size, source_descriptors, None, refine)
        tgt_d, tgt, tgt_normals, fine_tree, tgt_spacing = _one_side(tgt, sensors[1], voxel_size, target_descriptors, tgt_normals, refine)
        src_d, src, _, src_tree, src_spacing = pending.result()
    if refine is not None and threshold is None:
        # from the spacing of whichever cloud gives the smaller: the same in both directions
        threshold = min(src_spacing, tgt_spacing)
    src_ds, src_n, tgt_ds, tgt_n = src_d.points, src_d.normals, tgt_d.points, tgt_d.normals
    corr_s, corr_t = _match(src_d, tgt_d)
    poses = np.zeros((HYPOTHESES, 4, 4))
    counts = np.zeros(HYPOTHESES, np.int64)
    draws = 0
    if len(corr_s) >= 3:
        draws = _ransac(
            src_ds[corr_s],
            tgt_ds[corr_t],
            src_n[corr_s],
            tgt_n[corr_t],
            INLIER_DISTANCE * voxel_size,
            int(max_ransac_iterations),
            confidence,
            EDGE_RATIO,
            seed,
            math.cos(math.radians(DISTINCT_DEGREES)),
            DISTINCT_VOXELS * voxel_size,
            poses,
            counts,
        )
    method = "fpfh_ransac" if refine is None else f"fpfh_ransac+{refine}"
    if counts[0] < 3:
        return _failed(np.eye(4), draws, method, start, f"global registration failed: no consistent feature matches ({len(corr_s)} matches)")
    T = poses[0]

    n_iter = draws
    converged = True
    result = None
    if refine is not None:
        coarse_target = PointCloud(tgt_ds, normals=tgt_n)
        # RANSAC's best pose and every distinct runner-up with at least ALTERNATIVE_SHARE of
        # its inliers are refined on the down-sampled sets; the one that fits best goes on
        refined = []
        for h in np.flatnonzero(counts >= max(3, ALTERNATIVE_SHARE * counts[0])):
            found = align(
                src_ds, coarse_target, init=poses[h], method=refine, threshold=COARSE_THRESHOLD * voxel_size, max_iterations=30,
                tolerance=COARSE_TOLERANCE,
            )
            n_iter += found.n_iter
            # poses that ICP brought together are one candidate: the better-ranked one
            if not any(_same_pose(found.transform, other.transform, src_ds, DISTINCT_VOXELS * voxel_size) for other in refined):
                refined.append(found)
        result = refined[0]
        if len(refined) > 1:
            probe = src[fixed_sample(len(src), REFINE_SAMPLE, seed)]
            scores = [_share_within(probe, r.transform, fine_tree, JUDGE_SHARE * threshold) for r in refined]
            result = refined[int(np.argmax(scores))]
        if refine == "point_to_plane":
            result = _last_stage(src, tgt, tgt_normals, result.transform, threshold, src_tree, fine_tree, seed, precision)
        else:
            sample = fixed_sample(len(src), 2 * REFINE_SAMPLE, seed)
            fine_target = tgt if tgt_normals is None else PointCloud(tgt, normals=tgt_normals)
            result = align(
                src[sample], fine_target, init=result.transform, method=refine, threshold=threshold, max_iterations=30,
                tolerance=REFINE_TOLERANCE, target_tree=fine_tree,
            )
        n_iter += result.n_iter
        T, converged = result.transform, result.converged
        fitness, rmse = result.fitness, result.inlier_rmse
        threshold = result.threshold
    else:
        threshold = COARSE_THRESHOLD * voxel_size if threshold is None else threshold
        fitness, rmse = evaluate(src_ds, tgt_ds, T, threshold)
    degenerate, reason = (result.degenerate, result.degenerate_reason) if result is not None else (False, "")
    moved = pose_change(np.eye(4), T, src)
    failed = fitness < min_fitness
    if failed:
        degenerate, reason = True, f"global registration failed: fitness {fitness:.3f} below min_fitness {min_fitness}"
    return Alignment(
        transform=T,
        fitness=fitness,
        inlier_rmse=rmse,
        n_iter=n_iter,
        converged=converged and not failed,
        degenerate=degenerate,
        degenerate_reason=reason,
        threshold=threshold,
        method=method,
        seconds=time.perf_counter() - start,
        moved_degrees=moved[0],
        moved_distance=moved[1],
        uncertainty=float("nan") if result is None else result.uncertainty,
    )


def _one_side(points, sensor, voxel_size, descriptors, normals, refine):
    """(a cloud's descriptors, unless given; for the last refinement stage its distinct
    points, their normals (from ``normals``) and :func:`point_tree`, and :func:`align`'s
    default threshold from their spacing; the inputs, None and NaN without refinement)."""
    if descriptors is None:
        descriptors = _descriptors(points, sensor, voxel_size)
    if refine is None:
        return descriptors, points, normals, None, float("nan")
    points, normals, tree = distinct_target(points, normals, None)
    return descriptors, points, normals, tree, default_threshold(points, tree)


def _last_stage(src, tgt, tgt_normals, T, threshold, src_tree, tgt_tree, seed, precision) -> Alignment:
    """Two-way ICP (:func:`.two_way.refine_two_way`) from ``T`` on :data:`REFINE_SAMPLE`
    points of each cloud; when its uncertainty misses ``precision`` x the larger
    bounding-box diagonal (noisy points), once more on samples as large as the noise asks
    for (the uncertainty falls as 1 / sqrt(size)), both clouds projected onto their local
    planes."""
    options = dict(threshold=threshold, seed=seed, max_iterations=30, tolerance=REFINE_TOLERANCE)
    result = refine_two_way(src, tgt, T, sample=REFINE_SAMPLE, source_tree=src_tree, target_tree=tgt_tree, target_normals=tgt_normals, **options)
    if precision is None:
        return result
    goal = precision * max(box_diagonal(src), box_diagonal(tgt))
    if not result.uncertainty > goal or max(len(src), len(tgt)) <= REFINE_SAMPLE:
        return result
    # a power of two times the first sample, so that both directions choose the same size
    size = REFINE_SAMPLE * 2 ** math.ceil(math.log2(SAMPLE_MARGIN * (result.uncertainty / goal) ** 2))
    (smooth_src, src_normals), (smooth_tgt, smooth_normals) = _plane_projections(src, src_tree), _plane_projections(tgt, tgt_tree)
    again = refine_two_way(smooth_src, smooth_tgt, result.transform, sample=size, source_normals=src_normals, target_normals=smooth_normals, **options)
    return replace(again, n_iter=result.n_iter + again.n_iter)


def _plane_projections(points: np.ndarray, tree: cKDTree) -> tuple[np.ndarray, np.ndarray]:
    """``(projected (n, 3), normals (n, 3))``: every point projected onto the least-squares
    plane of its :data:`DENOISE_NEIGHBOURS` nearest points (``tree``: their cKDTree), and that
    plane's unit normal."""
    _, nbr = tree.query(points, k=min(DENOISE_NEIGHBOURS, len(points)), workers=query_workers(len(points)))
    nbr = np.ascontiguousarray(nbr, dtype=np.int64)
    normals = pca_normals(points, nbr)
    offset = np.einsum("ij,ij->i", points - points[nbr].mean(axis=1), normals)
    return points - offset[:, None] * normals, normals


def _same_pose(A: np.ndarray, B: np.ndarray, points: np.ndarray, shift: float) -> bool:
    """Whether poses ``A`` and ``B`` differ by at most :data:`DISTINCT_DEGREES` and put the
    centroid of ``points`` within ``shift`` of each other (RANSAC's rule for one pose)."""
    degrees, distance = pose_change(A, B, points)
    return degrees <= DISTINCT_DEGREES and distance <= shift


def _share_within(points: np.ndarray, T: np.ndarray, tree: cKDTree, distance: float) -> float:
    """Share of ``points (m, 3)`` moved by ``T`` with a point of ``tree`` within ``distance``."""
    d, _ = tree.query(points @ T[:3, :3].T + T[:3, 3], distance_upper_bound=distance, workers=query_workers(len(points)))
    return float(np.isfinite(d).mean())


def _check_voxel_size(voxel_size) -> float:
    voxel_size = float(voxel_size)
    if not (voxel_size > 0 and math.isfinite(voxel_size)):
        raise ValueError(f"voxel_size must be positive and finite, got {voxel_size}")
    return voxel_size


def _describe(points, sensor, voxel_size):
    """Down-sampled points, their oriented normals and FPFH descriptors."""
    ds, _ = voxel_down_sample(points, voxel_size)
    if len(ds) < 3:
        return ds, np.zeros_like(ds), np.zeros((len(ds), 33))
    tree = point_tree(ds)
    _, nbr = tree.query(ds, k=min(16, len(ds)), workers=query_workers(len(ds)))
    nbr = np.ascontiguousarray(nbr, dtype=np.int64)
    normals = orient_towards(ds, pca_normals(ds, nbr), sensor, nbr)
    return ds, normals, fpfh(ds, normals, radius=FEATURE_RADIUS * voxel_size, tree=tree)


def _match(src: Descriptors, tgt: Descriptors):
    """Indices ``(corr_s, corr_t)`` of mutual nearest descriptors (all source->target
    nearest ones when fewer than :data:`MIN_MUTUAL` are mutual)."""
    src_f, tgt_f = src.features, tgt.features
    if len(src_f) == 0 or len(tgt_f) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # approximate neighbours (within 2x the nearest distance, eps=1): 4x faster in 33-D,
    # 97% the same on the bunny, and the mutual check drops most of the rest (measured)
    _, fwd = tgt.feature_tree.query(src_f, eps=MATCH_EPS, workers=query_workers(len(src_f)))
    # only the target descriptors some source one picked can be mutual: query just those
    hit, slot = np.unique(fwd, return_inverse=True)
    _, back = src.feature_tree.query(tgt_f[hit], eps=MATCH_EPS, workers=query_workers(len(hit)))
    mutual = np.flatnonzero(back[slot.ravel()] == np.arange(len(src_f)))
    if len(mutual) < MIN_MUTUAL:
        mutual = np.arange(len(src_f))
    return mutual.astype(np.int64), fwd[mutual].astype(np.int64)


def _failed(T, n_iter, method, start, reason):
    return Alignment(
        transform=T,
        fitness=0.0,
        inlier_rmse=0.0,
        n_iter=n_iter,
        converged=False,
        degenerate=True,
        degenerate_reason=reason,
        method=method,
        seconds=time.perf_counter() - start,
    )


@njit(cache=True)
def _edges_agree(ps, pt, a, b, ratio):
    ls = math.sqrt((ps[a, 0] - ps[b, 0]) ** 2 + (ps[a, 1] - ps[b, 1]) ** 2 + (ps[a, 2] - ps[b, 2]) ** 2)
    lt = math.sqrt((pt[a, 0] - pt[b, 0]) ** 2 + (pt[a, 1] - pt[b, 1]) ** 2 + (pt[a, 2] - pt[b, 2]) ** 2)
    return min(ls, lt) >= ratio * max(ls, lt)


@njit(cache=True)
def _count_inliers(ps, pt, ns, nt, T, eps2, mask):
    """Matches brought within sqrt(eps2) by ``T`` with their oriented normals agreeing
    (angle under :data:`NORMAL_AGREEMENT` degrees); marks them in ``mask``."""
    count = 0
    for i in range(ps.shape[0]):
        d2 = 0.0
        dot = 0.0
        for a in range(3):
            v = T[a, 0] * ps[i, 0] + T[a, 1] * ps[i, 1] + T[a, 2] * ps[i, 2] + T[a, 3] - pt[i, a]
            d2 += v * v
            dot += (T[a, 0] * ns[i, 0] + T[a, 1] * ns[i, 1] + T[a, 2] * ns[i, 2]) * nt[i, a]
        mask[i] = d2 < eps2 and dot > _COS_AGREEMENT
        count += mask[i]
    return count


@njit(cache=True)
def _ransac(ps, pt, ns, nt, eps, max_draws, confidence, edge_ratio, seed, distinct_cos, distinct_shift, poses, counts):
    """The best mutually distinct poses over random 3-match draws from the matched points
    ``ps``, ``pt`` with oriented normals ``ns``, ``nt`` (all (m, 3)): written into ``poses
    (K, 4, 4)``, their inlier counts into ``counts (K,)`` (zeroed; best first), each re-fitted
    to its inliers. Two poses are the same when their rotations differ by an angle whose
    cosine is above ``distinct_cos`` and they put the centroid of ``ps`` within
    ``distinct_shift`` of each other. Stops after ``max_draws`` draws or once ``confidence``
    is reached for the best inlier ratio; returns the draws made."""
    np.random.seed(seed)
    m = ps.shape[0]
    K = counts.shape[0]
    eps2 = eps * eps
    needed = max_draws
    mask = np.zeros(m, np.bool_)
    T = np.eye(4)
    tri_s = np.empty((3, 3))
    tri_t = np.empty((3, 3))
    c = np.zeros(3)
    for i in range(m):
        for a in range(3):
            c[a] += ps[i, a] / m
    draws = 0
    while draws < min(max_draws, needed):
        draws += 1
        i = np.random.randint(m)
        j = np.random.randint(m)
        k = np.random.randint(m)
        if i == j or j == k or i == k:
            continue
        if not (_edges_agree(ps, pt, i, j, edge_ratio) and _edges_agree(ps, pt, j, k, edge_ratio) and _edges_agree(ps, pt, i, k, edge_ratio)):
            continue
        for a in range(3):
            tri_s[0, a], tri_s[1, a], tri_s[2, a] = ps[i, a], ps[j, a], ps[k, a]
            tri_t[0, a], tri_t[1, a], tri_t[2, a] = pt[i, a], pt[j, a], pt[k, a]
        kabsch_kernel(tri_s, tri_t, T)
        count = _count_inliers(ps, pt, ns, nt, T, eps2, mask)
        if count <= counts[K - 1]:
            continue
        if _keep_best(poses, counts, T, count, c, distinct_cos, distinct_shift) == 0:
            w = counts[0] / m
            fail = 1.0 - w * w * w
            needed = max_draws if fail >= 1.0 else (0 if fail <= 0.0 else math.ceil(math.log(1.0 - confidence) / math.log(fail)))
    for h in range(K):
        if counts[h] >= 3:
            counts[h] = _refit(ps, pt, ns, nt, poses[h], eps2, mask)
    return draws


@njit(cache=True)
def _keep_best(poses, counts, T, count, c, distinct_cos, distinct_shift):
    """Puts ``T`` with ``count`` inliers among the kept poses (best first) unless a kept pose
    the same as it (see :func:`_ransac`) has as many; returns its slot, -1 when not kept."""
    K = counts.shape[0]
    slot = K - 1
    for h in range(K):
        if counts[h] == 0:
            continue
        trace = 0.0
        shift2 = 0.0
        for a in range(3):
            for b in range(3):
                trace += poses[h, a, b] * T[a, b]
            d = poses[h, a, 3] - T[a, 3]
            for b in range(3):
                d += (poses[h, a, b] - T[a, b]) * c[b]
            shift2 += d * d
        if (trace - 1.0) / 2.0 > distinct_cos and shift2 < distinct_shift * distinct_shift:
            if count <= counts[h]:
                return -1
            slot = h
            break
    if slot == K - 1 and count <= counts[K - 1]:
        return -1
    # move the worse ones down, then place T
    while slot > 0 and counts[slot - 1] < count:
        poses[slot] = poses[slot - 1]
        counts[slot] = counts[slot - 1]
        slot -= 1
    poses[slot] = T
    counts[slot] = count
    return slot


@njit(cache=True)
def _refit(ps, pt, ns, nt, T, eps2, mask):
    """Re-fits ``T`` (in place) to its inliers, twice (each fit can gather a few more);
    returns the inlier count of the final pose's fit."""
    best = _count_inliers(ps, pt, ns, nt, T, eps2, mask)
    best_mask = mask.copy()
    trial = np.empty((4, 4))
    for _ in range(2):
        kabsch_kernel(ps[best_mask], pt[best_mask], trial)
        count = _count_inliers(ps, pt, ns, nt, trial, eps2, mask)
        if count < best:
            break
        best = count
        best_mask[:] = mask
    kabsch_kernel(ps[best_mask], pt[best_mask], T)
    return _count_inliers(ps, pt, ns, nt, T, eps2, mask)
