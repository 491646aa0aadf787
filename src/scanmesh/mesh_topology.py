"""Combinatorial queries on a triangle mesh's faces: edges, boundary, manifoldness, orientation.

Faces are ``F (m, 3)`` integer vertex indices (int32 or int64), counter-clockwise seen
from outside; half-edge ``k`` of face ``f`` runs ``F[f, k] -> F[f, (k + 1) % 3]``. A face
that repeats a vertex is *degenerate* and every query here ignores it (repair removes
such faces); :func:`degenerate_faces` finds them. Each query accepts ``edges=`` an
:class:`EdgeFaces` already built for the same faces, so several queries share one pass.

All queries are linear in the number of faces (numba kernels over flat arrays). The edge
table is a counting sort of the half-edges by their smaller vertex: on the bunny (69k
faces) about 7 ms against 20 ms for the same table from a stable argsort of packed keys.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .delaunay2d.flips import slot
from .errors import InvalidDataError
from .graph_kernels import csr_from_edges, root_labels, uf_find

__all__ = [
    "EdgeFaces",
    "as_faces",
    "boundary_edges",
    "boundary_loops",
    "components",
    "degenerate_faces",
    "edge_faces",
    "euler_characteristic",
    "face_components",
    "fan_roots",
    "is_consistently_oriented",
    "nonmanifold_edges",
    "nonmanifold_vertices",
    "uf_union",
    "vertex_fans",
]


@dataclass(frozen=True, eq=False)
class EdgeFaces:
    """The undirected edges of a face list and the faces around each.

    - ``edges (e, 2) int64``: unique edges ``(i, j)`` with ``i < j``, sorted lexicographically;
    - ``counts (e,) int64``: number of (non-degenerate) faces containing each edge
      (1 = boundary, 2 = manifold interior, > 2 = non-manifold);
    - ``indptr (e + 1,) int64``, ``faces (indptr[-1],) int64``, ``corners (indptr[-1],) int8``:
      CSR edge -> faces: the faces of edge ``t`` are ``faces[indptr[t]:indptr[t + 1]]``
      (ascending), and there the edge is the face's half-edge ``corners[...]``, so its
      direction in that face is ``F[f, k] -> F[f, (k + 1) % 3]``;
    - ``face_edges (m, 3) int64``: edge index of each face's half-edge ``k``, ``-1`` for
      degenerate faces;
    - ``n_vertices``: the vertex count the table was built for.
    """

    edges: np.ndarray
    counts: np.ndarray
    indptr: np.ndarray
    faces: np.ndarray
    corners: np.ndarray
    face_edges: np.ndarray
    n_vertices: int

    def __len__(self) -> int:
        return len(self.edges)


# ----------------------------------------------------------------------------- input checks


def as_faces(faces, n_vertices: int | None = None) -> np.ndarray:
    """``faces`` as a C-contiguous ``(m, 3) int64`` array, copying only if needed.

    Raises :class:`~scanmesh.errors.InvalidDataError` for a shape other than ``(m, 3)``,
    a non-integer dtype, a negative index, or (given ``n_vertices``) an index >= it.
    """
    arr = np.asarray(faces)
    if arr.size == 0:
        return np.empty((0, 3), np.int64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidDataError(f"faces must have shape (m, 3), got {arr.shape}", hint="pass triangles only")
    if arr.dtype.kind not in "iu":
        raise InvalidDataError(f"faces must be integer vertex indices, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    lo, hi = int(arr.min()), int(arr.max())
    if lo < 0:
        f = int(np.flatnonzero((arr < 0).any(axis=1))[0])
        raise InvalidDataError(f"face {f} has a negative vertex index {arr[f].tolist()}")
    if n_vertices is not None and hi >= n_vertices:
        f = int(np.flatnonzero((arr >= n_vertices).any(axis=1))[0])
        raise InvalidDataError(f"face {f} references vertex {int(arr[f].max())} but there are only {n_vertices} vertices")
    return arr


def _vertex_count(faces: np.ndarray, n_vertices: int | None) -> int:
    if n_vertices is None:
        return int(faces.max()) + 1 if faces.size else 0
    if n_vertices < 0:
        raise InvalidDataError(f"n_vertices must be >= 0, got {n_vertices}")
    return int(n_vertices)


def _table(faces, n_vertices: int | None, edges: EdgeFaces | None) -> tuple[np.ndarray, EdgeFaces]:
    arr = as_faces(faces, n_vertices)
    if edges is None:
        edges = _build(arr, _vertex_count(arr, n_vertices))
    elif len(edges.face_edges) != len(arr):
        raise InvalidDataError(f"edges= was built for {len(edges.face_edges)} faces, got {len(arr)}")
    return arr, edges


# ----------------------------------------------------------------------------- kernels


@njit(cache=True)
def _edge_table_kernel(faces, n):
    m = faces.shape[0]
    # counting sort of the half-edges h = 3f + k by their smaller vertex
    lo = np.empty(3 * m, np.int64)
    hi = np.empty(3 * m, np.int64)
    start = np.zeros(n + 1, np.int64)
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        degenerate = a == b or b == c or a == c
        for k in range(3):
            h = 3 * f + k
            u = faces[f, k]
            v = faces[f, k + 1 if k < 2 else 0]
            if degenerate:
                lo[h] = -1
            else:
                lo[h] = min(u, v)
                hi[h] = max(u, v)
                start[lo[h] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    total = start[n]
    order = np.empty(total, np.int64)
    key = np.empty(total, np.int64)
    fill = start[:-1].copy()
    for h in range(3 * m):
        if lo[h] >= 0:
            order[fill[lo[h]]] = h
            key[fill[lo[h]]] = hi[h]
            fill[lo[h]] += 1
    # within each bucket, a stable sort by the larger vertex (half-edge ids are ascending already)
    n_edges = 0
    for i in range(n):
        s, e = start[i], start[i + 1]
        if e - s > 24:
            perm = np.argsort(key[s:e], kind="mergesort")
            key[s:e] = key[s:e][perm]
            order[s:e] = order[s:e][perm]
        else:
            for p in range(s + 1, e):
                kp, op = key[p], order[p]
                q = p - 1
                while q >= s and key[q] > kp:
                    key[q + 1] = key[q]
                    order[q + 1] = order[q]
                    q -= 1
                key[q + 1] = kp
                order[q + 1] = op
        for p in range(s, e):
            if p == s or key[p] != key[p - 1]:
                n_edges += 1
    # runs of equal (lo, hi) are the edges
    edges = np.empty((n_edges, 2), np.int64)
    counts = np.zeros(n_edges, np.int64)
    indptr = np.empty(n_edges + 1, np.int64)
    efaces = np.empty(total, np.int64)
    corners = np.empty(total, np.int8)
    face_edges = np.full((m, 3), -1, np.int64)
    t = -1
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            if p == start[i] or key[p] != key[p - 1]:
                t += 1
                edges[t, 0] = i
                edges[t, 1] = key[p]
                indptr[t] = p
            counts[t] += 1
            h = order[p]
            efaces[p] = h // 3
            corners[p] = h % 3
            face_edges[h // 3, h % 3] = t
    indptr[n_edges] = total
    return edges, counts, indptr, efaces, corners, face_edges


@njit(cache=True)
def uf_union(parent, x, y):
    """Join the sets of ``x`` and ``y``, the smaller root becoming the root."""
    rx = uf_find(parent, x)
    ry = uf_find(parent, y)
    if rx < ry:
        parent[ry] = rx
    elif ry < rx:
        parent[rx] = ry


@njit(cache=True)
def fan_roots(faces, counts, indptr, efaces, corners):
    """Group the corners ``3f + k`` at each vertex into fans: corners of two faces sharing an
    edge that lies in exactly two faces are joined. Returns ``parent (3m,) int64`` (a
    union-find forest: corners in one fan share a root; degenerate faces' corners are
    their own roots)."""
    m = faces.shape[0]
    parent = np.arange(3 * m, dtype=np.int64)
    for t in range(counts.shape[0]):
        if counts[t] != 2:
            continue
        f, g = efaces[indptr[t]], efaces[indptr[t] + 1]
        k = corners[indptr[t]]
        a = faces[f, k]
        b = faces[f, (k + 1) % 3]
        uf_union(parent, 3 * f + k, 3 * g + slot(faces, g, a))
        uf_union(parent, 3 * f + (k + 1) % 3, 3 * g + slot(faces, g, b))
    for c in range(3 * m):
        uf_find(parent, c)
    return parent


@njit(cache=True)
def _fan_counts(faces, parent, n):
    m = faces.shape[0]
    fans = np.zeros(n, np.int64)
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if a == b or b == c or a == c:
            continue
        for k in range(3):
            if parent[3 * f + k] == 3 * f + k:
                fans[faces[f, k]] += 1
    return fans


@njit(cache=True)
def _face_roots(m, counts, indptr, efaces):
    """Union-find forest over the faces, joining the faces of every edge."""
    parent = np.arange(m, dtype=np.int64)
    for t in range(counts.shape[0]):
        for p in range(indptr[t] + 1, indptr[t + 1]):
            uf_union(parent, efaces[indptr[t]], efaces[p])
    return parent


@njit(cache=True)
def _opposed(faces, counts, indptr, efaces, corners):
    """Is every edge in at most two faces, traversed in opposite directions when in two?"""
    for t in range(counts.shape[0]):
        if counts[t] > 2:
            return False
        if counts[t] == 2:
            p = indptr[t]
            f, k, g, j = efaces[p], corners[p], efaces[p + 1], corners[p + 1]
            if faces[f, k] != faces[g, j + 1 if j < 2 else 0]:
                return False
    return True


@njit(cache=True)
def _walk_loops(bu, bv, n):
    """Cut the boundary edges ``bu[i] -> bv[i]`` into simple vertex cycles.

    Walks forward along the edges' own direction, taking an edge against its direction
    only where none leads on (inconsistent orientation); a vertex met twice closes the
    sub-cycle since its first visit. Returns ``(flat vertices, offsets)``; a walk that
    cannot close (odd boundary degree, from edges in 3+ faces) is returned as a path.
    """
    b = bu.shape[0]
    indptr, _, inc = csr_from_edges(n, bu, bv)
    used = np.zeros(b, np.bool_)
    pos = np.full(n, -1, np.int64)
    path = np.empty(b + 1, np.int64)
    out = np.empty(2 * b + 1, np.int64)
    offsets = np.zeros(b + 2, np.int64)
    n_out = 0
    n_loops = 0
    scan = np.zeros(n, np.int64)  # per vertex: incident edges before this are used
    for s in range(b):
        if used[s]:
            continue
        used[s] = True
        length = 0
        path[0] = bu[s]
        pos[bu[s]] = 0
        length = 1
        cur = bv[s]
        while True:
            if pos[cur] >= 0:
                first = pos[cur]
                for p in range(first, length):
                    out[n_out] = path[p]
                    n_out += 1
                    pos[path[p]] = -1
                n_loops += 1
                offsets[n_loops] = n_out
                length = first
                if length == 0:
                    break
            pos[cur] = length
            path[length] = cur
            length += 1
            # next unused edge at cur: leaving cur along its direction first
            nxt = -1
            back = -1
            while scan[cur] < indptr[cur + 1] - indptr[cur] and used[inc[indptr[cur] + scan[cur]]]:
                scan[cur] += 1
            for p in range(indptr[cur] + scan[cur], indptr[cur + 1]):
                i = inc[p]
                if used[i]:
                    continue
                if bu[i] == cur:
                    nxt = i
                    break
                if back < 0:
                    back = i
            if nxt < 0:
                nxt = back
            if nxt < 0:
                for p in range(length):
                    out[n_out] = path[p]
                    n_out += 1
                    pos[path[p]] = -1
                n_loops += 1
                offsets[n_loops] = n_out
                break
            used[nxt] = True
            cur = bv[nxt] if bu[nxt] == cur else bu[nxt]
    return out[:n_out], offsets[: n_loops + 1]


# ----------------------------------------------------------------------------- public API


def _build(arr: np.ndarray, n: int) -> EdgeFaces:
    edges, counts, indptr, efaces, corners, face_edges = _edge_table_kernel(arr, n)
    return EdgeFaces(edges, counts, indptr, efaces, corners, face_edges, n)


def edge_faces(faces, n_vertices: int | None = None) -> EdgeFaces:
    """The :class:`EdgeFaces` table of ``faces (m, 3)`` (``n_vertices`` defaults to the
    largest index + 1). Raises :class:`~scanmesh.errors.InvalidDataError` on a bad shape,
    dtype or index."""
    arr = as_faces(faces, n_vertices)
    return _build(arr, _vertex_count(arr, n_vertices))


def degenerate_faces(faces) -> np.ndarray:
    """``(m,) bool``: the faces that repeat a vertex index."""
    arr = as_faces(faces)
    return (arr[:, 0] == arr[:, 1]) | (arr[:, 1] == arr[:, 2]) | (arr[:, 0] == arr[:, 2])


def boundary_edges(faces, *, edges: EdgeFaces | None = None) -> np.ndarray:
    """``(b, 2) int64``: the edges in exactly one face, directed as in that face, in the
    order of :attr:`EdgeFaces.edges`. For faces CCW from outside, the surface lies to the
    left of each directed boundary edge seen from outside."""
    arr, table = _table(faces, None, edges)
    p = table.indptr[:-1][table.counts == 1]
    f, k = table.faces[p], table.corners[p].astype(np.int64)
    return np.column_stack([arr[f, k], arr[f, (k + 1) % 3]]) if len(p) else np.empty((0, 2), np.int64)


def boundary_loops(faces, *, edges: EdgeFaces | None = None) -> list[np.ndarray]:
    """The boundary edges cut into simple cycles: a list of ``(k,) int64`` vertex arrays,
    loop ``v`` having edges ``v[i] -> v[i + 1]`` and ``v[-1] -> v[0]`` in the direction of
    their faces (so a hole in a surface CCW from outside runs clockwise around the hole).

    Loops touching at a vertex are returned separately. Only when some edge lies in 3+
    faces can a boundary walk fail to close; it is then returned as an open path.
    """
    arr, table = _table(faces, None, edges)
    b = boundary_edges(arr, edges=table)
    if not len(b):
        return []
    flat, offsets = _walk_loops(b[:, 0].copy(), b[:, 1].copy(), table.n_vertices)
    return [flat[offsets[i] : offsets[i + 1]] for i in range(len(offsets) - 1)]


def nonmanifold_edges(faces, *, edges: EdgeFaces | None = None) -> np.ndarray:
    """``(e, 2) int64``: the edges ``(i, j)``, ``i < j``, that lie in more than two faces."""
    _, table = _table(faces, None, edges)
    return table.edges[table.counts > 2]


def vertex_fans(faces, n_vertices: int, *, edges: EdgeFaces | None = None) -> np.ndarray:
    """``(n_vertices,) int64``: the number of fans at each vertex — groups of its faces
    connected through edges at the vertex that lie in exactly two faces (0 for a vertex in
    no face, 1 for a manifold vertex)."""
    arr, table = _table(faces, n_vertices, edges)
    parent = fan_roots(arr, table.counts, table.indptr, table.faces, table.corners)
    return _fan_counts(arr, parent, _vertex_count(arr, n_vertices))


def nonmanifold_vertices(faces, n_vertices: int, *, edges: EdgeFaces | None = None) -> np.ndarray:
    """``(v,) int64`` ascending: the vertices whose faces' link is not a single path or
    cycle — several fans (a bowtie), or on an edge in more than two faces."""
    arr, table = _table(faces, n_vertices, edges)
    bad = vertex_fans(arr, n_vertices, edges=table) > 1
    bad[table.edges[table.counts > 2].ravel()] = True
    return np.flatnonzero(bad)


def face_components(faces, *, edges: EdgeFaces | None = None) -> tuple[np.ndarray, int]:
    """Faces connected through shared edges: ``(labels (m,) int64, count)``, labels
    ``0 .. count-1`` numbered in order of each component's first face, ``-1`` for
    degenerate faces."""
    _, table = _table(faces, None, edges)
    labels, count = root_labels(_face_roots(len(table.face_edges), table.counts, table.indptr, table.faces))
    good = table.face_edges[:, 0] >= 0  # degenerate faces are singletons: take them out, renumber
    used = np.zeros(count, np.bool_)
    used[labels[good]] = True
    labels = np.where(good, (np.cumsum(used) - 1)[labels], -1)
    return labels, int(used.sum())


def components(faces, n_vertices: int, *, edges: EdgeFaces | None = None) -> tuple[np.ndarray, int]:
    """Edge-connected face components, labelled on the vertices: ``(labels (n_vertices,)
    int64, count)``. A vertex takes the smallest label among its faces' components (a
    non-manifold vertex can join several); vertices in no face get ``-1`` and are not
    counted."""
    arr, table = _table(faces, n_vertices, edges)
    face_labels, count = face_components(arr, edges=table)
    labels = np.full(_vertex_count(arr, n_vertices), np.iinfo(np.int64).max, np.int64)
    good = face_labels >= 0
    np.minimum.at(labels, arr[good].ravel(), np.repeat(face_labels[good], 3))
    labels[labels == np.iinfo(np.int64).max] = -1
    return labels, count


def is_consistently_oriented(faces, *, edges: EdgeFaces | None = None) -> bool:
    """True when no directed edge occurs in two faces: every edge shared by two faces is
    traversed in opposite directions (an edge in 3+ faces can never be)."""
    arr, table = _table(faces, None, edges)
    return bool(_opposed(arr, table.counts, table.indptr, table.faces, table.corners))


def euler_characteristic(faces, n_vertices: int, *, edges: EdgeFaces | None = None) -> int:
    """``V - E + F`` over the non-degenerate faces, their edges and the vertices they use
    (2 for a sphere, 0 for a torus, 1 for a disc; isolated vertices do not count)."""
    arr, table = _table(faces, n_vertices, edges)
    good = table.face_edges[:, 0] >= 0
    used = np.zeros(_vertex_count(arr, n_vertices), np.bool_)
    used[arr[good].ravel()] = True
    return int(used.sum()) - len(table.edges) + int(good.sum())
