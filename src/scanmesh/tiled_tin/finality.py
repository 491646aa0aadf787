"""Which triangles of a tile's local triangulation are final, and which parts of cells to load when not.

A tile triangulates its own points together with part of its neighbourhood. Each cell
has a *known box*: a closed box within which every point of the cell is loaded (the
whole cell for the tile's own cells, the halo box for the cells around them, nothing for
the others). The region whose points are all present is the union of the cells' known
boxes, the parts of cells outside the bounding box of their points, and everything
outside the survey. A local triangle is *final* — a triangle of the whole survey's Delaunay triangulation,
ties included, since the tie rule depends on coordinates only — when its closed
circumdisc lies in that region; a local hull edge is final (an edge of the survey's hull)
when no unknown point can lie strictly beyond its line or on the edge itself. When every
triangle and hull edge touching a tile's own points is final, the stars of those points
are the survey's, so every triangle the tile owns is found.

The disc is computed in floating point and then enlarged by a bound on its rounding
error (eight units in the last place on every term, the centre's error counted twice), so
the test can only say "not final" wrongly — which loads more — never "final" wrongly; a
triangle too flat for the bound counts as an unbounded disc. Hull edges are decided with
the exact orientation predicate. What a triangle that is not final needs is the box
around the part of its disc in each cell, so a flat triangle along the survey's edge,
whose huge disc only grazes the data, loads a sliver, not the cells.

A tile redoing the stars of some points triangulates only a subset of what it loaded. A
triangle of the subset is final when, besides, no loaded point outside the subset is in
conflict with it — strictly inside its circle, the symbolic perturbation of the exact
in-circle predicate deciding ties as the engine does (:func:`near_conflicts`,
:func:`conflict_among`); the points of the subset are not, the triangle being theirs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..predicates import incircle_perturbed_xy, orient2d_xy

_EPS = 2.0**-53
_STACK = 256  # deeper than any k-d tree built from a sample (at most ~64 levels)


@njit(cache=True)
def _disc(X, Y, a, b, c):
    """Centre and conservative radius of the closed circumdisc of (a, b, c); radius inf if unbounded."""
    ax, ay = X[a], Y[a]
    bx, by = X[b] - ax, Y[b] - ay
    cx, cy = X[c] - ax, Y[c] - ay
    B = bx * bx + by * by
    C = cx * cx + cy * cy
    d = 2.0 * (bx * cy - by * cx)
    err_d = 16.0 * _EPS * (abs(bx * cy) + abs(by * cx))
    if abs(d) <= 2.0 * err_d:
        return ax, ay, np.inf
    nx = cy * B - by * C
    ny = bx * C - cx * B
    ux, uy = nx / d, ny / d
    denom = abs(d) - err_d
    dx = (8.0 * _EPS * (abs(cy) * B + abs(by) * C) + abs(ux) * err_d) / denom
    dy = (8.0 * _EPS * (abs(bx) * C + abs(cx) * B) + abs(uy) * err_d) / denom
    r = np.sqrt(ux * ux + uy * uy)
    slack = 2.0 * (dx + dy) + 8.0 * _EPS * (r + abs(ax) + abs(ay))
    return ax + ux, ay + uy, r * (1.0 + 1e-12) + slack


@njit(cache=True, inline="always")
def _disc_meets(cx, cy, r, x0, y0, x1, y1):
    if r == np.inf:
        return True
    qx = min(max(cx, x0), x1)
    qy = min(max(cy, y0), y1)
    return (qx - cx) ** 2 + (qy - cy) ** 2 <= r * r * (1.0 + 1e-12)


@njit(cache=True)
def _pieces(rect, K, out):
    """The closed rectangles covering ``rect`` outside the known box ``K`` (into ``out (4, 4)``); their count."""
    x0, y0, x1, y1 = rect[0], rect[1], rect[2], rect[3]
    if K[0] > K[2] or x0 > K[2] or x1 < K[0] or y0 > K[3] or y1 < K[1]:
        out[0, 0], out[0, 1], out[0, 2], out[0, 3] = x0, y0, x1, y1
        return 1
    k = 0
    if x0 < K[0]:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = x0, y0, K[0], y1
        k += 1
    if x1 > K[2]:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = K[2], y0, x1, y1
        k += 1
    lo, hi = max(x0, K[0]), min(x1, K[2])
    if y0 < K[1]:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = lo, y0, hi, K[1]
        k += 1
    if y1 > K[3]:
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = lo, K[3], hi, y1
        k += 1
    return k


@njit(cache=True, inline="always")
def _widen(need, cell, x0, y0, x1, y1):
    need[cell, 0] = min(need[cell, 0], x0)
    need[cell, 1] = min(need[cell, 1], y0)
    need[cell, 2] = max(need[cell, 2], x1)
    need[cell, 3] = max(need[cell, 3], y1)


@njit(cache=True)
def _need_disc(cx, cy, r, p, need, cell):
    """Widen ``need[cell]`` by a box holding the part of the disc inside rectangle ``p`` (4,)."""
    if r == np.inf:
        _widen(need, cell, p[0], p[1], p[2], p[3])
        return
    qx = min(max(cx, p[0]), p[2])  # the point of the rectangle nearest the centre, which the disc holds
    qy = min(max(cy, p[1]), p[3])
    w = np.sqrt(max(r * r - (qy - cy) ** 2, 0.0)) * (1.0 + 1e-9)
    h = np.sqrt(max(r * r - (qx - cx) ** 2, 0.0)) * (1.0 + 1e-9)
    _widen(need, cell, min(max(p[0], cx - w), qx), min(max(p[1], cy - h), qy), max(min(p[2], cx + w), qx), max(min(p[3], cy + h), qy))


@njit(cache=True, inline="always")
def _unknown(cell, count, box, known):
    """Whether ``cell`` may hold points not loaded: it has points and its known box misses part of their box."""
    if cell < 0 or count[cell] == 0:
        return False
    return not (known[cell, 0] <= box[cell, 0] and known[cell, 1] <= box[cell, 1] and known[cell, 2] >= box[cell, 2] and known[cell, 3] >= box[cell, 3])


@njit(cache=True)
def _side(ax, ay, bx, by, x0, y0, x1, y1):
    """(least, greatest) orientation sign of the rectangle's corners against the line a -> b."""
    lo, hi = 1, -1
    for k in range(4):
        px = x0 if k % 2 == 0 else x1
        py = y0 if k < 2 else y1
        o = orient2d_xy(ax, ay, bx, by, px, py)
        s = 1 if o > 0.0 else (-1 if o < 0.0 else 0)
        lo = min(lo, s)
        hi = max(hi, s)
    return lo, hi


@njit(cache=True)
def _edge_open(ax, ay, bx, by, x0, y0, x1, y1):
    """Whether a point of the closed rectangle may lie strictly right of a -> b or on the segment a b."""
    lo, _ = _side(ax, ay, bx, by, x0, y0, x1, y1)
    if lo < 0:
        return True
    if lo > 0:
        return False
    return not (max(x0, min(ax, bx)) > min(x1, max(ax, bx)) or max(y0, min(ay, by)) > min(y1, max(ay, by)))


@njit(cache=True, inline="always")
def _meets(edge, q0, q1, q2, q3, x0, y0, x1, y1):
    """Whether the closed rectangle meets the disc (q0, q1) radius q2, or, with ``edge``, may hold
    a point against the hull edge (q0, q1) -> (q2, q3)."""
    if edge:
        return _edge_open(q0, q1, q2, q3, x0, y0, x1, y1)
    return _disc_meets(q0, q1, q2, x0, y0, x1, y1)


@njit(cache=True)
def _mark(edge, q0, q1, q2, q3, axis, left, right, leaf_cell, rect, box, count, known, need, stack, pieces):
    """Widen ``need`` of every cell whose unknown part the disc or hull edge (see :func:`_meets`)
    meets: by the box of the disc's part in it, or the whole part for an edge. Whether there was one."""
    stack[0] = 0
    top = 1
    hit = False
    while top > 0:
        top -= 1
        node = stack[top]
        if not _meets(edge, q0, q1, q2, q3, rect[node, 0], rect[node, 1], rect[node, 2], rect[node, 3]):
            continue
        if axis[node] >= 0:
            stack[top] = left[node]
            stack[top + 1] = right[node]
            top += 2
            continue
        cell = leaf_cell[node]
        if not _unknown(cell, count, box, known):
            continue
        for p in range(_pieces(box[cell], known[cell], pieces)):
            if _meets(edge, q0, q1, q2, q3, pieces[p, 0], pieces[p, 1], pieces[p, 2], pieces[p, 3]):
                if edge:
                    _widen(need, cell, pieces[p, 0], pieces[p, 1], pieces[p, 2], pieces[p, 3])
                else:
                    _need_disc(q0, q1, q2, pieces[p], need, cell)
                hit = True
    return hit


@njit(cache=True)
def unfinished(X, Y, T, hull, own, axis, left, right, leaf_cell, rect, box, count, known, H, need, bad_vertex):
    """Count the local triangles (``T (m, 3)``) and hull edges (``hull (k,)`` CCW loop) touching an
    own point (``own (n,) bool``) that are not final, widening ``need (c, 4)`` (boxes, empty
    as ``x0 > x1``) over the parts of cells to load. The other arguments: the layout's tree,
    the cells' point ``count``, the bounding ``box (c, 4)`` of their points, the box
    ``known (c, 4)`` of each cell within which its points are loaded, and a box ``H`` within
    which every point is loaded (a shortcut for the common case). ``bad_vertex (n,) bool``
    is set at the own vertices of what is not final."""
    stack = np.empty(_STACK, np.int64)
    pieces = np.empty((4, 4))
    bad = 0
    for t in range(T.shape[0]):
        a, b, c = T[t, 0], T[t, 1], T[t, 2]
        if not (own[a] or own[b] or own[c]):
            continue
        cx, cy, r = _disc(X, Y, a, b, c)
        if cx - r >= H[0] and cx + r <= H[2] and cy - r >= H[1] and cy + r <= H[3]:
            continue
        if _mark(False, cx, cy, r, 0.0, axis, left, right, leaf_cell, rect, box, count, known, need, stack, pieces):
            bad += 1
            for v in (a, b, c):
                bad_vertex[v] |= own[v]
    k = hull.shape[0]
    for i in range(k):
        a, b = hull[i], hull[(i + 1) % k]
        if (own[a] or own[b]) and _mark(True, X[a], Y[a], X[b], Y[b], axis, left, right, leaf_cell, rect, box, count, known, need, stack, pieces):
            bad += 1
            bad_vertex[a] |= own[a]
            bad_vertex[b] |= own[b]
    return bad


@njit(cache=True)
def discs(X, Y, T, flag):
    """The triangles of ``T (m, 3)`` touching a ``flag``-ged vertex, and their conservative
    circumdiscs (:func:`_disc`): ``(rows (s,) int64, cx, cy, r (s,) float64)``, r inf if unbounded."""
    m = T.shape[0]
    rows = np.empty(m, np.int64)
    cx, cy, r = np.empty(m), np.empty(m), np.empty(m)
    s = 0
    for t in range(m):
        a, b, c = T[t, 0], T[t, 1], T[t, 2]
        if flag[a] or flag[b] or flag[c]:
            rows[s] = t
            cx[s], cy[s], r[s] = _disc(X, Y, a, b, c)
            s += 1
    return rows[:s], cx[:s], cy[:s], r[:s]


@njit(cache=True)
def near_conflicts(X, Y, T, rows, r, PX, PY, in_set, near, dist):
    """For each triangle ``T[rows[i]]`` (counter-clockwise, over points ``X, Y`` of a subset of
    the loaded points ``PX, PY``; ``in_set`` marks the loaded points of the subset) with
    conservative radius ``r[i]``, given the ``k`` loaded points ``near (s, k)`` nearest its
    disc's centre at ``dist (s, k)`` (ascending): ``(conflict (s, k) bool, open (s,) bool)``,
    which of them lie strictly inside its circle (the symbolic perturbation deciding ties)
    and whether the k do not decide that no other loaded point does (the k-th is within
    ``r``, or the disc is unbounded). Points of the subset never lie inside: the triangle is
    Delaunay in the subset."""
    s, k = near.shape
    conflict = np.zeros((s, k), np.bool_)
    undecided = np.zeros(s, np.bool_)
    for i in range(s):
        a, b, c = T[rows[i], 0], T[rows[i], 1], T[rows[i], 2]
        undecided[i] = r[i] == np.inf or dist[i, k - 1] <= r[i]
        if r[i] == np.inf:
            continue
        for j in range(k):
            if dist[i, j] > r[i]:
                break
            q = near[i, j]
            if not in_set[q]:
                conflict[i, j] = incircle_perturbed_xy(X[a], Y[a], X[b], Y[b], X[c], Y[c], PX[q], PY[q]) > 0.0
    return conflict, undecided


# compiled at import, so that precompile caches it: few runs ever reach it
@njit("int64(float64[::1], float64[::1], int64, int64, int64, float64[::1], float64[::1], int64[::1], float64, float64)", cache=True)
def conflict_among(X, Y, a, b, c, PX, PY, candidates, cx, cy):
    """Of the loaded points ``candidates (q,)``, the one strictly inside the circle of the
    counter-clockwise triangle (a, b, c) nearest ``(cx, cy)``; -1 if none."""
    best, best_d = -1, np.inf
    for q in candidates:
        if incircle_perturbed_xy(X[a], Y[a], X[b], Y[b], X[c], Y[c], PX[q], PY[q]) > 0.0:
            d = (PX[q] - cx) ** 2 + (PY[q] - cy) ** 2
            if d < best_d:
                best, best_d = q, d
    return best
