"""Multi-view alignment: bring several overlapping scans into the frame of one of them.

:func:`align_scans` works in four stages:

1. **Down-sampling**: every scan is voxel down-sampled (``voxel_size``) and given PCA
   normals; all later stages work on these clouds.
2. **Pairs**: with ``init`` poses, the pairs whose clouds overlap under those poses are
   refined by point-to-plane ICP from them; without, every pair is registered from no
   pose by :func:`~scanmesh.alignment.register_global` (FPFH + RANSAC, then ICP), each
   scan's descriptors computed once (:func:`~scanmesh.alignment.global_registration.describe`,
   one feature voxel for all scans). A pair
   is kept when its overlap (fitness, the larger of the two directions) and its
   point-to-plane inlier RMSE against the correspondence distance say the two scans
   really lie on one surface.
3. **Pose graph**: the kept pairs are edges of a pose graph
   (:func:`~scanmesh.alignment.pose_graph.optimize_pose_graph`) whose information
   matrices are the point-to-plane ``sum J^T J`` of each pair's correspondences, so the
   graph's cost is each pair's ICP cost to second order: the optimum is close to the one
   of simultaneous multi-view ICP. A robust loss (line process) down-weights wrong pairs;
   pairs left with a small weight are dropped as inconsistent with the loops.
4. **Re-linearization, coarse to fine**: each pair that overlaps enough under the
   graph's poses is refined by ICP again from them with a smaller correspondence
   distance, its information recomputed, and the graph solved again (``rounds`` solves in all; the pairs are
   judged after a first ICP at the first solve's distance).

Poses map each scan's coordinates into the reference scan's frame (``poses[reference]``
is the identity); lengths are in the scans' units.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import DegenerateInputError, InvalidDataError
from ..geometry import check_finite, points_of
from ..normals import estimate_normals
from ..progress import Progress
from ..transforms import apply_transform, invert_rigid
from .features import shared_sensors
from .global_registration import VOXEL_FRACTION, describe, register_global
from .icp import align, point_spacing
from .pose_graph import (
    PoseEdge,
    check_poses,
    optimize_pose_graph,
    point_to_plane_information,
)
from .voxel import voxel_down_sample

#: A pair whose robust pose-graph weight ends below this is dropped as a wrong match.
MIN_EDGE_WEIGHT = 0.1
#: ICP iterations per pair in the re-linearization rounds: from the pose graph's poses
#: more iterations changed no bunny pose by 0.001 degree or 0.001 mm (measured).
REFINE_ITERATIONS = 20


@dataclass(frozen=True)
class PairRegistration:
    """One pair of scans used as a pose-graph edge.

    ``transform (4, 4)`` maps scan ``source``'s coordinates into scan ``target``'s (the
    pair's own ICP result); ``fitness`` is the larger share of either scan's
    down-sampled points with a match in the other within the correspondence distance;
    ``inlier_rmse`` the RMS distance of those matches (scans' units); ``weight`` the
    edge's final robust weight in ``[0, 1]``.
    """

    source: int
    target: int
    transform: np.ndarray
    fitness: float
    inlier_rmse: float
    weight: float


@dataclass(frozen=True)
class RejectedPair:
    """A pair of scans that was not used, and why (one line)."""

    source: int
    target: int
    reason: str


@dataclass(frozen=True, eq=False)
class MultiAlignment:
    """The result of :func:`align_scans`.

    Attributes
    ----------
    poses : (n, 4, 4) float64, scan ``i`` -> reference frame.
    fitness : (n,) float64, share of each scan's down-sampled points within
        ``threshold`` of another scan after alignment.
    inlier_rmse : (n,) float64, point-to-plane RMS distance of those points to their
        nearest point in another scan (scans' units).
    pairs : the pairs used as pose-graph edges.
    rejected : the pairs tried and not used in the end, each with the reason of the last
        decision on it.
    reference : index of the reference scan.
    voxel_size, threshold : the down-sampling voxel edge and the final ICP
        correspondence distance used (scans' units).
    stage_seconds : wall time of each stage (``"downsample"``, ``"features"`` (without
        ``init``), ``"pairs"``, ``"pose_graph"``, ``"refine"``, ``"report"``).
    """

    poses: np.ndarray
    fitness: np.ndarray
    inlier_rmse: np.ndarray
    pairs: tuple[PairRegistration, ...]
    rejected: tuple[RejectedPair, ...]
    reference: int
    voxel_size: float
    threshold: float
    stage_seconds: Mapping[str, float]

    def write_conf(self, path, names: Sequence[str], *, frame=None, camera=None) -> None:
        """Write the poses as a Stanford ``.conf`` (``bmesh <name>`` lines, atomically).

        ``names`` are the scans' file names, in the order the scans were given;
        ``frame`` (4, 4) is the reference scan's pose in the file's frame (default the
        identity: the file's frame is the reference scan's); ``camera`` the optional
        ``camera`` line's pose.
        """
        from ..io.conf import write_conf

        if len(names) != len(self.poses):
            raise InvalidDataError(f"{len(names)} names for {len(self.poses)} poses")
        F = np.eye(4) if frame is None else check_poses(np.asarray(frame)[None], 1, name="frame")[0]
        write_conf(path, dict(zip(names, F[None] @ self.poses)), camera=camera)


def align_scans(
    scans: Sequence,
    *,
    reference: int = 0,
    init=None,
    voxel_size: float | None = None,
    threshold: float | None = None,
    min_fitness: float = 0.2,
    max_rmse_ratio: float = 0.25,
    robust_scale: float = 1.0,
    rounds: int = 2,
    seed: int = 0,
    quiet: bool = False,
) -> MultiAlignment:
    """Align overlapping ``scans`` into the frame of ``scans[reference]``; see the module doc.

    Parameters
    ----------
    scans : two or more PointCloud, Mesh (vertices), ``(n, 3)`` arrays or trimesh, Open3D
        or PyVista objects (:func:`scanmesh.interop.coerce`), same units.
    reference : the scan whose frame is the common frame.
    init : optional ``(n, 4, 4)`` initial poses (scan -> any common frame, e.g. from a
        ``.conf``); then only pairs overlapping under them are registered, from them.
    voxel_size : down-sampling voxel edge; default twice the median point spacing.
    threshold : the final ICP correspondence distance; default one voxel. Pairs are
        found at a coarse distance of ``max(4 voxels, threshold)``, refined and judged
        at the first round's distance (see ``rounds``).
    min_fitness : a pair needs at least this share of one scan's points matched within
        the judging distance.
    max_rmse_ratio : ... and a point-to-plane inlier RMSE at most this fraction of the
        judging distance (on the Stanford bunny, right pairs give 0.1-0.2, wrong poses
        found by global registration 0.38-0.5: matches spread up to the distance).
    robust_scale : pose-graph line-process scale, in correspondence distances: a pair
        whose disagreement with the others moves its points by ``robust_scale`` times
        the round's correspondence distance (RMS) is weighted 1/4.
    rounds : pose-graph solves, at correspondence distances in geometric steps from the
        coarse distance down to ``threshold`` (the coarse one excluded: with the default
        2, at two voxels and then one). Before each, every kept pair's ICP is re-run at
        that distance; after the first, every pair overlapping by ``min_fitness`` within
        twice that distance under the previous graph's poses is registered from them.
    seed : seed of global registration's RANSAC (results are deterministic).
    quiet : no progress lines (they appear only on a TTY anyway).

    Raises :class:`InvalidDataError` for fewer than two scans, bad ``reference`` /
    ``init``, and :class:`DegenerateInputError` when some scan cannot be linked to the
    reference by accepted pairs (the message names the scans).
    """
    timer = _StageTimer()
    clouds = _check_scans(scans)
    n = len(clouds)
    if not 0 <= reference < n:
        raise InvalidDataError(f"reference scan {reference} is not in 0..{n - 1}")
    init_poses = None if init is None else check_poses(init, n, name="init")
    if rounds < 1:
        raise InvalidDataError(f"rounds must be at least 1, got {rounds}")

    if voxel_size is None:
        voxel_size = 2.0 * _median_spacing(clouds)
    if not (np.isfinite(voxel_size) and voxel_size > 0):
        raise InvalidDataError(f"voxel_size must be a positive length, got {voxel_size!r}")
    threshold = float(voxel_size) if threshold is None else float(threshold)
    if not (np.isfinite(threshold) and threshold > 0):
        raise InvalidDataError(f"threshold must be a positive length, got {threshold!r}")
    coarse = max(4.0 * voxel_size, threshold)
    fine = [_Scan.build(c, voxel_size, v) for c, v in zip(clouds, shared_sensors(scans))]
    timer.lap("downsample")

    # Coarse to fine: pairs are found at the coarse distance, then every ICP and pose-graph
    # round runs at a smaller one, down to ``threshold`` (a large distance biases pairs
    # that overlap only partly; a small one cannot start from the coarse poses).
    distances = np.geomspace(coarse, threshold, rounds + 1)[1:]
    test = _PairTest(min_fitness, max_rmse_ratio, distances[0])
    if init_poses is None:
        candidates = [(i, j, None) for i in range(n) for j in range(i + 1, n)]
        stage = "global registration"
        # one feature voxel for all pairs, so that each scan's descriptors are computed once
        feature_voxel = VOXEL_FRACTION * float(np.median([np.linalg.norm(np.ptp(s.points, axis=0)) for s in fine]))
        described = [describe(s.cloud, feature_voxel) for s in fine]
        timer.lap("features")
    else:
        candidates = _overlapping_pairs(fine, init_poses, coarse)
        stage = "pairwise ICP"
    kept: dict[tuple[int, int], _Edge] = {}
    rejected: dict[tuple[int, int], str] = {}
    with Progress(f"{stage} ({len(candidates)} pairs)", total=len(candidates), quiet=quiet) as progress:
        for i, j, T0 in candidates:
            if T0 is None:
                found = register_global(
                    fine[i].cloud, fine[j].cloud, threshold=coarse, seed=seed, precision=None,
                    source_descriptors=described[i], target_descriptors=described[j],
                )
            else:
                found = align(fine[i].cloud, fine[j].cloud, init=T0, threshold=coarse)
            result = align(fine[i].cloud, fine[j].cloud, init=found.transform, threshold=distances[0])
            _sort(kept, rejected, (i, j), *test.judge(fine, i, j, result, found))
            progress.advance()
    timer.lap("pairs")

    poses, weights = None, None
    for round_, distance in enumerate(distances):
        if round_ > 0:
            # Every pair that overlaps under the graph's poses, registered from them: a pair
            # global registration got wrong, or one dropped as inconsistent, gets a new chance.
            # Pairs that overlap too little even at twice the distance cannot pass the test
            # after ICP from these (close) poses: they are not tried (saves a third of the
            # round on the bunny, same poses; measured).
            test = _PairTest(min_fitness, max_rmse_ratio, distance)
            candidates = _overlapping_pairs(fine, poses, distance, min_overlap=min_fitness)
            tried = {(i, j) for i, j, _ in candidates}
            for key in kept.keys() - tried:
                rejected[key] = f"overlap < {min_fitness:.2f} of the points within {2 * distance:.3g} under the pose graph's poses"
            kept = {}
            with Progress(f"refining pairs (round {round_ + 1} of {rounds})", total=len(candidates), quiet=quiet) as progress:
                for i, j, T0 in candidates:
                    result = align(fine[i].cloud, fine[j].cloud, init=T0, threshold=distance, max_iterations=REFINE_ITERATIONS)
                    _sort(kept, rejected, (i, j), *test.judge(fine, i, j, result, result))
                    progress.advance()
            timer.lap("refine")
        poses, weights = _solve_graph(n, kept, rejected, reference, poses, init_poses, robust_scale, distance)
        timer.lap("pose_graph")

    fitness, rmse = _scan_fitness(fine, poses, threshold)
    pairs = tuple(
        PairRegistration(i, j, _frozen(e.transform), e.fitness, e.rmse, float(w))
        for ((i, j), e), w in zip(kept.items(), weights)
    )
    timer.lap("report")
    return MultiAlignment(
        poses=_frozen(poses),
        fitness=_frozen(fitness),
        inlier_rmse=_frozen(rmse),
        pairs=pairs,
        rejected=tuple(RejectedPair(i, j, reason) for (i, j), reason in sorted(rejected.items())),
        reference=reference,
        voxel_size=float(voxel_size),
        threshold=threshold,
        stage_seconds=dict(timer.seconds),
    )


def overlap_distance(scans: Sequence, poses, *, threshold: float, min_overlap: float = 0.05) -> tuple[float, np.ndarray]:
    """How tightly posed scans fit: mean nearest-neighbour distance between overlapping scans.

    For every ordered pair ``(i, j)`` the points of scan ``i`` (moved by ``poses[i]``)
    are matched to their nearest point of scan ``j`` (moved by ``poses[j]``); matches
    within ``threshold`` count, and the pair overlaps when at least ``min_overlap`` of
    scan ``i``'s points match. Returns ``(mean over all matches of all overlapping
    ordered pairs, (n, n) per-pair means with nan off the overlap)`` in the scans' units.
    Both directions count, so the figure does not favour either scan of a pair.
    """
    clouds = _check_scans(scans)
    X = check_poses(poses, len(clouds))
    world = [apply_transform(points_of(c), X[k]) for k, c in enumerate(clouds)]
    trees = [cKDTree(w) for w in world]
    n = len(world)
    means = np.full((n, n), np.nan)
    total, count = 0.0, 0
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            d, _ = trees[j].query(world[i], distance_upper_bound=threshold, workers=-1)
            d = d[np.isfinite(d)]
            if d.size >= min_overlap * len(world[i]) and d.size:
                means[i, j] = d.mean()
                total += float(d.sum())
                count += d.size
    return (total / count if count else float("nan")), means


@dataclass(frozen=True)
class _Scan:
    """A down-sampled scan with normals and its k-d tree."""

    cloud: object  # PointCloud with normals
    tree: cKDTree

    @classmethod
    def build(cls, points: np.ndarray, voxel_size: float, sensor: tuple[np.ndarray, bool] | None = None) -> _Scan:
        """``sensor``: the scan's ``(pose (4, 4), orthographic)``, kept so the features face it."""
        from ..geometry import PointCloud

        down, _ = voxel_down_sample(points, voxel_size)
        if len(down) < 3:
            raise DegenerateInputError(f"a scan has only {len(down)} voxels of size {voxel_size:g}", hint="use a smaller voxel_size")
        tree = cKDTree(down)
        viewpoint, metadata = (None, {}) if sensor is None else (sensor[0], {"camera": "orthographic"} if sensor[1] else {})
        return cls(PointCloud(down, normals=estimate_normals(down, tree=tree), viewpoint=viewpoint, metadata=metadata), tree)

    @property
    def points(self) -> np.ndarray:
        return self.cloud.points


@dataclass(frozen=True)
class _Edge:
    transform: np.ndarray
    fitness: float
    rmse: float
    matched: np.ndarray  # (k, 3) aligned source points, target frame
    normals: np.ndarray  # (k, 3) target normals at their matches


class _PairTest:
    """Accepts or rejects a pairwise registration, and gathers its correspondences."""

    def __init__(self, min_fitness: float, max_rmse_ratio: float, threshold: float) -> None:
        self.min_fitness = min_fitness
        self.max_rmse = max_rmse_ratio * threshold
        self.threshold = threshold

    def judge(self, fine: list[_Scan], i: int, j: int, result, found) -> tuple[_Edge | None, str]:
        """``result``: the pair's registration at the judging distance; ``found``: the coarse one."""
        edge = _correspondences(fine, i, j, result.transform, self.threshold)
        if found.degenerate and found.degenerate_reason and edge.fitness < self.min_fitness:
            return None, found.degenerate_reason
        if edge.fitness < self.min_fitness:
            return None, f"overlap {edge.fitness:.2f} < {self.min_fitness:.2f} of the points within {self.threshold:.3g}"
        if edge.rmse > self.max_rmse:
            return None, f"point-to-plane RMSE {edge.rmse:.3g} > {self.max_rmse:.3g}: the surfaces do not lie on each other"
        if len(edge.matched) < 6:
            return None, f"only {len(edge.matched)} correspondences"
        return edge, ""


def _correspondences(fine: list[_Scan], i: int, j: int, transform, threshold: float) -> _Edge:
    """Matches of scan ``i`` (moved by ``transform``) in scan ``j`` within ``threshold``."""
    T = np.asarray(transform, dtype=np.float64)
    moved = apply_transform(fine[i].points, T)
    d_ij, near = fine[j].tree.query(moved, distance_upper_bound=threshold, workers=-1)
    back = apply_transform(fine[j].points, invert_rigid(T))
    d_ji, _ = fine[i].tree.query(back, distance_upper_bound=threshold, workers=-1)
    hit = np.isfinite(d_ij)
    fitness = float(max(hit.mean(), np.isfinite(d_ji).mean()))
    matched, normals = moved[hit], fine[j].cloud.normals[near[hit]]
    offsets = np.einsum("ij,ij->i", matched - fine[j].points[near[hit]], normals)
    rmse = float(np.sqrt(np.mean(offsets**2))) if hit.any() else float("inf")
    return _Edge(T, fitness, rmse, matched, normals)


def _sort(kept: dict, rejected: dict, key: tuple[int, int], edge, reason: str) -> None:
    """File a judged pair under ``kept`` or (with its reason) ``rejected``."""
    if edge is None:
        kept.pop(key, None)
        rejected[key] = reason
    else:
        kept[key] = edge
        rejected.pop(key, None)


def _solve_graph(n, kept, rejected, reference, poses, init_poses, robust_scale, threshold):
    """Optimize the pose graph of ``kept``; drop the edges the robust loss rejects, then solve again."""
    while True:
        _check_connected(n, kept, reference)
        keys = list(kept)
        # chi2 of an edge = (its matches / the median edge's) x (the median RMSE / its
        # RMSE)^2 x (RMS normal displacement its disagreement causes / threshold)^2:
        # pairs weigh by overlap and by their own noise (a wrong pose that passed the
        # tests still fits worse), and the robust scale reads in correspondence distances.
        counts = np.array([len(kept[k].matched) for k in keys], dtype=np.float64)
        rmse = np.array([max(kept[k].rmse, 1e-12 * threshold) for k in keys])
        scale = (np.median(rmse) / rmse) ** 2 / (threshold**2 * np.median(counts))
        edges = [
            PoseEdge(i, j, kept[(i, j)].transform, w * point_to_plane_information(kept[(i, j)].matched, kept[(i, j)].normals))
            for (i, j), w in zip(keys, scale)
        ]
        start = poses
        if start is None and init_poses is not None:
            start = _rebase(init_poses, reference)
        result = optimize_pose_graph(n, edges, reference=reference, init=start, robust="line_process", robust_scale=robust_scale)
        bad = np.flatnonzero(result.weights < MIN_EDGE_WEIGHT)
        if bad.size == 0:
            return result.poses, result.weights
        for k in bad:
            i, j = keys[k]
            del kept[(i, j)]
            rejected[(i, j)] = (
                f"inconsistent with the other pairs: off by {result.rotation_error_deg[k]:.3g} deg, "
                f"{result.translation_error[k]:.3g} (weight {result.weights[k]:.2g})"
            )
        poses = None  # the dropped edges may have steered the solution: start afresh


def _rebase(poses: np.ndarray, reference: int) -> np.ndarray:
    """Poses relative to the reference scan's frame."""
    return invert_rigid(poses[reference])[None] @ poses


def _check_connected(n: int, kept, reference: int) -> None:
    from ..spanning_tree import minimum_spanning_tree

    edges = np.array(list(kept), dtype=np.int64).reshape(-1, 2)
    forest = minimum_spanning_tree(n, edges, np.zeros(len(edges)))
    cut = np.flatnonzero(forest.labels != forest.labels[reference])
    if cut.size:
        raise DegenerateInputError(
            f"scans {', '.join(map(str, cut.tolist()))} could not be linked to the reference scan {reference} "
            "by any accepted pair",
            hint="they overlap too little; give initial poses (init) or more overlapping scans",
        )


def _overlapping_pairs(fine: list[_Scan], init_poses: np.ndarray, threshold: float, min_overlap: float = 0.05):
    """Pairs ``(i, j, T0)`` whose clouds overlap under ``init_poses``: at least ``min_overlap``
    of the points of scan ``i`` or of scan ``j`` lie within 2 x threshold of the other scan."""
    out = []
    n = len(fine)
    for i in range(n):
        for j in range(i + 1, n):
            T0 = invert_rigid(init_poses[j]) @ init_poses[i]
            for a, b, T in ((i, j, T0), (j, i, invert_rigid(T0))):
                d, _ = fine[b].tree.query(apply_transform(fine[a].points, T), distance_upper_bound=2 * threshold, workers=-1)
                if np.isfinite(d).mean() >= min_overlap:
                    out.append((i, j, T0))
                    break
    return out


def _scan_fitness(fine: list[_Scan], poses: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Per scan: share of its points within ``threshold`` of another scan, and the
    point-to-plane RMS distance of those points to their nearest point there."""
    n = len(fine)
    fitness = np.zeros(n)
    rmse = np.zeros(n)
    for i in range(n):
        best = np.full(len(fine[i].points), np.inf)
        offset = np.zeros(len(fine[i].points))
        for j in range(n):
            if j == i:
                continue
            # scan j's tree is in its own frame: bring scan i's points there
            moved = apply_transform(fine[i].points, invert_rigid(poses[j]) @ poses[i])
            d, near = fine[j].tree.query(moved, distance_upper_bound=threshold, workers=-1)
            closer = d < best
            k = near[closer]
            offset[closer] = np.einsum("ij,ij->i", moved[closer] - fine[j].points[k], fine[j].cloud.normals[k])
            best[closer] = d[closer]
        hit = np.isfinite(best)
        fitness[i] = hit.mean()
        rmse[i] = float(np.sqrt(np.mean(offset[hit] ** 2))) if hit.any() else 0.0
    return fitness, rmse


def _check_scans(scans) -> list[np.ndarray]:
    if isinstance(scans, np.ndarray) or len(scans) < 2:
        raise InvalidDataError("align_scans needs a sequence of at least two scans")
    out = []
    for k, s in enumerate(scans):
        pts = points_of(s)
        if len(pts) < 3:
            raise InvalidDataError(f"scan {k} has {len(pts)} points; at least 3 are needed")
        check_finite(pts, f"scan {k}")
        out.append(pts)
    return out


def _median_spacing(clouds: list[np.ndarray]) -> float:
    """Median over the scans of each scan's median nearest-neighbour distance."""
    return float(np.median([point_spacing(pts, cKDTree(pts)) for pts in clouds]))


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


class _StageTimer:
    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + now - self._last
        self._last = now
