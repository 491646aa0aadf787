"""Delaunay triangulation by convex layers: triangulate between the layers, then flip.

The paper's layer scheme. The convex layers (onion peeling, :func:`scanmesh.hull.convex_layers`)
nest: each layer is the boundary of the hull of the points inside the previous one,
collinear boundary points included. The region between two consecutive layers, an
annulus bounded by two convex loops, is triangulated by one merge walk around both
loops: from a bridge edge (outer vertex o, inner vertex i) it adds the triangle on the
next outer or the next inner edge, whichever keeps the triangulation valid, choosing by
in-circle when both do (as the merge step of divide and conquer). The innermost
layer is a convex polygon (clipped ear by ear), a segment (whose loop runs there and back)
or one point. Lawson flips (:func:`scanmesh.delaunay2d.flips.make_delaunay`) then turn
this triangulation into the Delaunay one. Every decision is an exact predicate, in-circle
ties broken by the perturbation keyed on coordinates (:mod:`scanmesh.predicates`), so the
flips end at the same triangulation as the other methods.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.delaunay2d.flips import make_delaunay
from scanmesh.hull.monotone import chain
from scanmesh.predicates import incircle_perturbed_xy, orient2d_xy

# _in_cone's flag as np.bool_, not True/False: numba compiles a kernel once per literal
# argument value, so a literal pair means two compiled copies.
_YES, _NO = np.bool_(True), np.bool_(False)


@njit(cache=True)
def _layer_loops(x, y, seq, starts):
    """The CCW loop of every layer, concatenated: ``(loops, loop_starts)`` (int64).

    ``seq`` lists the points layer by layer, each layer sorted by (x, y), layer k being
    ``seq[starts[k]:starts[k + 1]]``. A loop starts at its lexicographically smallest
    point; a collinear (last) layer of c >= 2 points runs there and back (2c - 2 entries).
    """
    nl = starts.shape[0] - 1
    u = seq.shape[0]
    loops = np.empty(2 * u, dtype=np.int64)
    lstart = np.empty(nl + 1, dtype=np.int64)
    lower = np.empty(u, dtype=np.int64)
    upper = np.empty(u, dtype=np.int64)
    w = 0
    for k in range(nl):
        lstart[k] = w
        s, e = starts[k], starts[k + 1]
        c = e - s
        part = seq[s:e]
        nlo = chain(x, y, part, c, lower, 1.0, True)
        nup = chain(x, y, part, c, upper, -1.0, True)
        if nlo == c and nup == c:  # every point on both chains: a segment (or one point)
            for i in range(c):
                loops[w] = part[i]
                w += 1
            for i in range(c - 2, 0, -1):
                loops[w] = part[i]
                w += 1
        else:
            for i in range(nlo - 1):
                loops[w] = lower[i]
                w += 1
            for i in range(nup - 1, 0, -1):
                loops[w] = upper[i]
                w += 1
    lstart[nl] = w
    return loops, lstart


@njit(cache=True)
def _orient(P, a, b, c):
    return orient2d_xy(P[a, 0], P[a, 1], P[b, 0], P[b, 1], P[c, 0], P[c, 1])


@njit(cache=True)
def _emit(P, T, cnt, a, b, c):
    """Store triangle (a, b, c) at row ``cnt``; returns False if it is not strictly CCW."""
    T[cnt, 0], T[cnt, 1], T[cnt, 2] = a, b, c
    return _orient(P, a, b, c) > 0.0


@njit(cache=True)
def _in_cone(P, apex, first, last, q, closed_end):
    """Is q strictly inside the cone at ``apex`` swept CCW from ``first`` to ``last`` (< 180 degrees)?

    With ``closed_end`` the ray towards ``last`` counts as inside too.
    """
    if _orient(P, apex, first, q) <= 0.0:
        return False
    o = _orient(P, apex, q, last)
    return o > 0.0 or (closed_end and o == 0.0)


@njit(cache=True)
def _annulus(P, O, I, T, cnt):
    """Triangulate between the outer loop O and the inner loop I (both CCW); returns (cnt, ok).

    From the bridge (o, i) the next triangle is (o, o', i) or (o, i', i), o' and i' the
    successors: the inner step needs o strictly right of i -> i', the outer step needs
    the triangle to keep clear of the inner polygon's corner at i. When both are
    possible the (perturbed) in-circle test picks the locally Delaunay one (as in a merge step).
    """
    m = O.shape[0]
    k = I.shape[0]
    a = 0
    b = k if k == 1 else 0  # a single inner point has no edge to advance along
    ok = True
    while a < m or b < k:
        oa = O[a % m]
        oa1 = O[(a + 1) % m]
        ib = I[b % k]
        ib1 = I[(b + 1) % k]
        ib0 = I[(b - 1) % k]
        inner = b < k and _orient(P, ib, ib1, oa) < 0.0
        outer = a < m and not (
            _in_cone(P, ib, oa, oa1, ib1, _YES) or _in_cone(P, ib, oa, oa1, ib0, _YES) or _in_cone(P, ib, ib1, ib0, oa1, _NO)
        )
        if inner and outer:
            inner = incircle_perturbed_xy(P[oa, 0], P[oa, 1], P[oa1, 0], P[oa1, 1], P[ib, 0], P[ib, 1], P[ib1, 0], P[ib1, 1]) > 0.0
        elif not (inner or outer):
            ok = False
            inner = b < k
        if inner:
            ok &= _emit(P, T, cnt, oa, ib1, ib)
            b += 1
        else:
            ok &= _emit(P, T, cnt, oa, oa1, ib)
            a += 1
        cnt += 1
    return cnt, ok


@njit(cache=True)
def _clip_polygon(P, L, T, cnt):
    """Triangulate the convex loop L (positive area, collinear points allowed) by clipping strict corners.

    A corner v between p and n is clipped unless that would leave the rest of the loop
    flat (all on the line p n). Returns (cnt, ok).
    """
    k = L.shape[0]
    prv = np.empty(k, dtype=np.int64)
    nxt = np.empty(k, dtype=np.int64)
    gone = np.zeros(k, dtype=np.bool_)
    stack = np.empty(3 * k + 3, dtype=np.int64)
    for i in range(k):
        prv[i] = (i - 1) % k
        nxt[i] = (i + 1) % k
    left = k
    top = 0
    progress = True
    while left > 3 and progress:
        progress = False
        top = 0
        for i in range(k):
            if not gone[i]:
                stack[top] = i
                top += 1
        while top > 0 and left > 3:
            top -= 1
            v = stack[top]
            if gone[v]:
                continue
            p, n = prv[v], nxt[v]
            if _orient(P, L[p], L[v], L[n]) > 0.0 and _orient(P, L[p], L[n], L[nxt[n]]) != 0.0:
                _emit(P, T, cnt, L[p], L[v], L[n])
                cnt += 1
                gone[v] = True
                nxt[p] = n
                prv[n] = p
                left -= 1
                stack[top] = p
                stack[top + 1] = n
                top += 2
                progress = True
    for v in range(k):
        if not gone[v]:
            ok = _emit(P, T, cnt, L[prv[v]], L[v], L[nxt[v]])
            return cnt + 1, ok and left == 3
    return cnt, False


@njit(cache=True)
def _is_polygon(P, L):
    """Does the loop L span positive area (not all points on the line of its first two)?"""
    for i in range(2, L.shape[0]):
        if _orient(P, L[0], L[1], L[i]) != 0.0:
            return True
    return False


@njit(cache=True)
def _fill(P, loops, lstart):
    """Triangles (2u, 3) int32 of the annuli and the innermost polygon, their count, and an ok flag."""
    u = P.shape[0]
    T = np.empty((2 * u, 3), dtype=np.int32)
    nl = lstart.shape[0] - 1
    cnt = np.int64(0)  # not a literal 0: numba would compile the callees for that type too
    ok = True
    for k in range(nl - 1):
        cnt, good = _annulus(P, loops[lstart[k] : lstart[k + 1]], loops[lstart[k + 1] : lstart[k + 2]], T, cnt)
        ok &= good
    inner = loops[lstart[nl - 1] : lstart[nl]]
    if _is_polygon(P, inner):  # else a segment or a point, already joined to the layer around it
        cnt, good = _clip_polygon(P, inner, T, cnt)
        ok &= good
    return T[:cnt], ok


@njit(cache=True)
def neighbors_of(T, u):
    """(m, 3) int32 neighbours of the CCW triangles T (m, 3) int32 over u vertices, -1 on the boundary.

    ``N[t, j]`` is the triangle holding the reversed edge opposite ``T[t, j]``, found
    among the edges leaving that edge's head (directed edges bucketed by origin).
    """
    m = T.shape[0]
    start = np.zeros(u + 1, dtype=np.int64)
    for t in range(m):
        for j in range(3):
            start[T[t, j] + 1] += 1
    for v in range(u):
        start[v + 1] += start[v]
    fill = start[:u].copy()
    out_t = np.empty(3 * m, dtype=np.int32)
    out_j = np.empty(3 * m, dtype=np.int32)
    for t in range(m):
        for j in range(3):
            a = T[t, j]
            out_t[fill[a]] = t
            out_j[fill[a]] = j
            fill[a] += 1
    N = np.full((m, 3), -1, dtype=np.int32)
    for t in range(m):
        for j in range(3):
            a = T[t, j]
            b = T[t, (j + 1) % 3]
            for e in range(start[b], start[b + 1]):
                s = out_t[e]
                if T[s, (out_j[e] + 1) % 3] == a:
                    N[t, (j + 2) % 3] = s
                    break
    return N


def triangulate_layers(P: np.ndarray, ids: np.ndarray):
    """Delaunay triangulation of distinct, not all collinear points ``P`` (u, 2) float64 sorted by (x, y).

    ``ids`` (u,) maps rows of P to input indices. Returns ``(triangles (m, 3), neighbors
    (m, 3), hull (k,))`` in input indices (``ids.dtype``), CCW, -1 neighbours on the
    hull, the hull starting at ``ids[0]``.
    """
    from scanmesh.hull import convex_layers

    u = len(P)
    layer = convex_layers(P)
    seq = np.argsort(layer, kind="stable")
    starts = np.searchsorted(layer[seq], np.arange(int(layer.max()) + 2))
    x = np.ascontiguousarray(P[:, 0])
    y = np.ascontiguousarray(P[:, 1])
    loops, lstart = _layer_loops(x, y, seq.astype(np.int64), starts.astype(np.int64))
    T, ok = _fill(P, loops, lstart)
    if not ok or len(T) != 2 * u - 2 - (lstart[1] - lstart[0]):
        raise RuntimeError("layers: the layer triangulation came out invalid (an internal error; please report it)")
    T = np.ascontiguousarray(T)
    N = neighbors_of(T, u)
    make_delaunay(P, T, N, len(T))
    return ids[T], N.astype(ids.dtype), ids[loops[lstart[0] : lstart[1]]]
