"""Exact 3-D convex hull: incremental construction with outside sets, farthest point first.

Method (the structure of Qhull's, with exact decisions). Four affinely independent
points (chosen far apart, checked with exact orient3d) make the first tetrahedron;
every other point goes to the *outside set* of one face it sees (strictly above the
face's plane), or is dropped when it sees none. Repeatedly, the point of a face's
outside set farthest from the face (a float estimate: it only picks the order) is
inserted: the faces it sees are found by a walk from its face (they form one connected
cap), the cap's boundary edges (the horizon) are joined to the point by new faces, and
the points in the removed faces' outside sets move to the first new face they see, or
are dropped (they are then inside the new hull). Every visibility decision is an exact
:func:`~scanmesh.predicates.orient3d_xyz` sign; "sees" means strictly, so a point on the
plane of a face is never inserted through that face. O(n log n) on typical inputs;
O(n^2) in the worst case (no randomized bound is claimed).

Output faces are triangles, counter-clockwise seen from outside. Coplanar hull points:
a flat face of 4 or more points comes out as a triangulation of that polygon, in which a
point in the middle of the face or on one of its edges can be a vertex if it was
inserted before the points that cover it (never a point inside the hull). Of equal
points, the lowest index is reported.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.predicates import orient2d_xy, orient3d_xyz

from ..distinct import sorted_unique


@njit(cache=True, inline="always")
def orient_points(P, a, b, c, d):
    """> 0 iff point d is below (inside of) the face (a, b, c), CCW seen from outside."""
    return orient3d_xyz(P[a, 0], P[a, 1], P[a, 2], P[b, 0], P[b, 1], P[b, 2],
                        P[c, 0], P[c, 1], P[c, 2], P[d, 0], P[d, 1], P[d, 2])  # fmt: skip


@njit(cache=True)
def collinear3(P, a, b, c):
    """Exactly: are points a, b, c of ``P`` (n, 3) on one line? (All three projections collinear.)"""
    for u, v in ((0, 1), (1, 2), (2, 0)):
        if orient2d_xy(P[a, u], P[a, v], P[b, u], P[b, v], P[c, u], P[c, v]) != 0.0:
            return False
    return True


@njit(cache=True)
def farthest(P, a, b, c, stage):
    """The index of the point farthest (in floats) from point a (stage 1), the line ab (2) or the plane abc (3)."""
    ux, uy, uz = P[b, 0] - P[a, 0], P[b, 1] - P[a, 1], P[b, 2] - P[a, 2]
    vx, vy, vz = P[c, 0] - P[a, 0], P[c, 1] - P[a, 1], P[c, 2] - P[a, 2]
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    best = -1.0
    arg = 0
    for i in range(P.shape[0]):
        dx, dy, dz = P[i, 0] - P[a, 0], P[i, 1] - P[a, 1], P[i, 2] - P[a, 2]
        if stage == 1:
            v = dx * dx + dy * dy + dz * dz
        elif stage == 2:
            cx, cy, cz = dy * uz - dz * uy, dz * ux - dx * uz, dx * uy - dy * ux
            v = cx * cx + cy * cy + cz * cz
        else:
            v = abs(dx * nx + dy * ny + dz * nz)
        if v > best:
            best = v
            arg = i
    return arg


@njit(cache=True)
def first_off_line(P, a, b, start):
    """The first index i >= ``start`` with P[i] not on the line through a and b; -1 if none."""
    for i in range(start, P.shape[0]):
        if not collinear3(P, a, b, i):
            return i
    return -1


@njit(cache=True)
def first_off_plane(P, a, b, c, start):
    """The first index i >= ``start`` with P[i] not on the plane through a, b, c; -1 if none."""
    for i in range(start, P.shape[0]):
        if orient_points(P, a, b, c, i) != 0.0:
            return i
    return -1


@njit(cache=True)
def _incremental(P, seeds):
    """Faces (m, 3) int64 of the hull of ``P``, grown from the tetrahedron ``seeds``.

    No helper taking arrays is called in the loops: numba surrounds such calls with
    atomic reference counting that costs more than the geometry.
    """
    n = P.shape[0]
    cap = 4 * n + 16
    fv = np.empty((cap, 3), dtype=np.int64)
    fn = np.empty((cap, 3), dtype=np.int64)
    live = np.zeros(cap, dtype=np.bool_)
    head = np.full(cap, -1, dtype=np.int64)  # first point of each face's outside set
    seen = np.full(cap, -1, dtype=np.int64)  # the point a face's visibility was last tested for
    visible = np.zeros(cap, dtype=np.bool_)
    free = np.empty(cap, dtype=np.int64)
    nfree = 0
    nxt = np.full(n, -1, dtype=np.int64)  # next point in the same outside set
    owner = np.full(n, -1, dtype=np.int64)  # face whose outside set holds the point
    start_of = np.full(n, -1, dtype=np.int64)
    end_of = np.full(n, -1, dtype=np.int64)
    cone = np.empty(cap, dtype=np.int64)
    new = np.empty(cap, dtype=np.int64)
    hor_a = np.empty(cap, dtype=np.int64)
    hor_b = np.empty(cap, dtype=np.int64)
    hor_g = np.empty(cap, dtype=np.int64)
    far = np.full(cap, -1, dtype=np.int64)  # farthest point of each outside set ...
    height = np.zeros(cap)  # ... and its (float) orient3d magnitude
    pending = np.empty(cap, dtype=np.int64)  # faces that got outside points (some may be gone)
    npending = 0

    # the first tetrahedron, faces oriented so the fourth vertex is inside
    for t in range(4):
        a, b, c, d = seeds[(t + 1) % 4], seeds[(t + 2) % 4], seeds[(t + 3) % 4], seeds[t]
        if orient_points(P, a, b, c, d) < 0.0:
            b, c = c, b
        fv[t, 0], fv[t, 1], fv[t, 2] = a, b, c
        live[t] = True
        new[t] = t
    nfaces = 4
    nh = 4
    for f in range(4):
        for k in range(3):
            for g in range(4):
                for kk in range(3):
                    if fv[g, kk] == fv[f, (k + 1) % 3] and fv[g, (kk + 1) % 3] == fv[f, k]:
                        fn[f, k] = g
    # every other point starts in the outside set of a placeholder face, handed out below
    holder = cap - 1
    for p in range(n - 1, -1, -1):
        if p != seeds[0] and p != seeds[1] and p != seeds[2] and p != seeds[3]:
            nxt[p] = head[holder]
            head[holder] = p
    cone[0] = holder
    nvis = 1
    p = -1
    while nvis > 0:
        # the outside points of the removed faces go to the first new face they see (strictly)
        for t in range(nvis):
            f = cone[t]
            q = head[f]
            while q >= 0:
                following = nxt[q]
                owner[q] = -1
                h = 0
                while q != p and h < nh and owner[q] < 0:
                    g = new[h]
                    a, b, c = fv[g, 0], fv[g, 1], fv[g, 2]
                    o = orient3d_xyz(P[a, 0], P[a, 1], P[a, 2], P[b, 0], P[b, 1], P[b, 2],
                                     P[c, 0], P[c, 1], P[c, 2], P[q, 0], P[q, 1], P[q, 2])  # fmt: skip
                    if o < 0.0:
                        owner[q] = g
                        nxt[q] = head[g]
                        if head[g] < 0:
                            pending[npending] = g
                            npending += 1
                        head[g] = q
                        if -o > height[g]:  # |o| grows with the distance to the face's plane
                            height[g] = -o
                            far[g] = q
                    h += 1
                q = following
            head[f] = -1
            if f != holder:
                live[f] = False
                visible[f] = False
                free[nfree] = f
                nfree += 1
        if p >= 0:
            owner[p] = -1
        # the next point: the farthest of a live face's outside set (as Qhull does)
        while npending > 0 and (not live[pending[npending - 1]] or head[pending[npending - 1]] < 0):
            npending -= 1
        nvis = 0
        if npending == 0:
            continue
        p = far[pending[npending - 1]]
        # the faces p sees: a walk from its face over neighbours that p also sees; their border is the horizon
        nh = 0
        cone[0] = owner[p]
        seen[owner[p]] = p
        visible[owner[p]] = True
        nstack = 1
        while nstack > nvis:
            f = cone[nvis]
            nvis += 1
            for k in range(3):
                g = fn[f, k]
                if seen[g] != p:
                    seen[g] = p
                    a, b, c = fv[g, 0], fv[g, 1], fv[g, 2]
                    visible[g] = orient3d_xyz(P[a, 0], P[a, 1], P[a, 2], P[b, 0], P[b, 1], P[b, 2],
                                              P[c, 0], P[c, 1], P[c, 2], P[p, 0], P[p, 1], P[p, 2]) < 0.0  # fmt: skip
                    if visible[g]:
                        cone[nstack] = g
                        nstack += 1
                if not visible[g]:
                    hor_a[nh] = fv[f, k]
                    hor_b[nh] = fv[f, (k + 1) % 3]
                    hor_g[nh] = g
                    nh += 1
        # new faces (a, b, p) on the horizon edges, linked to the kept faces and to each other
        for h in range(nh):
            if nfree > 0:
                nfree -= 1
                f = free[nfree]
            else:
                f = nfaces
                nfaces += 1
            a, b, g = hor_a[h], hor_b[h], hor_g[h]
            fv[f, 0], fv[f, 1], fv[f, 2] = a, b, p
            live[f] = True
            height[f] = 0.0
            fn[f, 0] = g
            for kk in range(3):
                if fv[g, kk] == b and fv[g, (kk + 1) % 3] == a:
                    fn[g, kk] = f
            start_of[a] = f
            end_of[b] = f
            new[h] = f
        for h in range(nh):
            f = new[h]
            fn[f, 1] = start_of[fv[f, 1]]
            fn[f, 2] = end_of[fv[f, 0]]
    out = np.empty((int(live[:nfaces].sum()), 3), dtype=np.int64)
    m = 0
    for f in range(nfaces):
        if live[f]:
            out[m] = fv[f]
            m += 1
    return out


@njit(cache=True)
def _lowest_equal(P, vertices):
    """For each index in ``vertices`` (distinct points, sorted lexicographically), the lowest index of a point equal to it."""
    rep = vertices.copy()
    h = vertices.shape[0]
    vx = np.empty(h)
    for t in range(h):
        vx[t] = P[vertices[t], 0]
    for i in range(P.shape[0]):
        x = P[i, 0]
        t = np.searchsorted(vx, x)  # the first vertex with this x, if any
        while t < h and vx[t] == x:
            v = vertices[t]
            if P[v, 1] == P[i, 1] and P[v, 2] == P[i, 2] and i < rep[t]:
                rep[t] = i
            t += 1
    return rep


def incremental_hull(P: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Triangles (m, 3) int64, CCW from outside, of the hull of ``P`` ((n, 3) float64, finite).

    ``seeds``: four indices of affinely independent points (the first tetrahedron).
    """
    faces = _incremental(P, seeds)
    used = sorted_unique(faces)
    used = used[np.lexsort((P[used, 2], P[used, 1], P[used, 0]))]
    rep = _lowest_equal(P, used)
    remap = np.zeros(len(P), dtype=np.int64)
    remap[used] = rep
    return remap[faces]
