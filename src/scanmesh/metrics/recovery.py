"""Which reference faces a mesh reproduces exactly, and which a Delaunay method could.

An edge shared by two faces is *locally Delaunay* on the surface when the two angles
opposite it sum to at most 180 degrees, i.e. when their cotangents sum to ``>= 0``. An
edge not shared by exactly two faces (boundary, or non-manifold: in three or more) has no
such pair of angles and counts as Delaunay; an edge of a face of zero area does not. A
face whose three edges are locally Delaunay is *Delaunay-recoverable*: a Delaunay-based
reconstruction from the vertices can be expected to produce it, and not the others.
(These rules give the issue's figures: 93.9% of the bunny's faces, 93.5% of the
horse's, 58% of the dragon res4's, which has 803 edges in 4 to 10 faces.)
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from ..distinct import sorted_unique
from ..errors import InvalidDataError
from ..geometry import Mesh

# |cot a + cot b| / 2 within this fraction of (1 / sin^2 a + 1 / sin^2 b) is decided exactly instead
# (about 1000 times the rounding error bound of the floating-point cotangents)
_AMBIGUOUS = 1e-13


def delaunay_edges(mesh: Mesh, table=None) -> np.ndarray:
    """``(e,) bool`` over ``edge_faces(mesh.faces).edges``: True for the locally Delaunay edges.

    Clear cases are decided from the floating-point cotangent sums; sums within rounding
    of 0 (cocircular corners, such as the diagonals of a square grid, or needle angles)
    and edges of faces whose area rounds to 0 are decided exactly with rational
    arithmetic on the input coordinates.
    """
    from ..mesh_topology import edge_faces
    from .measures import edge_cotangents

    faces = np.asarray(mesh.faces, dtype=np.int64)
    if table is None:
        table = edge_faces(faces, len(mesh.vertices))
    sums, scale, zero_area = edge_cotangents(mesh.vertices, faces, table.face_edges, len(table.edges))
    ok = ((table.counts != 2) | (sums >= 0.0)) & ~zero_area
    unsure = np.flatnonzero((table.counts == 2) & (zero_area | (np.abs(sums) <= _AMBIGUOUS * scale)))
    for t in unsure.tolist():
        p = table.indptr[t]
        f, g = table.faces[p], table.faces[p + 1]
        c, d = faces[f, (table.corners[p] + 2) % 3], faces[g, (table.corners[p + 1] + 2) % 3]
        ok[t] = _exactly_delaunay(mesh.vertices, *table.edges[t].tolist(), int(c), int(d))
    return ok


def _exactly_delaunay(V: np.ndarray, a: int, b: int, c: int, d: int) -> bool:
    """Exactly: ``cot(angle at c of abc) + cot(angle at d of abd) >= 0``.

    With ``cot = (u . v) / |u x v|`` the sign of ``p |y| + q |x|`` (``p, q`` the dot
    products, ``x, y`` the cross products) is found without roots: equal signs settle it,
    otherwise compare ``p^2 |y|^2`` with ``q^2 |x|^2``.
    """
    A, B, C, D = ([Fraction(float(t)) for t in V[i]] for i in (a, b, c, d))

    def dot_cross2(o):
        u = [A[k] - o[k] for k in range(3)]
        v = [B[k] - o[k] for k in range(3)]
        cross = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
        return sum(u[k] * v[k] for k in range(3)), sum(x * x for x in cross)

    p, x2 = dot_cross2(C)
    q, y2 = dot_cross2(D)
    if x2 == 0 or y2 == 0:
        return False
    if p >= 0 and q >= 0:
        return True
    if p <= 0 and q <= 0:
        return False
    return p * p * y2 >= q * q * x2 if p > 0 else q * q * x2 >= p * p * y2


def delaunay_recoverable_faces(mesh: Mesh) -> np.ndarray:
    """``(m,) bool``: the faces of ``mesh`` whose three edges are locally Delaunay (see the module).

    Faces that repeat a vertex are never recoverable.
    """
    from ..mesh_topology import edge_faces

    table = edge_faces(mesh.faces, len(mesh.vertices))
    ok = delaunay_edges(mesh, table)
    fe = table.face_edges
    return (fe[:, 0] >= 0) & ok[np.maximum(fe, 0)].all(axis=1)


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """``(n,) int64`` ids of the rows of ``rows (n, k)``: equal rows (``==`` on every column)
    share an id, which is the index of the first of them in lexicographic order."""
    if not len(rows):
        return np.zeros(0, np.int64)
    order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    new = np.ones(len(rows), dtype=np.bool_)
    new[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)
    ids = np.empty(len(rows), np.int64)
    ids[order] = order[np.flatnonzero(new)[np.cumsum(new) - 1]]
    return ids


def vertex_match(mesh: Mesh, reference: Mesh) -> np.ndarray:
    """``(n,) int64``: for each vertex of ``mesh``, a vertex of ``reference`` at exactly the same
    coordinates, or ``-1``."""
    ref = reference.vertices
    ids = _row_ids(np.concatenate([ref, mesh.vertices]))
    owner = ids[len(ref) :]
    return np.where(owner < len(ref), owner, -1).astype(np.int64)


def recovered_faces(mesh: Mesh, reference: Mesh) -> np.ndarray:
    """``(m_ref,) bool``: the reference faces that ``mesh`` has too, as the same vertex triple
    (any order or orientation), vertices matched by exact coordinates.

    Raises :class:`~scanmesh.errors.InvalidDataError` when a vertex used by ``mesh``'s faces
    is not a reference vertex (the comparison then means nothing).
    """
    ref_id = _row_ids(reference.vertices)  # reference vertices with equal coordinates are one vertex
    match = vertex_match(mesh, reference)
    used = sorted_unique(mesh.faces)
    missing = used[match[used] < 0]
    if len(missing):
        raise InvalidDataError(
            f"{len(missing)} of the mesh's {len(used)} used vertices are not reference vertices "
            f"(first: vertex {int(missing[0])} at {mesh.vertices[missing[0]].tolist()})",
            hint="face recovery needs a mesh built on the reference's own vertices",
        )
    theirs = np.sort(ref_id[reference.faces], axis=1)
    ours = np.sort(ref_id[match[mesh.faces]], axis=1)
    ids = _row_ids(np.concatenate([theirs, ours]))
    present = np.zeros(len(ids), dtype=np.bool_)
    present[ids[len(theirs) :]] = True
    return present[ids[: len(theirs)]]
