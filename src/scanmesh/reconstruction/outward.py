"""Closed components turned to face outward.

The spanning-tree orientation of the normals can get a whole part's side wrong where it
crosses a part thinner than the sampling; the faces built on those normals then enclose
their part inside out (camel: a 410-face component with a negative volume, bull: 92 faces).
:func:`turned_outward` reverses every closed component that encloses a negative volume and
lies inside no other closed component (one that does is a cavity's wall, which faces in).
"""

from __future__ import annotations

import numpy as np

from ..distinct import sorted_unique
from ..mesh_topology import boundary_edges, face_components
from ..metrics.measures import signed_volume


def turned_outward(points: np.ndarray, faces: np.ndarray, *, single_closed: bool = False) -> tuple[np.ndarray, list[int]]:
    """``faces (m, 3)`` over ``points (n, 3) float64`` with the closed edge-connected
    components that are inside out reversed (see the module), and their face counts
    (largest first). ``single_closed``: the caller knows the faces form one closed
    component (only its volume is needed). A new array when any is reversed, else ``faces``."""
    if not len(faces):
        return faces, []
    if single_closed:
        return (faces, []) if signed_volume(points, faces) >= 0 else (faces[:, ::-1].copy(), [len(faces)])
    label, count = face_components(faces)
    open_part = np.zeros(count, np.bool_)
    border = boundary_edges(faces)
    if len(border):
        at = np.zeros(len(points), np.int64) - 1
        at[faces.reshape(-1)] = np.repeat(label, 3)
        open_part[sorted_unique(at[border[:, 0]])] = True
    closed = [c for c in range(count) if not open_part[c]]
    volume = {c: signed_volume(points, faces[label == c]) for c in closed}
    turned = []
    for c in closed:
        if volume[c] >= 0:
            continue
        probe = points[faces[label == c][0, 0]]
        inside = sum(_winding(probe, points, faces[label == d]) for d in closed if d != c)
        if abs(inside) < 0.5:
            turned.append(c)
    if not turned:
        return faces, []
    flip = np.isin(label, turned)
    out = faces.copy()
    out[flip] = out[flip][:, ::-1]
    return out, sorted((np.bincount(label)[turned]).tolist(), reverse=True)


def _winding(x: np.ndarray, points: np.ndarray, faces: np.ndarray) -> float:
    """Winding number of point ``x (3,)`` about the closed ``faces`` (the sum of their solid
    angles over 4 pi, Van Oosterom & Strackee 1983): about +1 inside a part facing out, -1
    inside one facing in, 0 outside."""
    a, b, c = (points[faces[:, k]] - x for k in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
    denominator = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la
    return float(2.0 * np.arctan2(numerator, denominator).sum() / (4.0 * np.pi))
