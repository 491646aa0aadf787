"""Manifold repair: drop few faces (greedily) so a face list is an oriented 2-manifold, then orient it.

:func:`make_manifold` never adds or moves vertices. It keeps faces greedily in priority
order, so when two faces compete for an edge (or a vertex's fan) the preferred one stays:

1. faces repeating a vertex index are dropped (*degenerate*);
2. a face on the same three vertices as a kept face is dropped (*duplicate*, either
   orientation);
3. a face whose edge already has two kept faces is dropped (*over-shared edge*);
4. at a vertex whose kept faces form several fans, the faces of every fan but the
   heaviest (most faces, then the most preferred face) are dropped (*non-manifold
   vertex*); dropping can split another vertex's fan, so this repeats until none is left;
   then faces dropped in steps 3-4 that now fit (no edge over-shared, each corner joining
   its vertex's fan) are taken back, in priority order;
5. faces are oriented consistently by a breadth-first walk over shared edges from each
   component's most preferred face; a face contradicting the walk (a Möbius-like
   component) is dropped (*non-orientable*) and steps 4-5 repeat;
6. a closed component (no boundary edge) is turned outward (signed volume > 0); an open
   one keeps the orientation that most of its input faces had.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import InvalidDataError
from ..geometry import check_finite, index_dtype, real_points
from ..graph_kernels import uf_find
from ..interop import coerce_vertices_faces
from ..mesh_topology import as_faces, uf_union
from ..tie_order import stable_argsort

__all__ = ["RepairReport", "longest_edges_squared", "make_manifold"]

# why a face was dropped (RepairReport.reason); 0 = kept
KEPT, DEGENERATE, DUPLICATE, OVERSHARED_EDGE, NONMANIFOLD_VERTEX, NONORIENTABLE = range(6)
_REASONS = ("kept", "degenerate", "duplicate", "overshared_edge", "nonmanifold_vertex", "nonorientable")


@dataclass(frozen=True, eq=False)
class RepairReport:
    """What :func:`make_manifold` changed.

    - ``kept (k,) int64``: ascending indices of the input faces kept; output face ``i`` is
      input face ``kept[i]``, reversed when ``flipped[i]``;
    - ``flipped (k,) bool``: kept faces whose orientation was reversed;
    - ``reason (m,) int8``: per input face, 0 = kept, else why it was dropped: 1 degenerate,
      2 duplicate, 3 over-shared edge, 4 non-manifold vertex, 5 non-orientable;
    - ``components``, ``closed_components``: edge-connected components of the result,
      and how many of them have no boundary edge;
    - ``rounds``: passes of steps 4-5 needed;
    - ``component (k,) int64``: the edge-connected component of each output face, numbered
      ``0 .. components - 1``.
    """

    kept: np.ndarray
    flipped: np.ndarray
    reason: np.ndarray
    components: int
    closed_components: int
    rounds: int
    component: np.ndarray

    def counts(self) -> dict[str, int]:
        """Faces dropped per reason, and faces flipped."""
        tally = np.bincount(self.reason, minlength=len(_REASONS))
        out = {name: int(tally[i]) for i, name in enumerate(_REASONS) if i}
        out["flipped"] = int(self.flipped.sum())
        return out

    @property
    def dropped(self) -> int:
        """Number of input faces not kept."""
        return len(self.reason) - len(self.kept)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (counts, not the index arrays)."""
        return {
            "faces_in": len(self.reason),
            "faces_kept": len(self.kept),
            "dropped": self.counts() | {"total": self.dropped},
            "components": self.components,
            "closed_components": self.closed_components,
            "rounds": self.rounds,
        }

    def summary_lines(self) -> list[str]:
        """Human-readable lines, e.g. for the CLI."""
        c = self.counts()
        drops = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in c.items() if k != "flipped" and v)
        return [
            f"repair: kept {len(self.kept)} of {len(self.reason)} faces" + (f" (dropped {drops})" if drops else ""),
            f"repair: flipped {c['flipped']} faces; {self.components} components, {self.closed_components} closed",
        ]


# ----------------------------------------------------------------------------- kernels


@njit(cache=True)
def longest_edges_squared(verts, faces):
    """``(m,) float64``: squared length of each face's longest edge."""
    out = np.empty(faces.shape[0])
    for f in range(faces.shape[0]):
        best = 0.0
        for k in range(3):
            a, b = faces[f, k], faces[f, k + 1 if k < 2 else 0]
            d = 0.0
            for c in range(3):
                t = verts[a, c] - verts[b, c]
                d += t * t
            best = max(best, d)
        out[f] = best
    return out


@njit(cache=True)
def _edge_ids(faces, n):
    """Number the undirected edges of ``faces (m, 3)`` (int32 or int64) on ``n`` vertices:
    ``(face_edges (m, 3), n_edges)``, ``face_edges[f, k]`` (faces' dtype) the edge of
    half-edge ``k`` of face ``f``, -1 for a degenerate face. Only the ids, which is all
    repair needs: the half-edges bucketed by their smaller vertex (a counting sort), each
    bucket's larger vertices numbered through a stamp array, no sort within a bucket and no
    edge list or CSR (bunny, 69k faces: about 3 ms against 7 ms for
    :func:`~scanmesh.mesh_topology.edge_faces`, measured)."""
    m = faces.shape[0]
    start = np.zeros(n + 1, np.int64)
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if a != b and b != c and a != c:
            start[min(a, b) + 1] += 1
            start[min(b, c) + 1] += 1
            start[min(c, a) + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    half = np.empty(start[n], faces.dtype)
    other = np.empty(start[n], faces.dtype)
    fill = start[:-1].copy()
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if a == b or b == c or a == c:
            continue
        for k in range(3):
            u, w = faces[f, k], faces[f, k + 1 if k < 2 else 0]
            lo = min(u, w)
            half[fill[lo]] = 3 * f + k
            other[fill[lo]] = max(u, w)
            fill[lo] += 1
    face_edges = np.full((m, 3), -1, faces.dtype)
    stamp = np.full(n, -1, faces.dtype)
    ident = np.empty(n, faces.dtype)
    t = 0
    for v in range(n):
        for p in range(start[v], start[v + 1]):
            w = other[p]
            if stamp[w] != v:
                stamp[w] = v
                ident[w] = t
                t += 1
            face_edges[half[p] // 3, half[p] % 3] = ident[w]
    return face_edges, t


@njit(cache=True)
def _same_vertices(faces, f, g):
    a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
    for k in range(3):
        x = faces[g, k]
        if x != a and x != b and x != c:
            return False
    return True


@njit(cache=True)
def _has_twin(faces, face_edges, slots, reason, f):
    """Does a kept face on ``f``'s first edge have the same three vertices as ``f``?"""
    e0 = face_edges[f, 0]
    for s in range(2):
        h = slots[e0, s]
        if h >= 0 and reason[h // 3] == KEPT and _same_vertices(faces, f, h // 3):
            return True
    return False


@njit(cache=True)
def _greedy_edges(faces, face_edges, n_edges, order, reason):
    """Steps 1-3 in the order ``order``. Returns ``slots (e, 2)``, the half-edges ``3 f + k``
    of the faces kept on each edge (-1 = none; a face dropped later stays in its slots), and
    ``twin (3m,)``, for each half-edge of a kept face that of the other kept face on its
    edge (-1 = none; meaningful while both faces are kept)."""
    slots = np.full((n_edges, 2), -1, faces.dtype)
    twin = np.full(3 * faces.shape[0], -1, faces.dtype)
    for f in order:
        if face_edges[f, 0] < 0:
            reason[f] = DEGENERATE
            continue
        if _has_twin(faces, face_edges, slots, reason, f):
            reason[f] = DUPLICATE
            continue
        if slots[face_edges[f, 0], 1] >= 0 or slots[face_edges[f, 1], 1] >= 0 or slots[face_edges[f, 2], 1] >= 0:
            reason[f] = OVERSHARED_EDGE
            continue
        for k in range(3):
            e = face_edges[f, k]
            if slots[e, 0] < 0:
                slots[e, 0] = 3 * f + k
            else:
                slots[e, 1] = 3 * f + k
                twin[3 * f + k] = slots[e, 0]
                twin[slots[e, 0]] = 3 * f + k
    return slots, twin


@njit(cache=True)
def _partner(twin, reason, h):
    """The half-edge of the other kept face on the edge of half-edge ``h`` (of a kept
    face), or -1."""
    o = twin[h]
    if o < 0 or reason[o // 3] != KEPT:
        return -1
    return o


@njit(cache=True)
def _turn(faces, twin, reason, v, h):
    """One step around vertex ``v`` in its fan: leaving a kept face through its half-edge
    ``h`` (an edge at ``v``), the half-edge at ``v`` through which the next face is left,
    or -1 at the fan's boundary."""
    o = _partner(twin, reason, h)
    if o < 0:
        return -1
    g, j = o // 3, o % 3
    if faces[g, j] == v:
        return 3 * g + (j - 1 if j else 2)
    return 3 * g + (j + 1 if j < 2 else 0)


@njit(cache=True)
def _fan_size(faces, twin, reason, c, mark, tag):
    """The number of faces in the fan of kept corner ``c = 3 f + k`` at its vertex, found by
    walking around the vertex; with ``tag >= 0`` they are marked ``mark[face] = tag``."""
    f, k = c // 3, c % 3
    v = faces[f, k]
    count = 1
    if tag >= 0:
        mark[f] = tag
    for h0 in (c, 3 * f + (k - 1 if k else 2)):
        h = _turn(faces, twin, reason, v, h0)
        while h >= 0 and h // 3 != f:
            count += 1
            if tag >= 0:
                mark[h // 3] = tag
            h = _turn(faces, twin, reason, v, h)
        if h >= 0:  # back at f: a closed fan
            break
    return count


@njit(cache=True)
def _fan_forest(faces, twin, reason):
    """``parent (3m,)`` (faces' dtype): a union-find forest over the corners ``3 f + k``
    joining the corners of two kept faces at the ends of an edge they share; a fan's root
    is its smallest corner. (One edge after another, independent steps: on the bunny about
    4x faster than walking around every vertex, whose steps each wait for the memory read
    of the one before.)"""
    parent = np.empty(3 * faces.shape[0], faces.dtype)
    for c in range(parent.shape[0]):
        parent[c] = c
    for h in range(twin.shape[0]):
        o = twin[h]
        if o < h or reason[h // 3] != KEPT or reason[o // 3] != KEPT:
            continue
        f, k, g, j = h // 3, h % 3, o // 3, o % 3
        k1, j1 = 3 * f + (k + 1 if k < 2 else 0), 3 * g + (j + 1 if j < 2 else 0)
        if faces[g, j] == faces[f, k]:  # the edge runs the same way in both faces
            uf_union(parent, h, o)
            uf_union(parent, k1, j1)
        else:
            uf_union(parent, h, j1)
            uf_union(parent, k1, o)
    return parent


@njit(cache=True)
def _corner_lists(faces, reason, pick):
    """``(start (n + 1,), corners)``: the kept corners ``3 f + k`` at each vertex with
    ``pick (n,) bool``, those of vertex ``v`` at ``corners[start[v]:start[v + 1]]``."""
    n = pick.shape[0]
    start = np.zeros(n + 1, np.int64)
    for f in range(faces.shape[0]):
        if reason[f] == KEPT:
            for k in range(3):
                if pick[faces[f, k]]:
                    start[faces[f, k] + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    corners = np.empty(start[n], np.int64)
    fill = start[:-1].copy()
    for f in range(faces.shape[0]):
        if reason[f] == KEPT:
            for k in range(3):
                v = faces[f, k]
                if pick[v]:
                    corners[fill[v]] = 3 * f + k
                    fill[v] += 1
    return start, corners


@njit(cache=True)
def _drop_light_fans(reason, start, corners, fan, order):
    """At each vertex, drop the faces of all its fans but the heaviest (most faces, then
    the face earliest in ``order``): the corners of vertex ``v`` are
    ``corners[start[v]:start[v + 1]]``, ``fan`` labels each one's fan. Returns the faces
    dropped, ``(d,) int64``."""
    m = reason.shape[0]
    rank = np.empty(m, np.int64)
    rank[order] = np.arange(m)
    losers = np.empty(corners.shape[0], np.int64)
    n_losers = 0
    for v in range(start.shape[0] - 1):
        if start[v + 1] - start[v] < 2:
            continue
        here, label = corners[start[v] : start[v + 1]], fan[start[v] : start[v + 1]]
        by_fan = np.argsort(label)
        # the fans as runs of equal labels
        win, win_size, win_rank = -1, 0, m
        i = 0
        while i < len(here):
            j, best = i, m
            while j < len(here) and label[by_fan[j]] == label[by_fan[i]]:
                best = min(best, rank[here[by_fan[j]] // 3])
                j += 1
            if j - i > win_size or (j - i == win_size and best < win_rank):
                win, win_size, win_rank = label[by_fan[i]], j - i, best
            i = j
        for i in range(len(here)):
            if label[i] != win:
                losers[n_losers] = here[i] // 3
                n_losers += 1
    dropped = np.empty(n_losers, np.int64)
    d = 0
    for f in losers[:n_losers]:
        if reason[f] == KEPT:
            reason[f] = NONMANIFOLD_VERTEX
            dropped[d] = f
            d += 1
    return dropped[:d]


@njit(cache=True)
def _prune_fans(faces, twin, reason, order, n):
    """Step 4 once over all vertices: group kept corners into fans; at a vertex with
    several fans drop the faces of all but the heaviest (most faces, then the face
    earliest in ``order``). Returns the faces dropped, ``(d,) int64``."""
    parent = _fan_forest(faces, twin, reason)
    fans = np.zeros(n, np.int64)
    for f in range(faces.shape[0]):
        if reason[f] == KEPT:
            for k in range(3):
                if parent[3 * f + k] == 3 * f + k:
                    fans[faces[f, k]] += 1
    several = fans > 1
    if not several.any():
        return np.zeros(0, np.int64)
    start, corners = _corner_lists(faces, reason, several)
    fan = np.empty(corners.shape[0], np.int64)
    for p in range(corners.shape[0]):
        fan[p] = uf_find(parent, corners[p])
    return _drop_light_fans(reason, start, corners, fan, order)


@njit(cache=True)
def _vertices_of(faces, dropped, n):
    """``(n,) bool``: the vertices of the faces ``dropped``."""
    out = np.zeros(n, np.bool_)
    for f in dropped:
        for k in range(3):
            out[faces[f, k]] = True
    return out


@njit(cache=True)
def _prune_fans_at(faces, twin, reason, order, dropped, n):
    """Step 4 again after the faces ``dropped`` went: as :func:`_prune_fans`, at their
    vertices only (the others' fans did not change), the fans found by walking around
    each vertex."""
    start, corners = _corner_lists(faces, reason, _vertices_of(faces, dropped, n))
    mark = np.full(faces.shape[0], -1, np.int64)
    fan = np.empty(corners.shape[0], np.int64)
    tag = np.int64(0)  # not a literal: numba would compile _fan_size for Literal[int](0) too
    for v in range(n):
        base = tag
        for p in range(start[v], start[v + 1]):
            if mark[corners[p] // 3] < base:
                _fan_size(faces, twin, reason, corners[p], mark, tag)
                tag += 1
            fan[p] = mark[corners[p] // 3]
    return _drop_light_fans(reason, start, corners, fan, order)


@njit(cache=True)
def _several_fans(faces, twin, reason, dropped, n):
    """Whether a vertex of the faces ``dropped (d,) int64`` has its kept faces in more than
    one fan."""
    start, corners = _corner_lists(faces, reason, _vertices_of(faces, dropped, n))
    none = np.zeros(0, np.int64)
    for v in range(n):
        count = start[v + 1] - start[v]
        if count > 1 and _fan_size(faces, twin, reason, corners[start[v]], none, np.int64(-1)) != count:
            return True
    return False


def _prune_all_fans(faces, twin, reason, order, n):
    """Step 4 until every vertex has one fan. Dropping a face changes the fans of its own
    vertices only, so after the first pass only those are looked at again."""
    dropped = _prune_fans(faces, twin, reason, order, n)
    while len(dropped) and _several_fans(faces, twin, reason, dropped, n):
        dropped = _prune_fans_at(faces, twin, reason, order, dropped, n)


@njit(cache=True)
def _alive(slots, reason, e):
    """Number of kept faces on edge ``e``."""
    a, b = slots[e, 0], slots[e, 1]
    return int(a >= 0 and reason[a // 3] == KEPT) + int(b >= 0 and reason[b // 3] == KEPT)


@njit(cache=True)
def _reinsert(faces, face_edges, slots, twin, reason, order, n):
    """Step 4b: in ``order``, take back faces dropped in steps 3-4 that now fit: each edge
    has at most one kept face, no kept face has the same vertices, and at each corner the
    face touches the vertex's (single) fan through an edge, or the vertex has no face.
    Updates ``slots`` and ``twin``; returns the number taken back."""
    at = np.zeros(n, np.int64)
    for f in range(faces.shape[0]):
        if reason[f] == KEPT:
            for k in range(3):
                at[faces[f, k]] += 1
    added = 0
    for f in order:
        if reason[f] != OVERSHARED_EDGE and reason[f] != NONMANIFOLD_VERTEX:
            continue
        fits = True
        for k in range(3):
            if _alive(slots, reason, face_edges[f, k]) > 1:
                fits = False
        if _has_twin(faces, face_edges, slots, reason, f):
            fits = False
        for k in range(3):
            if at[faces[f, k]] and not _alive(slots, reason, face_edges[f, k]) and not _alive(slots, reason, face_edges[f, k - 1 if k else 2]):
                fits = False
        if not fits:
            continue
        for k in range(3):
            e = face_edges[f, k]
            h = 3 * f + k
            twin[h] = -1
            for s in range(2):
                if slots[e, s] >= 0 and reason[slots[e, s] // 3] == KEPT:
                    twin[h] = slots[e, s]
                    twin[slots[e, s]] = h
            # the slot f had (it is not its own neighbour), else one without a kept face
            s = 1 if slots[e, 1] == h else 0 if slots[e, 0] < 0 or reason[slots[e, 0] // 3] != KEPT else 1
            slots[e, s] = h
            at[faces[f, k]] += 1
        reason[f] = KEPT
        added += 1
    return added


@njit(cache=True)
def _orient(verts, faces, twin, reason, order, flip, label):
    """Steps 5-6 once: breadth-first orientation from each component's first face in
    ``order``, filling ``flip`` and ``label``; the later face of every edge the walk cannot
    make consistent is dropped (reason 5). Returns ``(components, dropped, closed (c,) bool,
    turn (c,) bool)``; ``turn`` marks the components to reverse as a whole: closed ones whose
    signed volume is negative (float64, about a vertex of the component), open ones that
    the walk reversed for more than half of their faces."""
    m = faces.shape[0]
    label[:] = -1
    queue = np.empty(m, faces.dtype)
    closed = np.ones(m, np.bool_)
    turn = np.zeros(m, np.bool_)
    c = 0
    dropped = 0
    for s in order:
        if reason[s] != KEPT or label[s] >= 0:
            continue
        label[s] = c
        flip[s] = False
        head, tail = 0, 1
        queue[0] = s
        o = faces[s, 0]
        volume = 0.0
        flipped = 0
        while head < tail:
            f = queue[head]
            head += 1
            if reason[f] != KEPT:
                continue
            flipped += flip[f]
            a, b, e = faces[f, 0], faces[f, 1], faces[f, 2]
            ux, uy, uz = verts[a, 0] - verts[o, 0], verts[a, 1] - verts[o, 1], verts[a, 2] - verts[o, 2]
            vx, vy, vz = verts[b, 0] - verts[o, 0], verts[b, 1] - verts[o, 1], verts[b, 2] - verts[o, 2]
            wx, wy, wz = verts[e, 0] - verts[o, 0], verts[e, 1] - verts[o, 1], verts[e, 2] - verts[o, 2]
            det = ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx)
            volume += -det if flip[f] else det
            for k in range(3):
                h = _partner(twin, reason, 3 * f + k)
                if h < 0:
                    closed[c] = False
                    continue
                # the shared edge runs the same way in g as in f: they disagree unless exactly one is flipped
                g = h // 3
                same = faces[g, h % 3] == faces[f, k]
                if label[g] < 0:
                    label[g] = c
                    flip[g] = flip[f] ^ same
                    queue[tail] = g
                    tail += 1
                elif (flip[g] ^ flip[f]) != same:
                    reason[g] = NONORIENTABLE
                    dropped += 1
        turn[c] = volume < 0.0 if closed[c] else 2 * flipped > tail
        c += 1
    return c, dropped, closed[:c], turn[:c]


@njit(cache=True)
def _gather(faces, reason, flip, label, turn):
    """The kept faces in input order, each reversed when ``flip[f] ^ turn[label[f]]``:
    ``(faces (k, 3), kept (k,) int64, flipped (k,) bool, component (k,) int64)``."""
    k = 0
    for f in range(faces.shape[0]):
        k += reason[f] == KEPT
    out = np.empty((k, 3), faces.dtype)
    kept = np.empty(k, np.int64)
    flipped = np.empty(k, np.bool_)
    component = np.empty(k, np.int64)
    i = 0
    for f in range(faces.shape[0]):
        if reason[f] != KEPT:
            continue
        kept[i], component[i] = f, label[f]
        flipped[i] = flip[f] ^ turn[label[f]]
        out[i, 0], out[i, 1], out[i, 2] = (faces[f, 2], faces[f, 1], faces[f, 0]) if flipped[i] else (faces[f, 0], faces[f, 1], faces[f, 2])
        i += 1
    return out, kept, flipped, component


# ----------------------------------------------------------------------------- public API


def _priority_order(verts: np.ndarray, faces: np.ndarray, priority) -> np.ndarray:
    if priority is None:
        # default: shorter longest edge first (long edges are the usual spurious bridges)
        return stable_argsort(longest_edges_squared(verts, faces))
    pr = np.asarray(priority, dtype=np.float64)
    if pr.shape != (len(faces),):
        raise InvalidDataError(f"priority must have shape ({len(faces)},), one value per face, got {pr.shape}")
    if not np.all(np.isfinite(pr)):
        raise InvalidDataError(f"priority has a non-finite value at face {int(np.flatnonzero(~np.isfinite(pr))[0])}")
    return stable_argsort(-pr)


def _compact(given, faces: np.ndarray, n: int) -> np.ndarray:
    """The checked ``faces (m, 3) int64`` as int32 when every vertex index and half-edge id
    ``3 f + k`` fits (the kernels' tables then take half the memory: bunny 20% faster),
    reusing ``given`` when it already is that."""
    if max(n, 3 * len(faces)) >= 2**31:
        return faces
    given = np.asarray(given)
    if given.dtype == np.int32 and given.flags.c_contiguous and given.shape == faces.shape:
        return given
    return faces.astype(np.int32)


def make_manifold(vertices, faces=None, *, priority=None) -> tuple[np.ndarray, RepairReport]:
    """An oriented 2-manifold subset of ``faces``, and a :class:`RepairReport`.

    Parameters
    ----------
    vertices : ``(n, 3)`` float, finite (or a trimesh, Open3D or PyVista object: its
        vertices); used for the default priority and the outward test. A mesh (scanmesh's,
        trimesh's, Open3D's, PyVista's) with ``faces`` None gives both.
    faces : ``(m, 3)`` int vertex indices, any orientation.
    priority : optional ``(m,)`` float; higher is kept first when faces compete (ties: input
        order). Default: shorter longest edge first.

    Returns
    -------
    ``faces (k, 3)`` (int32, or int64 for ``n >= 2**31``): the kept faces in input order,
    some reversed, such that every edge lies in at most two faces, every vertex's faces
    form one fan, no face repeats a vertex or another face's vertex set, each
    edge-connected component is consistently oriented, closed components are CCW seen from
    outside (positive signed volume, summed in float64 about one of its vertices)
    and open ones keep their input majority orientation.
    """
    vertices, faces = coerce_vertices_faces(vertices, faces, "make_manifold")
    verts = real_points(vertices, dims=(3,), caller="make_manifold")
    check_finite(verts, "make_manifold")
    n = len(verts)
    arr = _compact(faces, as_faces(faces, n), n)
    m = len(arr)
    reason = np.zeros(m, np.int8)
    flip = np.zeros(m, np.bool_)
    label = np.empty(m, arr.dtype)
    if m == 0:
        empty = np.empty(0, np.int64)
        return np.empty((0, 3), index_dtype(n)), RepairReport(empty, np.empty(0, np.bool_), reason, 0, 0, 0, empty)
    order = _priority_order(verts, arr, priority)
    face_edges, n_edges = _edge_ids(arr, n)
    slots, twin = _greedy_edges(arr, face_edges, n_edges, order, reason)
    rounds = 0
    while True:
        rounds += 1
        _prune_all_fans(arr, twin, reason, order, n)
        _reinsert(arr, face_edges, slots, twin, reason, order, n)
        count, dropped, closed, turn = _orient(verts, arr, twin, reason, order, flip, label)
        if not dropped:
            break
    out, kept, flip_kept, component = _gather(arr, reason, flip, label, turn)
    report = RepairReport(kept, flip_kept, reason, int(count), int(closed.sum()), rounds, component)
    return out.astype(index_dtype(n), copy=False), report
