"""Iterative closest point: point-to-point (Kabsch/Umeyama) and point-to-plane (Chen–Medioni).

:func:`align` refines a rigid pose ``source -> target`` from an initial guess. Each
iteration pairs every source point with its nearest target point (cKDTree), rejects
pairs farther than the threshold, optionally keeps only the closest share (trimming,
for partial overlap), and solves for the pose update in closed form (point-to-point)
or from the linearized point-to-plane normal equations (6x6). A voxel pyramid runs
the same loop coarse to fine. The conditioning of the point-to-plane system tells
when the geometry cannot fix all six degrees of freedom (a plane sliding on a plane).
"""

from __future__ import annotations

import math
import time
from functools import partial

import numpy as np
from numba import njit
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from .. import row_threads
from ..distinct import distinct_points, nearest_distinct_distances, sorted_unique
from ..errors import DegenerateInputError
from ..geometry import Mesh, PointCloud, check_finite, real_points
from ..interop import coerce
from ..normals import neighbourhood_normals
from ..transforms import is_rotation, rotation_angle_deg
from .result import Alignment
from .voxel import box_diagonal, voxel_down_sample

METHODS = ("point_to_plane", "point_to_point")

#: Eigenvalue ratio (smallest / largest) of the normalized point-to-plane system below
#: which a direction counts as unconstrained: the result is flagged ``degenerate`` and
#: the update does not move along that direction.
DEGENERACY_RATIO = 1e-3

#: Default correspondence threshold: this many times the target's median point spacing,
#: but at most :data:`THRESHOLD_EXTENT` x the diagonal of its bounding box.
THRESHOLD_SPACINGS = 10.0
THRESHOLD_EXTENT = 1.0 / 50.0
#: Voxel sizes of the "auto" pyramid, as fractions of the target's bounding-box diagonal
#: (levels not coarser than 2 point spacings are left out), then full resolution.
AUTO_LEVELS = (1.0 / 40.0, 1.0 / 100.0)
#: A pyramid level's threshold is at least this many times its voxel size.
LEVEL_THRESHOLD = 4.0
#: Weight of point-to-point equations added to the point-to-plane ones on the coarse
#: levels: it damps the tangential sliding that makes plain point-to-plane steps
#: diverge from far poses (measured: success from 10-20 degrees 80% -> 95% on Blob scans).
COARSE_POINT_WEIGHT = 0.1

#: :func:`align`'s verification warns when global registration's pose lies more than this
#: many degrees (or the threshold) from ICP's and brings at least :data:`BASIN_MARGIN`
#: more of the source within the threshold.
BASIN_DEGREES = 1.0
BASIN_MARGIN = 0.05

_SPACING_SAMPLE = 2000
#: Queries of fewer points run on one thread: scipy starts its worker threads on every
#: call, which costs more than it saves below about this size (measured on bunny ICP).
_PARALLEL_QUERY = 20_000


def point_tree(points: np.ndarray) -> cKDTree:
    """A cKDTree on ``points (n, 3)`` built for scans: sliding-midpoint splits, no node
    shrinking, leaves of 32 points — about 2x faster to build and 1.5x faster to query on
    the bunny scans than scipy's default balanced tree with leaves of 16 (measured)."""
    return cKDTree(points, leafsize=32, balanced_tree=False, compact_nodes=False)


#: The ``workers`` argument for a cKDTree query of ``n`` points in the alignment's queries.
query_workers = partial(row_threads.query_workers, minimum=_PARALLEL_QUERY)



def align(
    source,
    target,
    *,
    init=None,
    method: str = "point_to_plane",
    threshold: float | None = None,
    max_iterations: int = 50,
    trim: float = 0.5,
    voxel_sizes=None,
    tolerance: float = 1e-3,
    target_tree: cKDTree | None = None,
    verify: bool | None = None,
) -> Alignment:
    """Refine the rigid pose of ``source`` onto ``target`` by ICP; returns an :class:`Alignment`.

    ``source``, ``target``: PointCloud, Mesh (its vertices), ``(n, 3)`` array, or a trimesh,
    Open3D or PyVista object (:func:`scanmesh.interop.coerce`), same units.
    Target normals are taken from the PointCloud/Mesh when present at full resolution,
    else estimated (:func:`scanmesh.normals.estimate_normals`, k=16; their sign does not
    matter); only point-to-plane uses them in the loop.
    ``init``: ``(4, 4)`` initial rigid source->target transform (identity when None), or
    ``"global"``: start from :func:`~scanmesh.alignment.register_global`'s pose, for scans
    with no pose at all. ICP is a local method: from the identity it finds the pose only
    when the scans are already nearly aligned (measured on noisy synthetic scans: 90% of
    starts 15 degrees off, 30% of those 45 degrees off).
    ``method``: ``"point_to_plane"`` (linearized Chen–Medioni, 6x6 normal equations) or
    ``"point_to_point"`` (closed-form Kabsch/Umeyama step, no scale).
    ``threshold``: correspondence rejection distance at the finest level, in the points'
    units; default :data:`THRESHOLD_SPACINGS` x the median nearest-neighbour spacing of
    the target, at most :data:`THRESHOLD_EXTENT` x its bounding-box diagonal. Each
    pyramid level uses max(threshold, :data:`LEVEL_THRESHOLD` x its voxel size).
    ``trim``: share in (0, 1] of the distance-accepted correspondences kept each
    iteration at the finest level, the closest ones (trimmed ICP; 1.0 keeps all). The
    default 0.5 suits overlaps down to about half. Point-to-plane's coarser levels keep
    all of them and add :data:`COARSE_POINT_WEIGHT` x the point-to-point equations (for
    reach); point-to-point trims at every level.
    ``voxel_sizes``: None = full resolution only; ``"auto"`` = voxels of
    :data:`AUTO_LEVELS` x the target's bounding-box diagonal, then full resolution; or
    a sequence of voxel edge lengths, coarse to fine (0 = full resolution).
    ``max_iterations``: per level. ``tolerance``: a level ends when an update moves no
    matched source point more than ``tolerance`` x that level's threshold.
    ``target_tree``: a :func:`point_tree` of exactly the target's points, used instead of
    building one (the result is the same); ValueError when it holds other points.
    Clouds that repeat points (a file storing every point twice) are used with each
    distinct point once: spacing, normals, matches and fitness come from the distinct points.
    ``verify``: also run :func:`~scanmesh.alignment.register_global` and set ``warning``
    when its pose differs from ICP's by more than :data:`BASIN_DEGREES` degrees or the
    threshold and brings at least :data:`BASIN_MARGIN` more of the source within the
    threshold; None (default): verify exactly when ``init`` is None (the identity start).
    ``fitness`` and ``inlier_rmse`` are those of the finest level's points at the
    final pose; ``moved_degrees`` / ``moved_distance`` say how far that is from the start,
    ``uncertainty`` how precisely the final matches fix it (:class:`Alignment`). ``degenerate`` is set when the point-to-plane system at the final pose
    has an eigenvalue below :data:`DEGENERACY_RATIO` x its largest (after scaling the
    rotation part by the size of the overlap): fewer than six constrained directions.
    Raises :class:`~scanmesh.errors.DegenerateInputError` for fewer than 3 points in
    either set, :class:`~scanmesh.errors.InvalidDataError` for non-finite coordinates.
    """
    start = time.perf_counter()
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not 0.0 < trim <= 1.0:
        raise ValueError(f"trim must lie in (0, 1], got {trim}")
    if int(max_iterations) < 1:
        raise ValueError(f"max_iterations must be at least 1, got {max_iterations}")
    if not tolerance > 0:
        raise ValueError(f"tolerance must be positive, got {tolerance}")
    source, target = coerce(source), coerce(target)
    src, _ = cloud_arrays(source, "source", caller="align")
    src = distinct_points(src)[0]
    tgt, tgt_normals = cloud_arrays(target, "target", caller="align")
    if verify is None:
        verify = init is None
    if isinstance(init, str):
        if init != "global":
            raise ValueError(f"init must be a 4x4 transform, None or 'global', got {init!r}")
        from .global_registration import register_global

        init = register_global(source, target).transform
    T = initial_transform(init)
    start_pose = T.copy()
    sizes = _voxel_sizes(voxel_sizes)
    full_tree = target_tree
    if full_tree is not None and not (isinstance(full_tree, cKDTree) and np.array_equal(full_tree.data, tgt)):
        raise ValueError("target_tree must be a cKDTree on exactly the target's points")
    tgt, tgt_normals, full_tree = distinct_target(tgt, tgt_normals, full_tree)
    if threshold is None or sizes == "auto":
        spacing = point_spacing(tgt, full_tree)
    diagonal = box_diagonal(tgt)
    if threshold is None:
        threshold = _default_threshold(spacing, diagonal)
    if not (threshold > 0 and math.isfinite(threshold)):
        raise ValueError(f"threshold must be positive and finite, got {threshold}")
    if sizes == "auto":
        sizes = tuple(f * diagonal for f in AUTO_LEVELS if f * diagonal > 2.0 * spacing) + (0.0,)
    n_iter = 0
    converged = False
    for k, size in enumerate(sizes):
        last = k == len(sizes) - 1
        level = _Level(src, tgt, tgt_normals, full_tree, size, max(threshold, LEVEL_THRESHOLD * size))
        # point-to-plane's coarse levels: untrimmed and damped, for reach; the finest level
        # (and every point-to-point level, which drifts on partial overlap untrimmed): trimmed
        weight, level_trim = (COARSE_POINT_WEIGHT, 1.0) if not last and method == "point_to_plane" else (0.0, trim)
        T, iters, converged, stats = _icp_level(level, T, method, int(max_iterations), level_trim, tolerance, weight)
        n_iter += iters
    fitness, rmse, system = stats
    if not converged:
        fitness, rmse, system = _evaluate_level(level, T, trim)
    degenerate, reason = _degeneracy(system, level, T, trim)
    moved_degrees, moved_distance = pose_change(start_pose, T, src)
    warning = _basin_warning(source, target, level, T) if verify else ""
    return Alignment(
        transform=T,
        fitness=fitness,
        inlier_rmse=rmse,
        n_iter=n_iter,
        converged=converged,
        degenerate=degenerate,
        degenerate_reason=reason,
        threshold=level.threshold,
        method=method,
        seconds=time.perf_counter() - start,
        moved_degrees=moved_degrees,
        moved_distance=moved_distance,
        uncertainty=_uncertainty(level, T, trim) if method == "point_to_plane" else float("nan"),
        warning=warning,
    )


def pose_change(before: np.ndarray, after: np.ndarray, points: np.ndarray) -> tuple[float, float]:
    """``(degrees, distance)`` between two poses of ``points (n, 3)``: the rotation angle of
    ``after @ inverse(before)`` and how far the points' centroid moves between them."""
    c = points.mean(axis=0)
    angle = rotation_angle_deg(after[:3, :3] @ before[:3, :3].T)
    return angle, float(np.linalg.norm((after[:3, :3] - before[:3, :3]) @ c + after[:3, 3] - before[:3, 3]))


def _uncertainty(level: _Level, T: np.ndarray, trim: float) -> float:
    """:func:`spread` of the final trimmed point-to-plane matches of ``level`` at ``T``."""
    p, j, _, _ = _matches(level, T, trim)
    if len(p) <= 6:
        return float("nan")
    q, n = level.target[j], level.normals_at(j)
    return spread(p, q, n, _plane_system(p, q, n)[0][0])


def spread(p: np.ndarray, q: np.ndarray, n: np.ndarray, H: np.ndarray) -> float:
    """RMS displacement of the moved points ``p (m, 3)`` that the residual noise of their
    point-to-plane pairs (targets ``q``, normals ``n``) predicts: ``sigma * sqrt(trace(H^-1))``
    of their normalized system ``H (6, 6)`` (rotation in units of the points' RMS radius),
    over its constrained directions (:data:`DEGENERACY_RATIO`). Points' units."""
    residual = np.einsum("ij,ij->i", q - p, n)
    sigma2 = float(residual @ residual) / max(len(p) - 6, 1)
    vals = np.linalg.eigvalsh(H)
    vals = vals[vals > DEGENERACY_RATIO * vals[-1]]
    return math.sqrt(sigma2 * float(np.sum(1.0 / vals)))


def _basin_warning(source, target, level: _Level, T: np.ndarray) -> str:
    """The ``warning`` of :func:`align`'s verification ("" when global registration agrees,
    fails, or fits no better)."""
    from .global_registration import register_global

    found = register_global(source, target)
    if found.degenerate:
        return ""
    G = found.transform
    degrees, distance = pose_change(T, G, level.source)
    if degrees <= BASIN_DEGREES and distance <= level.threshold:
        return ""
    other, ours = _fitness(level, G), _fitness(level, T)
    if other < ours + BASIN_MARGIN:
        return ""
    return (
        f"ICP from the start settled {degrees:.1f} degrees / {distance:.3g} from the pose global registration finds, "
        f"which fits better (fitness {other:.2f} against {ours:.2f}): the start was not near the answer; "
        "pass init='global' or use register_global"
    )


def _fitness(level: _Level, T: np.ndarray) -> float:
    """Share of the level's source within its threshold of the target under ``T``."""
    return _matches(level, T, 1.0)[2]


def default_threshold(target: np.ndarray, tree: cKDTree) -> float:
    """:func:`align`'s default correspondence distance for ``target (n, 3)`` (``tree``: its
    :func:`point_tree`): :data:`THRESHOLD_SPACINGS` x its median point spacing, at most
    :data:`THRESHOLD_EXTENT` x its bounding-box diagonal (points' units)."""
    return _default_threshold(point_spacing(target, tree), box_diagonal(target))


def _default_threshold(spacing: float, diagonal: float) -> float:
    return min(THRESHOLD_SPACINGS * spacing, THRESHOLD_EXTENT * diagonal)


def evaluate(source, target, transform, threshold: float) -> tuple[float, float]:
    """``(fitness, inlier_rmse)`` of ``transform`` applied to ``source`` against ``target``:
    the share of source points with a target point within ``threshold``, and the RMS of
    those distances (0 when there are none). Points' units; no normals needed."""
    src, _ = cloud_arrays(source, "source", caller="evaluate")
    tgt, _ = cloud_arrays(target, "target", caller="evaluate")
    T = initial_transform(transform)
    d, _ = point_tree(tgt).query(src @ T[:3, :3].T + T[:3, 3], distance_upper_bound=threshold, workers=query_workers(len(src)))
    ok = np.isfinite(d)
    count = int(ok.sum())
    return count / len(src), float(np.sqrt(np.mean(d[ok] ** 2))) if count else 0.0


def kabsch(source_points, target_points) -> np.ndarray:
    """The rigid ``(4, 4)`` transform minimizing ``sum |T(source_i) - target_i|^2`` (no scale).

    ``source_points``, ``target_points``: ``(m, 3)`` paired rows, ``m >= 3`` not all
    collinear for a unique answer (otherwise one of the minimizers is returned).
    Kabsch/Umeyama: SVD of the cross-covariance, with the reflection case corrected.
    """
    P = real_points(source_points, dims=(3,), caller="kabsch")
    Q = real_points(target_points, dims=(3,), caller="kabsch")
    if len(P) != len(Q) or len(P) < 3:
        raise ValueError(f"kabsch needs two (m, 3) arrays with the same m >= 3, got {P.shape} and {Q.shape}")
    out = np.eye(4)
    kabsch_kernel(P, Q, out)
    return out


@njit(cache=True)
def kabsch_kernel(P, Q, out):
    """Kabsch on paired rows ``P, Q (m, 3) float64``; writes the 4x4 transform into ``out``."""
    m = P.shape[0]
    pc = np.zeros(3)
    qc = np.zeros(3)
    for i in range(m):
        for a in range(3):
            pc[a] += P[i, a]
            qc[a] += Q[i, a]
    pc /= m
    qc /= m
    H = np.zeros((3, 3))
    for i in range(m):
        for a in range(3):
            da = P[i, a] - pc[a]
            for b in range(3):
                H[a, b] += da * (Q[i, b] - qc[b])
    U, _, Vt = np.linalg.svd(H)
    R = Vt.T @ U.T
    if np.linalg.det(R) < 0.0:
        Vt[2, :] = -Vt[2, :]
        R = Vt.T @ U.T
    for a in range(3):
        for b in range(3):
            out[a, b] = R[a, b]
        out[a, 3] = qc[a] - (R[a, 0] * pc[0] + R[a, 1] * pc[1] + R[a, 2] * pc[2])


def cloud_arrays(obj, name: str, *, caller: str) -> tuple[np.ndarray, np.ndarray | None]:
    """``(points (n, 3) float64, normals (n, 3) or None)`` of a PointCloud, Mesh or array,
    checked finite and with at least 3 points."""
    normals = obj.normals if isinstance(obj, (PointCloud, Mesh)) else None
    points = obj.points if isinstance(obj, (PointCloud, Mesh)) else real_points(obj, dims=(3,), caller=caller)
    check_finite(points, f"{caller} ({name})")
    if len(points) < 3:
        raise DegenerateInputError(f"{caller}: the {name} has {len(points)} points; at least 3 are needed")
    return points, normals


def initial_transform(init) -> np.ndarray:
    """``init`` as a fresh rigid ``(4, 4) float64`` (identity for None); ValueError if not rigid."""
    if init is None:
        return np.eye(4)
    T = np.array(init, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"init must be a finite 4x4 transform, got shape {T.shape}")
    if not (is_rotation(T[:3, :3]) and np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])):
        raise ValueError("init must be rigid: a rotation block and last row (0, 0, 0, 1)")
    return T


def point_spacing(points: np.ndarray, tree: cKDTree) -> float:
    """Median distance from a point of ``points (n, 3)`` to its nearest *distinct* neighbour
    (over a fixed sample of at most 2000; ``tree``: a cKDTree on ``points``), so that a cloud
    storing every point twice has the spacing of its distinct points."""
    d = nearest_distinct_distances(tree, _spacing_sample(points), workers=query_workers(_SPACING_SAMPLE))
    spacing = float(np.median(d))
    if not (spacing > 0 and math.isfinite(spacing)):
        raise DegenerateInputError("the target's points all coincide; cannot default the threshold", hint="pass threshold=")
    return spacing


def distinct_target(points: np.ndarray, normals: np.ndarray | None, tree: cKDTree | None):
    """``(points, normals, tree)`` of a target with its repeated points left out (first
    occurrences kept, their normals with them, the tree rebuilt on them); the inputs, with
    a :func:`point_tree` built when ``tree`` is None, when the fixed spacing sample shows no
    repeated point. A target that stores every point twice would otherwise give each
    normal half its neighbours and count every match twice."""
    if tree is None:
        tree = point_tree(points)
    d, _ = tree.query(_spacing_sample(points), k=2, workers=query_workers(_SPACING_SAMPLE))
    if d[:, 1].min() > 0:
        return points, normals, tree
    unique, first = distinct_points(points)
    if first is None:
        return points, normals, tree
    return unique, None if normals is None else normals[first], point_tree(unique)


def _spacing_sample(points: np.ndarray) -> np.ndarray:
    """A fixed sample of at most :data:`_SPACING_SAMPLE` rows of ``points``."""
    return points[fixed_sample(len(points), _SPACING_SAMPLE, 0)]


def fixed_sample(n: int, size: int, seed: int) -> np.ndarray:
    """``(min(n, size),) int64``: ascending indices of a sample of ``size`` of ``n`` rows drawn
    with ``seed`` (all of them when ``n <= size``); the same for the same arguments."""
    if n <= size:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size, replace=False))


def _voxel_sizes(voxel_sizes):
    if voxel_sizes is None:
        return (0.0,)
    if isinstance(voxel_sizes, str):
        if voxel_sizes != "auto":
            raise ValueError(f"voxel_sizes must be None, 'auto' or a sequence of sizes, got {voxel_sizes!r}")
        return "auto"
    sizes = tuple(float(v) for v in voxel_sizes)
    if not sizes or any(not (v >= 0 and math.isfinite(v)) for v in sizes):
        raise ValueError(f"voxel_sizes must be non-negative and finite, coarse to fine, got {voxel_sizes!r}")
    return sizes


class _Level:
    """Source and target of one pyramid level, the target's tree, and its normals (given,
    or estimated on first use for just the target points that get matched)."""

    def __init__(self, src, tgt, tgt_normals, full_tree, size, threshold):
        self.threshold = threshold
        if size > 0:
            self.source, _ = voxel_down_sample(src, size)
            self.target, _ = voxel_down_sample(tgt, size)
            self.tree = point_tree(self.target)
            tgt_normals = None
        else:
            self.source, self.target = src, tgt
            self.tree = full_tree
        self._normals = tgt_normals
        self._known = None if tgt_normals is None else np.ones(len(self.target), dtype=bool)

    def normals_at(self, j: np.ndarray) -> np.ndarray:
        """Unit normals ``(len(j), 3)`` of target points ``j`` (signs arbitrary)."""
        if self._known is None:
            self._normals = np.empty((len(self.target), 3))
            self._known = np.zeros(len(self.target), dtype=bool)
        missing = sorted_unique(j[~self._known[j]])
        if len(missing):
            # the full cloud's normals cost ~100 ms at 40k points; ICP touches a fraction of them
            self._normals[missing] = neighbourhood_normals(self.target, self.tree, missing, 16, workers=query_workers(len(missing)))
            self._known[missing] = True
        return self._normals[j]


def _matches(level: _Level, T: np.ndarray, trim: float):
    """Current correspondences after trimming: (moved source points (m, 3), their target
    indices (m,)), and the fitness and RMSE of all distance-accepted ones (before trimming)."""
    p = level.source @ T[:3, :3].T + T[:3, 3]
    d, j = level.tree.query(p, distance_upper_bound=level.threshold, workers=query_workers(len(p)))
    ok = np.flatnonzero(np.isfinite(d))
    count = len(ok)
    fitness = count / len(p)
    rmse = float(np.sqrt(np.mean(d[ok] ** 2))) if count else 0.0
    if trim < 1.0 and count:
        keep = max(math.ceil(trim * count), min(count, 6))
        if keep < count:
            ok = ok[np.argpartition(d[ok], keep - 1)[:keep]]
    return p[ok], j[ok], fitness, rmse


def _plane_system(p, q, n):
    """Normalized point-to-plane normal equations at paired ``p``, ``q``, target normals ``n``.

    Unknowns x = (L w, t): rotation vector ``w`` about the centroid ``c`` of ``p`` scaled
    by the RMS radius ``L``, translation ``t``. Returns ((H (6,6), g (6,), c, L), the
    point-to-point equations in the same unknowns (H, g), the largest distance of a
    ``p`` from ``c``).
    """
    H, g, Hp, gp, c = np.zeros((6, 6)), np.zeros(6), np.zeros((6, 6)), np.zeros(6), np.zeros(3)
    L, radius = _plane_kernel(p, q, n, H, g, Hp, gp, c)
    return (H, g, c, L), (Hp, gp), radius


@njit(cache=True)
def _plane_kernel(p, q, n, H, g, Hp, gp, c):
    """Accumulates the systems of :func:`_plane_system` into the zeroed ``H, g`` (point-to-plane),
    ``Hp, gp`` (point-to-point) and the centroid into ``c``; returns (L, radius)."""
    # two passes over the pairs instead of numpy's (m, 6) temporaries: several times
    # faster per ICP iteration at a few thousand pairs (measured)
    m = p.shape[0]
    for i in range(m):
        for a in range(3):
            c[a] += p[i, a]
    for a in range(3):
        c[a] /= m
    ss, r2 = 0.0, 0.0
    row = np.empty(6)
    for i in range(m):
        x, y, z = p[i, 0] - c[0], p[i, 1] - c[1], p[i, 2] - c[2]
        d = x * x + y * y + z * z
        ss += d
        r2 = max(r2, d)
        nx, ny, nz = n[i, 0], n[i, 1], n[i, 2]
        dx, dy, dz = q[i, 0] - p[i, 0], q[i, 1] - p[i, 1], q[i, 2] - p[i, 2]
        row[0], row[1], row[2] = y * nz - z * ny, z * nx - x * nz, x * ny - y * nx
        row[3], row[4], row[5] = nx, ny, nz
        b = nx * dx + ny * dy + nz * dz
        for a in range(6):
            g[a] += row[a] * b
            for e in range(a, 6):
                H[a, e] += row[a] * row[e]
        # point-to-point: the rotation rows are the cross products with the unit axes
        Hp[0, 0] += y * y + z * z
        Hp[1, 1] += x * x + z * z
        Hp[2, 2] += x * x + y * y
        Hp[0, 1] -= x * y
        Hp[0, 2] -= x * z
        Hp[1, 2] -= y * z
        gp[0] += y * dz - z * dy
        gp[1] += z * dx - x * dz
        gp[2] += x * dy - y * dx
        gp[3] += dx
        gp[4] += dy
        gp[5] += dz
    L = math.sqrt(ss / m)
    if L == 0.0:
        L = 1.0
    for a in range(6):
        sa = 1.0 / L if a < 3 else 1.0
        g[a] *= sa
        gp[a] *= sa
        for e in range(a, 6):
            se = 1.0 / L if e < 3 else 1.0
            H[a, e] *= sa * se
            H[e, a] = H[a, e]
            Hp[a, e] *= sa * se
            Hp[e, a] = Hp[a, e]
    for a in range(3, 6):
        Hp[a, a] = m
    return L, math.sqrt(r2)


def _plane_step(H, g, c, L):
    """(pose update (4, 4), its rotation angle, its translation at the centroid) solving the
    normalized system, not moving along directions whose eigenvalue is below
    DEGENERACY_RATIO x the largest."""
    vals, vecs = np.linalg.eigh(H)
    keep = vals > DEGENERACY_RATIO * vals[-1]
    x = vecs[:, keep] @ ((vecs[:, keep].T @ g) / vals[keep])
    w = x[:3] / L
    R = Rotation.from_rotvec(w).as_matrix()
    step = np.eye(4)
    step[:3, :3] = R
    step[:3, 3] = c + x[3:] - R @ c
    return step, float(np.linalg.norm(w)), float(np.linalg.norm(x[3:]))


def _icp_level(level: _Level, T, method, max_iterations, trim, tolerance, point_weight):
    converged = False
    stats = (0.0, 0.0, None)
    iters = 0
    for iteration in range(1, max_iterations + 1):
        iters = iteration
        p, j, fitness, rmse = _matches(level, T, trim)
        system = None
        if len(p) < 6:
            stats = (fitness, rmse, None)
            break
        q = level.target[j]
        if method == "point_to_plane":
            system, (Hp, gp), radius = _plane_system(p, q, level.normals_at(j))
            H, g, c, L = system
            step, angle, shift = _plane_step(H + point_weight * Hp, g + point_weight * gp, c, L)
        else:
            step = np.eye(4)
            kabsch_kernel(p, q, step)
            c = p.mean(axis=0)
            pc = p - c
            radius = float(np.sqrt(np.max(np.einsum("ij,ij->i", pc, pc))))
            angle = float(np.arccos(np.clip((np.trace(step[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
            shift = float(np.linalg.norm(step[:3, :3] @ c + step[:3, 3] - c))
        stats = (fitness, rmse, system)
        T = step @ T
        if angle * radius + shift <= tolerance * level.threshold:
            converged = True
            break
    return T, iters, converged, stats


def _evaluate_level(level: _Level, T, trim):
    p, j, fitness, rmse = _matches(level, T, trim)
    system = _plane_system(p, level.target[j], level.normals_at(j))[0] if len(p) >= 6 else None
    return fitness, rmse, system


def _degeneracy(system, level: _Level, T, trim) -> tuple[bool, str]:
    if system is None:
        p, j, _, _ = _matches(level, T, trim)
        if len(p) < 6:
            return True, f"only {len(p)} correspondences within the threshold {level.threshold:.3g}: the pose is not determined"
        system = _plane_system(p, level.target[j], level.normals_at(j))[0]
    vals, vecs = np.linalg.eigh(system[0])
    weak = vals < DEGENERACY_RATIO * vals[-1]
    if not weak.any():
        return False, ""
    names = []
    for v in vecs[:, weak].T:
        rot, trans = np.linalg.norm(v[:3]), np.linalg.norm(v[3:])
        names.append("rotation" if rot > 2 * trans else "translation" if trans > 2 * rot else "screw motion")
    return True, (
        f"ill-conditioned: {int(weak.sum())} of 6 degrees of freedom unconstrained ({', '.join(names)}); "
        "the surfaces can slide on each other (e.g. plane on plane)"
    )
