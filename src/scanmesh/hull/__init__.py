"""Exact convex hulls and convex layers.

- :func:`convex_hull` — 2-D hull loop, by the paper's slab sampling made exact
  (``"sampled"``, :mod:`.sampled`) or Andrew's monotone chain (``"monotone"``,
  :mod:`.monotone`); both give the same answer.
- :func:`convex_hull_3d` — 3-D hull triangles, incremental with outside sets (:mod:`.hull3d`).
- :func:`convex_layers` — onion peeling, the layer index of every point (:mod:`.layers`).

Every geometric decision is an exact predicate (:mod:`scanmesh.predicates`). Inputs are
never modified; results index the input array.
"""

from __future__ import annotations

import numpy as np

from scanmesh.errors import DegenerateInputError
from scanmesh.geometry import check_finite, real_points
from scanmesh.interop import coerce_points

__all__ = ["convex_hull", "convex_hull_3d", "convex_layers"]

METHODS = ("sampled", "monotone")


def convex_hull(points, *, method: str = "sampled", collinear: bool = False) -> np.ndarray:
    """Convex hull of 2-D points as a counter-clockwise loop of indices into ``points``.

    Parameters
    ----------
    points : (n, 2) array-like of floats or integers (converted once to float64; never
        modified). The 3-D points of a trimesh, Open3D or PyVista object must be
        projected first, as (n, 3) arrays must.
    method : ``"sampled"`` (default) — bin the points into vertical and horizontal
        slabs, take the hull of the slab extremes, drop every point proven (exact
        orient2d) strictly inside it, and run the monotone chain on the rest; near one
        pass over memory on typical data, and falls back to the plain chain by itself
        when most points are on the hull. ``"monotone"`` — Andrew's monotone chain on all
        points. Both are exact and return identical arrays.
    collinear : also return the points lying in the middle of hull edges, in order along
        the boundary (default: vertices only, so the loop is strictly convex).

    Returns
    -------
    (h,) int64: the loop starts at the lexicographically smallest point (leftmost, then
    lowest) and runs counter-clockwise without repeating it. Of equal points, the lowest
    index is returned. Degenerate input: no points -> empty; one distinct point -> that
    point; all points on one line -> its two end points in (x, y) order (with
    ``collinear=True``, every distinct point on the segment, from one end to the other).

    Raises
    ------
    ValueError for a wrong shape or an unknown method; InvalidDataError for NaN/Inf.
    """
    if method not in METHODS:
        raise ValueError(f"unknown convex hull method {method!r}; choose one of {', '.join(METHODS)}")
    from scanmesh.hull.monotone import monotone_hull
    from scanmesh.hull.sampled import filter_survivors

    P = real_points(coerce_points(points), dims=(2,), caller="convex_hull")
    # the filter lets every non-finite point through, so only the survivors need the check
    survivors = filter_survivors(P) if method == "sampled" else None
    check_finite(P, "convex_hull", survivors)
    return monotone_hull(P[:, 0], P[:, 1], survivors, collinear=collinear)


def convex_layers(points) -> np.ndarray:
    """Convex layers (onion peeling): the layer index of every 2-D point, 0 = outermost.

    Layer 0 holds the points on the boundary of the convex hull — vertices and points
    on its edges; layer k the same for what is left after removing layers 0 .. k-1.
    Equal points share a layer; when the points left are all collinear (or just one),
    they form the last layer together.

    points : (n, 2) array-like of floats or integers (never modified). Returns (n,)
    int64. Method: a deletions-only tree of monotone chains (:mod:`.layers`), close to
    O(n log n) on typical data. Raises ValueError for a wrong shape, InvalidDataError
    for NaN/Inf.
    """
    P = real_points(coerce_points(points), dims=(2,), caller="convex_layers")
    check_finite(P, "convex_layers")
    from scanmesh.hull.layers import convex_layers_of

    return convex_layers_of(P[:, 0], P[:, 1])


def _seeds(P: np.ndarray) -> np.ndarray:
    """Four indices of affinely independent points, far apart; DegenerateInputError if there are none."""
    from scanmesh.hull.hull3d import (
        collinear3,
        farthest,
        first_off_line,
        first_off_plane,
        orient_points,
    )

    n = len(P)
    if n < 4:
        raise DegenerateInputError(f"convex_hull_3d needs at least 4 points, got {n}")
    a = int(np.argmin(P[:, 0]))
    b = farthest(P, a, a, a, 1)
    if not (P[b] != P[a]).any():
        raise DegenerateInputError(f"convex_hull_3d: all {n} points are equal to point {a} {P[a].tolist()}")
    c = farthest(P, a, b, a, 2)
    if collinear3(P, a, b, c):
        c = first_off_line(P, a, b, 0)
        if c < 0:
            raise DegenerateInputError(
                f"convex_hull_3d: all {n} points are collinear, on the line through points {a} and {b}; "
                "the hull is a segment"
            )
    e = farthest(P, a, b, c, 3)
    if orient_points(P, a, b, c, e) == 0.0:
        e = first_off_plane(P, a, b, c, 0)
        if e < 0:
            raise DegenerateInputError(
                f"convex_hull_3d: all {n} points are coplanar, on the plane through points {a}, {b} and {c}; "
                "the hull is flat",
                hint="project them onto that plane and use convex_hull",
            )
    return np.array([a, b, c, e], dtype=np.int64)


def convex_hull_3d(points) -> np.ndarray:
    """Convex hull of 3-D points as triangles of indices into ``points``.

    points : (n, 3) array-like of floats or integers (never modified), or a trimesh,
    Open3D or PyVista object (its points, :func:`scanmesh.interop.coerce_points`).

    Returns (m, 3) int64 triangles, counter-clockwise seen from outside, covering the
    hull's surface: a closed triangulated sphere whose vertices include every extreme
    point. Exact: incremental construction with outside sets, farthest point first, and
    exact orient3d (:mod:`.hull3d`; O(n log n) on typical data, O(n^2) worst case). A
    flat hull face with 4 or more points is returned as a triangulation of it (which may
    use points lying on that face or its edges as vertices); of equal points the lowest
    index is used.

    Raises ValueError for a wrong shape; InvalidDataError for NaN/Inf;
    DegenerateInputError when fewer than 4 points, or all points coplanar, collinear or
    equal (the hull has no volume; the message names points spanning what they lie on).
    """
    P = real_points(coerce_points(points), dims=(3,), caller="convex_hull_3d")
    check_finite(P, "convex_hull_3d")
    seeds = _seeds(P)
    from scanmesh.hull.hull3d import incremental_hull

    return incremental_hull(P, seeds)
