"""Euclidean minimum spanning tree (EMST) of 2-D and 3-D points, and minimum spanning
forests of any weighted graph.

The paper builds its tree with Kruskal over union-find (``fun_con``) on the edges lighter
than a pivot edge and, when that leaves several components, Prim (``fun_con1``) on the
graph of components. Here Kruskal sorts all candidate edges at once (a pivot that
sorts only the light edges first was measured slower: sorting is not the bottleneck), and
the components left by the candidate graph are joined as described below:

- 2-D: the candidate edges are the Delaunay edges, which contain an EMST, so the result
  is an exact EMST (``exact=True``) up to the rounding of the float64 edge lengths
  that order the edges.
- 3-D: the candidates are the symmetrized k-nearest-neighbour graph (scipy cKDTree).
  When it is disconnected, its components are joined by the minimum spanning tree of
  the graph of components, where two components are linked by their closest pair of
  points (Boruvka rounds, see :func:`_join_components`). The result is always one
  tree, but not always the exact EMST (``exact=False``).

Duplicate points are kept: every input point is a vertex of the tree, and each
duplicate hangs off the first occurrence of its coordinates (lowest input index) by a
zero-length edge, so ``n`` points give ``n - 1`` edges. ``EMST.n_unique`` counts the
distinct points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from scanmesh import graph_kernels as gk
from scanmesh.distinct import first_occurrences
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.geometry import check_finite, index_dtype, real_points
from scanmesh.interop import coerce_points

METHODS = ("kruskal", "prim")
_SPACING_REDUCE = ("mean", "max", "min")


@dataclass(frozen=True)
class SpanningForest:
    """Minimum spanning forest of a weighted graph on vertices ``0 .. n-1``.

    Attributes
    ----------
    index : (n - n_components,) int64, the rows of the input edge list in the forest, in
        the order the method took them (ascending weight for Kruskal, growth order for Prim).
    edges : (n - n_components, 2) int64, those edges with the smaller vertex first.
    weights : (n - n_components,) float64, their weights.
    labels : (n,) int64, component of every vertex, ``0 .. n_components-1``, numbered by
        each component's smallest vertex.
    n_components : number of connected components (isolated vertices count).
    """

    index: np.ndarray
    edges: np.ndarray
    weights: np.ndarray
    labels: np.ndarray
    n_components: int


@dataclass(frozen=True)
class EMST:
    """A Euclidean minimum spanning tree over all input points.

    Attributes
    ----------
    edges : (n - 1, 2) int64 indices into the input points, ``edges[:, 0] < edges[:, 1]``;
        duplicate points' zero-length edges first, then the tree edges in the order the
        method took them.
    lengths : (n - 1,) float64 Euclidean edge lengths, in the points' units.
    total : sum of ``lengths``.
    exact : True when the tree is an exact EMST (2-D: it is built on the Delaunay
        edges); False for the k-nearest-neighbour tree in 3-D.
    method : ``"kruskal"`` or ``"prim"``.
    n_unique : number of distinct points.
    n_candidate_edges : edges of the candidate graph on the distinct points.
    n_components_candidate : its connected components before they were joined.
    n_join_edges : edges added to join those components (``n_components_candidate - 1``).
    """

    edges: np.ndarray
    lengths: np.ndarray
    total: float
    exact: bool
    method: str
    n_unique: int
    n_candidate_edges: int
    n_components_candidate: int
    n_join_edges: int


def emst(points, *, method: str = "kruskal", k: int = 16) -> EMST:
    """Euclidean minimum spanning tree of ``points``.

    Parameters
    ----------
    points : (n, 2) or (n, 3) array of finite reals (converted once to float64; the
        input is not modified), or a trimesh, Open3D or PyVista object (its points).
    method : ``"kruskal"`` (all candidate edges sorted, union-find with path halving and
        union by rank) or ``"prim"`` (indexed binary heap). Both give a tree of the same
        total length; Kruskal is the faster.
    k : 3-D only: neighbours per point in the candidate graph (ignored in 2-D).

    Returns
    -------
    EMST spanning all ``n`` input points (``n - 1`` edges; none for ``n <= 1``).
    """
    _check_method(method)
    pts = _as_points(points)
    if pts.shape[1] == 3 and (not isinstance(k, (int, np.integer)) or k < 1):
        raise ValueError(f"k must be a positive integer, got {k!r}")
    n = pts.shape[0]
    unique_index, dup_edges = _dedupe(pts)
    upts = pts if unique_index.shape[0] == n else pts[unique_index]
    n_u = upts.shape[0]
    if pts.shape[1] == 2:
        cand = _candidate_edges_2d(upts)
    else:
        cand = _knn_edges(upts, int(k))
    forest = minimum_spanning_tree(n_u, cand, _edge_lengths(upts, cand), method=method)
    join = _join_components(upts, forest.labels, forest.n_components)
    tree = np.concatenate([forest.edges, join])
    lengths = np.concatenate([np.zeros(dup_edges.shape[0]), forest.weights, _edge_lengths(upts, join)])
    edges = np.concatenate([dup_edges, unique_index[tree]])
    return EMST(
        edges=edges,
        lengths=lengths,
        total=float(lengths.sum()),
        exact=pts.shape[1] == 2 and forest.n_components <= 1,
        method=method,
        n_unique=n_u,
        n_candidate_edges=int(cand.shape[0]),
        n_components_candidate=forest.n_components,
        n_join_edges=int(join.shape[0]),
    )


def minimum_spanning_tree(n: int, edges, weights, *, method: str = "kruskal") -> SpanningForest:
    """Minimum spanning forest of the graph on vertices ``0 .. n-1``.

    Parameters
    ----------
    n : number of vertices.
    edges : (m, 2) integer vertex pairs in ``[0, n)``; parallel edges and self loops allowed.
    weights : (m,) finite real edge weights (any sign).
    method : ``"kruskal"`` or ``"prim"``; both give a forest of the same total weight,
        and the same forest when the weights are distinct.
    """
    _check_method(method)
    u, v, w = _as_graph(n, edges, weights)
    if method == "kruskal":
        index, labels, c = _kruskal(n, u, v, w)
    else:
        indptr, nbr, eid = gk.csr_from_edges(n, u, v)
        index, labels, c = gk.prim_forest(n, indptr, nbr, eid, w)
    a, b = u[index].astype(np.int64), v[index].astype(np.int64)
    tree = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    return SpanningForest(index=index, edges=tree, weights=w[index], labels=labels, n_components=int(c))


def local_spacing(n: int, mst_edges, lengths, *, reduce: str = "mean") -> np.ndarray:
    """Per-point statistic of the lengths of the tree edges at each point.

    Parameters
    ----------
    n : number of points.
    mst_edges : (m, 2) integer point pairs (e.g. ``EMST.edges``).
    lengths : (m,) float64 edge lengths (e.g. ``EMST.lengths``).
    reduce : ``"mean"``, ``"max"`` or ``"min"`` over the edges at each point.

    Returns
    -------
    (n,) float64, ``nan`` at points without an edge. A duplicate point's zero-length
    edge counts like any other (its spacing is 0 with ``"min"``).
    """
    if reduce not in _SPACING_REDUCE:
        raise ValueError(f"reduce must be one of {', '.join(_SPACING_REDUCE)}, got {reduce!r}")
    u, v, w = _as_graph(n, mst_edges, lengths)
    ends = np.concatenate([u, v])
    w2 = np.concatenate([w, w])
    count = np.bincount(ends, minlength=n)
    if reduce == "mean":
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.bincount(ends, weights=w2, minlength=n) / count
    out = np.full(n, np.inf if reduce == "min" else -np.inf)
    (np.minimum if reduce == "min" else np.maximum).at(out, ends, w2)
    out[count == 0] = np.nan
    return out


def mst_adjacency(n: int, edges) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric CSR adjacency of an edge list (e.g. ``EMST.edges``) on ``n`` vertices.

    Returns ``(indptr (n+1,) int64, indices (2m,) int64)``: the neighbours of vertex ``i``
    are ``indices[indptr[i]:indptr[i+1]]``, in the order of the edge rows.
    """
    u, v, _ = _as_graph(n, edges, np.zeros(np.shape(edges)[0]))
    indptr, indices, _ = gk.csr_from_edges(n, u, v)
    return indptr, indices.astype(np.int64)


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")


def _as_points(points) -> np.ndarray:
    pts = real_points(coerce_points(points), dims=(2, 3), caller="emst")
    check_finite(pts, "emst")
    return pts


def _as_graph(n: int, edges, weights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked flat copies ``u, v`` (int32, or int64 for ``n >= 2**31``) and ``w`` (float64) of an edge list."""
    if not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    e = np.asarray(edges)
    if e.size == 0:
        e = e.reshape(0, 2)
    if e.ndim != 2 or e.shape[1] != 2 or not (np.issubdtype(e.dtype, np.integer) or e.size == 0):
        raise ValueError(f"edges must be an (m, 2) integer array, got shape {e.shape} and dtype {e.dtype}")
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (e.shape[0],):
        raise ValueError(f"weights must have shape ({e.shape[0]},), got {w.shape}")
    if e.size and (e.min() < 0 or e.max() >= n):
        raise ValueError(f"edge vertices must lie in [0, {n}), got [{e.min()}, {e.max()}]")
    if not np.isfinite(w).all():
        raise InvalidDataError(f"edge weight {int(np.flatnonzero(~np.isfinite(w))[0])} is NaN or infinite")
    e = e.astype(index_dtype(n))
    return np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1]), np.ascontiguousarray(w)


def _kruskal(n: int, u: np.ndarray, v: np.ndarray, w: np.ndarray):
    """Kruskal: all edges sorted once, then the union-find scan."""
    order = _weight_order(w)
    parent = np.arange(n, dtype=u.dtype)
    chosen = np.empty(max(n - 1, 0), np.int64)
    k = gk.kruskal_scan(u[order], v[order], parent, np.zeros(n, np.int8), chosen, chosen.shape[0])
    labels, c = gk.root_labels(parent)
    return order[chosen[:k]], labels, c


def _weight_order(w: np.ndarray) -> np.ndarray:
    """Edge indices (int64) in ascending order of ``w`` (equal weights in any order).

    numpy sorts plain 64-bit keys several times faster than it argsorts, so each key is
    the weight's order-preserving bit pattern with its low bits replaced by the edge
    index; runs whose weights share the kept high bits are then put right by
    :func:`~scanmesh.graph_kernels.sort_prefix_runs`.
    """
    m = w.shape[0]
    shift = max(int(m - 1).bit_length(), 1)
    bits = w.view(np.uint64)
    key = np.where(np.signbit(w), ~bits, bits | np.uint64(1 << 63))
    packed = ((key >> np.uint64(shift)) << np.uint64(shift)) | np.arange(m, dtype=np.uint64)
    packed.sort()
    return gk.sort_prefix_runs(packed, shift, w)


def _dedupe(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct points and how the duplicates attach.

    Returns ``(unique_index, dup_edges)``: the input index of the first occurrence of
    every distinct point, ascending, and ``(d, 2)`` int64 pairs (first occurrence,
    duplicate). ``-0.0`` equals ``0.0``.
    """
    first, slot = first_occurrences(pts)
    rep = first[slot]
    dup = np.flatnonzero(rep != np.arange(pts.shape[0]))
    return first, np.stack([rep[dup], dup], axis=1)


def _edge_lengths(pts: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(m,) float64 lengths of ``edges (m, 2)``; hypot, so tiny or huge coordinate
    differences neither underflow to 0 nor overflow."""
    a, b = edges[:, 0], edges[:, 1]
    out = np.abs(pts[a, 0] - pts[b, 0])
    for axis in range(1, pts.shape[1]):
        out = np.hypot(out, pts[a, axis] - pts[b, axis])
    return out


def _chain_edges(pts: np.ndarray) -> np.ndarray:
    """Edges between consecutive points in lexicographic order: the EMST of collinear points."""
    order = np.lexsort(pts.T[::-1])
    a, b = order[:-1], order[1:]
    return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)


def _delaunay_edges(pts: np.ndarray) -> np.ndarray:
    """Edges ``(m, 2)`` (integers) of the Delaunay triangulation of distinct 2-D points,
    by the project's engine.

    Raises DegenerateInputError when the points are all collinear.
    """
    from scanmesh.delaunay2d import delaunay

    return np.asarray(delaunay(pts).edges)


def _candidate_edges_2d(pts: np.ndarray) -> np.ndarray:
    """Delaunay edges of distinct 2-D points; the sorted chain when they are collinear."""
    if pts.shape[0] <= 2:
        return _chain_edges(pts)
    try:
        return _delaunay_edges(pts)
    except DegenerateInputError:  # the engine's verdict (exact): all points on one line
        return _chain_edges(pts)


def _knn_edges(pts: np.ndarray, k: int) -> np.ndarray:
    """Symmetrized k-nearest-neighbour graph of distinct points: (m, 2) int64, i < j, unique."""
    n = pts.shape[0]
    kk = min(k + 1, n)
    if kk < 2:
        return np.empty((0, 2), np.int64)
    _, nbr = cKDTree(pts).query(pts, k=kk)
    i = np.repeat(np.arange(n, dtype=np.int64), kk)
    j = nbr.reshape(-1).astype(np.int64)
    keep = i != j
    i, j = i[keep], j[keep]
    key = np.sort(np.minimum(i, j) * n + np.maximum(i, j))
    key = key[np.concatenate([[True], key[1:] != key[:-1]])]  # np.unique is ~50x slower here
    return np.stack([key // n, key % n], axis=1)


def _join_components(pts: np.ndarray, labels: np.ndarray, c: int) -> np.ndarray:
    """Edges that join ``c`` components (``labels (n,)``, ``0 .. c-1``) into one tree.

    The paper's step: the minimum spanning tree of the graph of components, where two
    components are linked by their closest pair of points. Boruvka rounds give it without
    computing all ``c^2`` closest pairs: in each round every component takes its shortest
    link to another one, found exactly by nearest-neighbour queries (see
    :func:`_nearest_outside`), and each round at least halves the number of components.
    A round first queries a few probes per component (its extreme points along the
    axes); their distances bound the component's link, and the queries of all its other
    points are cut off at that bound, so points far from any other component cost little.
    Returns ``(c - 1, 2)`` int64 point pairs, smaller index first.
    """
    joins = []
    labels = labels.copy()
    n = pts.shape[0]
    while c > 1:
        halves = []
        for bit in range(int(c - 1).bit_length()):
            ones = ((labels >> bit) & 1).astype(bool)
            halves.append([(idx, cKDTree(pts[idx])) for idx in (np.flatnonzero(~ones), np.flatnonzero(ones))])
        dist = np.full(n, np.inf)
        target = np.full(n, -1, np.int64)
        probes = np.unique(gk.extreme_points(pts, labels, c))
        _nearest_outside(pts, labels, halves, probes, None, dist, target)
        bound = np.full(c, np.inf)
        np.minimum.at(bound, labels[probes], dist[probes])
        _nearest_outside(pts, labels, halves, np.arange(n), bound, dist, target)
        src = gk.lightest_per_label(labels, c, dist, target)
        src = src[src >= 0]
        src = src[np.argsort(dist[src], kind="stable")]
        dst = target[src]
        parent = np.arange(c, dtype=np.int64)
        taken = np.empty(c - 1, np.int64)
        n_taken = gk.kruskal_scan(labels[src], labels[dst], parent, np.zeros(c, np.int8), taken, c - 1)
        a, b = src[taken[:n_taken]], dst[taken[:n_taken]]
        joins.append(np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1))
        relabel, c = gk.root_labels(parent)
        labels = relabel[labels]
    return np.concatenate(joins) if joins else np.empty((0, 2), np.int64)


def _nearest_outside(pts, labels, halves, query, bound, dist, target) -> None:
    """Lower ``dist[q]`` / set ``target[q]`` to the nearest point of another component,
    for the points ``query``.

    ``halves[bit]`` holds ``(indices, KD-tree)`` of the points whose label has that bit
    0, then 1. A point queries the half opposite to its own for every bit; two different
    labels differ in some bit, so it meets its nearest point of another component. With
    ``bound`` (per component), only points nearer than the bound of the query's
    component are looked for; queries are grouped by their bound rounded up to 1/16 of
    an octave, since cKDTree takes one bound per call.
    """
    for bit, sides in enumerate(halves):
        own = (labels[query] >> bit) & 1
        for side in (0, 1):
            q = query[own == side]
            idx, tree = sides[1 - side]
            if bound is None:
                groups = [(q, np.inf)]
            else:
                mant, expo = np.frexp(bound[labels[q]])  # bounds are finite: every component has probes
                step = expo * 16 + np.floor(mant * 16).astype(np.int64)  # mant in [0.5, 1): 8 .. 15
                groups = [(q[step == s], np.ldexp(((s % 16) + 1) / 16, s // 16)) for s in np.unique(step)]
            for qq, limit in groups:
                d, j = tree.query(pts[qq], k=1, distance_upper_bound=limit)
                closer = d < dist[qq]
                dist[qq[closer]] = d[closer]
                target[qq[closer]] = idx[j[closer]]
