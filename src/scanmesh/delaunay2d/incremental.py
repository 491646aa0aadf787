"""Randomized incremental Delaunay triangulation with Lawson flips (the "regular" algorithm).

Points are inserted in a biased randomized insertion order (BRIO, Amenta, Choi & Rote
2003): a random permutation cut into rounds of doubling size, each round sorted along a
Hilbert curve so consecutive points are close. Each point is located by a stochastic
visibility walk (Devillers, Pion & Teillaud 2002) from the last triangle touched, its
triangle (or edge) is split, and Lawson flips restore the Delaunay property.

There is no big finite enclosing triangle: a symbolic vertex at infinity (the "ghost")
closes the hull, so the triangulation always covers the plane and every decision is an
exact orientation or in-circle test (see :mod:`scanmesh.delaunay2d.flips`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.delaunay2d.flips import legalize_star, slot
from scanmesh.predicates import orient2d_xy

_HILBERT_BITS = 16
_FIRST_ROUND = 128  # BRIO rounds halve down to this size


@njit(cache=True)
def _hilbert_keys(P):
    """(u,) int64 Hilbert-curve index of each point on a 2^16 grid over the bounding box (ordering only)."""
    u = P.shape[0]
    side = 1 << _HILBERT_BITS
    x0, x1 = P[:, 0].min(), P[:, 0].max()
    y0, y1 = P[:, 1].min(), P[:, 1].max()
    sx = (side - 1) / (x1 - x0) if x1 > x0 else 0.0
    sy = (side - 1) / (y1 - y0) if y1 > y0 else 0.0
    keys = np.empty(u, dtype=np.int64)
    for i in range(u):
        x = int((P[i, 0] - x0) * sx)
        y = int((P[i, 1] - y0) * sy)
        d = 0
        s = side >> 1
        while s > 0:
            rx = 1 if (x & s) else 0
            ry = 1 if (y & s) else 0
            d += s * s * ((3 * rx) ^ ry)
            if ry == 0:  # reflect and transpose the quadrant so the curve stays connected
                if rx == 1:
                    x = side - 1 - x
                    y = side - 1 - y
                x, y = y, x
            s >>= 1
        keys[i] = d
    return keys


def insertion_order(P: np.ndarray, seed: int = 0) -> np.ndarray:
    """(u,) int32 BRIO order of the rows of ``P`` (u, 2): random rounds, Hilbert order inside each.

    Deterministic for a given ``seed``; only the running time depends on the order.
    """
    u = len(P)
    keys = _hilbert_keys(P)
    order = np.random.default_rng(seed).permutation(u).astype(np.int32)
    end = u
    while end > 0:
        start = end // 2 if end > _FIRST_ROUND else 0
        part = order[start:end]
        order[start:end] = part[np.argsort(keys[part])]
        end = start
    return order


@njit(cache=True)
def _locate(P, T, N, t, px, py, ghost, rnd):
    """Stochastic visibility walk from triangle t to the one holding (px, py).

    Returns ``(t, j, rnd)``: a real triangle with the point inside (j = -1) or on the edge
    opposite ``T[t, j]``; or a ghost triangle (j = -1) when the point is strictly outside
    the hull beyond its edge. ``rnd`` is the walk's random state (an xorshift word).
    """
    for k in range(3):
        if T[t, k] == ghost:
            t = N[t, k]
            break
    while True:
        rnd ^= (rnd << 13) & 0xFFFFFFFF
        rnd ^= rnd >> 17
        rnd ^= (rnd << 5) & 0xFFFFFFFF
        r = rnd % 3
        moved = False
        zero = -1
        for s in range(3):
            j = (r + s) % 3
            a = T[t, (j + 1) % 3]
            b = T[t, (j + 2) % 3]
            o = orient2d_xy(P[a, 0], P[a, 1], P[b, 0], P[b, 1], px, py)
            if o < 0.0:
                t = N[t, j]
                moved = True
                break
            if o == 0.0:
                zero = j
        if not moved:
            return t, zero, rnd
        for k in range(3):
            if T[t, k] == ghost:
                return t, -1, rnd


@njit(cache=True)
def _split_triangle(T, N, t, p, m, stack):
    """Split triangle t around new vertex p into slots t, m, m + 1; fills ``stack[:3]``."""
    a, b, c = T[t, 0], T[t, 1], T[t, 2]
    n0, n1, n2 = N[t, 0], N[t, 1], N[t, 2]
    B = m
    C = m + 1
    T[t, 0], T[t, 1], T[t, 2] = p, b, c
    N[t, 0], N[t, 1], N[t, 2] = n0, B, C
    T[B, 0], T[B, 1], T[B, 2] = p, c, a
    N[B, 0], N[B, 1], N[B, 2] = n1, C, t
    T[C, 0], T[C, 1], T[C, 2] = p, a, b
    N[C, 0], N[C, 1], N[C, 2] = n2, t, B
    N[n1, slot(N, n1, t)] = B
    N[n2, slot(N, n2, t)] = C
    stack[0], stack[1], stack[2] = t, B, C


@njit(cache=True)
def _split_edge(T, N, t, j, p, m, stack):
    """Split the edge opposite ``T[t, j]`` (and its two triangles) at new vertex p; fills ``stack[:4]``."""
    x = T[t, j]
    a = T[t, (j + 1) % 3]
    b = T[t, (j + 2) % 3]
    u = N[t, j]
    k = slot(N, u, t)
    q = T[u, k]
    na = N[t, (j + 2) % 3]
    nb = N[t, (j + 1) % 3]
    ma = N[u, (k + 1) % 3]
    mb = N[u, (k + 2) % 3]
    t2 = m
    u2 = m + 1
    T[t, 0], T[t, 1], T[t, 2] = p, x, a
    N[t, 0], N[t, 1], N[t, 2] = na, u2, t2
    T[t2, 0], T[t2, 1], T[t2, 2] = p, b, x
    N[t2, 0], N[t2, 1], N[t2, 2] = nb, t, u
    T[u, 0], T[u, 1], T[u, 2] = p, q, b
    N[u, 0], N[u, 1], N[u, 2] = mb, t2, u2
    T[u2, 0], T[u2, 1], T[u2, 2] = p, a, q
    N[u2, 0], N[u2, 1], N[u2, 2] = ma, u, t
    N[nb, slot(N, nb, t)] = t2
    N[ma, slot(N, ma, u)] = u2
    stack[0], stack[1], stack[2], stack[3] = t, t2, u, u2


@njit(cache=True)
def _triangulate(P, order):
    """Insert the rows of P in ``order``; returns ``(T, N, m, ghost)`` with ghost triangles included.

    The first two points of ``order`` and the first one off their line form the start
    triangle (``prepare`` guarantees one exists).
    """
    u = P.shape[0]
    ghost = u
    cap = 2 * u + 4
    T = np.empty((cap, 3), dtype=np.int32)
    N = np.empty((cap, 3), dtype=np.int32)
    stack = np.empty(cap + 8, dtype=np.int32)
    a, b = order[0], order[1]
    third = 2
    while orient2d_xy(P[a, 0], P[a, 1], P[b, 0], P[b, 1], P[order[third], 0], P[order[third], 1]) == 0.0:
        third += 1
    c = order[third]
    if orient2d_xy(P[a, 0], P[a, 1], P[b, 0], P[b, 1], P[c, 0], P[c, 1]) < 0.0:
        a, b = b, a
    T[0, 0], T[0, 1], T[0, 2] = a, b, c
    N[0, 0], N[0, 1], N[0, 2] = 2, 3, 1
    T[1, 0], T[1, 1], T[1, 2] = b, a, ghost
    N[1, 0], N[1, 1], N[1, 2] = 3, 2, 0
    T[2, 0], T[2, 1], T[2, 2] = c, b, ghost
    N[2, 0], N[2, 1], N[2, 2] = 1, 3, 0
    T[3, 0], T[3, 1], T[3, 2] = a, c, ghost
    N[3, 0], N[3, 1], N[3, 2] = 2, 1, 0
    # int64 from the start, not literals: numba would compile the callees for those types too
    m = np.int64(4)
    last = np.int64(0)
    rnd = np.int64(2463534242)
    for i in range(2, u):
        p = order[i]
        if i == third:
            continue
        t, j, rnd = _locate(P, T, N, last, P[p, 0], P[p, 1], ghost, rnd)
        if j < 0:
            _split_triangle(T, N, t, p, m, stack)
            m += 2
            top = 3
        else:
            _split_edge(T, N, t, j, p, m, stack)
            m += 2
            top = 4
        last = legalize_star(P, T, N, stack, top, ghost)
    return T, N, m, ghost


@njit(cache=True)
def _drop_ghosts(T, N, m, ghost, first):
    """The real triangles (local indices), their neighbours (-1 on the hull) and the CCW hull from ``first``."""
    new = np.full(m, -1, dtype=np.int32)
    count = 0
    for t in range(m):
        if T[t, 0] != ghost and T[t, 1] != ghost and T[t, 2] != ghost:
            new[t] = count
            count += 1
    tri = np.empty((count, 3), dtype=np.int32)
    nbr = np.empty((count, 3), dtype=np.int32)
    succ = np.full(ghost, -1, dtype=np.int32)
    k = 0
    for t in range(m):
        s = new[t]
        if s >= 0:
            for j in range(3):
                tri[s, j] = T[t, j]
                nbr[s, j] = new[N[t, j]]
        else:
            g = 0 if T[t, 0] == ghost else (1 if T[t, 1] == ghost else 2)
            # ghost (x, y, G): the hull runs y -> x counter-clockwise
            succ[T[t, (g + 2) % 3]] = T[t, (g + 1) % 3]
            k += 1
    hull = np.empty(k, dtype=np.int32)
    v = first
    for i in range(k):
        hull[i] = v
        v = succ[v]
    return tri, nbr, hull


def triangulate_incremental(P: np.ndarray, ids: np.ndarray, seed: int = 0):
    """Delaunay triangulation of distinct, not all collinear points ``P`` (u, 2) float64.

    ``ids`` (u,) maps rows of P to input indices. Returns ``(triangles (m, 3), neighbors
    (m, 3), hull (k,))`` in input indices (``ids.dtype``), CCW, -1 neighbours on the
    hull, the hull starting at ``ids[0]``.
    """
    T, N, m, ghost = _triangulate(P, insertion_order(P, seed))
    tri, nbr, hull = _drop_ghosts(T, N, m, ghost, 0)
    return ids[tri], nbr.astype(ids.dtype), ids[hull]
