"""The pieces a reconstruction broke into.

Where the tangent-plane rings fail across a whole band (a thin leg, a horn, a tail), manifold
repair leaves the part beyond it as a component of its own, bounded by a loop that faces a
loop of the surface it broke from, a band's width away. :func:`broken_pieces` finds them; the
reconstruction drops their faces, fills the surface's hole and puts their points back
(:mod:`.insertion`), so that the surface keeps one component. A component that is closed,
or whose loops face no other component, is a part of its own and stays.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..mesh_topology import boundary_loops

# a component's loops face another's across a band when the median distance from their
# vertices to the other components' boundary vertices is at most this many spacings
# (measured 2026-12-25 on the pieces of camel, bull, man, dragon_res4 and dragon_small:
# 0.7-3.7 for loops of 10 edges and more)
BAND_SPACINGS = 4.0
# pieces hold at most this share of the faces: putting back a larger part's points one by
# one does not rebuild its shape (half a 20k-point sphere put back so: a quarter of its
# faces turned inward), and two sheets side by side stay two
MAX_PIECE_SHARE = 0.01


def broken_pieces(faces: np.ndarray, labels: np.ndarray, points: np.ndarray, spacing: np.ndarray) -> np.ndarray:
    """``(m,) bool``: the faces of the components (``labels (m,)``, edge-connected) that
    are pieces broken from another: not the largest, at most :data:`MAX_PIECE_SHARE` of
    the faces, with boundary loops whose vertices
    lie at a median distance of at most :data:`BAND_SPACINGS` times their ``spacing (n,)``
    from the boundary vertices of other components (``points (n, 3)``)."""
    size = np.bincount(labels)
    piece = np.zeros(len(size), np.bool_)
    loops = boundary_loops(faces)
    if len(size) < 2 or not loops:
        return piece[labels]
    component = np.full(len(points), -1, np.int64)
    component[faces.reshape(-1)] = np.repeat(labels, 3)
    ring = np.concatenate(loops)
    owner = component[ring]
    largest = int(np.argmax(size))
    for c in np.unique(owner).tolist():
        mine = owner == c
        if c == largest or mine.all() or size[c] > MAX_PIECE_SHARE * len(faces):
            continue
        near = cKDTree(points[ring[~mine]]).query(points[ring[mine]])[0] / spacing[ring[mine]]
        piece[c] = np.median(near) <= BAND_SPACINGS
    return piece[labels]
