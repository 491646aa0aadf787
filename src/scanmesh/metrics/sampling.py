"""Area-weighted random points on a triangle mesh."""

from __future__ import annotations

import numpy as np

from .measures import face_areas


def sample_surface(vertices: np.ndarray, faces: np.ndarray, count: int, *, seed=0) -> np.ndarray:
    """``(count, 3) float64`` points uniformly distributed over the faces' area.

    A face is drawn with probability proportional to its area, then a point uniformly in
    it (``sqrt`` barycentric warp). ``seed``: anything ``numpy.random.default_rng`` takes.
    An empty or zero-area mesh gives no points.
    """
    areas = face_areas(vertices, faces)
    total = float(areas.sum())
    if count <= 0 or not total > 0.0:
        return np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    cumulative = np.cumsum(areas)
    picked = np.minimum(np.searchsorted(cumulative, rng.random(count) * cumulative[-1], side="right"), len(areas) - 1)
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    a, b, c = (vertices[faces[picked, k]] for k in range(3))
    return (1.0 - s)[:, None] * a + (s * (1.0 - r2))[:, None] * b + (s * r2)[:, None] * c
