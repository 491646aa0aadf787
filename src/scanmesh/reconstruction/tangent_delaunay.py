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
current ring neighbours ``a, c`` leaves ``p`` outside or on it (the angular sort goes by a
float pseudo-angle first, then is checked and completed with the exact orientation
test). Ties (four cocircular points) are broken by symbolic perturbation of the lifting
map, ``|x|^2 + eps^(index)``, with the lowest global index perturbed most
(:func:`scanmesh.predicates.incircle_keyed_xy`): every tangent plane that sees the same
exact coordinates makes the same choice.

Gopi's filters: a neighbour is ignored when its normal differs from ``p``'s by more
than ``max_normal_angle`` degrees (the other side of a thin sheet) or when it lies more
than ``max_elevation`` degrees off ``p``'s tangent plane. A ring is **certified** when it is
closed and the circumcircle of every one of its triangles lies within the distance of
the farthest neighbour examined, or when all points within the neighbour radius were
examined; uncertified rings are recomputed with more neighbours. The first test is exact
for points on the tangent plane only: a point farther away but up to ``max_elevation``
off the plane projects closer (by ``cos(max_elevation)``) and could still enter a
circumcircle. Measured: the test made exact for the 45 degree filter recomputes 1.6-2.3x
as many rings and takes 1.2-1.5x as long on the bunny, horse and dragon vertices, and
changes faces on all three while no figure gets better (bunny Hausdorff 1.40 -> 1.43%
of the diagonal, dragon recovered faces 77.05 -> 76.83%, the others within 0.01 points;
2026-12-15).

Rings, and the votes of each point's triangles, are independent from point to point:
their kernels run over two halves of the points on two threads, with the same result as
on one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from scanmesh.geometry import index_dtype, real_points
from scanmesh.grid_neighbours import PointIndex
from scanmesh.predicates import incircle_keyed_xy, orient2d_xy
from scanmesh.reconstruction.repair import longest_edges_squared
from scanmesh.row_threads import query_workers, rows_worth_splitting, split_rows
from scanmesh.tie_order import stable_argsort

from ..distinct import sorted_unique

# Gopi's normal filter. Horse / bunny / dragon vertices, Hausdorff % of the diagonal and
# boundary edges, at 60 degrees: 0.87 / 1.46 / 4.79 and 0 / 26 / 275; at 90: 0.53 / 1.40 /
# 4.79 and 0 / 26 / 114 (measured 2026-12-15; 70 left a 52-edge hole on the horse)
MAX_NORMAL_ANGLE = 90.0
_HASH = 0x5851F42D4C957F2D  # odd 63-bit multiplier (Knuth's MMIX LCG) for the edge hash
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
    tree: cKDTree | PointIndex | None = None,
    nbr: np.ndarray | None = None,
    max_normal_angle: float = MAX_NORMAL_ANGLE,
    max_elevation: float = 45.0,
    max_edge_ratio: float = 4.0,
    two_votes: bool = True,
    refine: bool = True,
) -> TangentDelaunay:
    """Triangles of the localized tangent-plane Delaunay triangulation of ``points (n, 3) float64``.

    ``normals (n, 3)`` must be unit and consistently oriented. ``k`` neighbours are examined
    first (``nbr (n, >=k) int64`` reuses a ``query`` table, ``tree`` a
    :class:`~scanmesh.grid_neighbours.PointIndex` or cKDTree built on ``points``);
    uncertified rings are recomputed with twice as many, up to ``k_max``.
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
        tree = PointIndex(points)
    k0 = min(k + 1, n)
    if nbr is None or nbr.shape[1] < k0:
        _, nbr = tree.query(points, k=k0, workers=-1)
    nbr = np.ascontiguousarray(nbr[:, :k0], dtype=np.int64)
    cos_normal = float(np.cos(np.radians(max_normal_angle)))
    tan_elev = float(np.tan(np.radians(max_elevation)))
    spacing = np.linalg.norm(points[nbr[:, min(6, k0 - 1)]] - points, axis=1)
    radius = max_edge_ratio * spacing

    wide = _WideNeighbours(tree, points, min(k_max + 1, n))

    def rings_of(rows, nrm, nbr_rows):
        """Rings of ``rows``, recomputing the uncertified ones with more neighbours."""
        rings = delaunay_rings(points, nrm, rows, nbr_rows, radius[rows], cos_normal=cos_normal, tan_elevation=tan_elev)
        redone = 0
        kk = k0
        while kk < wide.k and not rings.certified.all():
            kk = min(2 * (kk - 1) + 1, wide.k)
            redo = np.flatnonzero(~rings.certified)
            redone += len(redo)
            again = delaunay_rings(
                points, nrm, rows[redo], wide.of(rows[redo], kk), radius[rows[redo]],
                cos_normal=cos_normal, tan_elevation=tan_elev,
            )
            rings = _splice(rings, redo, again)
        return rings, redone

    every = np.arange(n, dtype=np.int64)
    rings, n_recomputed = rings_of(every, normals, nbr)
    code = _pair_votes(rings, every)
    faces, votes, n_two, edges = _vote(points, rings, code, two_votes)
    if refine and len(faces):
        # where the first pass left gaps, the PCA normals are often poor (creases, thin
        # parts): redo those rings, and their neighbours', with normals of the faces found
        better = _face_normals_at_vertices(points, faces, normals)
        gap = _gap_vertices(faces, edges, n)
        rows = sorted_unique(nbr[gap, :_REFINE_NEIGHBOURS])
        rows = rows[(rows >= 0) & (rows < n)]
        again, redone = rings_of(rows, better, nbr[rows])
        rings = _splice(rings, rows, again)
        n_recomputed += len(rows) + redone
        # a point's triangles change votes only where its ring or a member's ring changed
        # (the -1 padding reads the extra False)
        changed = np.zeros(n + 1, np.bool_)
        changed[rows] = True
        touched = np.flatnonzero(changed[:n] | changed[rings.members].any(axis=1))
        code = _pair_votes(rings, touched, code)
        faces, votes, n_two, _ = _vote(points, rings, code, two_votes)
    return TangentDelaunay(
        faces=faces.astype(index_dtype(n)), votes=votes, rings=rings, n_recomputed=n_recomputed, n_two_vote_candidates=n_two
    )


class _WideNeighbours:
    """The ``k`` nearest of the points whose rings need more neighbours, each queried once:
    the rings left uncertified by the first pass mostly stay so through the refinement pass
    (dragon_res4: 569 and 557 rows, 381 of them the same), and one query of all ``k`` costs
    less than one per doubling (cKDTree: 3.6 ms for 569 rows at 33 plus 4.4 ms for 395 at 65)."""

    def __init__(self, tree, points: np.ndarray, k: int):
        self.tree, self.points, self.k = tree, points, k
        self.slot = np.full(len(points), -1, np.int64)
        self.table = np.empty((0, k), np.int64)

    def of(self, rows: np.ndarray, kk: int) -> np.ndarray:
        """``(len(rows), kk) int64``: the ``kk <= k`` nearest of each of ``rows`` (the first
        ``kk`` of its ``k`` nearest: with a cKDTree, which of the points tied at the kk-th
        distance come first is scipy's choice)."""
        missing = sorted_unique(rows[self.slot[rows] < 0])
        if len(missing):
            # a PointIndex splits by the work itself; scipy starts threads on every call
            workers = -1 if isinstance(self.tree, PointIndex) else query_workers(len(missing))
            _, more = self.tree.query(self.points[missing], k=self.k, workers=workers)
            self.slot[missing] = len(self.table) + np.arange(len(missing))
            self.table = np.concatenate([self.table, more.astype(np.int64).reshape(len(missing), self.k)])
        return np.ascontiguousarray(self.table[self.slot[rows], :kk])


def _splice(rings: Rings, rows: np.ndarray, part: Rings) -> Rings:
    """``rings`` with rows ``rows`` replaced by ``part``: in place when ``part``'s rings fit
    ``rings.members``' width, else in a wider copy."""
    members = rings.members
    need = int(part.length.max(initial=0))
    if need > members.shape[1]:
        members = np.full((len(rings.length), need), -1, np.int64)
        members[:, : rings.members.shape[1]] = rings.members
    width = min(members.shape[1], part.members.shape[1])
    members[rows] = -1
    members[rows, :width] = part.members[:, :width]
    for name in ("length", "closed", "certified"):
        getattr(rings, name)[rows] = getattr(part, name)
    return Rings(members, rings.length, rings.closed, rings.certified)


@njit(cache=True)
def _face_normals_at_vertices(points, faces, fallback):
    """Area-weighted vertex normals ``(n, 3)`` of ``faces (m, 3)``; ``fallback (n, 3)`` rows
    where a vertex has no face or the faces disagree with it by more than 90 degrees."""
    n = points.shape[0]
    # one sum per corner slot, each in face order, added slot by slot: the rounding does
    # not depend on how a vertex's faces are listed beyond their order
    part = np.zeros((3, n, 3))
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ux, uy, uz = points[b, 0] - points[a, 0], points[b, 1] - points[a, 1], points[b, 2] - points[a, 2]
        vx, vy, vz = points[c, 0] - points[a, 0], points[c, 1] - points[a, 1], points[c, 2] - points[a, 2]
        cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        for k in range(3):
            v = faces[f, k]
            part[k, v, 0] += cx
            part[k, v, 1] += cy
            part[k, v, 2] += cz
    out = fallback.copy()
    for v in range(n):
        x = part[0, v, 0] + part[1, v, 0] + part[2, v, 0]
        y = part[0, v, 1] + part[1, v, 1] + part[2, v, 1]
        z = part[0, v, 2] + part[1, v, 2] + part[2, v, 2]
        length = np.sqrt(x * x + y * y + z * z)
        if length > 0.0 and x * fallback[v, 0] + y * fallback[v, 1] + z * fallback[v, 2] > 0.0:
            out[v, 0], out[v, 1], out[v, 2] = x / length, y / length, z / length
    return out


@njit(cache=True)
def _gap_vertices(faces, edges, n):
    """Vertices ``(g,) int64``, ascending, on an edge with only one face, or in no face;
    ``edges`` is the directed-edge set of ``faces`` (:func:`_accept_manifold`), in which
    no directed edge repeats."""
    gap = np.ones(n, np.bool_)
    for f in range(faces.shape[0]):
        for k in range(3):
            gap[faces[f, k]] = False
    for f in range(faces.shape[0]):
        for k in range(3):
            u, v = faces[f, k], faces[f, (k + 1) % 3]
            if not _edge_in(edges, v * n + u):
                gap[u] = True
                gap[v] = True
    return np.flatnonzero(gap)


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
    radius = np.asarray(radius, dtype=np.float64)
    split_rows(
        _rings_kernel, s, points, normals, rows, nbr, radius, cos_normal, tan_elevation, members, length, closed, certified,
        minimum=rows_worth_splitting(width),
    )
    return Rings(members, length, closed, certified)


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


@njit(cache=True, nogil=True)
def _rings_kernel(points, normals, rows, nbr, radius, cos_normal, tan_elevation, members, length, closed, certified, lo, hi):
    """Rings of rows ``lo .. hi - 1`` (see :func:`delaunay_rings`)."""
    width = nbr.shape[1]
    cx, cy, key, xs, ys = np.empty(width), np.empty(width), np.empty(width), np.empty(width), np.empty(width)
    ct, order, pos, gid = np.empty(width, np.int64), np.empty(width, np.int64), np.empty(width, np.int64), np.empty(width, np.int64)
    nxt, prv = np.empty(width, np.int64), np.empty(width, np.int64)
    for r in range(lo, hi):
        _ring(
            points, normals, rows[r], nbr[r], radius[r], cos_normal, tan_elevation,
            cx, cy, ct, key, order, xs, ys, pos, gid, nxt, prv, members[r], r, length, closed, certified,
        )


@njit(cache=True, inline="always")
def _ring(
    points, normals, i, nbr, radius, cos_normal, tan_elevation,
    cx, cy, ct, key, order, xs, ys, pos, gid, nxt, prv, out, r, length, closed, certified,
):
    """Ring of point ``i`` among ``nbr (K,)`` into ``out (K,)`` and row ``r`` of ``length``,
    ``closed``, ``certified``. Scratch ``(K,)``: the candidates' projections ``cx, cy`` and
    positions in ``nbr`` ``ct``, their pseudo-angle ``key`` order; the angular order ``xs, ys,
    pos, gid``; the ring's links ``nxt, prv``."""
    n = points.shape[0]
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
    r2 = radius * radius
    reach = 0.0
    cnt = 0
    for t in range(nbr.shape[0]):
        q = nbr[t]
        if q < 0 or q >= n or q == i:
            continue
        dx, dy, dz = points[q, 0] - px, points[q, 1] - py, points[q, 2] - pz
        d2 = dx * dx + dy * dy + dz * dz
        reach = max(reach, d2)
        if d2 > r2:
            continue
        if nx * normals[q, 0] + ny * normals[q, 1] + nz * normals[q, 2] < cos_normal:
            continue
        h = dx * nx + dy * ny + dz * nz
        x = dx * ux + dy * uy + dz * uz
        y = dx * vx + dy * vy + dz * vz
        if h * h > tan_elevation * tan_elevation * (x * x + y * y) or (x == 0.0 and y == 0.0):
            continue
        cx[cnt], cy[cnt], ct[cnt] = x, y, t
        # insertion by a pseudo-angle in [0, 4): cheap, and nearly the exact order below
        s = y / (abs(x) + abs(y))
        kv = s if x >= 0.0 and y >= 0.0 else (2.0 - s if x < 0.0 else 4.0 + s)
        j = cnt
        while j > 0 and kv < key[j - 1]:
            key[j], order[j] = key[j - 1], order[j - 1]
            j -= 1
        key[j], order[j] = kv, cnt
        cnt += 1
    # exact counter-clockwise order from the +x axis (one comparison per point when the
    # pseudo-angles were right); of points on one ray only the nearest can be a neighbour,
    # the first in nbr of coincident ones
    m = 0
    for w in range(cnt):
        c = order[w]
        x, y, t = cx[c], cy[c], ct[c]
        j = m
        while j > 0 and _before(x, y, xs[j - 1], ys[j - 1]):
            j -= 1
        if j > 0 and _same_ray(x, y, xs[j - 1], ys[j - 1]):
            d, e = abs(x) + abs(y), abs(xs[j - 1]) + abs(ys[j - 1])
            if d < e or (d == e and t < pos[j - 1]):
                xs[j - 1], ys[j - 1], pos[j - 1] = x, y, t
            continue
        for t2 in range(m, j, -1):
            xs[t2], ys[t2], pos[t2] = xs[t2 - 1], ys[t2 - 1], pos[t2 - 1]
        xs[j], ys[j], pos[j] = x, y, t
        m += 1
    for j in range(m):
        gid[j] = nbr[pos[j]]
    length[r] = 0
    closed[r] = False
    if m == 0:
        certified[r] = reach >= r2
        return
    # the gap of >= 180 degrees, if any, puts p on the hull of the projected set
    start = -1
    for j in range(m):
        c = (j + 1) % m
        o = orient2d_xy(0.0, 0.0, xs[j], ys[j], xs[c], ys[c])
        if m == 1 or o < 0.0 or (o == 0.0 and xs[j] * xs[c] + ys[j] * ys[c] < 0.0):
            start = c
            break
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
            if orient2d_xy(0.0, 0.0, xs[a], ys[a], xs[c], ys[c]) > 0.0 and incircle_keyed_xy(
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
            if incircle_keyed_xy(xs[a], ys[a], xs[cur], ys[cur], xs[c], ys[c], 0.0, 0.0, gid[a], gid[cur], gid[c], i) <= 0.0:
                nxt[a] = c
                prv[c] = a
                alive -= 1
                cur = a if prv[a] >= 0 else c
            else:
                cur = c
    # final when every point within the radius was examined, or when no point beyond
    # the examined ones can fall in a ring triangle's circumcircle
    complete = reach >= r2
    ok = is_closed
    j = head
    for t in range(alive):
        out[t] = gid[j]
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


def _vote(points, rings, code, two_votes):
    """Faces ``(m, 3) int64`` the rings agree on: every three-vote triangle, then (with
    ``two_votes``) the two-vote ones, shortest longest edge first, whose directed edges are
    all unused yet; their votes; the number of two-vote candidates; the set of the faces'
    directed edges (for :func:`_edge_in`, keys ``u * n + v``). ``code``: :func:`_pair_votes`
    of every row."""
    faces, votes, n_two = _collect_votes(rings.members, rings.length, code)
    three = np.flatnonzero(votes == 3)
    cand = np.flatnonzero(votes != 3) if two_votes else np.empty(0, np.int64)
    # shortest longest-edge first: the two-vote triangles most likely to be the surface's
    order = np.concatenate([three, cand[stable_argsort(longest_edges_squared(points, faces[cand]))]])
    accepted, edges = _accept_manifold(faces, order, len(three), len(points))
    chosen = order[accepted]
    return faces[chosen], votes[chosen], n_two, edges


@njit(cache=True, inline="always")
def _ring_has(members, length, closed, x, a, b):
    """True when ``a`` is followed by ``b`` in ``x``'s ring."""
    L = length[x]
    for t in range(L):
        if members[x, t] == a:
            if t + 1 < L:
                return members[x, t + 1] == b
            return closed[x] and members[x, 0] == b
    return False


@njit(cache=True, nogil=True)
def _votes_of_pairs(members, length, closed, rows, out, lo, hi):
    """Rows ``i = rows[lo .. hi - 1]`` of ``out (n, K) int8``: votes (2 or 3) of the triangle
    ``(i, members[i, t], next member)`` when ``i`` is the lowest-index vertex proposing it, else 0."""
    for j in range(lo, hi):
        i = rows[j]
        out[i, :] = 0
        L = length[i]
        for t in range(max(L - 1, 0) + (1 if closed[i] and L >= 3 else 0)):
            a = members[i, t]
            b = members[i, t + 1] if t + 1 < L else members[i, 0]
            # a proposer below i (or none but i) rules i out: ask the lower vertices first
            if a < i and b < i:
                continue
            if b < i:
                by_b = _ring_has(members, length, closed, b, i, a)
                if by_b:
                    continue
                by_a = _ring_has(members, length, closed, a, b, i)
            else:
                by_a = _ring_has(members, length, closed, a, b, i)
                if by_a and a < i:
                    continue
                by_b = _ring_has(members, length, closed, b, i, a)
            if by_a or by_b:
                out[i, t] = 1 + by_a + by_b


def _pair_votes(rings, rows, code=None):
    """``(n, K) int8`` (:func:`_votes_of_pairs`) with rows ``rows (r,) int64`` computed and
    the others taken from ``code`` (narrower when the rings have grown wider), or 0."""
    out = np.zeros(rings.members.shape, np.int8)
    if code is not None:
        out[:, : code.shape[1]] = code
    split_rows(_votes_of_pairs, len(rows), rings.members, rings.length, rings.closed, rows, out)
    return out


@njit(cache=True)
def _collect_votes(members, length, code):
    """Every proposed triangle with two or three votes once, from its lowest-index proposer
    (as ``code``, see :func:`_votes_of_pairs`, marks them): faces ``(m, 3) int64``, votes
    ``(m,) int8``, and how many have two."""
    n, width = code.shape
    total = 0
    for i in range(n):
        for t in range(width):
            total += code[i, t] != 0
    faces = np.empty((total, 3), np.int64)
    votes = np.empty(total, np.int8)
    m = 0
    for i in range(n):
        L = length[i]
        for t in range(width):
            if code[i, t]:
                faces[m, 0] = i
                faces[m, 1] = members[i, t]
                faces[m, 2] = members[i, t + 1] if t + 1 < L else members[i, 0]
                votes[m] = code[i, t]
                m += 1
    return faces, votes, int((votes == 2).sum())


@njit(cache=True, inline="always")
def _edge_slot(edges, key):
    """Slot of ``key`` in the open-addressing set ``edges`` (power-of-two size, -1 = empty):
    where it is, or the empty slot where it goes."""
    mask = edges.shape[0] - 1
    h = (key * _HASH) & mask
    while edges[h] >= 0 and edges[h] != key:
        h = (h + 1) & mask
    return h


@njit(cache=True)
def _edge_in(edges, key):
    return edges[_edge_slot(edges, key)] == key


@njit(cache=True)
def _accept_manifold(faces, order, n_forced, n):
    """Accept ``faces[order]`` in turn: the first ``n_forced`` always, the rest only when none
    of their directed edges is used yet. Returns ``accepted (len(order),) bool`` and the set
    of the accepted faces' directed edges (keys ``u * n + v``)."""
    m = order.shape[0]
    size = 1
    while size < 6 * m + 16:
        size *= 2
    edges = np.full(size, -1, np.int64)
    accepted = np.zeros(m, np.bool_)
    for j in range(m):
        f = order[j]
        if j >= n_forced:
            free = True
            for e in range(3):
                if _edge_in(edges, faces[f, e] * n + faces[f, (e + 1) % 3]):
                    free = False
                    break
            if not free:
                continue
        accepted[j] = True
        for e in range(3):
            key = faces[f, e] * n + faces[f, (e + 1) % 3]
            edges[_edge_slot(edges, key)] = key
    return accepted, edges
