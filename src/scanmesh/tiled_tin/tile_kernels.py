"""Numba kernels of a tile's output: its owned triangles in canonical order, their edge lengths."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def canonical_owned(T, ids, own):
    """The rows of ``T (m, 3)`` (local vertices with global ``ids (n,)``) whose lowest-id vertex is
    ``own``, each rotated to start at that vertex (orientation kept), sorted by their ids:
    (f, 3) int64 local vertices."""
    m = T.shape[0]
    out = np.empty((m, 3), np.int64)
    f = 0
    for t in range(m):
        k = 0
        if ids[T[t, 1]] < ids[T[t, k]]:
            k = 1
        if ids[T[t, 2]] < ids[T[t, k]]:
            k = 2
        if own[T[t, k]]:
            for j in range(3):
                out[f, j] = T[t, (k + j) % 3]
            f += 1
    out = out[:f]
    order = np.argsort(ids[out[:, 0]], kind="mergesort")
    out = out[order]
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
def edge_lengths(xyz, faces):
    """(3f,) float64 horizontal lengths of the edges of ``faces (f, 3)`` over ``xyz (v, 3)`` (shared edges twice)."""
    f = faces.shape[0]
    out = np.empty(3 * f)
    for t in range(f):
        for j in range(3):
            a, b = faces[t, j], faces[t, (j + 1) % 3]
            out[3 * t + j] = np.hypot(xyz[a, 0] - xyz[b, 0], xyz[a, 1] - xyz[b, 1])
    return out
