"""Andrew's monotone chain, exact: the reference 2-D convex hull.

The points are sorted lexicographically by (x, y) and equal points merged
(:func:`lexicographic`: numpy only, so nothing to compile), then the lower and the upper
chain are built left to right with the exact :func:`~scanmesh.predicates.orient2d_xy`.

Conventions (shared by every hull method):

- the loop is counter-clockwise and starts at the lexicographically smallest point
  (leftmost, then lowest);
- of equal points, the lowest input index stands for all of them;
- ``collinear=False``: vertices only (the loop is strictly convex); ``collinear=True``:
  also every point in the relative interior of a hull edge, in order along the boundary;
- all points on one line: the two end points of their segment (lexicographic order),
  or with ``collinear=True`` every distinct point on it, from one end to the other;
  one distinct point: that point alone.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.predicates import orient2d_xy


@njit(cache=True)
def chain(x, y, seq, count, out, side, keep_collinear):
    """One monotone chain over ``seq[:count]``: distinct indices sorted by (x, y).

    ``side`` = +1 builds the lower chain (left turns kept), -1 the upper chain (right
    turns kept), both from the first to the last point of ``seq``. ``keep_collinear``
    keeps points in the middle of a chain edge. Writes the chain to ``out`` and returns
    its length. The lower chain holds a vertical edge at the right end, the upper chain
    one at the left end, so together they cover the boundary once.
    """
    k = 0
    for t in range(count):
        p = seq[t]
        px = x[p]
        py = y[p]
        popping = True
        while popping and k >= 2:  # no `break`: numba adds reference counting around it
            a = out[k - 2]
            b = out[k - 1]
            o = side * orient2d_xy(x[a], y[a], x[b], y[b], px, py)
            if o > 0.0 or (o == 0.0 and keep_collinear):
                popping = False
            else:
                k -= 1
        out[k] = p
        k += 1
    return k


@njit(cache=True)
def _loop(x, y, seq, count, keep_collinear):
    lower = np.empty(count, dtype=np.int64)
    upper = np.empty(count, dtype=np.int64)
    nl = chain(x, y, seq, count, lower, 1.0, keep_collinear)
    nu = chain(x, y, seq, count, upper, -1.0, keep_collinear)
    same = nl == nu
    if same:
        for i in range(nl):
            if lower[i] != upper[i]:
                same = False
                break
    if same:  # every point on one line (or a single point): the chain is the answer
        return lower[:nl].copy()
    out = np.empty(nl + nu - 2, dtype=np.int64)
    out[: nl - 1] = lower[: nl - 1]
    for i in range(nu - 1):
        out[nl - 1 + i] = upper[nu - 1 - i]
    return out


def lexicographic(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct points of ``(x, y)`` in (x, y) order, and the map from every point to its representative.

    Returns ``(order, rep)``, int64: ``order`` the indices of the distinct points sorted
    lexicographically, each the lowest index among its equal points; ``rep`` (n,) that
    representative for every point. numpy's fast (unstable) argsort on x does the work;
    only runs of equal x are sorted again, by (x, y, index).
    """
    n = len(x)
    order = np.argsort(x).astype(np.int64, copy=False)
    xs = x[order]
    tie = xs[1:] == xs[:-1]
    if tie.any():
        run = np.zeros(n, dtype=bool)
        run[1:] |= tie
        run[:-1] |= tie
        pos = np.flatnonzero(run)  # runs of equal x stay in place: x is the first key
        sub = order[pos]
        order[pos] = sub[np.lexsort((sub, y[sub], x[sub]))]
        xs = x[order]
    ys = y[order]
    first = np.ones(n, dtype=bool)
    first[1:] = (xs[1:] != xs[:-1]) | (ys[1:] != ys[:-1])
    rep = np.empty(n, dtype=np.int64)
    rep[order] = order[first][np.cumsum(first) - 1]
    return order[first], rep


def monotone_hull(x: np.ndarray, y: np.ndarray, subset: np.ndarray | None = None, *, collinear: bool = False) -> np.ndarray:
    """Exact convex hull loop of the points ``(x[i], y[i])``, as int64 indices into ``x``.

    x, y : (n,) float64, finite (views of a (n, 2) array are fine). subset : optional
    increasing int64 indices restricting the hull to those points (the result still
    indexes ``x``). See the module docstring for the conventions.
    """
    if subset is not None:
        local = monotone_hull(np.ascontiguousarray(x[subset]), np.ascontiguousarray(y[subset]), collinear=collinear)
        return subset[local]
    if len(x) == 0:
        return np.empty(0, dtype=np.int64)
    # contiguous copies of column views: one compiled specialisation (O(n) against the sort)
    x, y = np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64)
    order, _ = lexicographic(x, y)
    return _loop(x, y, order, len(order), collinear)
