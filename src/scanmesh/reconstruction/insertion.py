"""Putting back the points a reconstruction left out.

Where the tangent-plane rings fail (thin parts, creases, saddles, a hoof's flat sole whose
normals came out wrong), manifold repair drops faces, tiny components are dropped and hole
filling closes the gaps from the loops' own vertices: points there end up in no face.
:func:`insert_points` puts each such point back: it splits the mesh face nearest to it in
three (or, lying exactly on one of its edges, that edge and the face across), then flips
the edges around it until each is Delaunay in the surface (the two angles facing it sum to
at most 180 degrees), as incremental Delaunay insertion does in the plane. A flip is
refused when it would repeat an edge or fold the surface (:data:`MAX_FOLD_DEGREES`). The
mesh stays an oriented manifold and every point lands on the surface where the reference
has it: the tip the tangent rings cut off, a crease they bridged. Outliers
(:data:`OUTLIER_SPACINGS`) stay out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from ..hull.hull3d import collinear3
from ..metrics.distance import closest_on_triangle

# a flip may leave the two faces at the edge at most this far from coplanar, or no farther
# apart than they were
MAX_FOLD_DEGREES = 30.0
# flips allowed per edge handed to the flipping (each flip makes the angles facing an edge
# sum to less; the bound guards against rounding cycles on a curved surface)
FLIPS_PER_EDGE = 8
# a point farther from the mesh, when its turn comes, than this many spacings of its
# neighbours (the median over its 6 nearest points of their mean distance to their own 6
# nearest) is an outlier and stays out: a stray return lies far from points that lie close
# together; a point in a sparsely sampled part is as far from its neighbours as they are
# from theirs. Measured 2026-12-25: the points left out on the shared models lay at most
# 4.2 spacings from the mesh (dragon_small)
OUTLIER_SPACINGS = 8.0


@dataclass(eq=False)
class InsertionReport:
    """What :func:`insert_points` did: ``inserted`` points, ``flips`` made, and
    ``left_out``, the points it did not place, by reason: ``"outlier"`` (farther than
    :data:`OUTLIER_SPACINGS` spacings from the mesh when its turn came),
    ``"degenerate"`` (every face near it lies on a line with it), ``"isolated"`` (no face
    near it or its nearest mesh points: the mesh has none, or only such faces)."""

    inserted: int = 0
    flips: int = 0
    left_out: dict = field(default_factory=dict)


def insert_points(points: np.ndarray, faces: np.ndarray, nbr: np.ndarray, candidates: np.ndarray,
                  spacing: np.ndarray, flip_first: np.ndarray | None = None) -> tuple[np.ndarray, InsertionReport]:
    """``faces (m, 3)`` of an oriented manifold through ``points (n, 3) float64`` with each
    point of ``candidates`` (distinct indices in no face) inserted, and what was done.
    ``nbr (n, k) int64``: each point's nearest neighbours, itself first; ``spacing (n,)``:
    each point's mean distance to its 6 nearest (the outlier rule's unit, taken over a
    point's neighbours). ``flip_first``: faces (indices into ``faces``) whose edges are
    flipped to Delaunay before (hole fills).
    Points are taken nearest to the mesh first, so a cluster of them grows in from its rim;
    a point with no face near waits for its neighbours, and when none of those comes, its
    nearest points in the mesh stand in for them. A point on an edge splits the edge. A new
    face array (``faces``' dtype): the surviving faces in their order, then the new ones."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    candidates = np.asarray(candidates, np.int64)
    near = np.ascontiguousarray(nbr[:, 1:], dtype=np.int64)
    n = len(points)
    if near.size and (near.min() < 0 or near.max() >= n):
        raise ValueError(f"insert_points: neighbour indices must lie in [0, {n}), got {near.min()} .. {near.max()}")
    if len(candidates) and (len(np.unique(candidates)) != len(candidates) or np.isin(candidates, faces).any()):
        raise ValueError("insert_points: the candidates must be distinct points that are in no face")
    report = InsertionReport()
    first = np.empty(0, np.int64) if flip_first is None else np.asarray(flip_first, np.int64)
    if not len(faces):
        if len(candidates):
            report.left_out["isolated"] = len(candidates)
        return faces, report
    if not len(candidates) and not len(first):
        return faces, report
    limit = (OUTLIER_SPACINGS * np.median(np.asarray(spacing, np.float64)[near[:, :6]], axis=1)) ** 2 if near.size else np.full(n, np.inf)
    fold = np.cos(np.radians(MAX_FOLD_DEGREES))
    state = np.zeros(n, np.int8)
    out, flips = _insert_all(points, np.ascontiguousarray(faces, dtype=np.int64), near, candidates, first,
                             limit, state, fold, FLIPS_PER_EDGE)
    report.flips += int(flips)
    left = candidates
    while len(left := left[state[left] == _WAITING]):
        # what is left has no face among its nearest neighbours, however many were placed:
        # its nearest points in the mesh stand in for them
        used = np.zeros(n, np.bool_)
        used[out.reshape(-1)] = True
        mesh_points = np.flatnonzero(used)
        k = min(near.shape[1], len(mesh_points))
        table = near.copy()
        nearest = cKDTree(points[mesh_points]).query(points[left], k=k)[1].reshape(len(left), k)
        table[left] = mesh_points[nearest][:, np.arange(near.shape[1]) % k]
        before = int((state == _INSERTED).sum())
        out, flips = _insert_all(points, out, table, left, first[:0], limit, state, fold, FLIPS_PER_EDGE)
        report.flips += int(flips)
        if int((state == _INSERTED).sum()) == before:
            break
    report.inserted = int((state[candidates] == _INSERTED).sum())
    for code, reason in ((_OUTLIER, "outlier"), (_DEGENERATE, "degenerate"), (_WAITING, "isolated")):
        count = int((state[candidates] == code).sum())
        if count:
            report.left_out[reason] = count
    return out.astype(faces.dtype), report


_WAITING, _INSERTED, _OUTLIER, _DEGENERATE = 0, 1, 2, 3


@njit(cache=True)
def _fan(v, head, nxt, alive, out):
    """The alive faces at vertex ``v`` into ``out`` (as long as the most a vertex can hold);
    their count."""
    k = 0
    e = head[v]
    while e >= 0:
        f = e // 3
        if alive[f]:
            out[k] = f
            k += 1
        e = nxt[e]
    return k


@njit(cache=True)
def _add(rows, alive, head, nxt, count, a, b, c):
    """Append face ``(a, b, c)`` as row ``count``; the new count."""
    rows[count, 0], rows[count, 1], rows[count, 2] = a, b, c
    alive[count] = True
    for j in range(3):
        v = rows[count, j]
        e = 3 * count + j
        nxt[e] = head[v]
        head[v] = e
    return count + 1


@njit(cache=True)
def _holds(rows, f, v):
    return rows[f, 0] == v or rows[f, 1] == v or rows[f, 2] == v


@njit(cache=True)
def _third(rows, f, u, v):
    for j in range(3):
        if rows[f, j] != u and rows[f, j] != v:
            return rows[f, j]
    return -1


@njit(cache=True)
def _nearest(points, rows, head, nxt, alive, used, near, p, fan):
    """The face nearest to point ``p`` among the faces at its neighbours ``near`` that are
    in the mesh, and its squared distance; (-1, inf) when there is none."""
    best, best_d = -1, np.inf
    px, py, pz = points[p, 0], points[p, 1], points[p, 2]
    for q in near:
        if not used[q]:
            continue
        for i in range(_fan(q, head, nxt, alive, fan)):
            f = fan[i]
            a, b, c = rows[f, 0], rows[f, 1], rows[f, 2]
            x, y, z = closest_on_triangle(px, py, pz, points[a, 0], points[a, 1], points[a, 2],
                                          points[b, 0], points[b, 1], points[b, 2], points[c, 0], points[c, 1], points[c, 2])
            d = (x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2
            if (d < best_d or (d == best_d and f < best)) and _on_edge(points, rows, f, p) != -2:
                best, best_d = f, d
    return best, best_d


@njit(cache=True)
def _on_edge(points, rows, f, p):
    """How splitting face ``f`` at ``p`` goes: -1 into three faces; ``j`` (0-2) along its
    edge ``rows[f, j] -> rows[f, j + 1]``, which ``p`` lies strictly inside; -2 not at all
    (``p`` on an edge's line outside it, or on a corner: a face of zero area)."""
    for j in range(3):
        a, b = rows[f, j], rows[f, (j + 1) % 3]
        if collinear3(points, a, b, p):
            inside = True
            for axis in range(3):
                lo, hi = min(points[a, axis], points[b, axis]), max(points[a, axis], points[b, axis])
                inside &= lo <= points[p, axis] <= hi
            same = True
            for axis in range(3):
                same &= points[p, axis] == points[a, axis] or points[p, axis] == points[b, axis]
            return j if inside and not same else -2
    return -1


@njit(cache=True)
def _angle(ax, ay, az, bx, by, bz):
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), ax * bx + ay * by + az * bz)


@njit(cache=True)
def _normal(points, a, b, c):
    ux, uy, uz = points[b, 0] - points[a, 0], points[b, 1] - points[a, 1], points[b, 2] - points[a, 2]
    vx, vy, vz = points[c, 0] - points[a, 0], points[c, 1] - points[a, 1], points[c, 2] - points[a, 2]
    return uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx


@njit(cache=True)
def _cos_between(points, a, b, c, d, e, f):
    """Cosine between the normals of faces ``(a, b, c)`` and ``(d, e, f)`` (-1 if one has none)."""
    x1, y1, z1 = _normal(points, a, b, c)
    x2, y2, z2 = _normal(points, d, e, f)
    length = np.sqrt((x1 * x1 + y1 * y1 + z1 * z1) * (x2 * x2 + y2 * y2 + z2 * z2))
    return (x1 * x2 + y1 * y2 + z1 * z2) / length if length > 0 else -1.0


@njit(cache=True)
def _flip_pays(points, w, u, v, d, fold_cos):
    """Faces ``(w, u, v)`` and ``(v, u, d)`` turned into ``(w, u, d)`` and ``(w, d, v)`` pay: the
    angles facing ``u v`` sum above 180 degrees, the new pair folds no more than
    ``fold_cos`` allows or than the old pair did, and neither new face turns its back on
    the old pair (a quad that is not convex)."""
    P, U, V, D = points[w], points[u], points[v], points[d]
    at_w = _angle(U[0] - P[0], U[1] - P[1], U[2] - P[2], V[0] - P[0], V[1] - P[1], V[2] - P[2])
    at_d = _angle(U[0] - D[0], U[1] - D[1], U[2] - D[2], V[0] - D[0], V[1] - D[1], V[2] - D[2])
    if at_w + at_d <= np.pi:
        return False
    x1, y1, z1 = _normal(points, w, u, v)
    x2, y2, z2 = _normal(points, v, u, d)
    sx, sy, sz = x1 + x2, y1 + y2, z1 + z2
    for a, b, c in ((w, u, d), (w, d, v)):
        nx, ny, nz = _normal(points, a, b, c)
        if nx * sx + ny * sy + nz * sz <= 0:
            return False
    old = _cos_between(points, w, u, v, v, u, d)
    return _cos_between(points, w, u, d, w, d, v) >= min(old, fold_cos)


@njit(cache=True)
def _flip_all(points, rows, alive, head, nxt, count, stack, top, budget, fold_cos, fan):
    """Flip the edges on ``stack[:top]`` (rows ``face, u, v``: the edge ``u -> v`` of ``face``),
    and those each flip exposes, to Delaunay where it pays; (the new row count, flips made)."""
    flips = 0
    while top > 0 and flips < budget:
        top -= 1
        t, u, v = stack[top, 0], stack[top, 1], stack[top, 2]
        if not alive[t]:
            continue
        j = 0 if rows[t, 0] == u else (1 if rows[t, 1] == u else 2)
        if rows[t, j] != u or rows[t, (j + 1) % 3] != v:
            continue
        w = rows[t, (j + 2) % 3]
        n_u = _fan(u, head, nxt, alive, fan)
        g, across = -1, 0
        for i in range(n_u):
            if fan[i] != t and _holds(rows, fan[i], v):
                g = fan[i]
                across += 1
        if across != 1:
            continue  # a border edge
        d = _third(rows, g, u, v)
        if n_u <= 3 or _fan(v, head, nxt, alive, fan) <= 3:
            continue  # u or v would keep two faces only
        w_d = False
        for i in range(_fan(d, head, nxt, alive, fan)):
            w_d |= _holds(rows, fan[i], w)
        if w_d or not _flip_pays(points, w, u, v, d, fold_cos):
            continue
        alive[t] = False
        alive[g] = False
        a = count
        count = _add(rows, alive, head, nxt, count, w, u, d)
        count = _add(rows, alive, head, nxt, count, w, d, v)
        if top + 4 > stack.shape[0]:
            grown = np.empty((2 * stack.shape[0] + 4, 3), np.int64)
            grown[:top] = stack[:top]
            stack = grown
        for x, y, z in ((a, w, u), (a, u, d), (a + 1, d, v), (a + 1, v, w)):
            stack[top, 0], stack[top, 1], stack[top, 2] = x, y, z
            top += 1
        flips += 1
    return count, flips


@njit(cache=True)
def _split(rows, alive, head, nxt, count, f, p, j, stack, fan):
    """Split face ``f`` at ``p``: in three (``j = -1``), or along its edge ``j`` together with
    the face across it; the link edges facing ``p`` go on ``stack``. (count, stack top)."""
    top = 0
    if j < 0:
        a, b, c = rows[f, 0], rows[f, 1], rows[f, 2]
        alive[f] = False
        for u, v in ((a, b), (b, c), (c, a)):
            stack[top, 0], stack[top, 1], stack[top, 2] = count, u, v
            top += 1
            count = _add(rows, alive, head, nxt, count, p, u, v)
        return count, top
    u, v, w = rows[f, j], rows[f, (j + 1) % 3], rows[f, (j + 2) % 3]
    alive[f] = False
    g = -1
    for i in range(_fan(u, head, nxt, alive, fan)):
        if _holds(rows, fan[i], v):
            g = fan[i]
    for x, y in ((v, w), (w, u)):
        stack[top, 0], stack[top, 1], stack[top, 2] = count, x, y
        top += 1
        count = _add(rows, alive, head, nxt, count, p, x, y)
    if g >= 0:
        d = _third(rows, g, u, v)
        alive[g] = False
        for x, y in ((u, d), (d, v)):
            stack[top, 0], stack[top, 1], stack[top, 2] = count, x, y
            top += 1
            count = _add(rows, alive, head, nxt, count, p, x, y)
    return count, top


@njit(cache=True)
def _insert_all(points, faces, near, candidates, flip_first, limit, state, fold_cos, flips_per_edge):
    """Kernel of :func:`insert_points` (``near``: the neighbour table without self; ``limit
    (n,)``: the outlier rule's squared distance for each point). Marks each candidate in ``state (n,) int8``
    (waiting, inserted, outlier, degenerate); (faces, flips made)."""
    n, m, c = points.shape[0], faces.shape[0], candidates.shape[0]
    budget = flips_per_edge * 4 * (c + flip_first.shape[0]) + 1
    capacity = m + 4 * c + 2 * budget
    rows = np.empty((capacity, 3), np.int64)
    alive = np.zeros(capacity, np.bool_)
    head = np.full(n, -1, np.int64)
    nxt = np.empty(3 * capacity, np.int64)
    used = np.zeros(n, np.bool_)
    count = 0
    degree = np.zeros(n, np.int64)
    for f in range(m):
        count = _add(rows, alive, head, nxt, count, faces[f, 0], faces[f, 1], faces[f, 2])
        for j in range(3):
            used[faces[f, j]] = True
            degree[faces[f, j]] += 1
    # a split adds at most 4 faces at a vertex, a flip one at each of two: no fan outgrows this
    fan = np.empty(degree.max() + 4 * c + 2 * budget, np.int64)
    stack = np.empty((max(3 * flip_first.shape[0], 16), 3), np.int64)
    top = 0
    for f in flip_first:
        for j in range(3):
            stack[top, 0], stack[top, 1], stack[top, 2] = f, rows[f, j], rows[f, (j + 1) % 3]
            top += 1
    count, flips = _flip_all(points, rows, alive, head, nxt, count, stack, top, budget, fold_cos, fan)
    waiting = candidates.copy()
    while waiting.shape[0] > 0:
        dist = np.empty(waiting.shape[0])
        for i in range(waiting.shape[0]):
            dist[i] = _nearest(points, rows, head, nxt, alive, used, near[waiting[i]], waiting[i], fan)[1]
        order = np.argsort(dist, kind="mergesort")
        ready = 0
        for i in order:
            if dist[i] == np.inf:
                break
            p = waiting[i]
            ready += 1
            f, d = _nearest(points, rows, head, nxt, alive, used, near[p], p, fan)
            if f < 0:
                state[p] = _DEGENERATE
                continue
            if d > limit[p]:
                state[p] = _OUTLIER
                continue
            count, top = _split(rows, alive, head, nxt, count, f, p, _on_edge(points, rows, f, p), stack, fan)
            count, done = _flip_all(points, rows, alive, head, nxt, count, stack, top, budget - flips, fold_cos, fan)
            flips += done
            used[p] = True
            state[p] = _INSERTED
        if ready == 0:
            break
        waiting = waiting[state[waiting] == _WAITING]
    return rows[:count][alive[:count]], flips
