"""Numba kernels of a tile's output: which triangles it owns, their canonical order, their edge lengths."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _lowest(T, ids, t):
    """Which corner (0, 1, 2) of triangle ``t`` has the lowest id."""
    k = 0
    if ids[T[t, 1]] < ids[T[t, k]]:
        k = 1
    if ids[T[t, 2]] < ids[T[t, k]]:
        k = 2
    return k


@njit(cache=True)
def owned(T, ids, own):
    """(m,) bool: the rows of ``T (m, 3)`` (local vertices with global ``ids (n,)``) whose lowest-id vertex is ``own``."""
    m = T.shape[0]
    out = np.empty(m, np.bool_)
    for t in range(m):
        out[t] = own[T[t, _lowest(T, ids, t)]]
    return out


@njit(cache=True)
def canonical(F, ids):
    """The triangles ``F (f, 3)`` (rows of points with global ``ids``), each rotated to start at
    its lowest id (orientation kept), sorted by their ids: (f, 3) int64 rows."""
    f = F.shape[0]
    out = np.empty((f, 3), np.int64)
    for t in range(f):
        k = _lowest(F, ids, t)
        for j in range(3):
            out[t, j] = F[t, (k + j) % 3]
    key = np.empty(f, np.int64)
    for t in range(f):
        key[t] = ids[out[t, 0]]
    out = out[np.argsort(key)]
    i = 0
    while i < f:  # within each run of one first vertex (a few triangles), order by the other two
        j = i + 1
        while j < f and out[j, 0] == out[i, 0]:
            j += 1
        for p in range(i + 1, j):
            a, b = out[p, 1], out[p, 2]
            q = p - 1
            while q >= i and (ids[out[q, 1]] > ids[a] or (ids[out[q, 1]] == ids[a] and ids[out[q, 2]] > ids[b])):
                out[q + 1, 1], out[q + 1, 2] = out[q, 1], out[q, 2]
                q -= 1
            out[q + 1, 1], out[q + 1, 2] = a, b
        i = j
    return out


@njit(cache=True)
def touching(T, flag):
    """(m,) bool: the rows of ``T (m, 3)`` with a vertex where ``flag (n,) bool`` is set."""
    m = T.shape[0]
    out = np.empty(m, np.bool_)
    for t in range(m):
        out[t] = flag[T[t, 0]] or flag[T[t, 1]] or flag[T[t, 2]]
    return out


@njit(cache=True)
def edge_lengths(xyz, faces):
    """(3f,) float64 horizontal lengths of the edges of ``faces (f, 3)`` over ``xyz (v, 3)`` (shared edges twice)."""
    f = faces.shape[0]
    out = np.empty(3 * f)
    for t in range(f):
        for j in range(3):
            a, b = faces[t, j], faces[t, (j + 1) % 3]
            out[3 * t + j] = np.hypot(xyz[a, 0] - xyz[b, 0], xyz[a, 1] - xyz[b, 1])
    return out
