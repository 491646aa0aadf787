"""Closed-object reconstruction: points all around an object in, a closed oriented mesh out.

Stages: consolidation of merged scans (below), oriented normals (given, turned towards
the scanner viewpoints, or estimated by PCA and oriented along the Hoppe spanning tree),
localized tangent-plane Delaunay (:mod:`.tangent_delaunay`), manifold repair
(:func:`.repair.make_manifold`), dropping of tiny components and hole filling
(:func:`.holes.fill_holes`). Faces are CCW seen from outside.

Where aligned scans overlap, their sheets interleave a fraction of the sampling spacing
apart along the normal (bunny, ``bun.conf``: 0.16 mm median, 0.43 mm at the 90th
percentile, against 0.5 mm spacing), so the tangent-plane rings of nearby points
disagree and the overlaps end up full of holes (77 loops and 133 components on the ten
bunny scans). *Consolidation* moves every point along its normal onto the least-squares
plane of its nearest neighbours (all scans together), which merges the sheets into one.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from scanmesh.distinct import first_occurrences, sorted_unique
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.geometry import Mesh, PointCloud, check_finite, index_dtype, real_points
from scanmesh.grid_neighbours import PointIndex
from scanmesh.mesh_topology import face_components
from scanmesh.normals import orient_by_tree, pca_normals
from scanmesh.progress import Progress
from scanmesh.reconstruction.holes import fill_holes
from scanmesh.reconstruction.insertion import insert_points
from scanmesh.reconstruction.outward import turned_outward
from scanmesh.reconstruction.pieces import broken_pieces
from scanmesh.reconstruction.repair import longest_edges_squared, make_manifold
from scanmesh.reconstruction.tangent_delaunay import MAX_NORMAL_ANGLE, tangent_delaunay
from scanmesh.working_scale import to_working

_MIN_POINTS = 4
_SPACING_NEIGHBOURS = 6
# ten bunny scans (bun.conf, merged): loops / components left with 16, 24, 32, 48
# neighbours 8/21, 2/13, 1/7, 6/12 (77/133 without); mean vertex displacement 0.1 mm
CONSOLIDATE_NEIGHBOURS = 24
# moves are clipped at this many times the median move: ten bunny scans closed at 8 (at
# 4: two loops of 55 and 75 edges and a handle); the demo blob's farthest vertex from the
# truth 0.013 (0.058 without a limit, 0.007 without consolidation)
CONSOLIDATE_LIMIT = 8.0
# components with fewer faces than this share of all faces are dropped: on merged scans
# they are bits of a second sheet (1-46 faces next to a 267k-face bunny, within 1.5 mm of it)
MIN_COMPONENT_SHARE = 1e-3
# A fill face this many spacings from every point caps a part with no points: an
# unscanned base, a single scan's rim. The spacing is the smaller of the loop's own
# (median over its vertices of the mean distance to the 6 nearest points) and the cloud's
# median: a scan's grazing rim is sampled sparsely, a CAD-like model's fine parts densely.
# Measured 2026-12-25 (the farthest fill face, in those spacings): gaps in closed models
# (horse, dragon, igea and eleven unseen ones, loops of 4-114 edges) 1.3-3.74; parts with no
# points 4.67-40 (the two missing polar caps of a 6000-point sphere, the synthetic blob's
# unscanned bottom at 120 and 160 pixels, bun000's rim and its 47-edge shadow); the bunny's
# base openings 4.60 and 5.26 (either is right: its reference is open there).
MAX_CAP_GAP = 4.0


def reconstruct_surface(
    cloud,
    *,
    k: int = 16,
    max_hole_edges: int | None = None,
    quiet: bool = False,
    k_normals: int = 16,
    k_max: int = 64,
    max_normal_angle: float = MAX_NORMAL_ANGLE,
    max_elevation: float = 45.0,
    max_edge_ratio: float = 4.0,
    two_votes: bool = True,
    consolidate: int | None = None,
    min_component_share: float = MIN_COMPONENT_SHARE,
    max_cap_gap: float | None = MAX_CAP_GAP,
) -> Mesh:
    """A triangle mesh through the points of ``cloud``, faces CCW seen from outside.

    ``cloud`` : a :class:`~scanmesh.geometry.PointCloud` or an ``(n, 3)`` array. Its
    ``normals`` are used when present (re-oriented when their signs are not consistent;
    zero-length ones, which files write for points without a normal, estimated and
    signed like their neighbours, or like the scanners see them where a whole component
    has none); else they are estimated from ``k_normals`` neighbours and oriented: towards
    the scanner when the cloud has a ``viewpoint`` (4x4 pose) or a per-point ``scan``
    attribute with ``metadata["viewpoints"]`` (one scanner position ``[x, y, z]`` per scan,
    as :func:`~scanmesh.reconstruction.merge.merge_scans` writes them, or one 4x4 pose),
    else along the Hoppe spanning tree (:func:`~scanmesh.normals.orient_normals`) and
    outward.

    ``k`` : neighbours examined per point for its Delaunay ring (doubled up to ``k_max``
    where the ring is not certified); ``max_normal_angle``, ``max_elevation`` (degrees):
    Gopi's neighbour filters; ``max_edge_ratio``: neighbours beyond this multiple of the
    distance to the 6th nearest are ignored (wide gaps are not bridged); ``two_votes``:
    also keep triangles two of their vertices propose; ``max_hole_edges``: boundary loops
    of at most this many edges are filled (``None``, the default: any size), unless the
    loop bounds a part with no points: its fill would put a face centroid farther than
    ``max_cap_gap`` spacings from every point (see :data:`MAX_CAP_GAP`; ``None`` turns the
    test off). A fill there would cap missing data with long faces.

    ``consolidate``: neighbours of the plane each point is moved onto before
    triangulating (0: none); default ``None``: :data:`CONSOLIDATE_NEIGHBOURS` when the
    cloud holds several scans (a ``scan`` attribute with two or more values, as
    :func:`~scanmesh.reconstruction.merge.merge_scans` writes), else 0.
    ``min_component_share``: after repair, edge-connected components with fewer faces
    than this share of all faces are dropped (0: keep all).

    Every distinct point ends in a face: the points the rings, the repair or the dropped
    components left out are put back (:func:`~scanmesh.reconstruction.insertion.insert_points`),
    except outliers (farther from the surface than
    :data:`~scanmesh.reconstruction.insertion.OUTLIER_SPACINGS` spacings of their neighbours).
    Components that are pieces broken from the surface across a band
    (:func:`~scanmesh.reconstruction.pieces.broken_pieces`) are dropped and their points put
    back, so the surface keeps one component.

    The result's vertices are the input points, in order (exact duplicates are kept but
    left unreferenced), moved along their normals when consolidated; ``normals`` the
    oriented normals; ``metadata`` counts what each
    stage did (``faces_3_votes``, ``faces_2_votes``, ``rings_recomputed``,
    ``faces_dropped_by_repair``, ``components_dropped`` (their face counts),
    ``pieces_dropped`` (their face counts), ``components_turned`` (closed components
    reversed as inside out, :func:`~scanmesh.reconstruction.outward.turned_outward`; their
    face counts), ``consolidated`` (neighbours, 0: not),
    ``displacement_mean`` and ``displacement_max`` (how far consolidation moved the
    points), ``holes_filled``, ``faces_added_by_holes`` (before the flips), ``open_loops``
    sizes, ``unscanned_loops_open`` (the sizes of those left open as unscanned),
    ``points_inserted``, ``points_left_out`` (by reason: ``outlier``, ``degenerate``,
    ``isolated``), ``flips`` (edges flipped after filling and inserting),
    ``unused_vertices`` (duplicates and points left out included), ``duplicates``,
    ``normals`` source) and ``seconds`` per stage.
    """
    if isinstance(cloud, PointCloud):
        pts, given, viewpoints = cloud.points, cloud.normals, _viewpoints(cloud)
    else:
        pts, given, viewpoints = real_points(cloud, dims=(3,), caller="reconstruct_surface"), None, None
    check_finite(pts, "reconstruct_surface")
    if min(k, k_normals) < 3 or k_max < k:
        raise ValueError(f"reconstruct_surface needs 3 <= k <= k_max and k_normals >= 3, got k={k}, k_max={k_max}, k_normals={k_normals}")
    if consolidate is None:
        consolidate = CONSOLIDATE_NEIGHBOURS if _several_scans(cloud) else 0
    if consolidate != 0 and consolidate < 3:
        raise ValueError(f"reconstruct_surface needs consolidate = 0 or >= 3 neighbours, got {consolidate}")
    if not 0 <= min_component_share < 1:
        raise ValueError(f"min_component_share must be in [0, 1), got {min_component_share}")
    n_all = len(pts)
    first, inverse = first_occurrences(pts)
    if len(first) < _MIN_POINTS:
        raise DegenerateInputError(f"reconstruct_surface needs at least {_MIN_POINTS} distinct points, got {len(first)}")
    upts = np.ascontiguousarray(pts[first])
    n = len(upts)
    # far-out units: every stage commutes exactly with this power-of-two scale
    upts, scale = to_working(upts)
    if viewpoints is not None:
        viewpoints = viewpoints * scale
    seconds = {}

    moved = np.zeros(n)
    if consolidate:
        t0 = time.perf_counter()
        with Progress("consolidation", quiet=quiet):
            before = upts
            upts = consolidated(upts, consolidate)
            moved = np.linalg.norm(upts - before, axis=1)
        seconds["consolidation"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with Progress("neighbours", quiet=quiet):
        tree = PointIndex(upts)
        dist, nbr = tree.query(upts, k=min(max(k, k_normals) + 1, n), workers=-1)
        nbr = np.ascontiguousarray(nbr, dtype=np.int64)
        spacing = dist[:, 1:_SPACING_NEIGHBOURS + 1].mean(axis=1)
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
    faces, dropped_components, label = _without_tiny_components(faces, min_component_share, repair_report.component)
    faces, dropped_pieces, components_left = _without_pieces(upts, faces, spacing, label)
    seconds["repair"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    with Progress("hole filling", quiet=quiet):
        n_kept = len(faces)
        # repair's faces, less whole components: an oriented manifold
        filled, holes_report = fill_holes(upts, faces, max_edges=max_hole_edges, checked=True)
        faces, unscanned = _unscanned_left_open(upts, filled, n_kept, holes_report, spacing, max_cap_gap)
    seconds["holes"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    n_filled = len(faces)
    with Progress("points put back", quiet=quiet):
        faces, insertion = insert_points(upts, np.asarray(faces), nbr, _unused(faces, n), spacing, np.arange(n_kept, n_filled))
        faces, turned = turned_outward(upts, faces, single_closed=components_left == 1 and not holes_report.open.size and not unscanned)
    seconds["insertion"] = time.perf_counter() - t0

    faces = np.asarray(faces)
    out_faces = first[faces].astype(index_dtype(n_all)) if len(faces) else np.empty((0, 3), index_dtype(n_all))
    all_normals = normals[inverse]
    vertices = upts[inverse] / scale if consolidate else pts
    moved /= scale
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
        "components_dropped": dropped_components,
        "pieces_dropped": dropped_pieces,
        "components_turned": turned,
        "consolidated": int(consolidate),
        "displacement_mean": float(moved.mean()),
        "displacement_max": float(moved.max()),
        "holes_filled": len(holes_report.filled) - len(unscanned),
        "faces_added_by_holes": n_filled - n_kept,
        "open_loops": sorted(holes_report.open.tolist() + unscanned, reverse=True),
        "unscanned_loops_open": unscanned,
        "unused_vertices": int(n_all - np.count_nonzero(np.bincount(out_faces.ravel(), minlength=n_all))),
        "points_inserted": insertion.inserted,
        "points_left_out": insertion.left_out,
        "flips": insertion.flips,
        "repair": repair_report.as_dict(),
        "hole_filling": holes_report.as_dict(),
        "seconds": seconds,
    }
    return Mesh(vertices, out_faces, normals=all_normals, metadata=metadata)


def consolidated(points: np.ndarray, k: int) -> np.ndarray:
    """``points (n, 3) float64`` each moved along its PCA normal onto the least-squares
    plane of its ``k`` nearest neighbours (itself included): overlapping sheets of
    slightly misaligned scans become one. A point farther from the plane than half its
    distance to the ``k``-th neighbour stays (a thin part or a sharp crease, not a second
    sheet); none moves more than :data:`CONSOLIDATE_LIMIT` times the median move. A new ``(n, 3) float64`` array."""
    dist, nbr = PointIndex(points).query(points, k=min(k, len(points)), workers=-1)
    nbr = np.ascontiguousarray(nbr, dtype=np.int64)
    normals = pca_normals(points, nbr)
    offset = np.einsum("ij,ij->i", points - points[nbr].mean(axis=1), normals)
    offset[np.abs(offset) > 0.5 * dist[:, -1]] = 0.0
    # no point moves more than a few typical offsets: few, far neighbours (a scan's rim)
    # tilt the plane
    limit = CONSOLIDATE_LIMIT * float(np.median(np.abs(offset)))
    np.clip(offset, -limit, limit, out=offset)
    return points - offset[:, None] * normals


def _unused(faces: np.ndarray, n: int) -> np.ndarray:
    """``(u,) int64`` ascending: the points ``0 .. n-1`` in no face of ``faces``."""
    return np.flatnonzero(np.bincount(np.asarray(faces).reshape(-1), minlength=n) == 0)


def _graph_components(nbr: np.ndarray) -> np.ndarray:
    """Connected-component label ``(n,) int`` of each point in the neighbour graph ``nbr (n, k)``."""
    n = len(nbr)
    rows = np.repeat(np.arange(n), nbr.shape[1])
    graph = coo_matrix((np.ones(rows.size, np.int8), (rows, nbr.reshape(-1))), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _unscanned_left_open(points, faces, n_kept, report, spacing, gap):
    """``faces`` (the first ``n_kept`` the mesh's, the rest the fills :func:`fill_holes`
    described in ``report``) without the fills of parts with no points, and those loops'
    edge counts (largest first). Such a loop has more than 3 edges and a face of its fill
    has its centroid farther than ``gap`` spacings from every point that could hold it up:
    the loops' own vertices and the points in no face (the spacing: the smaller of the
    loop's median ``spacing (n,)`` and the median of all); ``None`` turns the test off.
    The mesh's other vertices do not count: the fill of an open sheet's rim lies on them."""
    sizes = report.filled
    if len(faces) == n_kept or gap is None:
        return faces, []
    mesh_faces, new = faces[:n_kept], faces[n_kept:]
    owner = np.repeat(np.arange(len(sizes)), sizes - 2)  # loop j got sizes[j] - 2 faces, in order
    scale = np.minimum(_segment_medians(spacing[report.filled_vertices], sizes), np.median(spacing))
    support = np.union1d(report.filled_vertices, _unused(mesh_faces, len(points)))
    widest = np.zeros(len(sizes))
    np.maximum.at(widest, owner, cKDTree(points[support]).query(points[new].mean(axis=1))[0] / scale[owner])
    unscanned = (widest > gap) & (sizes > 3)
    kept = np.concatenate([mesh_faces, new[~unscanned[owner]]])
    return kept, sorted(sizes[unscanned].tolist(), reverse=True)


def _segment_medians(values: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """``np.median`` of each consecutive segment of ``values``, segment ``j`` of ``sizes[j] >= 1``
    entries: ``(len(sizes),) float64``."""
    segment = np.repeat(np.arange(len(sizes)), sizes)
    ordered = values[np.lexsort((values, segment))]
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return 0.5 * (ordered[starts + (sizes - 1) // 2] + ordered[starts + sizes // 2])


def _several_scans(cloud) -> bool:
    scan = cloud.attributes.get("scan") if isinstance(cloud, PointCloud) else None
    return scan is not None and len(scan) > 0 and np.min(scan) != np.max(scan)


def _without_tiny_components(faces: np.ndarray, share: float, label: np.ndarray | None = None) -> tuple[np.ndarray, list[int], np.ndarray]:
    """``faces`` without the edge-connected components of fewer than ``share`` of all
    faces, the face counts of those dropped (largest first), and the component label of
    each face kept. ``label (len(faces),)``: each face's component when known
    (:func:`make_manifold`'s ``report.component``)."""
    if label is None:
        label, _ = face_components(faces)
    if not share or not len(faces):
        return faces, [], label
    size = np.bincount(label)
    tiny = size < share * len(faces)
    if not tiny.any():
        return faces, [], label
    kept = ~tiny[label]
    return faces[kept], sorted(size[tiny].tolist(), reverse=True), label[kept]


def _without_pieces(points: np.ndarray, faces: np.ndarray, spacing: np.ndarray, label: np.ndarray) -> tuple[np.ndarray, list[int], int]:
    """``faces`` without the pieces broken from another component (:func:`broken_pieces`;
    their points are put back later), the face counts of those dropped (largest first),
    and the number of components left. ``label (len(faces),)``: each face's component."""
    count = len(sorted_unique(label))
    if not len(faces) or count < 2:
        return faces, [], count
    piece = broken_pieces(faces, np.unique(label, return_inverse=True)[1], points, spacing)
    dropped = np.bincount(label[piece]).compress(np.bincount(label[piece]) > 0)
    return faces[~piece], sorted(dropped.tolist(), reverse=True), count - len(dropped)


def _priority(pts: np.ndarray, faces: np.ndarray, votes: np.ndarray) -> np.ndarray:
    """Repair keeps three-vote faces first, then shorter longest edges first."""
    longest = np.sqrt(longest_edges_squared(pts, faces))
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
    table = np.ascontiguousarray(nbr[:, :k_normals])
    view = None if viewpoints is None else viewpoints[first] - pts
    if given is not None:
        check_finite(given, "reconstruct_surface (normals)")
        length = np.linalg.norm(given, axis=1)
        known = length > 0
        if not known.any():
            given = None  # all zero: as if none were given
    if given is not None:
        normals = given / np.where(known, length, 1.0)[:, None]
        source = "given"
        if not known.all():
            # files write zero normals for points their writer had none for
            normals = _unknown_estimated(pts, normals, known, table, view)
            source = f"given, {int((~known).sum())} of zero length estimated"
        if _sign_conflicts(normals, nbr) <= 0.01 * nbr.size:
            return normals, source
        source += ", re-oriented"
    else:
        normals = pca_normals(pts, table)
        source = "estimated"
    if view is not None:
        # A scanner sees its grazing points' surface edge-on, so turning each normal towards
        # its own scanner guesses their side (7.5% wrong on the demo blob's merged scans,
        # tearing the seams between scans open). The spanning tree carries the signs along
        # the surface; the scanners vote each component's side, weighted by how squarely
        # they see it.
        normals = orient_by_tree(pts, normals, table, outward=False)
        flip = _facing_away(normals, view, _graph_components(table))
        return np.where(flip[:, None], -normals, normals), source + ", towards the scanners"
    return orient_by_tree(pts, normals, table), source + ", oriented by spanning tree"


def _facing_away(normals: np.ndarray, view: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """``(n,) bool``: the points whose component (``labels (n,)``) faces away from its scanners
    on the whole: the cosines between ``normals (n, 3)`` and ``view (n, 3)`` (each point to its
    scanner) sum below zero."""
    cos = np.einsum("ij,ij->i", normals, view) / np.maximum(np.linalg.norm(view, axis=1), np.finfo(float).tiny)
    return np.bincount(labels, cos)[labels] < 0


def _unknown_estimated(pts, normals, known, table, view=None):
    """``normals (n, 3) float64`` with the rows where ``known (n,) bool`` is False replaced by
    PCA normals over ``table (n, k) int64``, signed by the spanning-tree orientation of all
    of them, turned per connected component to agree with the known normals. A component
    with none is turned towards its scanners when ``view (n, 3)`` (each point to its
    scanner) is given, else outward. A new ``(n, 3) float64`` array."""
    out = normals.copy()
    out[~known] = pca_normals(pts, table[~known])
    tree = orient_by_tree(pts, out, table, outward=view is None)
    labels = _graph_components(table)
    c = labels.max() + 1
    agree = np.bincount(labels[known], np.einsum("ij,ij->i", tree[known], out[known]), minlength=c)
    flip = agree[labels] < 0
    if view is not None:
        blind = np.bincount(labels[known], minlength=c)[labels] == 0
        flip[blind] = _facing_away(tree, view, labels)[blind]
    tree[flip] *= -1.0
    out[~known] = tree[~known]
    return out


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
