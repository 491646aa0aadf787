"""Input checks shared by the Delaunay methods: validate, sort, merge duplicates, reject degenerate sets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.geometry import check_finite, real_points
from scanmesh.interop import coerce_points
from scanmesh.predicates import orient2d_xy


@dataclass(frozen=True)
class Prepared:
    """Distinct input points sorted lexicographically by (x, y).

    points : (n, 2) float64, the caller's points (a float64 view or copy, never modified).
    sorted_points : (u, 2) float64 C-contiguous, the u distinct points in (x, y) order — a
        fresh array the methods may permute in place — multiplied by a power of two
        when needed (exact) so that every predicate runs without underflow or overflow
        (see :func:`safe_exponent`); Delaunay and orientation tests are invariant under it.
    sorted_ids : (u,) int32 (int64 for huge inputs), the input index of each row of
        ``sorted_points`` (the first occurrence among equal points).
    duplicates : (n,) same dtype, for each input point the index of the point it was merged
        with (itself if unique).
    """

    points: np.ndarray
    sorted_points: np.ndarray
    sorted_ids: np.ndarray
    duplicates: np.ndarray


def _xy(pts: np.ndarray, i) -> str:
    return f"({float(pts[i, 0])!r}, {float(pts[i, 1])!r})"


def as_points2d(points) -> np.ndarray:
    """``points`` as an (n, 2) float64 array (no copy when already so); ValueError on other shapes.

    float32, float64 and integer inputs are accepted (float32 converts exactly).
    NaN or infinite coordinates raise :class:`InvalidDataError`.
    """
    arr = np.asarray(coerce_points(points))
    if arr.ndim == 2 and arr.shape[1] == 3:
        raise ValueError(
            "delaunay expects 2-D points of shape (n, 2), got (n, 3); project them first, "
            "e.g. points[:, :2] for the xy plane or onto their best-fit plane"
        )
    arr = real_points(arr, dims=(2,), caller="delaunay")
    check_finite(arr, "delaunay")
    return arr


@njit(cache=True)
def _sort_ties_and_merge(x, y, order, dup):
    """Finish a sort by x into a lexicographic (x, y) sort and merge equal points.

    ``order`` (n,) holds the indices sorted by x alone; runs of equal x are re-sorted by
    y (then by index, so the first occurrence represents its duplicates) in place.
    Fills ``dup`` and returns the number of distinct points, which are compacted to the
    front of ``order``.
    """
    n = order.shape[0]
    i = 0
    while i < n:
        j = i + 1
        xi = x[order[i]]
        while j < n and x[order[j]] == xi:
            j += 1
        if j - i > 1:
            run = order[i:j].copy()
            keys = np.empty(j - i)
            for k in range(j - i):
                keys[k] = y[run[k]]
            srt = np.argsort(keys, kind="mergesort")
            for k in range(j - i):
                order[i + k] = run[srt[k]]
            # within equal (x, y), smallest input index first
            k = i
            while k < j:
                m = k + 1
                while m < j and y[order[m]] == y[order[k]]:
                    m += 1
                if m - k > 1:
                    order[k:m] = np.sort(order[k:m])
                k = m
        i = j
    u = 0
    for i in range(n):
        v = order[i]
        if u > 0 and x[order[u - 1]] == x[v] and y[order[u - 1]] == y[v]:
            dup[v] = order[u - 1]
        else:
            dup[v] = v
            order[u] = v
            u += 1
    return u


@njit(cache=True)
def _first_off_line(p):
    """Index of the first row of ``p`` not on the line through rows 0 and u-1 (exactly); -1 if none."""
    u = p.shape[0]
    ax, ay, bx, by = p[0, 0], p[0, 1], p[u - 1, 0], p[u - 1, 1]
    for i in range(1, u - 1):
        if orient2d_xy(ax, ay, bx, by, p[i, 0], p[i, 1]) != 0.0:
            return i
    return -1


# Nonzero |coordinates| in [2^_LOW, 2^_HIGH): every exact value in incircle (degree 4 in the
# coordinates) is then a multiple of 2^-1072 (4 * (_LOW - 52)) below 2^1010, so no error-free
# transformation underflows or overflows and the filters' error bounds hold.
_LOW = -216
_HIGH = 250


@njit(cache=True)
def _magnitude_range(p):
    """(largest |coordinate|, smallest nonzero |coordinate| or inf) of the (u, 2) array ``p``."""
    big = 0.0
    small = np.inf
    for i in range(p.shape[0]):
        for j in range(2):
            a = abs(p[i, j])
            big = max(big, a)
            if a != 0.0:
                small = min(small, a)
    return big, small


def safe_exponent(*arrays: np.ndarray) -> int:
    """The power of two ``s`` (0 when possible) that brings all nonzero |coordinates| of the
    (k, 2) float64 ``arrays`` into the range where the predicates are exact;
    :class:`InvalidDataError` if they span too much."""
    ranges = [_magnitude_range(a) for a in arrays]
    big = max(r[0] for r in ranges)
    small = min(r[1] for r in ranges)
    if big == 0.0:
        return 0
    top = int(np.frexp(big)[1])  # big < 2^top
    bottom = int(np.frexp(small)[1]) - 1  # small >= 2^bottom
    s = 0
    if top > _HIGH:
        s = _HIGH - top
    elif bottom < _LOW:
        s = _LOW - bottom
    if bottom + s < _LOW or top + s > _HIGH:
        raise InvalidDataError(
            f"nonzero coordinate magnitudes span {small!r} to {big!r}, more than 2^{_HIGH - _LOW}; "
            "exact predicates cannot represent their products",
            hint="round coordinates that are negligibly small to 0, or drop them",
        )
    return s


def prepare(points) -> Prepared:
    """Validate, sort and de-duplicate ``points``; raise if no triangle can be formed.

    Raises ValueError for a wrong shape, :class:`InvalidDataError` for NaN/Inf (or
    coordinates spanning more than about 10^140 in magnitude, see :func:`safe_exponent`), and
    :class:`DegenerateInputError` when fewer than 3 distinct points remain or all points
    are collinear (the message names the end points of the segment they span).
    """
    pts = as_points2d(points)
    n = len(pts)
    itype = np.int32 if n < 2**31 - 1 else np.int64
    x = np.ascontiguousarray(pts[:, 0])
    y = np.ascontiguousarray(pts[:, 1])
    order = np.argsort(x).astype(itype)
    dup = np.empty(n, dtype=itype)
    u = _sort_ties_and_merge(x, y, order, dup) if n else 0
    ids = order[:u].copy()
    if u < 3:
        shown = ", ".join(_xy(pts, i) for i in ids)
        raise DegenerateInputError(
            f"cannot triangulate: only {u} distinct point{'s' if u != 1 else ''} ({n} given){': ' + shown if u else ''}",
            hint="a triangulation needs at least 3 distinct, non-collinear points",
        )
    sorted_points = np.ascontiguousarray(pts[ids])
    s = safe_exponent(sorted_points)
    if s:
        np.ldexp(sorted_points, s, out=sorted_points)
    if _first_off_line(sorted_points) < 0:
        a, b = int(ids[0]), int(ids[-1])
        raise DegenerateInputError(
            f"cannot triangulate: all {u} distinct points are collinear, on the segment from point {a} "
            f"{_xy(pts, a)} to point {b} {_xy(pts, b)}",
            hint="a triangulation needs at least 3 non-collinear points",
        )
    return Prepared(points=pts, sorted_points=sorted_points, sorted_ids=ids, duplicates=dup)
