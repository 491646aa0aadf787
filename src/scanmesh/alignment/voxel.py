"""Voxel down-sampling: one point per occupied cell of a cubic grid, the centroid of its points."""

from __future__ import annotations

import numpy as np


def voxel_down_sample(points: np.ndarray, voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """``(centroids (m, 3) float64, inverse (n,) int64)`` of ``points (n, 3) float64``.

    The grid has cubic cells of edge ``voxel_size`` (points' units) anchored at the
    minimum corner of the points; each occupied cell gives the centroid of its points,
    and ``inverse[i]`` is the cell (row of ``centroids``) of point ``i``. Cells are
    ordered by their (x, y, z) grid index, so the result does not depend on input order.
    """
    if not (voxel_size > 0 and np.isfinite(voxel_size)):
        raise ValueError(f"voxel_size must be positive and finite, got {voxel_size}")
    lo = points.min(axis=0)
    cells = np.floor((points - lo) / voxel_size).astype(np.int64)
    dims = cells.max(axis=0) + 1
    if float(dims[0]) * float(dims[1]) * float(dims[2]) >= 2.0**62:
        raise ValueError(f"voxel_size {voxel_size} is too small for the extent of the points")
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    m = len(counts)
    centroids = np.empty((m, 3))
    for axis in range(3):
        centroids[:, axis] = np.bincount(inverse, weights=points[:, axis], minlength=m) / counts
    return centroids, inverse.astype(np.int64, copy=False)
