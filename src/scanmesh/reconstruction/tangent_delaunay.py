"""Localized tangent-plane Delaunay triangulation (Gopi, Krishnan & Silva 2000).

Every point ``p`` with oriented normal ``n`` projects its nearest neighbours on its
tangent plane and keeps its **Delaunay ring**: the neighbours of ``p`` in the 2-D
Delaunay triangulation of the projected set, in counter-clockwise order seen from the
tip of ``n``. Consecutive ring members ``a, c`` make the candidate triangle ``(p, a, c)``;
a triangle is accepted when all three of its vertices propose it, then triangles two
vertices propose are added where every directed edge stays unused (so each edge keeps at
most two faces, oppositely oriented).

The ring is computed exactly on the projected float64 coordinates. With ``p`` at the
origin, inversion ``q -> q / |q|^2`` maps circles through ``p`` to lines, so the Delaunay
neighbours of ``p`` are the vertices of the convex hull of the inverted neighbours (and of
``p`` itself when ``p`` lies on the hull of the projected set). Their orientation test
``orient2d(a', q', c')`` has the sign of ``incircle(a, q, c, p)``, so the hull is found by
deleting, around the angularly sorted neighbours, every ``q`` whose circle through its
current ring neighbours ``a, c`` leaves ``p`` outside or on it. Ties (four cocircular
points) are broken by symbolic perturbation of the lifting map, ``|x|^2 + eps^(index)``,
with the lowest global index perturbed most: every tangent plane that sees the same
exact coordinates makes the same choice.

Gopi's filters: a neighbour is ignored when its normal differs from ``p``'s by more
than ``max_normal_angle`` degrees (the other side of a thin sheet) or when it lies more
than ``max_elevation`` degrees off ``p``'s tangent plane. A ring is **certified** when it is
closed and the circumcircle of every one of its triangles lies within the distance of
the farthest neighbour examined (so points further away cannot change it), or when all
points within the neighbour radius were examined; uncertified rings are recomputed with
more neighbours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from scanmesh.geometry import index_dtype, real_points
from scanmesh.mesh_topology import boundary_edges
from scanmesh.predicates import incircle_xy, orient2d_xy

_HASH = 0x5851F42D4C957F2D  # odd 63-bit multiplier (Knuth's MMIX LCG) for the edge hash
_DONE = np.iinfo(np.int64).max
_REFINE_NEIGHBOURS = 7  # a gap point and its 6 nearest get new rings in the refinement pass


@dataclass(frozen=True)
class Rings:
    """Delaunay rings of a set of points.

    ``members (s, K) int64``: ring of row ``i`` in its first ``length[i]`` slots (global
    point indices, counter-clockwise about the normal; -1 pads); ``closed (s,) bool``:
    the ring goes all around (else it is a chain from one side of the gap to the
    other); ``certified (s,) bool``: see the module docstring.
    """

    members: np.ndarray
    length: np.ndarray
    closed: np.ndarray
    certified: np.ndarray


@dataclass(frozen=True)
class TangentDelaunay:
    """Result of :func:`tangent_delaunay`.

    ``faces (m, 3)`` CCW about the vertices' normals (outward for outward normals);
    ``votes (m,) int8``: how many of the face's vertices proposed it (3 or 2);
    ``rings``: every point's final :class:`Rings`; ``n_recomputed``: rings computed again
    with more neighbours; ``n_two_vote_candidates``: triangles two vertices proposed
    (``(votes == 2).sum()`` of them were added).
    """

    faces: np.ndarray
    votes: np.ndarray
    rings: Rings
    n_recomputed: int
    n_two_vote_candidates: int


def tangent_delaunay(
    points: np.ndarray,
    normals: np.ndarray,
    *,
    k: int = 16,
    k_max: int = 64,
    tree: cKDTree | None = None,
    nbr: np.ndarray | None = None,
    max_normal_angle: float = 60.0,
    max_elevation: float = 45.0,
    max_edge_ratio: float = 4.0,
    two_votes: bool = True,
    refine: bool = True,
) -> TangentDelaunay:
    """Triangles of the localized tangent-plane Delaunay triangulation of ``points (n, 3) float64``.

    ``normals (n, 3)`` must be unit and consistently oriented. ``k`` neighbours are examined
    first (``nbr (n, >=k) int64`` reuses a ``cKDTree.query`` table, ``tree`` a tree built on
    ``points``); uncertified rings are recomputed with twice as many, up to ``k_max``.
    Angles in degrees. Neighbours farther than ``max_edge_ratio`` times the distance to
    the point's 6th nearest neighbour are ignored (so rings stay open at real holes
    instead of bridging them). ``two_votes`` adds the triangles two vertices agree on.
    ``refine`` recomputes the rings around the gaps the first pass leaves (edges with one
    face, points in none) and their neighbours' with normals of the faces found.
    """
    points = real_points(points, dims=(3,), caller="tangent_delaunay")
    normals = real_points(normals, dims=(3,), caller="tangent_delaunay")
    n = len(points)
    if len(normals) != n:
        raise ValueError(f"tangent_delaunay got {n} points but {len(normals)} normals")
    if k < 2 or k_max < k:
        raise ValueError(f"tangent_delaunay needs 2 <= k <= k_max, got k={k}, k_max={k_max}")
    if tree is None:
        tree = cKDTree(points)
    k0 = min(k + 1, n)
    if nbr is None or nbr.shape[1] < k0:
        _, nbr = tree.query(points, k=k0, workers=-1)
    nbr = np.ascontiguousarray(nbr[:, :k0], dtype=np.int64)
    cos_normal = float(np.cos(np.radians(max_normal_angle)))
    tan_elev = float(np.tan(np.radians(max_elevation)))
    spacing = np.linalg.norm(points[nbr[:, min(6, k0 - 1)]] - points, axis=1)
    radius = max_edge_ratio * spacing

    def rings_of(rows, nrm):
        """Rings of ``rows``, recomputing the uncertified ones with more neighbours."""
        rings = delaunay_rings(points, nrm, rows, nbr[rows], radius[rows], cos_normal=cos_normal, tan_elevation=tan_elev)
        redone = 0
        kk = k0
        while kk < min(k_max + 1, n) and not rings.certified.all():
            kk = min(2 * (kk - 1) + 1, k_max + 1, n)
            redo = np.flatnonzero(~rings.certified)
            redone += len(redo)
            _, more = tree.query(points[rows[redo]], k=kk, workers=-1)
            again = delaunay_rings(
                points, nrm, rows[redo], np.ascontiguousarray(more, dtype=np.int64), radius[rows[redo]],
                cos_normal=cos_normal, tan_elevation=tan_elev,
            )
            rings = _splice(rings, redo, again)
        return rings, redone

    rings, n_recomputed = rings_of(np.arange(n, dtype=np.int64), normals)
    faces, votes, n_two = _vote(points, rings, two_votes)
    if refine and len(faces):
        # where the first pass left gaps, the PCA normals are often poor (creases, thin
        # parts): redo those rings, and their neighbours', with normals of the faces found
        better = _face_normals_at_vertices(points, faces, normals)
        gap = _gap_vertices(faces, n)
        rows = np.unique(nbr[gap, :_REFINE_NEIGHBOURS].reshape(-1))
        rows = rows[(rows >= 0) & (rows < n)]
        again, redone = rings_of(rows, better)
        rings = _splice(rings, rows, again)
        n_recomputed += len(rows) + redone
        faces, votes, n_two = _vote(points, rings, two_votes)
    return TangentDelaunay(
        faces=faces.astype(index_dtype(n)), votes=votes, rings=rings, n_recomputed=n_recomputed, n_two_vote_candidates=n_two
    )


def _splice(rings: Rings, rows: np.ndarray, part: Rings) -> Rings:
    """``rings`` with rows ``rows`` replaced by ``part``."""
    width = max(rings.members.shape[1], part.members.shape[1])
    members = np.full((len(rings.length), width), -1, np.int64)
    members[:, : rings.members.shape[1]] = rings.members
    members[rows] = -1
    members[rows, : part.members.shape[1]] = part.members
    out = [members]
    for name in ("length", "closed", "certified"):
        a = getattr(rings, name).copy()
        a[rows] = getattr(part, name)
        out.append(a)
    return Rings(*out)


def _face_normals_at_vertices(points, faces, fallback):
    """Area-weighted vertex normals of ``faces``; ``fallback`` rows where a vertex has no
    face or the faces disagree with it by more than 90 degrees."""
    f = faces.astype(np.int64)
    fn = np.cross(points[f[:, 1]] - points[f[:, 0]], points[f[:, 2]] - points[f[:, 0]])
    n = len(points)
    acc = np.stack([sum(np.bincount(f[:, c], fn[:, d], n) for c in range(3)) for d in range(3)], axis=1)
    length = np.linalg.norm(acc, axis=1)
    ok = (length > 0) & (np.einsum("ij,ij->i", acc, fallback) > 0)
    out = fallback.copy()
    out[ok] = acc[ok] / length[ok, None]
    return out


def _gap_vertices(faces, n):
    """Vertices on an edge with only one face, or in no face."""
    on_edge = np.zeros(n, np.bool_)
    on_edge[boundary_edges(faces).reshape(-1)] = True
    on_edge[np.setdiff1d(np.arange(n), faces.reshape(-1))] = True
    return np.flatnonzero(on_edge)


def delaunay_rings(points, normals, rows, nbr, radius=None, *, cos_normal: float = 0.5, tan_elevation: float = 1.0) -> Rings:
    """Delaunay rings of ``points[rows]`` among their neighbours ``nbr (len(rows), K) int64``
    (global indices; the point itself and -1 or ``n`` entries are skipped). Neighbours
    with ``n_p . n_q < cos_normal``, elevation above ``atan(tan_elevation)`` or farther
    than ``radius (len(rows),)`` (default: no limit) are ignored."""
    if radius is None:
        radius = np.full(len(rows), np.inf)
    s, width = nbr.shape
    members = np.full((s, width), -1, np.int64)
    length = np.zeros(s, np.int64)
    closed = np.zeros(s, np.bool_)
    certified = np.zeros(s, np.bool_)
    _rings_kernel(points, normals, rows, nbr, np.asarray(radius, dtype=np.float64), cos_normal, tan_elevation, members, length, closed, certified)
    return Rings(members, length, closed, certified)


@njit(cache=True, inline="always")
def _incircle_sos(ax, ay, bx, by, cx, cy, dx, dy, ga, gb, gc, gd):
    """Sign of ``incircle(a, b, c, d)`` with lifts ``|x|^2 + eps^(g)``: the lowest global index
    decides a tie, through the cofactor of its lift in the 4x4 lifted determinant."""
    det = incircle_xy(ax, ay, bx, by, cx, cy, dx, dy)
    if det != 0.0:
        return det
    # rows a, b, c, d of det[x, y, x^2+y^2, 1]; raising row r's lift adds (-1)^r minor_r
    order = np.empty(4, np.int64)
    order[0] = ga
    order[1] = gb
    order[2] = gc
    order[3] = gd
    for _ in range(4):
        best = 0
        for r in range(1, 4):
            if order[r] < order[best]:
                best = r
        if best == 0:
            m = orient2d_xy(bx, by, cx, cy, dx, dy)
        elif best == 1:
            m = -orient2d_xy(ax, ay, cx, cy, dx, dy)
        elif best == 2:
            m = orient2d_xy(ax, ay, bx, by, dx, dy)
        else:
            m = -orient2d_xy(ax, ay, bx, by, cx, cy)
        if m != 0.0:
            return m
        order[best] = _DONE
    return 0.0


@njit(cache=True, inline="always")
def _before(ax, ay, bx, by):
    """Strict counter-clockwise angular order about the origin, starting at the +x axis."""
    ha = 0 if (ay > 0.0 or (ay == 0.0 and ax > 0.0)) else 1
    hb = 0 if (by > 0.0 or (by == 0.0 and bx > 0.0)) else 1
    if ha != hb:
        return ha < hb
    return orient2d_xy(0.0, 0.0, ax, ay, bx, by) > 0.0


@njit(cache=True, inline="always")
def _same_ray(ax, ay, bx, by):
    return orient2d_xy(0.0, 0.0, ax, ay, bx, by) == 0.0 and ax * bx + ay * by > 0.0


@njit(cache=True)  # serial: prange was slower on the shared 2-core machine (measured under load)
def _rings_kernel(points, normals, rows, nbr, radius, cos_normal, tan_elevation, members, length, closed, certified):
    s, width = nbr.shape
    n = points.shape[0]
    for r in range(s):
        i = rows[r]
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        # tangent frame (u, v) with u x v = n
        if abs(nx) <= abs(ny) and abs(nx) <= abs(nz):
            ux, uy, uz = 0.0, nz, -ny
        elif abs(ny) <= abs(nz):
            ux, uy, uz = -nz, 0.0, nx
        else:
            ux, uy, uz = ny, -nx, 0.0
        un = np.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / un, uy / un, uz / un
        vx, vy, vz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
        xs = np.empty(width)
        ys = np.empty(width)
        gid = np.empty(width, np.int64)
        reach = 0.0
        m = 0
        for t in range(width):
            q = nbr[r, t]
            if q < 0 or q >= n or q == i:
                continue
            dx, dy, dz = points[q, 0] - px, points[q, 1] - py, points[q, 2] - pz
            d2 = dx * dx + dy * dy + dz * dz
            reach = max(reach, d2)
            if d2 > radius[r] * radius[r]:
                continue
            if nx * normals[q, 0] + ny * normals[q, 1] + nz * normals[q, 2] < cos_normal:
                continue
            h = dx * nx + dy * ny + dz * nz
            x = dx * ux + dy * uy + dz * uz
            y = dx * vx + dy * vy + dz * vz
            if h * h > tan_elevation * tan_elevation * (x * x + y * y) or (x == 0.0 and y == 0.0):
                continue
            # insertion into angular order; of points on one ray only the nearest can be a neighbour
            j = m
            while j > 0 and _before(x, y, xs[j - 1], ys[j - 1]):
                j -= 1
            if j > 0 and _same_ray(x, y, xs[j - 1], ys[j - 1]):
                if abs(x) + abs(y) < abs(xs[j - 1]) + abs(ys[j - 1]):
                    xs[j - 1], ys[j - 1], gid[j - 1] = x, y, q
                continue
            for t2 in range(m, j, -1):
                xs[t2], ys[t2], gid[t2] = xs[t2 - 1], ys[t2 - 1], gid[t2 - 1]
            xs[j], ys[j], gid[j] = x, y, q
            m += 1
        if m == 0:
            certified[r] = reach >= radius[r] * radius[r]
            continue
        # the gap of >= 180 degrees, if any, puts p on the hull of the projected set
        start = -1
        for j in range(m):
            c = (j + 1) % m
            o = orient2d_xy(0.0, 0.0, xs[j], ys[j], xs[c], ys[c])
            if m == 1 or o < 0.0 or (o == 0.0 and xs[j] * xs[c] + ys[j] * ys[c] < 0.0):
                start = c
                break
        nxt = np.empty(m, np.int64)
        prv = np.empty(m, np.int64)
        for j in range(m):
            nxt[j] = (j + 1) % m
            prv[j] = (j - 1) % m
        alive = m
        is_closed = start < 0
        if is_closed:
            head = 0
            cur = 0
            stable = 0
            while stable < alive and alive > 3:
                a = prv[cur]
                c = nxt[cur]
                if orient2d_xy(0.0, 0.0, xs[a], ys[a], xs[c], ys[c]) > 0.0 and _incircle_sos(
                    xs[a], ys[a], xs[cur], ys[cur], xs[c], ys[c], 0.0, 0.0, gid[a], gid[cur], gid[c], i
                ) <= 0.0:
                    nxt[a] = c
                    prv[c] = a
                    alive -= 1
                    if head == cur:
                        head = c
                    cur = a
                    stable = 0
                else:
                    cur = c
                    stable += 1
        else:
            head = start
            last = (start - 1) % m
            nxt[last] = -1
            prv[start] = -1
            cur = nxt[start]
            while cur >= 0 and nxt[cur] >= 0:
                a = prv[cur]
                c = nxt[cur]
                if _incircle_sos(xs[a], ys[a], xs[cur], ys[cur], xs[c], ys[c], 0.0, 0.0, gid[a], gid[cur], gid[c], i) <= 0.0:
                    nxt[a] = c
                    prv[c] = a
                    alive -= 1
                    cur = a if prv[a] >= 0 else c
                else:
                    cur = c
        # final when every point within the radius was examined, or when no point beyond
        # the examined ones can fall in a ring triangle's circumcircle
        complete = reach >= radius[r] * radius[r]
        ok = is_closed
        j = head
        for t in range(alive):
            members[r, t] = gid[j]
            c = nxt[j]
            if c >= 0 and (is_closed or t < alive - 1):
                # circumcircle of (p, a, c) within reach: diameter 2R = |a||c||a-c| / |a x c|
                cross = xs[j] * ys[c] - ys[j] * xs[c]
                ex, ey = xs[j] - xs[c], ys[j] - ys[c]
                prod = np.sqrt((xs[j] * xs[j] + ys[j] * ys[j]) * (xs[c] * xs[c] + ys[c] * ys[c]) * (ex * ex + ey * ey))
                if not prod < np.sqrt(reach) * abs(cross):
                    ok = False
            j = c
        length[r] = alive
        closed[r] = is_closed
        certified[r] = ok or complete


def _vote(points, rings, two_votes):
    faces, votes, n_two = _vote_kernel(rings.members, rings.length, rings.closed)
    if not two_votes:
        keep = votes == 3
        return faces[keep], votes[keep], n_two
    three = votes == 3
    cand = np.flatnonzero(~three)
    # shortest longest-edge first: the two-vote triangles most likely to be the surface's
    tri = points[faces[cand]]
    longest = np.max(np.stack([np.sum((tri[:, a] - tri[:, b]) ** 2, axis=1) for a, b in ((0, 1), (1, 2), (2, 0))]), axis=0)
    order = np.concatenate([np.flatnonzero(three), cand[np.argsort(longest, kind="stable")]])
    accepted = _accept_manifold(faces[order], int(three.sum()), len(points))
    chosen = order[accepted]
    return faces[chosen], votes[chosen], n_two


@njit(cache=True)
def _ring_has(members, length, closed, x, a, b):
    """True when ``a`` is followed by ``b`` in ``x``'s ring."""
    L = length[x]
    for t in range(L):
        if members[x, t] == a:
            if t + 1 < L:
                return members[x, t + 1] == b
            return closed[x] and members[x, 0] == b
    return False


@njit(cache=True)
def _vote_kernel(members, length, closed):
    """Every proposed triangle once, from its lowest-index proposer, with its vote count."""
    n = members.shape[0]
    total = 0
    for i in range(n):
        total += max(length[i] - 1, 0) + (1 if closed[i] and length[i] >= 3 else 0)
    faces = np.empty((total, 3), np.int64)
    votes = np.empty(total, np.int8)
    m = 0
    n_two = 0
    for i in range(n):
        L = length[i]
        pairs = max(L - 1, 0) + (1 if closed[i] and L >= 3 else 0)
        for t in range(pairs):
            a = members[i, t]
            b = members[i, (t + 1) % L]
            by_a = _ring_has(members, length, closed, a, b, i)
            by_b = _ring_has(members, length, closed, b, i, a)
            if (by_a and a < i) or (by_b and b < i):
                continue
            v = 1 + by_a + by_b
            if v < 2:
                continue
            faces[m, 0] = i
            faces[m, 1] = a
            faces[m, 2] = b
            votes[m] = v
            n_two += v == 2
            m += 1
    return faces[:m], votes[:m], n_two


@njit(cache=True)
def _accept_manifold(faces, n_forced, n):
    """Accept ``faces`` in order; the first ``n_forced`` always, the rest only when none of their
    directed edges is used yet (open-addressing set of keys ``u * n + v``)."""
    m = faces.shape[0]
    size = 1
    while size < 6 * m + 16:
        size *= 2
    table = np.full(size, -1, np.int64)
    accepted = np.zeros(m, np.bool_)
    for f in range(m):
        if f >= n_forced:
            free = True
            for e in range(3):
                key = faces[f, e] * n + faces[f, (e + 1) % 3]
                h = (key * _HASH) & (size - 1)
                while table[h] >= 0:
                    if table[h] == key:
                        free = False
                        break
                    h = (h + 1) & (size - 1)
                if not free:
                    break
            if not free:
                continue
        accepted[f] = True
        for e in range(3):
            key = faces[f, e] * n + faces[f, (e + 1) % 3]
            h = (key * _HASH) & (size - 1)
            while table[h] >= 0 and table[h] != key:
                h = (h + 1) & (size - 1)
            table[h] = key
    return accepted
