"""Per-element measures of a triangle mesh: corner angles, face areas, enclosed volume, and per
edge the cotangents of the opposite angles.

The cotangent sums serve both the cotangent Laplacian (:mod:`scanmesh.smoothing`) and the
local Delaunay test of an edge (:mod:`.recovery`): the two angles opposite an edge sum to
at most 180 degrees exactly when their cotangents sum to ``>= 0``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(m, 3) float64`` angle in radians at corner ``k`` of each face (``atan2(|u x v|, u . v)``,
    accurate for needle triangles too; 0 at every corner of a face that repeats a vertex)."""
    out = np.empty((len(faces), 3))
    for k in range(3):
        o = vertices[faces[:, k]]
        u = vertices[faces[:, (k + 1) % 3]] - o
        v = vertices[faces[:, (k + 2) % 3]] - o
        out[:, k] = np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))
    return out


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(m,) float64`` area of each face, in units squared."""
    a = vertices[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - a, vertices[faces[:, 2]] - a), axis=1)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume enclosed by closed faces ``(m, 3)`` over ``vertices (n, 3) float64``
    (positive when the faces are counter-clockwise seen from outside), in units cubed.

    Summed as tetrahedra from the vertices' centroid, so far-off coordinates lose no digits.
    """
    if not len(faces):
        return 0.0
    origin = vertices.mean(axis=0)
    a, b, c = (vertices[faces[:, k]] - origin for k in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


@njit(cache=True)
def edge_cotangents(vertices, faces, face_edges, n_edges):
    """Per edge, over the non-degenerate faces holding it: ``(sum, error_scale, zero_area)``
    with ``sum (e,) float64`` the sum of ``cot`` of the opposite angles over 2 (the
    cotangent Laplacian weight), ``error_scale (e,)`` the sum of ``1 + cot^2 = 1 / sin^2``
    of those angles (the rounding error of a cotangent computed here is a small multiple
    of machine epsilon times that), ``zero_area (e,) bool`` True when a face of zero area
    (in floating point) holds the edge; such a face adds nothing to the sums.

    ``face_edges (m, 3)``: the edge index of each face's half-edge ``k`` (``F[f, k] ->
    F[f, k+1]``), ``-1`` for faces that repeat a vertex (as in
    :attr:`scanmesh.mesh_topology.EdgeFaces.face_edges`).
    """
    w = np.zeros(n_edges)
    scale = np.zeros(n_edges)
    zero_area = np.zeros(n_edges, np.bool_)
    for f in range(faces.shape[0]):
        if face_edges[f, 0] < 0:
            continue
        for k in range(3):
            # half-edge k is opposite the corner k + 2
            o = faces[f, (k + 2) % 3]
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            ux = vertices[a, 0] - vertices[o, 0]
            uy = vertices[a, 1] - vertices[o, 1]
            uz = vertices[a, 2] - vertices[o, 2]
            vx = vertices[b, 0] - vertices[o, 0]
            vy = vertices[b, 1] - vertices[o, 1]
            vz = vertices[b, 2] - vertices[o, 2]
            cx = uy * vz - uz * vy
            cy = uz * vx - ux * vz
            cz = ux * vy - uy * vx
            cross = np.sqrt(cx * cx + cy * cy + cz * cz)
            e = face_edges[f, k]
            if cross == 0.0:
                zero_area[e] = True
                continue
            cot = (ux * vx + uy * vy + uz * vz) / cross
            w[e] += 0.5 * cot
            scale[e] += 1.0 + cot * cot
    return w, scale, zero_area
