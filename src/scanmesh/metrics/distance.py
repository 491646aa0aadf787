"""Exact point-to-mesh distance: the nearest point on the nearest triangle, through a BVH.

The triangles go into a bounding-volume hierarchy (axis-aligned boxes), each node split
at the median of its triangles' centroids along the longest side of their box.
A query descends nearer child first and skips a box whose distance exceeds the best
triangle distance found so far: a box's distance is a lower bound for every triangle in
it, so no triangle that could be nearer is skipped (the answer equals brute force up to
rounding of the distances themselves). The query points are visited in Morton order and
each starts with the previous answer's triangle as its first bound. The closest point on
a triangle is Ericson's Voronoi-region test (Real-Time Collision Detection, 5.1.5).

Written here rather than taken from scipy: cKDTree holds points, not triangles, and a
centroid tree needs a radius bound that large faces make useless.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..distinct import sorted_unique
from ..geometry import Mesh, check_finite, real_points
from ..interop import coerce, coerce_points

_LEAF = 4  # triangles per leaf


def point_to_mesh_distance(points, mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance from each point to the nearest point of ``mesh``'s triangles.

    points : ``(n, 3)`` array-like of floats (never modified), or a trimesh, Open3D or
        PyVista object (its points, :func:`scanmesh.interop.coerce_points`).
    mesh : a :class:`~scanmesh.geometry.Mesh` (or a trimesh, Open3D or PyVista mesh) with
        at least one face.

    Returns ``(d (n,) float64, face (n,) int64, closest (n, 3) float64)``: the distance
    (mesh units), the index of a nearest face (one of them on ties) and the nearest
    point on it. Faces of zero area count as segments or points.
    Raises ValueError for a wrong shape, InvalidDataError for NaN/Inf or a mesh without faces.
    """
    from ..errors import InvalidDataError

    P = real_points(coerce_points(points), dims=(3,), caller="point_to_mesh_distance")
    check_finite(P, "point_to_mesh_distance")
    mesh = coerce(mesh)
    if not isinstance(mesh, Mesh):
        raise TypeError(f"point_to_mesh_distance expects a scanmesh Mesh, got {type(mesh).__name__}")
    if not len(mesh.faces):
        raise InvalidDataError("point_to_mesh_distance: the mesh has no faces", hint="measure against a mesh with triangles")
    check_finite(mesh.vertices, "point_to_mesh_distance (mesh vertices)", sorted_unique(mesh.faces))
    return TriangleBVH(mesh.vertices, mesh.faces).query(P)


class TriangleBVH:
    """A BVH over triangles ``faces (m, 3)``, ``m >= 1``, of ``vertices (n, 3) float64`` (only
    the vertices the faces use are read); build once, query often."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        corners = vertices[np.asarray(faces)]  # (m, 3, 3)
        # work relative to the centre of the box: far-off coordinates keep their digits
        self.origin = 0.5 * (corners.min(axis=(0, 1)) + corners.max(axis=(0, 1)))
        corners = corners - self.origin
        order, self.child, self.start, self.count = _build(np.ascontiguousarray(corners.mean(axis=1)), _LEAF)
        self.order = order
        self.triangles = np.ascontiguousarray(corners[order])
        self.lo, self.hi = _boxes(self.triangles, self.child, self.start, self.count)

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(d, face, closest)`` for ``points (n, 3) float64`` (see :func:`point_to_mesh_distance`)."""
        local = points - self.origin
        visit = np.argsort(_morton(local), kind="stable").astype(np.int64)
        d2, tri, closest = _query(local, visit, self.triangles, self.lo, self.hi, self.child, self.start, self.count)
        return np.sqrt(d2), self.order[tri], closest + self.origin


def _morton(points: np.ndarray) -> np.ndarray:
    """``(n,) uint64`` Morton keys of ``points (n, 3)``: 21 bits per axis over their bounding box."""
    if not len(points):
        return np.zeros(0, np.uint64)
    lo = points.min(axis=0)
    span = np.maximum(points.max(axis=0) - lo, np.finfo(np.float64).tiny)
    q = np.minimum(((points - lo) / span * 2097151.0).astype(np.uint64), np.uint64(2097151))
    key = np.zeros(len(points), np.uint64)
    for axis in range(3):
        x = q[:, axis]
        x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
        key |= x << np.uint64(axis)
    return key


@njit(cache=True)
def _select(idx, key, s, e, k):
    """Reorder ``idx[s:e]`` so that ``idx[k]`` holds the element of rank ``k - s`` by ``key[idx]``,
    with no larger key before it and no smaller after it (quickselect, median-of-3 pivot)."""
    lo, hi = s, e - 1
    while hi > lo:
        mid = (lo + hi) // 2
        a, b, c = key[idx[lo]], key[idx[mid]], key[idx[hi]]
        pivot = max(min(a, b), min(max(a, b), c))
        i, j = lo, hi
        while i <= j:
            while key[idx[i]] < pivot:
                i += 1
            while key[idx[j]] > pivot:
                j -= 1
            if i <= j:
                idx[i], idx[j] = idx[j], idx[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return


@njit(cache=True)
def _build(centroids, leaf):
    """A median-split BVH over triangles with ``centroids (m, 3)``: each node splits its range
    at the median along the longest side of its centroids' box.

    Returns ``(order (m,), child (k,), start (k,), count (k,))``: the triangles in leaf order;
    an inner node's children are ``child`` and ``child + 1``, a leaf (``child == -1``) holds
    ``order[start:start + count]``. Children come after their parent.
    """
    m = centroids.shape[0]
    # halving gives fewer than 2 m / leaf leaves, so fewer than 4 m / leaf nodes
    cap = 4 * ((m + leaf - 1) // leaf) + 1
    order = np.arange(m)
    child = np.full(cap, -1, np.int64)
    start = np.zeros(cap, np.int64)
    count = np.zeros(cap, np.int64)
    count[0] = m
    k = 1
    stack = np.empty(128, np.int64)
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        s, n = start[node], count[node]
        if n <= leaf:
            continue
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for t in range(s, s + n):
            for a in range(3):
                lo[a] = min(lo[a], centroids[order[t], a])
                hi[a] = max(hi[a], centroids[order[t], a])
        axis = int(np.argmax(hi - lo))
        half = n // 2
        _select(order, centroids[:, axis], s, s + n, s + half)
        child[node] = k
        start[k], count[k] = s, half
        start[k + 1], count[k + 1] = s + half, n - half
        stack[sp] = k
        stack[sp + 1] = k + 1
        sp += 2
        k += 2
    return order, child[:k].copy(), start[:k].copy(), count[:k].copy()


@njit(cache=True)
def _boxes(tris, child, start, count):
    """``(lo (k, 3), hi (k, 3))`` bounding boxes of the nodes over ``tris (m, 3, 3)`` in leaf order."""
    k = child.shape[0]
    lo = np.full((k, 3), np.inf)
    hi = np.full((k, 3), -np.inf)
    for node in range(k - 1, -1, -1):
        if child[node] < 0:
            for t in range(start[node], start[node] + count[node]):
                for c in range(3):
                    for a in range(3):
                        lo[node, a] = min(lo[node, a], tris[t, c, a])
                        hi[node, a] = max(hi[node, a], tris[t, c, a])
        else:
            for c in (child[node], child[node] + 1):
                for a in range(3):
                    lo[node, a] = min(lo[node, a], lo[c, a])
                    hi[node, a] = max(hi[node, a], hi[c, a])
    return lo, hi


@njit(cache=True)
def _gap2(lo, hi, p):
    """Squared distance from ``p`` to the interval ``[lo, hi]``."""
    if p < lo:
        return (lo - p) * (lo - p)
    if p > hi:
        return (p - hi) * (p - hi)
    return 0.0


@njit(cache=True)
def _box_d2(lo, hi, node, px, py, pz):
    """Squared distance from ``p`` to box ``node`` (0 inside)."""
    return _gap2(lo[node, 0], hi[node, 0], px) + _gap2(lo[node, 1], hi[node, 1], py) + _gap2(lo[node, 2], hi[node, 2], pz)


@njit(cache=True)
def closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point ``(x, y, z)`` to ``p`` on triangle ``abc`` (Ericson's region tests; a
    zero-area triangle is handled as its segments and points)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        if not d1 - d3 > 0.0:
            return _closest_on_edges(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz)
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        if not d2 - d6 > 0.0:
            return _closest_on_edges(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz)
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        if not (d4 - d3) + (d5 - d6) > 0.0:
            return _closest_on_edges(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz)
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
    denom = va + vb + vc
    if not denom > 0.0:
        # zero area (collinear or equal corners): the nearest point of the three edges
        return _closest_on_edges(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz)
    v = vb / denom
    w = vc / denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w


@njit(cache=True)
def _closest_on_segment(px, py, pz, ax, ay, az, bx, by, bz):
    dx, dy, dz = bx - ax, by - ay, bz - az
    length2 = dx * dx + dy * dy + dz * dz
    t = 0.0
    if length2 > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy + (pz - az) * dz) / length2))
    return ax + t * dx, ay + t * dy, az + t * dz


@njit(cache=True)
def _closest_on_edges(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    best = np.inf
    qx, qy, qz = ax, ay, az
    for ux, uy, uz, vx, vy, vz in ((ax, ay, az, bx, by, bz), (bx, by, bz, cx, cy, cz), (cx, cy, cz, ax, ay, az)):
        sx, sy, sz = _closest_on_segment(px, py, pz, ux, uy, uz, vx, vy, vz)
        d = (px - sx) ** 2 + (py - sy) ** 2 + (pz - sz) ** 2
        if d < best:
            best = d
            qx, qy, qz = sx, sy, sz
    return qx, qy, qz


@njit(cache=True)
def _triangle_d2(tris, t, px, py, pz):
    qx, qy, qz = closest_on_triangle(
        px, py, pz,
        tris[t, 0, 0], tris[t, 0, 1], tris[t, 0, 2],
        tris[t, 1, 0], tris[t, 1, 1], tris[t, 1, 2],
        tris[t, 2, 0], tris[t, 2, 1], tris[t, 2, 2],
    )  # fmt: skip
    return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2, qx, qy, qz


@njit(cache=True)
def _query(points, visit, tris, lo, hi, child, start, count):
    n = points.shape[0]
    d2 = np.empty(n)
    tri = np.empty(n, np.int64)
    closest = np.empty((n, 3))
    stack = np.empty(256, np.int64)
    guess = np.int64(0)  # not a literal 0: numba would compile _triangle_d2 for that type too
    for r in range(n):
        i = visit[r]
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        best, bx, by, bz = _triangle_d2(tris, guess, px, py, pz)
        best_t = guess
        stack[0] = 0
        sp = 1
        while sp > 0:
            sp -= 1
            node = stack[sp]
            if _box_d2(lo, hi, node, px, py, pz) >= best:
                continue  # nothing in it is strictly nearer
            c = child[node]
            if c < 0:
                for t in range(start[node], start[node] + count[node]):
                    d, qx, qy, qz = _triangle_d2(tris, t, px, py, pz)
                    if d < best:
                        best, best_t, bx, by, bz = d, t, qx, qy, qz
                continue
            dl = _box_d2(lo, hi, c, px, py, pz)
            dr = _box_d2(lo, hi, c + 1, px, py, pz)
            # push the farther child first so the nearer one is searched first
            if dl <= dr:
                if dr < best:
                    stack[sp] = c + 1
                    sp += 1
                if dl < best:
                    stack[sp] = c
                    sp += 1
            else:
                if dl < best:
                    stack[sp] = c
                    sp += 1
                if dr < best:
                    stack[sp] = c + 1
                    sp += 1
        d2[i] = best
        tri[i] = best_t
        closest[i, 0] = bx
        closest[i, 1] = by
        closest[i, 2] = bz
        guess = best_t
    return d2, tri, closest
