"""Distinct points: exact duplicates found and set aside before any spacing or normal.

Public sample clouds exist that store every point twice (PCL-tutorial style PCD files);
a nearest-neighbour distance of such a cloud is zero at every point, and a median of
them says the points coincide when they do not. Every spacing, threshold, voxel size and
normal in scanmesh comes from the distinct points:

- :func:`first_occurrences` — each distinct point's first index and every point's slot.
- :func:`distinct_points` — the distinct points themselves (the input when there are no
  duplicates).
- :func:`nearest_distinct_distances` — each query's distance to the nearest point of a
  tree at a *non-zero* distance, so that a tree holding duplicates still gives spacings.
- :func:`sorted_unique` — the distinct values of an integer array, sorted (``np.unique``,
  faster).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from . import graph_kernels


def sorted_unique(values) -> np.ndarray:
    """The distinct values of the integer array ``values`` (any shape), ascending, 1-D, as
    ``np.unique(values)`` gives them. numpy 2.4's ``np.unique`` finds an integer array's
    values by hashing, which measured 4-30x slower than sorting here (945k face indices:
    250 ms against 8 ms)."""
    flat = np.sort(np.asarray(values), axis=None)
    if flat.size < 2:
        return flat
    return flat[np.concatenate(([True], flat[1:] != flat[:-1]))]


def first_occurrences(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(first (m,) int64, slot (n,) int64)`` for ``points (n, d) float64``: the index of the
    first occurrence of each distinct point, ascending, and for every point the position of
    its first occurrence in ``first`` (so ``points[first][slot] == points``). ``-0.0``
    equals ``0.0``; NaN coordinates are never equal."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    rep = graph_kernels.first_occurrences(pts, np.argsort(pts[:, 0]))
    is_first = rep == np.arange(len(pts))
    rank = np.cumsum(is_first) - 1
    return np.flatnonzero(is_first), rank[rep]


def distinct_points(points: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """``(distinct (m, d) float64, first (m,) int64 or None)``: the first occurrence of every
    distinct row of ``points (n, d)``, in input order, and their input indices; ``points``
    itself and None when no row repeats (no copy)."""
    first, _ = first_occurrences(points)
    if len(first) == len(points):
        return points, None
    return points[first], first


def nearest_distinct_distances(tree: cKDTree, queries: np.ndarray, *, k: int = 4, workers: int = 1) -> np.ndarray:
    """``(m,) float64``: for each of ``queries (m, d)``, the distance to the nearest point of
    ``tree`` that does not coincide with it (``inf`` when the tree holds no such point).

    Queries the ``k`` nearest first and widens the search fourfold for the rows whose ``k``
    neighbours all coincide with them (a point stored ``k`` times or more)."""
    q = np.asarray(queries, dtype=np.float64)
    out = np.full(len(q), np.inf)
    rows = np.arange(len(q))
    kk = min(max(int(k), 2), tree.n)
    while len(rows) and kk >= 1:
        d, _ = tree.query(q[rows], k=kk, workers=workers)
        d = d.reshape(len(rows), kk)
        positive = d > 0
        found = positive.any(axis=1)
        out[rows[found]] = d[found, positive[found].argmax(axis=1)]
        rows = rows[~found]
        if kk == tree.n:
            break
        kk = min(4 * kk, tree.n)
    return out
