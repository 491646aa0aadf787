"""Hole filling: close the small boundary loops of an oriented manifold mesh with new faces.

:func:`fill_holes` triangulates each boundary loop of at most ``max_edges`` edges from its
own vertices (no vertex is added) by the dynamic programme of Liepa (2003, "Filling holes
in meshes"): over all triangulations of the loop, minimise first the worst dihedral angle
(between two new faces, or a new face and the mesh face across a loop edge), then the sum
of the squared edge lengths of the new faces (compact triangles; Liepa uses the area,
which cannot tell triangulations of a flat hole apart). O(k^3) time for a loop of k
edges; above ``DP_LIMIT`` edges a greedy ear-clipping by the same criteria is used. Like
Liepa's, the programme is exact for the second criterion alone (a flat hole) but only a
good heuristic for the first, since the fold across a diagonal depends on which
triangulation of the smaller polygon was kept.

A new edge never duplicates an edge of the mesh (the result stays manifold), and new
faces are oriented like their neighbours (a loop runs along its faces' edges, the new
faces run the other way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import InvalidDataError
from ..geometry import check_finite, index_dtype, real_points
from ..graph_kernels import csr_from_edges
from ..interop import coerce_vertices_faces
from ..mesh_topology import as_faces, boundary_loops, edge_faces, is_consistently_oriented, vertex_fans
from ..row_threads import split_rows

__all__ = ["DEFAULT_MAX_EDGES", "DP_LIMIT", "HoleReport", "fill_holes"]

# Loops of at most this many edges are filled by default. The reference bunny (bun_zipper)
# has five real openings of 22, 39, 40, 42 and 80 edges, which stay open. Surface
# reconstruction of its vertices (before filling) left 4-8 edge gaps mostly, a few of 9-15
# and two of 19 and 23 away from the openings, and loops of 11, 15 and 21 edges on them
# (it bridges most of the openings); on the closed horse and dragon_res4 most gaps are 3-16
# edges, a few 17-106. No edge count separates gaps from openings there; 16 closes the
# bulk of the gaps and keeps every reference opening.
DEFAULT_MAX_EDGES = 16
DP_LIMIT = 300
# programme steps (k^3 / 6 for a loop of k edges, ~40 ns each) from which two threads pay
_PARALLEL_WORK = 20_000

# dihedral costs (1 - cos angle) are compared in steps of this size, so that rounding noise
# on a flat hole does not choose its shape (the second criterion does)
_COST_RESOLUTION = 1e-9
_DEGENERATE_COST = 3.0  # a zero-area new face: worse than any real fold (costs are in [0, 2])


@dataclass(frozen=True, eq=False)
class HoleReport:
    """What :func:`fill_holes` did.

    - ``filled (h,) int64``: edge counts of the loops filled, in the order their faces were
      appended (loop ``j`` got ``filled[j] - 2`` faces);
    - ``filled_vertices (filled.sum(),) int64``: those loops' vertices, loop after loop
      (loop ``j`` is the slice from ``filled[:j].sum()``, in boundary order);
    - ``open (o,) int64``: edge counts of the loops left open;
    - ``blocked``: how many of those have at most ``max_edges`` edges but no triangulation
      that keeps the mesh manifold (every one needs an edge the mesh has, or the loop is a
      lone triangle, which a fill would double);
    - ``faces_added``: new faces, appended after the input faces;
    - ``max_edges``: the limit used (-1: none).
    """

    filled: np.ndarray
    filled_vertices: np.ndarray
    open: np.ndarray
    blocked: int
    faces_added: int
    max_edges: int

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {
            "loops_filled": len(self.filled),
            "loops_open": len(self.open),
            "filled_sizes": sorted(self.filled.tolist()),
            "open_sizes": sorted(self.open.tolist()),
            "blocked": self.blocked,
            "faces_added": self.faces_added,
            "max_edges": self.max_edges,
        }

    def summary_lines(self) -> list[str]:
        """Human-readable lines, e.g. for the CLI."""
        which = f"of <= {self.max_edges} edges" if self.max_edges >= 0 else "(no size limit)"
        left = f"holes: {len(self.open)} left open"
        if len(self.open):
            sizes = sorted(self.open.tolist(), reverse=True)
            left += " (edges: " + ", ".join(map(str, sizes[:10])) + (" ..." if len(sizes) > 10 else "") + ")"
        if self.blocked:
            left += f", {self.blocked} of them not fillable without a non-manifold edge"
        return [f"holes: filled {len(self.filled)} loops {which} with {self.faces_added} faces", left]


# ----------------------------------------------------------------------------- kernels


@njit(cache=True)
def _has_edge(adj_ptr, adj, a, b):
    for p in range(adj_ptr[a], adj_ptr[a + 1]):
        if adj[p] == b:
            return True
    return False


@njit(cache=True)
def _unit_normal(verts, a, b, c):
    """Unit normal of triangle ``a b c`` (CCW), and its length before normalising (twice the area)."""
    ux, uy, uz = verts[b, 0] - verts[a, 0], verts[b, 1] - verts[a, 1], verts[b, 2] - verts[a, 2]
    vx, vy, vz = verts[c, 0] - verts[a, 0], verts[c, 1] - verts[a, 1], verts[c, 2] - verts[a, 2]
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    if length == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return nx / length, ny / length, nz / length, length


@njit(cache=True)
def _row(side, i):
    return side[i, 0], side[i, 1], side[i, 2], side[i, 3]


@njit(cache=True)
def _fold(n1, n2):
    """Dihedral cost ``1 - cos`` between unit normals, degenerate faces costing most."""
    if n1[3] == 0.0 or n2[3] == 0.0:
        return _DEGENERATE_COST
    return 1.0 - (n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2])


@njit(cache=True)
def _squared_edges(verts, a, b, c):
    s = 0.0
    for x, y in ((a, b), (b, c), (c, a)):
        for d in range(3):
            t = verts[x, d] - verts[y, d]
            s += t * t
    return s


@njit(cache=True)
def _better(fold, size, best_fold, best_size):
    qf = np.floor(fold / _COST_RESOLUTION)
    qb = np.floor(best_fold / _COST_RESOLUTION)
    return qf < qb or (qf == qb and size < best_size)


@njit(cache=True)
def _triangulate_dp(verts, w, side, adj_ptr, adj):
    """Liepa's programme over polygon ``w (k,)`` (CCW as the new faces run); ``side (k, 4)``:
    unit normal and length of the mesh face across polygon edge ``w[i] -> w[i+1]``.
    Returns new faces ``(k-2, 3)``, or an empty array when every triangulation needs an edge
    the mesh already has."""
    k = w.shape[0]
    inf = np.inf
    fold = np.full((k, k), inf)
    size = np.full((k, k), inf)
    apex = np.full((k, k), -1, np.int64)
    # normal[i, j]: unit normal and length of the face on chord i-j inside the sub-polygon
    # i..j (its best apex's, or the mesh face across a polygon edge), made once
    normal = np.zeros((k, k, 4))
    for i in range(k - 1):
        fold[i, i + 1] = 0.0
        size[i, i + 1] = 0.0
        normal[i, i + 1] = side[i]
    for gap in range(2, k):
        for i in range(k - gap):
            j = i + gap
            if gap < k - 1 and _has_edge(adj_ptr, adj, w[i], w[j]):
                continue
            for m in range(i + 1, j):
                if fold[i, m] == inf or fold[m, j] == inf:
                    continue
                t = _unit_normal(verts, w[i], w[m], w[j])
                f = max(fold[i, m], fold[m, j], _fold(t, _row(normal[i], m)), _fold(t, _row(normal[m], j)))
                if gap == k - 1:
                    f = max(f, _fold(t, _row(side, k - 1)))
                s = size[i, m] + size[m, j] + _squared_edges(verts, w[i], w[m], w[j])
                if apex[i, j] < 0 or _better(f, s, fold[i, j], size[i, j]):
                    fold[i, j] = f
                    size[i, j] = s
                    apex[i, j] = m
            if apex[i, j] >= 0:
                normal[i, j, 0], normal[i, j, 1], normal[i, j, 2], normal[i, j, 3] = _unit_normal(verts, w[i], w[apex[i, j]], w[j])
    if apex[0, k - 1] < 0:
        return np.empty((0, 3), np.int64)
    out = np.empty((k - 2, 3), np.int64)
    stack = np.empty((k, 2), np.int64)
    stack[0, 0], stack[0, 1] = 0, k - 1
    top, n_out = 1, 0
    while top:
        top -= 1
        i, j = stack[top, 0], stack[top, 1]
        if j - i < 2:
            continue
        m = apex[i, j]
        out[n_out, 0], out[n_out, 1], out[n_out, 2] = w[i], w[m], w[j]
        n_out += 1
        stack[top, 0], stack[top, 1] = i, m
        stack[top + 1, 0], stack[top + 1, 1] = m, j
        top += 2
    return out


@njit(cache=True)
def _triangulate_ears(verts, w, side, adj_ptr, adj):
    """Greedy ear clipping for long loops: repeatedly cut the ear ``prev cur next`` whose
    new face folds least against the faces across its two polygon edges (then the shortest
    new edge), never making an edge the mesh already has. Empty result when stuck."""
    k = w.shape[0]
    nxt = np.empty(k, np.int64)
    prv = np.empty(k, np.int64)
    for i in range(k):
        nxt[i] = (i + 1) % k
        prv[i] = (i - 1) % k
    normal = side.copy()  # normal[i]: the face across polygon edge i -> nxt[i]
    out = np.empty((k - 2, 3), np.int64)
    left = k
    start = 0
    for n_out in range(k - 2):
        best, best_fold, best_size = -1, np.inf, np.inf
        i = start
        for _ in range(left):
            a, c = prv[i], nxt[i]
            if left == 3 or not _has_edge(adj_ptr, adj, w[a], w[c]):
                t = _unit_normal(verts, w[a], w[i], w[c])
                f = max(_fold(t, _row(normal, a)), _fold(t, _row(normal, i)))
                if left == 3:
                    f = max(f, _fold(t, _row(normal, c)))
                s = _squared_edges(verts, w[a], w[i], w[c])
                if best < 0 or _better(f, s, best_fold, best_size):
                    best, best_fold, best_size = i, f, s
            i = nxt[i]
        if best < 0:
            return np.empty((0, 3), np.int64)
        a, c = prv[best], nxt[best]
        out[n_out, 0], out[n_out, 1], out[n_out, 2] = w[a], w[best], w[c]
        normal[a, 0], normal[a, 1], normal[a, 2], normal[a, 3] = _unit_normal(verts, w[a], w[best], w[c])
        nxt[a], prv[c] = c, a
        left -= 1
        start = a
    return out


@njit(cache=True, nogil=True)
def _fill_loops(verts, faces, flat, offsets, limit, dp_limit, face_of_tail, adj_ptr, adj, schedule, first, out, status, lo, hi):
    """Triangulate the loops ``i = schedule[lo .. hi - 1]``, loop ``i`` being
    ``flat[offsets[i]:offsets[i+1]]``, when they have at most ``limit`` edges: loop ``i``'s
    ``k - 2`` new faces go to ``out[first[i]:]`` and its ``status[i]`` is 1 filled, 0 too
    long, -1 blocked (no triangulation without a duplicate edge, or a lone triangle that
    would be doubled). Loops share no vertex on a manifold, so their fills are independent.
    """
    for r in range(lo, hi):
        i = schedule[r]
        loop = flat[offsets[i] : offsets[i + 1]]
        k = loop.shape[0]
        if k > limit:
            continue
        if k == 3 and face_of_tail[loop[0]] == face_of_tail[loop[1]] == face_of_tail[loop[2]]:
            status[i] = -1
            continue
        w = loop[::-1].copy()
        # polygon edge w[j] -> w[j+1] is loop edge w[j+1] -> w[j], whose face starts at w[j+1]
        side = np.empty((k, 4))
        for j in range(k):
            f = face_of_tail[w[(j + 1) % k]]
            side[j, 0], side[j, 1], side[j, 2], side[j, 3] = _unit_normal(verts, faces[f, 0], faces[f, 1], faces[f, 2])
        new = _triangulate_dp(verts, w, side, adj_ptr, adj) if k <= dp_limit else _triangulate_ears(verts, w, side, adj_ptr, adj)
        if new.shape[0] == 0:
            status[i] = -1
            continue
        out[first[i] : first[i] + k - 2] = new
        status[i] = 1


def _fill_all(verts, faces, flat, offsets, limit, face_of_tail, adj_ptr, adj):
    """``(new faces (a, 3) int64, status (loops,) int8)`` of :func:`_fill_loops` over every
    loop, in loop order. When the programme's work (``k^3 / 6`` steps a loop) is large, the
    loops are dealt, costliest first, alternately to two threads."""
    sizes = np.diff(offsets)
    fillable = sizes <= limit
    room = np.where(fillable, sizes - 2, 0)
    first = np.concatenate([[0], np.cumsum(room)[:-1]]).astype(np.int64)
    out = np.empty((int(room.sum()), 3), np.int64)
    status = np.zeros(len(sizes), np.int8)
    work = np.where(fillable, np.minimum(sizes, DP_LIMIT).astype(np.float64) ** 3 / 6, 0.0)
    by_cost = np.argsort(-work, kind="stable")
    schedule = np.concatenate([by_cost[0::2], by_cost[1::2]]).astype(np.int64)
    args = (verts, faces, flat, offsets, limit, DP_LIMIT, face_of_tail, adj_ptr, adj, schedule, first, out, status)
    if work.sum() >= _PARALLEL_WORK:
        split_rows(_fill_loops, len(sizes), *args, minimum=2)
    else:
        _fill_loops(*args, 0, len(sizes))
    done = np.repeat(status == 1, room)
    return out[done], status


# ----------------------------------------------------------------------------- public API


def fill_holes(vertices, faces=None, *, max_edges: int | None = DEFAULT_MAX_EDGES, checked: bool = False) -> tuple[np.ndarray, HoleReport]:
    """``faces`` with the boundary loops of at most ``max_edges`` edges closed, and a
    :class:`HoleReport`.

    Parameters
    ----------
    vertices : ``(n, 3)`` float, finite (or a trimesh, Open3D or PyVista object: its vertices).
        A mesh (scanmesh's or one of theirs) with ``faces`` None gives both.
    faces : ``(m, 3)`` int, an oriented manifold (every edge in at most two faces,
        consistently oriented, every vertex one fan) such as
        :func:`~scanmesh.reconstruction.repair.make_manifold` returns; anything else raises
        :class:`~scanmesh.errors.InvalidDataError`.
    max_edges : fill loops with at most this many edges (``None``: all). Default
        :data:`DEFAULT_MAX_EDGES` (16), which leaves the reference bunny's openings open
        (see the note at its definition). Degenerate faces are ignored and kept.
    checked : the caller vouches that ``faces`` is such a manifold (faces straight from
        ``make_manifold``, or whole edge-connected components of them), and the test is
        skipped (4.5 ms of the bunny's 69k faces). A wrong promise gives wrong fills.

    Returns
    -------
    ``faces (m + a, 3)`` (int32, int64 for ``n >= 2**31``): the input faces, unchanged and
    in order, then the ``a`` new ones. A loop of k edges gets k - 2 faces; each filled
    loop raises the Euler characteristic by one.
    """
    vertices, faces = coerce_vertices_faces(vertices, faces, "fill_holes")
    verts = real_points(vertices, dims=(3,), caller="fill_holes")
    check_finite(verts, "fill_holes")
    n = len(verts)
    arr = as_faces(faces, n)
    if max_edges is not None and max_edges < 3:
        raise InvalidDataError(f"max_edges must be at least 3 (a triangle) or None, got {max_edges}")
    limit = int(max_edges) if max_edges is not None else max(3, 3 * len(arr))
    table = edge_faces(arr, n)
    if not checked:
        _require_oriented_manifold(arr, n, table)
    loops = boundary_loops(arr, edges=table)
    # the face across each boundary edge, by the edge's tail (one per vertex on a manifold)
    b = table.indptr[:-1][table.counts == 1]
    bf, bk = table.faces[b], table.corners[b].astype(np.int64)
    face_of_tail = np.full(n, -1, np.int64)
    face_of_tail[arr[bf, bk]] = bf
    adj_ptr, adj, _ = csr_from_edges(n, table.edges[:, 0].copy(), table.edges[:, 1].copy())
    flat = np.concatenate(loops) if loops else np.empty(0, np.int64)
    offsets = np.cumsum([0] + [len(loop) for loop in loops]).astype(np.int64)
    extra, status = _fill_all(verts, arr, flat, offsets, limit, face_of_tail, adj_ptr, adj)
    sizes = np.diff(offsets)
    out = np.concatenate([arr, extra]).astype(index_dtype(n))
    done = status == 1
    report = HoleReport(sizes[done], flat[np.repeat(done, sizes)], sizes[~done], int((status < 0).sum()), len(extra), limit if max_edges is not None else -1)
    return out, report


def _require_oriented_manifold(arr: np.ndarray, n: int, table) -> None:
    hint = "run scanmesh.reconstruction.repair.make_manifold first"
    if np.any(table.counts > 2):
        raise InvalidDataError(f"fill_holes needs a manifold mesh: {int((table.counts > 2).sum())} edges lie in more than two faces", hint=hint)
    if np.any(vertex_fans(arr, n, edges=table) > 1):
        raise InvalidDataError("fill_holes needs a manifold mesh: some vertices join several fans of faces", hint=hint)
    if not is_consistently_oriented(arr, edges=table):
        raise InvalidDataError("fill_holes needs consistently oriented faces", hint=hint)
