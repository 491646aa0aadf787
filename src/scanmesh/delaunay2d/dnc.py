"""Divide-and-conquer Delaunay triangulation (Guibas & Stolfi 1985, with Dwyer's alternating cuts).

The point set is split at the median along x, each half at its median along y, and so
on (Dwyer 1987), by in-place selection on one array of coordinates; leaves of 2 or 3
points are triangulated directly and sibling triangulations are merged bottom-up by the
Guibas–Stolfi zipper (lower common tangent, then rising "bubble" with in-circle tests).
A merge across a horizontal cut is the same code: the in-circle and orientation tests
are invariant under a quarter turn, so only the order used to pick the extreme hull
vertices changes, (x, y) for vertical cuts and (y, -x) for horizontal ones.

The subdivision is stored as flat int32 arrays over half-edges ``e`` (``e ^ 1`` is its
twin): ``org[e]`` its origin vertex, ``onext[e]`` / ``oprev[e]`` the next half-edge out
of the same origin counter-clockwise / clockwise. Deleted edges are recycled, so 3n
edges suffice. The tree is walked with an explicit stack (depth ~ log2 n); every
geometric decision uses the exact predicates of :mod:`scanmesh.predicates`, the in-circle
test with its ties broken by the perturbation keyed on coordinates, so the result is the
one triangulation every method returns.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.predicates import incircle_perturbed_xy, orient2d_xy
from scanmesh.tie_order import order_tie_runs

_STACK = 256  # explicit-stack depth; the tree depth is about 2 * log2(n) < 130 for any n < 2^63


@njit(cache=True)
def _less(p, i, j, axis):
    """Is point i before point j in the cut order of ``axis`` ((x, y) for 0, (y, -x) for 1)?"""
    if axis == 0:
        return p[i, 0] < p[j, 0] or (p[i, 0] == p[j, 0] and p[i, 1] < p[j, 1])
    return p[i, 1] < p[j, 1] or (p[i, 1] == p[j, 1] and p[i, 0] > p[j, 0])


@njit(cache=True)
def _swap(p, ids, i, j):
    x, y, v = p[i, 0], p[i, 1], ids[i]
    p[i, 0] = p[j, 0]
    p[i, 1] = p[j, 1]
    ids[i] = ids[j]
    p[j, 0] = x
    p[j, 1] = y
    ids[j] = v


@njit(cache=True)
def _dwyer_order(y_order):
    """The row order that makes every node of the alternating-cut tree a contiguous range.

    Rows are the points sorted by (x, y); ``y_order`` lists them sorted by (y, -x). The
    root splits at the middle in (x, y) order, its children in (y, -x) order, and so on,
    halving ranges ``[lo, hi)`` at ``(lo + hi) >> 1`` until they hold 2 or 3 rows. Both
    orders are kept, level by level: the list sorted along the cut axis is split by
    index, the other one partitioned stably (branch-free) to the same halves, so each
    level costs three linear passes instead of a selection. Returns the (x, y)-order list.
    """
    u = y_order.shape[0]
    lists = np.empty((2, u), dtype=np.int32)
    for i in range(u):
        lists[0, i] = i
        lists[1, i] = y_order[i]
    tmp_l = np.empty(u + 1, dtype=np.int32)
    tmp_r = np.empty(u + 1, dtype=np.int32)
    flag = np.empty(u, dtype=np.int32)
    cap = u // 2 + 2
    los = np.empty(cap, dtype=np.int64)
    his = np.empty(cap, dtype=np.int64)
    nlos = np.empty(cap, dtype=np.int64)
    nhis = np.empty(cap, dtype=np.int64)
    los[0], his[0] = 0, u
    count = 1 if u > 3 else 0
    depth = 0
    while count > 0:
        prim = lists[depth & 1]
        oth = lists[1 - (depth & 1)]
        ncount = 0
        for k in range(count):
            lo, hi = los[k], his[k]
            mid = (lo + hi) >> 1
            for i in range(lo, mid):
                flag[prim[i]] = 0
            for i in range(mid, hi):
                flag[prim[i]] = 1
            il, ir = lo, mid
            for i in range(lo, hi):
                v = oth[i]
                f = flag[v]
                tmp_l[il] = v
                tmp_r[ir] = v
                il += 1 - f
                ir += f
            for i in range(lo, mid):
                oth[i] = tmp_l[i]
            for i in range(mid, hi):
                oth[i] = tmp_r[i]
            if mid - lo > 3:
                nlos[ncount], nhis[ncount] = lo, mid
                ncount += 1
            if hi - mid > 3:
                nlos[ncount], nhis[ncount] = mid, hi
                ncount += 1
        los, nlos = nlos, los
        his, nhis = nhis, his
        count = ncount
        depth += 1
    return lists[0].copy()


# ------------------------------------------------------------------ quad-edge ops


@njit(cache=True)
def _make_edge(org, onext, oprev, free, a, b):
    """New edge a -> b (isolated); returns its half-edge out of a. ``free[0]`` heads the free list, ``free[1]`` the next unused edge."""
    if free[0] >= 0:
        e = free[0]
        free[0] = onext[e]
    else:
        e = 2 * free[1]
        free[1] += 1
    org[e] = a
    org[e + 1] = b
    onext[e] = e
    oprev[e] = e
    onext[e + 1] = e + 1
    oprev[e + 1] = e + 1
    return e


@njit(cache=True)
def _splice(onext, oprev, a, b):
    """Guibas–Stolfi splice on the origin rings of half-edges a and b (joins two rings or splits one)."""
    an = onext[a]
    bn = onext[b]
    onext[a] = bn
    onext[b] = an
    oprev[bn] = a
    oprev[an] = b


@njit(cache=True)
def _connect(org, onext, oprev, free, a, b):
    """New edge from dest(a) to org(b), in the face left of a and b; returns it."""
    e = _make_edge(org, onext, oprev, free, org[a ^ 1], org[b])
    _splice(onext, oprev, e, oprev[a ^ 1])  # lnext(a)
    _splice(onext, oprev, e ^ 1, b)
    return e


@njit(cache=True)
def _delete(org, onext, oprev, free, e):
    s = e ^ 1
    _splice(onext, oprev, e, oprev[e])
    _splice(onext, oprev, s, oprev[s])
    e &= ~1
    org[e] = -1
    org[e + 1] = -1
    onext[e] = free[0]
    free[0] = e


# ------------------------------------------------------------------ predicates on ids


@njit(cache=True, inline="always")
def _ccw(p, a, b, c):
    return orient2d_xy(p[a, 0], p[a, 1], p[b, 0], p[b, 1], p[c, 0], p[c, 1]) > 0.0


@njit(cache=True, inline="always")
def _inside(p, a, b, c, d):
    """Is d strictly inside the circle of CCW a, b, c, ties broken by the perturbation keyed on
    coordinates (:func:`scanmesh.predicates.incircle_perturbed_xy`; rows of ``p`` are not in
    lexicographic order here)? False when d is a or b (a candidate ring wrapped round)."""
    return incircle_perturbed_xy(p[a, 0], p[a, 1], p[b, 0], p[b, 1], p[c, 0], p[c, 1], p[d, 0], p[d, 1]) > 0.0


# ------------------------------------------------------------------ leaves and merges


@njit(cache=True)
def _leaf(p, ids, org, onext, oprev, free, lo, hi, axis):
    """Triangulate rows lo..hi-1 (2 or 3 points); returns a half-edge with the outer face on its left."""
    if hi - lo == 2:
        return _make_edge(org, onext, oprev, free, lo, lo + 1)
    # sort the three rows in cut order so a collinear leaf is the chain a - b - c
    if _less(p, lo + 1, lo, axis):
        _swap(p, ids, lo + 1, lo)
    if _less(p, lo + 2, lo + 1, axis):
        _swap(p, ids, lo + 2, lo + 1)
        if _less(p, lo + 1, lo, axis):
            _swap(p, ids, lo + 1, lo)
    a, b, c = lo, lo + 1, lo + 2
    e1 = _make_edge(org, onext, oprev, free, a, b)
    e2 = _make_edge(org, onext, oprev, free, b, c)
    _splice(onext, oprev, e1 ^ 1, e2)
    if _ccw(p, a, b, c):
        _connect(org, onext, oprev, free, e2, e1)
        return e1 ^ 1
    if _ccw(p, a, c, b):
        _connect(org, onext, oprev, free, e2, e1)
    return e1


@njit(cache=True)
def _extreme(p, org, oprev, e, axis, want_max):
    """Walk the outer face from half-edge e; the outer-face half-edge leaving the first/last vertex in ``axis`` order."""
    best = e
    f = oprev[e ^ 1]  # lnext
    while f != e:
        if want_max:
            if _less(p, org[best], org[f], axis):
                best = f
        elif _less(p, org[f], org[best], axis):
            best = f
        f = oprev[f ^ 1]
    return best


@njit(cache=True)
def _merge(p, org, onext, oprev, free, left_hull, right_hull, axis):
    """Zip two triangulations separated in ``axis`` order; returns an outer-face half-edge of the union."""
    # np.bool_, not literals: numba would compile _extreme once for each
    ldi = _extreme(p, org, oprev, left_hull, axis, np.bool_(True))
    rdi = onext[_extreme(p, org, oprev, right_hull, axis, np.bool_(False))]
    # lower common tangent
    while True:
        if _ccw(p, org[rdi], org[ldi], org[ldi ^ 1]):
            ldi = oprev[ldi ^ 1]  # lnext
        elif _ccw(p, org[ldi], org[rdi ^ 1], org[rdi]):
            rdi = onext[rdi ^ 1]  # rprev
        else:
            break
    basel = _connect(org, onext, oprev, free, rdi ^ 1, ldi)
    outer = basel
    while True:
        bo = org[basel]
        bd = org[basel ^ 1]
        # the left and right candidate loops mirror each other (onext / oprev); folding them
        # into one helper that takes the ring array made the whole merge 1.5x slower
        lcand = onext[basel ^ 1]
        lvalid = _ccw(p, org[lcand ^ 1], bd, bo)
        if lvalid:
            while True:
                nxt = onext[lcand]
                if not _inside(p, bd, bo, org[lcand ^ 1], org[nxt ^ 1]):
                    break
                _delete(org, onext, oprev, free, lcand)
                lcand = nxt
            lvalid = _ccw(p, org[lcand ^ 1], bd, bo)
        rcand = oprev[basel]
        rvalid = _ccw(p, org[rcand ^ 1], bd, bo)
        if rvalid:
            while True:
                nxt = oprev[rcand]
                if not _inside(p, bd, bo, org[rcand ^ 1], org[nxt ^ 1]):
                    break
                _delete(org, onext, oprev, free, rcand)
                rcand = nxt
            rvalid = _ccw(p, org[rcand ^ 1], bd, bo)
        if not lvalid and not rvalid:
            break
        if not lvalid or (rvalid and _inside(p, org[lcand ^ 1], org[lcand], org[rcand], org[rcand ^ 1])):
            basel = _connect(org, onext, oprev, free, rcand, basel ^ 1)
        else:
            basel = _connect(org, onext, oprev, free, basel ^ 1, lcand ^ 1)
    return outer


@njit(cache=True)
def _build(p, ids, org, onext, oprev, free):
    """Triangulate the rows of ``p`` (in :func:`_dwyer_order`); returns an outer-face half-edge."""
    n = p.shape[0]
    lo_s = np.empty(_STACK, dtype=np.int64)
    hi_s = np.empty(_STACK, dtype=np.int64)
    depth_s = np.empty(_STACK, dtype=np.int64)
    state_s = np.empty(_STACK, dtype=np.int64)
    hull_s = np.empty(_STACK, dtype=np.int64)
    top = 0
    hulls = 0
    lo_s[0], hi_s[0], depth_s[0], state_s[0] = 0, n, 0, 0
    top = 1
    while top > 0:
        top -= 1
        lo, hi, depth, state = lo_s[top], hi_s[top], depth_s[top], state_s[top]
        axis = depth & 1
        if hi - lo <= 3:
            hull_s[hulls] = _leaf(p, ids, org, onext, oprev, free, lo, hi, axis)
            hulls += 1
            continue
        mid = (lo + hi) >> 1
        if state == 1:
            hulls -= 2
            hull_s[hulls] = _merge(p, org, onext, oprev, free, hull_s[hulls], hull_s[hulls + 1], axis)
            hulls += 1
            continue
        state_s[top] = 1
        top += 1
        lo_s[top], hi_s[top], depth_s[top], state_s[top] = mid, hi, depth + 1, 0
        top += 1
        lo_s[top], hi_s[top], depth_s[top], state_s[top] = lo, mid, depth + 1, 0
        top += 1
    return hull_s[0]


@njit(cache=True)
def _extract(ids, org, onext, face, used, outer, m):
    """Triangles, neighbours and hull from the subdivision, in input indices.

    ``face`` (the no longer needed ``oprev`` array) is overwritten with the triangle of
    each half-edge (-1 outer face). Faces are walked with lprev(e) = twin(onext(e)).
    """
    for e in range(2 * used):
        face[e] = -2
    k = 0
    e = outer
    while True:
        face[e] = -1
        k += 1
        e = onext[e] ^ 1
        if e == outer:
            break
    hull = np.empty(k, dtype=ids.dtype)
    e = outer
    for i in range(k):
        hull[i] = ids[org[e]]
        e = onext[e] ^ 1
    tris = np.empty((m, 3), dtype=ids.dtype)
    nbrs = np.empty((m, 3), dtype=ids.dtype)
    t = 0
    for e0 in range(2 * used):
        if org[e0] < 0 or face[e0] != -2:
            continue
        if t == m:
            raise RuntimeError("dnc: more faces than 2n - 2 - k (internal error)")
        e2 = onext[e0] ^ 1  # c -> a
        e1 = onext[e2] ^ 1  # b -> c
        face[e0] = t
        face[e1] = t
        face[e2] = t
        tris[t, 0] = ids[org[e0]]
        tris[t, 1] = ids[org[e1]]
        tris[t, 2] = ids[org[e2]]
        nbrs[t, 0] = e1 ^ 1
        nbrs[t, 1] = e2 ^ 1
        nbrs[t, 2] = e0 ^ 1
        t += 1
    if t != m:
        raise RuntimeError("dnc: fewer faces than 2n - 2 - k (internal error)")
    for t in range(m):
        for j in range(3):
            nbrs[t, j] = face[nbrs[t, j]]
    return tris, nbrs, hull


def triangulate_dnc(sorted_points: np.ndarray, sorted_ids: np.ndarray):
    """Delaunay triangulation of distinct points sorted by (x, y), not all collinear.

    sorted_points : (u, 2) float64 C-contiguous, not modified.
    sorted_ids : (u,) int32/int64 input index of each row.
    Returns ``(triangles (m, 3), neighbors (m, 3), hull (k,))`` in input indices, same
    integer dtype as ``sorted_ids``: triangles CCW, ``neighbors[t, j]`` opposite
    ``triangles[t, j]`` (-1 on the hull), hull CCW with collinear boundary points;
    ``m = 2u - 2 - k``.
    """
    u = len(sorted_points)
    y_order = np.argsort(sorted_points[:, 1]).astype(np.int32)
    order_tie_runs(sorted_points[:, 1], y_order, True)
    rows = _dwyer_order(y_order)
    del y_order
    p = sorted_points[rows]
    ids = sorted_ids[rows]
    del rows
    edges = 3 * u
    org = np.empty(2 * edges, dtype=np.int32)
    onext = np.empty(2 * edges, dtype=np.int32)
    oprev = np.empty(2 * edges, dtype=np.int32)
    free = np.array([-1, 0], dtype=np.int64)
    outer = _build(p, ids, org, onext, oprev, free)
    return _extract_sized(ids, org, onext, oprev, int(free[1]), outer, u)


@njit(cache=True)
def _extract_sized(ids, org, onext, face, used, outer, u):
    k = 0
    e = outer
    while True:
        k += 1
        e = onext[e] ^ 1
        if e == outer:
            break
    return _extract(ids, org, onext, face, used, outer, 2 * u - 2 - k)
