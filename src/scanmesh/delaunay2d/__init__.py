"""Exact 2-D Delaunay triangulation: ``delaunay(points, *, method="dnc") -> Triangulation``.

One module per algorithm (``dnc``: divide and conquer, ``incremental``: randomized
insertion, ``layers``: convex layers then flips); ``prepare`` holds the checks every
method shares, ``triangulation`` the result type, ``flips`` the Lawson flips and
``voronoi`` the dual diagram.
"""

from __future__ import annotations

import numpy as np

from scanmesh.delaunay2d.prepare import prepare
from scanmesh.delaunay2d.triangulation import Triangulation
from scanmesh.delaunay2d.voronoi import Voronoi, voronoi

__all__ = ["Triangulation", "Voronoi", "delaunay", "voronoi"]

_METHODS = ("dnc", "incremental", "layers")


def delaunay(points, *, method: str = "dnc") -> Triangulation:
    """Delaunay triangulation of 2-D points, exact for every input.

    Parameters
    ----------
    points : (n, 2) array-like of float64, float32 or integers; never modified or
        reordered. (n, 3) points must be projected first (ValueError says so), and so
        must the points of a trimesh, Open3D or PyVista object, which are 3-D.
    method : ``"dnc"`` (default): Guibas–Stolfi divide and conquer with Dwyer's
        alternating cuts; ``"incremental"``: randomized incremental insertion (BRIO
        order, walking point location, Lawson flips); ``"layers"``: triangulate the
        annuli between consecutive convex layers, then flip to Delaunay.

    Returns
    -------
    Triangulation whose indices refer to ``points``: CCW ``triangles``, ``neighbors``
    (-1 on the hull), CCW ``hull`` with collinear boundary points, and the
    ``duplicates`` map (equal points are merged, only the first occurrence is used).

    Where several Delaunay triangulations exist (four or more cocircular points), the one
    returned is the Delaunay triangulation of the points under a symbolic perturbation of
    the lifting map (Devillers & Teillaud, as CGAL's perturbed ``side_of_oriented_circle``):
    each point's lift ``x² + y²`` is raised by ``eps^(1 + r)``, ``eps`` infinitesimal and ``r``
    the point's rank in lexicographic (x, then y) order. So four cocircular points are
    decided as if the lexicographically smallest of them lay just outside the circle
    through the other three (a unit square is split by the diagonal that avoids its
    lower-left corner); no point is ever taken to be on a circumcircle. The rule
    depends only on the coordinates, so every method returns the same triangles, a
    permutation of the input gives the same triangles (indices renamed; among equal points
    the first occurrence in the given order represents them), and for any subset S of the
    points every triangle whose three vertices are in S is also a triangle of
    ``delaunay(S)``. Orientations are not perturbed: the hull keeps its collinear points, and
    the result is a Delaunay triangulation of the unperturbed points too (no point strictly
    inside a circumcircle).

    Raises
    ------
    ValueError for a wrong shape or unknown method; scanmesh.errors.InvalidDataError for
    NaN/Inf; scanmesh.errors.DegenerateInputError when fewer than 3 distinct points or
    all points collinear (the message names the segment).
    """
    if method not in _METHODS:
        raise ValueError(f"unknown Delaunay method {method!r}; choose one of {', '.join(_METHODS)}")
    prep = prepare(points)
    if method == "dnc":
        from scanmesh.delaunay2d.dnc import triangulate_dnc as run
    elif method == "incremental":
        from scanmesh.delaunay2d.incremental import triangulate_incremental as run
    else:
        from scanmesh.delaunay2d.layers import triangulate_layers as run

    first = prep.sorted_ids[0]  # the lexicographically smallest point, a hull vertex
    triangles, neighbors, hull = run(prep.sorted_points, prep.sorted_ids)
    start = int(np.flatnonzero(hull == first)[0])
    return Triangulation(
        points=prep.points,
        triangles=triangles,
        neighbors=neighbors,
        hull=np.roll(hull, -start),
        duplicates=prep.duplicates,
    )
