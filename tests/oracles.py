"""Slow, trusted references for geometry tests: exact rational predicates, a brute-force hull,
and a full check of a 2-D Delaunay triangulation.

Every float64 is a dyadic rational, so :class:`fractions.Fraction` evaluates the
determinants exactly. :func:`check_delaunay` uses these Fractions on small inputs and the
(separately Fraction-tested) adaptive predicates of :mod:`scanmesh.predicates` on large ones.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np


def _sign(v) -> int:
    return (v > 0) - (v < 0)


def _fr(p):
    return [Fraction(float(x)) for x in p]


def orient2d_exact(a, b, c) -> int:
    """Sign of ``det[b - a, c - a]`` in exact rationals: +1 CCW, -1 CW, 0 collinear."""
    (ax, ay), (bx, by), (cx, cy) = _fr(a), _fr(b), _fr(c)
    return _sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))


def incircle_exact(a, b, c, d) -> int:
    """Sign of the in-circle determinant in exact rationals: +1 iff d inside circle of CCW a, b, c."""
    (ax, ay), (bx, by), (cx, cy), (dx, dy) = _fr(a), _fr(b), _fr(c), _fr(d)
    rows = [(px - dx, py - dy) for px, py in ((ax, ay), (bx, by), (cx, cy))]
    (a1, a2), (b1, b2), (c1, c2) = rows
    al, bl, cl = a1 * a1 + a2 * a2, b1 * b1 + b2 * b2, c1 * c1 + c2 * c2
    det = al * (b1 * c2 - c1 * b2) + bl * (c1 * a2 - a1 * c2) + cl * (a1 * b2 - b1 * a2)
    return _sign(det)


def orient3d_exact(a, b, c, d) -> int:
    """Sign of ``det[a - d, b - d, c - d]`` in exact rationals (+1: d below the plane of CCW a, b, c)."""
    a, b, c, d = _fr(a), _fr(b), _fr(c), _fr(d)
    m = [[p[k] - d[k] for k in range(3)] for p in (a, b, c)]
    det = (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )
    return _sign(det)


def convex_hull_exact(points: np.ndarray) -> list[int]:
    """Indices of the boundary points of the convex hull, CCW, collinear boundary points included.

    ``points`` (n, 2) must hold distinct points, not all collinear. Monotone chain in
    exact arithmetic, keeping points that lie on a hull edge. Starts at the
    lexicographically smallest point.
    """
    order = sorted(range(len(points)), key=lambda i: (float(points[i, 0]), float(points[i, 1])))

    def chain(seq):
        out: list[int] = []
        for i in seq:
            while len(out) >= 2 and orient2d_exact(points[out[-2]], points[out[-1]], points[i]) < 0:
                out.pop()
            out.append(i)
        return out

    lower = chain(order)
    upper = chain(order[::-1])
    hull = lower[:-1] + upper[:-1]
    # a collinear run on an edge between the lower and upper chain ends is kept by both chains
    seen: set[int] = set()
    return [i for i in hull if not (i in seen or seen.add(i))]


def _orient_signs(points, i, j, k, exact: bool) -> np.ndarray:
    if exact:
        return np.array([orient2d_exact(points[a], points[b], points[c]) for a, b, c in zip(i, j, k)], dtype=int)
    from scanmesh.predicates import orient2d

    return np.sign(orient2d(points[i], points[j], points[k])).astype(int)


def _incircle_signs(points, i, j, k, l, exact: bool) -> np.ndarray:
    if exact:
        return np.array(
            [incircle_exact(points[a], points[b], points[c], points[d]) for a, b, c, d in zip(i, j, k, l)], dtype=int
        )
    from scanmesh.predicates import incircle

    return np.sign(incircle(points[i], points[j], points[k], points[l])).astype(int)


def check_delaunay(tri, points: np.ndarray, *, exact: bool | None = None) -> None:
    """Assert that ``tri`` (a :class:`scanmesh.delaunay2d.Triangulation`) is a Delaunay triangulation of ``points``.

    Checks: indices in range; every triangle strictly CCW; each directed edge used once;
    ``neighbors`` symmetric and consistent with shared edges (-1 exactly on boundary
    edges); the boundary edges form one loop equal to ``tri.hull`` and to the exact
    convex hull (small inputs); every unique point used and duplicates mapped to an equal
    representative; triangle count ``2n - 2 - k``; every interior edge locally Delaunay
    (the opposite vertex not strictly inside the circumcircle). ``exact=None`` picks
    Fractions for up to 3000 points, the adaptive predicates above that.
    """
    pts = np.asarray(points, dtype=np.float64)
    if exact is None:
        exact = len(pts) <= 3000
    T = np.asarray(tri.triangles)
    N = np.asarray(tri.neighbors)
    dup = np.asarray(tri.duplicates)
    m = len(T)
    assert T.shape == (m, 3) and N.shape == (m, 3)
    assert dup.shape == (len(pts),)
    assert (T >= 0).all() and (len(pts) > T).all()

    # duplicates: representative is a unique point with identical coordinates
    assert (pts[dup] == pts).all()
    assert (dup[dup] == dup).all()
    unique = np.flatnonzero(dup == np.arange(len(pts)))
    n = len(unique)
    assert set(np.unique(T).tolist()) == set(unique.tolist()), "every unique point used, no duplicate used"

    assert (_orient_signs(pts, T[:, 0], T[:, 1], T[:, 2], exact) > 0).all(), "triangle not strictly CCW"

    # directed edges (T[:, j], T[:, j+1]) and the vertex opposite each
    a = T.ravel()
    b = T[:, [1, 2, 0]].ravel()
    key = a.astype(np.int64) * len(pts) + b
    assert len(np.unique(key)) == len(key), "a directed edge is used twice"
    order = np.argsort(key)
    rev = b.astype(np.int64) * len(pts) + a
    pos = np.clip(np.searchsorted(key, rev, sorter=order), 0, len(key) - 1)
    twin = np.where(key[order[pos]] == rev, order[pos], -1)
    # the neighbour opposite vertex j lies across directed edge 3t + (j + 1) % 3
    across = twin.reshape(m, 3)[:, [1, 2, 0]]
    assert (np.where(across >= 0, across // 3, -1) == N).all(), "neighbors do not match the shared edges"

    # boundary loop: directed edges with no twin, followed head to tail, CCW with interior on the left
    lone = np.flatnonzero(twin < 0)
    succ = dict(zip(a[lone].tolist(), b[lone].tolist()))
    assert len(succ) == len(lone), "boundary passes a vertex twice"
    hull = [int(h) for h in tri.hull]
    k = len(hull)
    assert k == len(lone)
    assert all(succ[hull[i]] == hull[(i + 1) % k] for i in range(k)), "hull is not the boundary loop, CCW"
    if n <= 400:
        ref = convex_hull_exact(pts[unique])
        ref = [int(unique[i]) for i in ref]
        s = hull.index(ref[0])
        assert hull[s:] + hull[:s] == ref, "boundary differs from the exact convex hull"
    else:
        h = np.array(hull)
        # convex with all points inside: no point strictly right of a boundary edge (spot check per edge sample)
        assert (_orient_signs(pts, h, np.roll(h, -1), np.roll(h, -2), exact) >= 0).all(), "boundary not convex"
    assert m == 2 * n - 2 - k, f"triangle count {m} != 2n-2-k = {2 * n - 2 - k}"

    # local Delaunay: for each interior edge, the far vertex of the neighbour is not strictly inside
    t_idx, j_idx = np.nonzero(N >= 0)
    keep = t_idx < N[t_idx, j_idx]
    t_idx, j_idx = t_idx[keep], j_idx[keep]
    u = N[t_idx, j_idx]
    opposite = T[u][np.arange(len(u)), np.argmax(N[u] == t_idx[:, None], axis=1)]
    s = _incircle_signs(pts, T[t_idx, 0], T[t_idx, 1], T[t_idx, 2], opposite, exact)
    assert (s <= 0).all(), f"{int((s > 0).sum())} interior edges are not locally Delaunay"


def triangle_set(tri) -> set[tuple[int, int, int]]:
    """The triangles as a set of vertex triples rotated to start at their smallest index (orientation kept)."""
    T = np.asarray(tri.triangles if hasattr(tri, "triangles") else tri)
    r = np.argmin(T, axis=1)
    rot = np.stack([T[np.arange(len(T)), (r + s) % 3] for s in range(3)], axis=1)
    return set(map(tuple, rot.tolist()))
