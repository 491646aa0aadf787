"""Lawson edge flips over flat triangle arrays, with exact in-circle tests.

A triangulation is held as ``T`` (cap, 3) int32 vertex rows, counter-clockwise, and
``N`` (cap, 3) int32, ``N[t, j]`` the triangle across the edge opposite ``T[t, j]``
(-1 on a fixed boundary). Vertex indices are rows of ``P`` (u, 2) float64, except the
optional ``ghost`` vertex, a symbolic point at infinity (pass -1 for none): a triangle
``(x, y, ghost)`` stands for the open half-plane left of ``x -> y`` outside the hull,
and its "circumcircle" is that half-plane plus the open segment ``x y``. With the ghost
every triangulation covers the whole plane and hull edges flip like any other.
In-circle ties are broken by the symbolic perturbation of :mod:`scanmesh.predicates`
keyed on coordinates, so the flips end at the one triangulation of the perturbed points.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.predicates import incircle_perturbed_xy, orient2d_xy


@njit(cache=True, inline="always")
def slot(N, u, t):
    """The position k with ``N[u, k] == t``."""
    if N[u, 0] == t:
        return 0
    if N[u, 1] == t:
        return 1
    return 2


@njit(cache=True)
def _strictly_between(P, x, y, q):
    """Is q, collinear with x and y, strictly inside segment x y?"""
    k = 0 if P[x, 0] != P[y, 0] else 1
    lo = min(P[x, k], P[y, k])
    hi = max(P[x, k], P[y, k])
    return lo < P[q, k] < hi


@njit(cache=True)
def in_circle(P, T, t, q, ghost):
    """Is vertex q strictly inside the circumcircle of triangle t (ghost rules above)?

    For a real triangle, ties (q on the circle) are broken by the perturbation keyed on
    coordinates (:func:`scanmesh.predicates.incircle_perturbed_xy`): q is then strictly
    inside or outside, never on. The ghost's half-planes are not perturbed (the lift
    perturbation leaves orientations, hence the hull, alone).
    """
    if q == ghost:
        return False
    for k in range(3):
        if T[t, k] == ghost:
            x = T[t, (k + 1) % 3]
            y = T[t, (k + 2) % 3]
            o = orient2d_xy(P[x, 0], P[x, 1], P[y, 0], P[y, 1], P[q, 0], P[q, 1])
            if o != 0.0:
                return o > 0.0
            return _strictly_between(P, x, y, q)
    a, b, c = T[t, 0], T[t, 1], T[t, 2]
    return incircle_perturbed_xy(P[a, 0], P[a, 1], P[b, 0], P[b, 1], P[c, 0], P[c, 1], P[q, 0], P[q, 1]) > 0.0


@njit(cache=True)
def flip(T, N, t, j):
    """Flip the edge opposite ``T[t, j]``, shared with ``u = N[t, j]``; returns u.

    With ``t = (p, a, b)`` and q the far vertex of u, afterwards ``t = (p, a, q)`` and
    ``u = (p, q, b)``: p sits at position 0 of both, opposite their outer edges.
    """
    p = T[t, j]
    a = T[t, (j + 1) % 3]
    b = T[t, (j + 2) % 3]
    u = N[t, j]
    k = slot(N, u, t)
    q = T[u, k]
    ta = N[t, (j + 2) % 3]
    tb = N[t, (j + 1) % 3]
    ua = N[u, (k + 1) % 3]
    ub = N[u, (k + 2) % 3]
    T[t, 0], T[t, 1], T[t, 2] = p, a, q
    N[t, 0], N[t, 1], N[t, 2] = ua, u, ta
    T[u, 0], T[u, 1], T[u, 2] = p, q, b
    N[u, 0], N[u, 1], N[u, 2] = ub, tb, t
    if ua >= 0:
        N[ua, slot(N, ua, u)] = t
    if tb >= 0:
        N[tb, slot(N, tb, t)] = u
    return u


@njit(cache=True)
def legalize_star(P, T, N, stack, top, ghost):
    """Flip until the triangles around a new vertex p are Delaunay; returns the last triangle touched.

    ``stack[:top]`` holds triangles with p at position 0 whose outer edge (opposite p)
    may be illegal. Each flip replaces one such edge by two (Lawson's insertion step).
    """
    last = stack[0]
    while top > 0:
        top -= 1
        t = stack[top]
        u = N[t, 0]
        if u < 0:
            continue
        if in_circle(P, T, t, T[u, slot(N, u, t)], ghost):
            u = flip(T, N, t, np.int32(0))  # the type of j below: one compiled flip
            stack[top] = t
            stack[top + 1] = u
            top += 2
        last = t
    return last


@njit(cache=True)
def make_delaunay(P, T, N, m):
    """Flip the triangulation ``T[:m]`` (no ghost, -1 on the boundary) to Delaunay; returns the flip count.

    Every interior edge starts on a stack; an illegal edge is flipped and the four edges
    of its quadrilateral are pushed again (Lawson's algorithm: terminates, O(m^2) flips
    in the worst case, few for near-Delaunay starts).
    """
    cap = 8 * m + 16
    st_t = np.empty(cap, dtype=np.int32)
    st_j = np.empty(cap, dtype=np.int32)
    top = 0
    for t in range(m):
        for j in range(3):
            if N[t, j] > t:
                st_t[top] = t
                st_j[top] = j
                top += 1
    flips = 0
    while top > 0:
        top -= 1
        t = st_t[top]
        j = st_j[top]
        u = N[t, j]
        if u < 0 or not in_circle(P, T, t, T[u, slot(N, u, t)], np.int64(-1)):
            continue
        u = flip(T, N, t, j)
        flips += 1
        if top + 4 > cap:
            cap2 = 2 * cap
            nt = np.empty(cap2, dtype=np.int32)
            nj = np.empty(cap2, dtype=np.int32)
            nt[:top] = st_t[:top]
            nj[:top] = st_j[:top]
            st_t, st_j, cap = nt, nj, cap2
        st_t[top], st_j[top] = t, 0
        st_t[top + 1], st_j[top + 1] = t, 2
        st_t[top + 2], st_j[top + 2] = u, 0
        st_t[top + 3], st_j[top + 3] = u, 1
        top += 4
    return flips
