"""Point normals: estimated by PCA of each point's nearest neighbours, then oriented.

- :func:`estimate_normals` — unit normals ``(n, 3) float64`` without a consistent sign.
- :func:`orient_normals` — consistent signs: towards a viewpoint, or propagated along the
  minimum spanning tree of the k-nearest-neighbour graph (Hoppe et al. 1992) and turned
  outward for closed shapes.

Both work on the *distinct* points: a point stored several times (some public clouds store
every point twice) is one neighbour of the others, not several, and its copies get the
normal of its first occurrence. Duplicates are looked for only when the neighbour query
finds a point at distance zero from another, so a cloud without any costs nothing more.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from scanmesh.distinct import first_occurrences
from scanmesh.errors import DegenerateInputError
from scanmesh.geometry import check_finite, real_points
from scanmesh.interop import coerce_points
from scanmesh.spanning_tree import minimum_spanning_tree
from scanmesh.working_scale import to_working


def estimate_normals(points, *, k: int = 16, tree: cKDTree | None = None, workers: int = -1) -> np.ndarray:
    """Unit normals ``(n, 3) float64`` of ``points (n, 3)``, **unoriented** (each sign arbitrary).

    Each normal is the eigenvector of the smallest eigenvalue of the covariance of the
    point's ``k`` nearest neighbours, the point itself included (``k`` is capped at ``n``),
    or of 4 or 16 times as many where the ``k`` lie on a line (anisotropic sampling, as
    along a line scanner's lines: :func:`neighbourhood_normals`).
    ``tree`` is a :class:`scipy.spatial.cKDTree` already built on ``points``, reused when given;
    ``workers``: threads of its neighbour query (cKDTree's meaning: -1 all cores).
    The neighbours are distinct points: a point stored several times has the normal of its
    first occurrence, from its ``k`` nearest distinct points.
    ``points`` may be a trimesh, Open3D or PyVista object (its points).
    Raises :class:`~scanmesh.errors.DegenerateInputError` for fewer than 3 distinct points.
    """
    pts = real_points(coerce_points(points), dims=(3,), caller="estimate_normals")
    check_finite(pts, "estimate_normals")
    if k < 3:
        raise ValueError(f"estimate_normals needs k >= 3 neighbours, got k={k}")
    n = len(pts)
    if n < 3:
        raise DegenerateInputError(f"estimate_normals needs at least 3 points, got {n}")
    # far-out units: the covariances (and a tree's distances) commute exactly with this scale
    work, _ = to_working(pts)
    if tree is None:
        tree = cKDTree(work)
    elif tree.n != n:
        raise ValueError(f"tree holds {tree.n} points but points has {n}")
    else:
        work = pts  # the points the given tree holds
    dist, nbr = tree.query(work, k=min(k, n), workers=workers)
    if not dist[:, 1].all():  # a point coincides with another: neighbours among the distinct points
        first, slot = first_occurrences(work)
        if len(first) < n:
            distinct = work[first]
            if len(distinct) < 3:
                raise DegenerateInputError(f"estimate_normals needs at least 3 distinct points, got {len(distinct)} ({n} in all)")
            return neighbourhood_normals(distinct, cKDTree(distinct), np.arange(len(distinct)), k, workers=workers)[slot]
    return neighbourhood_normals(work, tree, np.arange(n), k, workers=workers, nbr=nbr)


def orient_normals(points, normals, *, k: int = 16, viewpoint=None, outward: bool = True) -> np.ndarray:
    """``normals (n, 3)`` of ``points (n, 3)`` with consistent signs, as a new ``(n, 3) float64`` array.

    With ``viewpoint (3,)`` each normal is turned towards it (``n . (viewpoint - p) >= 0``).
    Otherwise the signs are propagated along the minimum spanning tree of the
    ``k``-nearest-neighbour graph weighted by ``1 - |n_i . n_j|`` (Hoppe et al. 1992), so
    that neighbours on a smooth sheet agree; each connected component of that graph on
    its own. Across a part only a few spacings thick that rule carries one sign to both
    sides (an ellipsoid of axes 1, 1, 0.1 in 3,000 points: 1,451 wrong). Measured and not
    taken (2026-12-15): deciding the sign by the circle through both points (``n_i``
    reflected in the edge's mirror plane) and weighting edges off the tangent planes more
    cut the wrongly oriented dragon_res4 vertices from 544 to 171 (the ellipsoid's to 23),
    but left 1.5x as many wrong on a sphere with noise of 0.8 spacings and 1.75-2.5x as many
    on the Kinect frames; the weighting alone: 117, and 1.1-2.6x as many. Scans are noisy.
    With ``outward`` each component is then flipped as a whole when
    ``sum_i n_i . (p_i - c)`` is negative (``c`` its centroid): for a closed, evenly
    sampled surface that sum estimates three times the enclosed volume (divergence
    theorem), so it is positive exactly when the normals point outward.
    Without a viewpoint the tree joins distinct points (each point stored several times
    counted once, with the normal of its first occurrence); each copy is then signed like
    its first occurrence. ``points`` (not ``normals``) may be a trimesh, Open3D or PyVista
    object (its points).
    """
    pts = real_points(coerce_points(points), dims=(3,), caller="orient_normals")
    check_finite(pts, "orient_normals")
    nrm = real_points(normals, dims=(3,), caller="orient_normals")
    if len(nrm) != len(pts):
        raise ValueError(f"orient_normals got {len(pts)} points but {len(nrm)} normals")
    check_finite(nrm, "orient_normals (normals)")
    if viewpoint is not None:
        vp = np.asarray(viewpoint, dtype=np.float64)
        if vp.shape != (3,) or not np.isfinite(vp).all():
            raise ValueError(f"viewpoint must be 3 finite coordinates, got {vp.tolist()}")
        flip = np.einsum("ij,ij->i", nrm, vp - pts) < 0
        return np.where(flip[:, None], -nrm, nrm)
    n = len(pts)
    if n == 0:
        return nrm.copy()
    if k < 2:
        raise ValueError(f"orient_normals needs k >= 2 neighbours, got k={k}")
    work, _ = to_working(pts)  # far-out units: squared distances stay in range
    dist, nbr = cKDTree(work).query(work, k=min(k, n), workers=-1)
    if n > 1 and not dist[:, 1].all():  # a point coincides with another: orient the distinct points
        first, slot = first_occurrences(work)
        if len(first) < n:
            distinct = work[first]
            _, nbr = cKDTree(distinct).query(distinct, k=min(k, len(distinct)), workers=-1)
            nbr = np.ascontiguousarray(np.reshape(nbr, (len(distinct), -1)), dtype=np.int64)
            signed = orient_by_tree(distinct, nrm[first], nbr, outward=outward)[slot]
            return np.where((np.einsum("ij,ij->i", nrm, signed) < 0)[:, None], -nrm, nrm)
    return orient_by_tree(work, nrm, np.ascontiguousarray(nbr, dtype=np.int64), outward=outward)


def orient_by_tree(points: np.ndarray, normals: np.ndarray, nbr: np.ndarray, *, outward: bool = True) -> np.ndarray:
    """:func:`orient_normals` without a viewpoint, given the neighbour table ``nbr (n, k) int64``
    (row ``i``: indices of the points nearest ``points[i]``, as from ``cKDTree.query``)."""
    n = len(points)
    edges, weights = _hoppe_graph(normals, nbr)
    forest = minimum_spanning_tree(n, edges, weights, method="prim")
    # Prim lists the edges in growth order: each joins one reached vertex to a new one.
    out = normals.copy()
    _propagate_signs(out, forest.edges, forest.labels)
    if outward:
        c = forest.n_components
        count = np.bincount(forest.labels, minlength=c).astype(np.float64)
        centroid = np.stack([np.bincount(forest.labels, points[:, d], c) for d in range(3)], axis=1) / count[:, None]
        flux = np.bincount(forest.labels, np.einsum("ij,ij->i", out, points - centroid[forest.labels]), c)
        out[flux[forest.labels] < 0] *= -1.0
    return out


@njit(cache=True)
def _hoppe_graph(normals, nbr):
    """The directed kNN edges ``(m, 2) int64`` without self loops, weights ``1 - |n_i . n_j|``."""
    n, k = nbr.shape
    edges = np.empty((n * k, 2), np.int64)
    weights = np.empty(n * k)
    m = 0
    for i in range(n):
        for t in range(k):
            j = nbr[i, t]
            if j == i:
                continue
            edges[m, 0] = i
            edges[m, 1] = j
            weights[m] = 1.0 - abs(normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1] + normals[i, 2] * normals[j, 2])
            m += 1
    return edges[:m], weights[:m]


@njit(cache=True)
def _propagate_signs(normals, edges, labels):
    n = normals.shape[0]
    reached = np.zeros(n, np.bool_)
    seen_label = np.zeros(n, np.bool_)
    for i in range(n):  # each component's root is its first vertex, where Prim started
        if not seen_label[labels[i]]:
            seen_label[labels[i]] = True
            reached[i] = True
    for e in range(edges.shape[0]):
        a = edges[e, 0]
        b = edges[e, 1]
        if reached[b]:
            a, b = b, a
        reached[b] = True
        if normals[a, 0] * normals[b, 0] + normals[a, 1] * normals[b, 1] + normals[a, 2] * normals[b, 2] < 0.0:
            normals[b, 0] = -normals[b, 0]
            normals[b, 1] = -normals[b, 1]
            normals[b, 2] = -normals[b, 2]


LINE_SPREAD = 0.05
"""A neighbourhood whose covariance's middle eigenvalue is below this share of its largest
lies on a line: its spread across (a standard deviation) is under 22% of its spread along."""

WIDER = (4, 16)
"""Factors by which :func:`neighbourhood_normals` widens a neighbourhood that lies on a line."""


def pca_normals(points: np.ndarray, nbr: np.ndarray, *, spread: bool = False):
    """Unit normals ``(len(nbr), 3)``, unoriented, given the neighbour table ``nbr (r, k) int64``
    into ``points (n, 3)``: row ``i`` lists the points whose covariance gives normal ``i`` (for
    :func:`estimate_normals`, point ``i`` itself and its ``k - 1`` nearest; any subset of rows
    gives the normals of those points only). With ``spread``, also ``(r,)``: each
    covariance's middle eigenvalue over its largest (near 0: the points lie on a line, and
    the normal is any direction across it)."""
    out = np.empty((len(nbr), 3))
    ratio = np.empty(len(nbr))
    _pca_kernel(points, nbr, out, ratio)
    return (out, ratio) if spread else out


def neighbourhood_normals(points: np.ndarray, tree: cKDTree, rows: np.ndarray, k: int, *, workers: int = -1, nbr=None) -> np.ndarray:
    """Unit normals ``(len(rows), 3)``, unoriented, of ``points[rows]`` from their ``k`` nearest
    points (``tree``: a cKDTree on ``points``), each neighbourhood widened to
    :data:`WIDER` times ``k`` points in turn while its points lie on a line
    (:data:`LINE_SPREAD`): a line scanner's or a spinning LiDAR's points lie many times
    closer along its lines than across them, and ``k`` nearest on one line leave the
    normal undetermined. ``nbr``: the ``k`` nearest of ``rows``, when already queried."""
    k = min(k, len(points))
    if nbr is None:
        _, nbr = tree.query(points[rows], k=k, workers=workers)
    normals, ratio = pca_normals(points, np.ascontiguousarray(nbr.reshape(len(rows), k), dtype=np.int64), spread=True)
    for factor in WIDER:
        line = np.flatnonzero(ratio < LINE_SPREAD)
        wide = min(factor * k, len(points))
        if not len(line) or wide <= k:
            break
        _, nbr = tree.query(points[rows[line]], k=wide, workers=workers)
        normals[line], ratio[line] = pca_normals(points, np.ascontiguousarray(nbr.reshape(len(line), wide), dtype=np.int64), spread=True)
    return normals


@njit(cache=True, nogil=True)  # register_global runs it beside another thread
def _pca_kernel(points, nbr, out, ratio):
    # A per-point 3x3 Jacobi solve in numba: about 2x faster than LAPACK's batched eigh
    # on (n, 3, 3) (bunny, 36k points, k=16: 20 ms against 43 ms, measured) and as accurate.
    n, k = nbr.shape
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for i in range(n):
        cx = cy = cz = 0.0
        for j in range(k):
            q = nbr[i, j]
            cx += points[q, 0]
            cy += points[q, 1]
            cz += points[q, 2]
        cx /= k
        cy /= k
        cz /= k
        xx = xy = xz = yy = yz = zz = 0.0
        for j in range(k):
            q = nbr[i, j]
            dx = points[q, 0] - cx
            dy = points[q, 1] - cy
            dz = points[q, 2] - cz
            xx += dx * dx
            xy += dx * dy
            xz += dx * dz
            yy += dy * dy
            yz += dy * dz
            zz += dz * dz
        a[0, 0] = xx
        a[0, 1] = a[1, 0] = xy
        a[0, 2] = a[2, 0] = xz
        a[1, 1] = yy
        a[1, 2] = a[2, 1] = yz
        a[2, 2] = zz
        _jacobi3(a, v)
        m = 0
        if a[1, 1] < a[m, m]:
            m = 1
        if a[2, 2] < a[m, m]:
            m = 2
        top = max(a[0, 0], max(a[1, 1], a[2, 2]))
        ratio[i] = (a[0, 0] + a[1, 1] + a[2, 2] - top - a[m, m]) / top if top > 0.0 else 0.0
        norm = np.sqrt(v[0, m] ** 2 + v[1, m] ** 2 + v[2, m] ** 2)
        out[i, 0] = v[0, m] / norm
        out[i, 1] = v[1, m] / norm
        out[i, 2] = v[2, m] / norm


@njit(cache=True, nogil=True)
def _jacobi3(a, v):
    """Diagonalize the symmetric 3x3 ``a`` in place by cyclic Jacobi rotations; ``v`` gets the
    eigenvectors as columns (eigenvalue ``a[m, m]`` for column ``m``)."""
    for r in range(3):
        for c in range(3):
            v[r, c] = 1.0 if r == c else 0.0
    for _ in range(50):
        off = a[0, 1] ** 2 + a[0, 2] ** 2 + a[1, 2] ** 2
        scale = a[0, 0] ** 2 + a[1, 1] ** 2 + a[2, 2] ** 2
        if off <= 1e-30 * scale:
            return
        _rotate(a, v, 0, 1)
        _rotate(a, v, 0, 2)
        _rotate(a, v, 1, 2)


@njit(cache=True, nogil=True, inline="always")
def _rotate(a, v, p, q):
    """One Jacobi rotation zeroing ``a[p, q]`` (``a' = J^T a J``, ``v' = v J``)."""
    apq = a[p, q]
    if apq == 0.0:
        return
    theta = (a[q, q] - a[p, p]) / (2.0 * apq)
    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
    if theta < 0.0:
        t = -t
    c = 1.0 / np.sqrt(t * t + 1.0)
    s = t * c
    for r in range(3):
        arp = a[r, p]
        arq = a[r, q]
        a[r, p] = c * arp - s * arq
        a[r, q] = s * arp + c * arq
    for r in range(3):
        apr = a[p, r]
        aqr = a[q, r]
        a[p, r] = c * apr - s * aqr
        a[q, r] = s * apr + c * aqr
    for r in range(3):
        vrp = v[r, p]
        vrq = v[r, q]
        v[r, p] = c * vrp - s * vrq
        v[r, q] = s * vrp + c * vrq
