"""Closed-object reconstruction: points all around an object in, a closed oriented mesh out.

Stages: oriented normals (given, turned towards the scanner viewpoints, or estimated by
PCA and oriented along the Hoppe spanning tree), localized tangent-plane Delaunay
(:mod:`.tangent_delaunay`), manifold repair (:func:`.repair.make_manifold`) and hole
filling (:func:`.holes.fill_holes`). Faces are CCW seen from outside.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from scanmesh import graph_kernels
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.geometry import Mesh, PointCloud, check_finite, index_dtype, real_points
from scanmesh.normals import orient_by_tree, pca_normals
from scanmesh.progress import Progress
from scanmesh.reconstruction.holes import fill_holes
from scanmesh.reconstruction.repair import make_manifold
from scanmesh.reconstruction.tangent_delaunay import tangent_delaunay

_MIN_POINTS = 4
# A closed object's gaps left by the tangent Delaunay reach ~45 edges at creases and thin
# parts (horse: loops of 44, 39, 21 ... edges at the default 16, 6 boundary edges left at
# 50, measured); the bunny's unscanned base openings (22-80 edges) get closed too.
MAX_HOLE_EDGES = 50


def reconstruct_surface(
    cloud,
    *,
    k: int = 16,
    max_hole_edges: int | None = MAX_HOLE_EDGES,
    quiet: bool = False,
    k_normals: int = 16,
    k_max: int = 64,
    max_normal_angle: float = 60.0,
    max_elevation: float = 45.0,
    max_edge_ratio: float = 4.0,
    two_votes: bool = True,
) -> Mesh:
    """A triangle mesh through the points of ``cloud``, faces CCW seen from outside.

    ``cloud`` : a :class:`~scanmesh.geometry.PointCloud` or an ``(n, 3)`` array. Its
    ``normals`` are used when present (re-oriented when their signs are not consistent);
    else they are estimated from ``k_normals`` neighbours and oriented, towards the
    scanner when the cloud has a ``viewpoint`` (4x4 pose) or a per-point ``scan``
    attribute with ``metadata["viewpoints"]`` (one scanner position ``[x, y, z]`` per scan,
    as :func:`~scanmesh.reconstruction.merge.merge_scans` writes them, or one 4x4 pose), else along the
    Hoppe spanning tree and outward.

    ``k`` : neighbours examined per point for its Delaunay ring (doubled up to ``k_max``
    where the ring is not certified); ``max_normal_angle``, ``max_elevation`` (degrees):
    Gopi's neighbour filters; ``max_edge_ratio``: neighbours beyond this multiple of the
    distance to the 6th nearest are ignored (wide gaps are not bridged); ``two_votes``:
    also keep triangles two of their vertices propose; ``max_hole_edges``: boundary loops
    of at most this many edges are filled (``None``: all; filling also closes an open
    sheet whose border is that short, so lower it for open surfaces).

    The result's vertices are the input points, in order (exact duplicates are kept but
    left unreferenced); ``normals`` the oriented normals; ``metadata`` counts what each
    stage did (``faces_3_votes``, ``faces_2_votes``, ``rings_recomputed``,
    ``faces_dropped_by_repair``, ``holes_filled``, ``open_loops`` sizes,
    ``unused_vertices`` (duplicates included), ``duplicates``, ``normals`` source) and
    ``seconds`` per stage.
    """
    if isinstance(cloud, PointCloud):
        pts, given, viewpoints = cloud.points, cloud.normals, _viewpoints(cloud)
    else:
        pts, given, viewpoints = real_points(cloud, dims=(3,), caller="reconstruct_surface"), None, None
    check_finite(pts, "reconstruct_surface")
    if min(k, k_normals) < 3 or k_max < k:
        raise ValueError(f"reconstruct_surface needs 3 <= k <= k_max and k_normals >= 3, got k={k}, k_max={k_max}, k_normals={k_normals}")
    n_all = len(pts)
    first, inverse = _first_occurrences(pts)
    if len(first) < _MIN_POINTS:
        raise DegenerateInputError(f"reconstruct_surface needs at least {_MIN_POINTS} distinct points, got {len(first)}")
    upts = np.ascontiguousarray(pts[first])
    n = len(upts)
    seconds = {}

    t0 = time.perf_counter()
    with Progress("neighbours", quiet=quiet):
        tree = cKDTree(upts)
        _, nbr = tree.query(upts, k=min(max(k, k_normals) + 1, n), workers=-1)
        nbr = np.ascontiguousarray(nbr, dtype=np.int64)
    seconds["neighbours"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with Progress("normals", quiet=quiet):
        normals, source = _oriented_normals(upts, nbr, k_normals, None if given is None else given[first], viewpoints, first)
    seconds["normals"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with Progress("tangent Delaunay", quiet=quiet):
        td = tangent_delaunay(
            upts, normals, k=k, k_max=k_max, tree=tree, nbr=nbr,
            max_normal_angle=max_normal_angle, max_elevation=max_elevation,
            max_edge_ratio=max_edge_ratio, two_votes=two_votes,
        )
    seconds["tangent_delaunay"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with Progress("manifold repair", quiet=quiet):
        faces, repair_report = make_manifold(upts, td.faces, priority=_priority(upts, td.faces, td.votes))
    seconds["repair"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with Progress("hole filling", quiet=quiet):
        faces, holes_report = fill_holes(upts, faces, max_edges=max_hole_edges)
    seconds["holes"] = time.perf_counter() - t0

    faces = np.asarray(faces)
    out_faces = first[faces].astype(index_dtype(n_all)) if len(faces) else np.empty((0, 3), index_dtype(n_all))
    all_normals = normals[inverse]
    metadata = {
        "points": n_all,
        "duplicates": n_all - n,
        "normals": source,
        "faces_3_votes": int((td.votes == 3).sum()),
        "faces_2_votes": int((td.votes == 2).sum()),
        "two_vote_candidates": td.n_two_vote_candidates,
        "rings_recomputed": td.n_recomputed,
        "rings_open": int((~td.rings.closed).sum()),
        "faces_dropped_by_repair": int(repair_report.dropped),
        "holes_filled": len(holes_report.filled),
        "faces_added_by_holes": int(holes_report.faces_added),
        "open_loops": sorted(holes_report.open.tolist(), reverse=True),
        "unused_vertices": int(n_all - len(np.unique(out_faces))) if len(out_faces) else n_all,
        "repair": repair_report.as_dict(),
        "hole_filling": holes_report.as_dict(),
        "seconds": seconds,
    }
    return Mesh(pts, out_faces, normals=all_normals, metadata=metadata)


def _priority(pts: np.ndarray, faces: np.ndarray, votes: np.ndarray) -> np.ndarray:
    """Repair keeps three-vote faces first, then shorter longest edges first."""
    tri = pts[faces]
    longest = np.sqrt(np.max([np.sum((tri[:, a] - tri[:, b]) ** 2, axis=1) for a, b in ((0, 1), (1, 2), (2, 0))], axis=0))
    return votes - 0.5 * longest / max(float(longest.max(initial=0.0)), np.finfo(float).tiny)


def _viewpoints(cloud: PointCloud) -> np.ndarray | None:
    """Per-point scanner position ``(n, 3)``, or None when the cloud does not say."""
    if cloud.viewpoint is not None:
        return np.broadcast_to(cloud.viewpoint[:3, 3], cloud.points.shape)
    scan = cloud.attributes.get("scan")
    poses = cloud.metadata.get("viewpoints")
    if scan is None or poses is None:
        return None
    centres = np.asarray(poses, dtype=np.float64)
    if centres.ndim == 3 and centres.shape[1:] == (4, 4):
        centres = centres[:, :3, 3]
    if centres.ndim != 2 or centres.shape[1] != 3:
        raise InvalidDataError(f"reconstruct_surface: metadata['viewpoints'] must hold one [x, y, z] or 4x4 pose per scan, got shape {centres.shape}")
    ids = np.asarray(scan).astype(np.int64)
    if ids.min(initial=0) < 0 or ids.max(initial=0) >= len(centres):
        raise InvalidDataError(
            f"reconstruct_surface: point attribute 'scan' refers to scan {ids.max()} but metadata['viewpoints'] has {len(centres)} poses"
        )
    return centres[ids]


def _oriented_normals(pts, nbr, k_normals, given, viewpoints, first):
    if given is not None:
        check_finite(given, "reconstruct_surface (normals)")
        length = np.linalg.norm(given, axis=1)
        if not (length > 0).all():
            raise InvalidDataError(
                f"reconstruct_surface: normal {int(np.flatnonzero(~(length > 0))[0])} has zero length",
                hint="drop the normals (normals=None) to have them estimated",
            )
        normals = given / length[:, None]
        if _sign_conflicts(normals, nbr) <= 0.01 * nbr.size:
            return normals, "given"
        source = "given, re-oriented"
    else:
        normals = pca_normals(pts, np.ascontiguousarray(nbr[:, :k_normals]))
        source = "estimated"
    if viewpoints is not None:
        vp = viewpoints[first]
        flip = np.einsum("ij,ij->i", normals, vp - pts) < 0
        return np.where(flip[:, None], -normals, normals), source + ", towards the scanners"
    return orient_by_tree(pts, normals, nbr[:, :k_normals]), source + ", oriented by spanning tree"


@njit(cache=True)
def _sign_conflicts(normals, nbr):
    """Neighbour pairs whose normals are nearly parallel lines (|cos| > 0.9) but point apart
    (a few are two sides of a thin sheet; half of all pairs when the signs are random)."""
    count = 0
    for i in range(nbr.shape[0]):
        for t in range(nbr.shape[1]):
            j = nbr[i, t]
            d = normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1] + normals[i, 2] * normals[j, 2]
            if d < -0.9:
                count += 1
    return count


def _first_occurrences(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the first occurrence of each distinct point (ascending) and, for every
    point, the position of its first occurrence in that list."""
    rep = graph_kernels.first_occurrences(pts, np.argsort(pts[:, 0], kind="stable"))
    is_first = rep == np.arange(len(pts))
    rank = np.cumsum(is_first) - 1
    return np.flatnonzero(is_first), rank[rep]
