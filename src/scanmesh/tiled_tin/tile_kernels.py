"""Numba kernels of a tile's output: which triangles it owns, each starting at its lowest vertex, their edge lengths."""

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
def rotated(F):
    """The triangles ``F (f, 3)`` each rotated to start at its lowest vertex, orientation kept: (f, 3) int64."""
    f = F.shape[0]
    out = np.empty((f, 3), np.int64)
    for t in range(f):
        a, b, c = F[t, 0], F[t, 1], F[t, 2]
        if b < a and b < c:
            a, b, c = b, c, a
        elif c < a and c < b:
            a, b, c = c, a, b
        out[t, 0], out[t, 1], out[t, 2] = a, b, c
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
def squared_edge_lengths(xyz, faces):
    """(3f,) float64 squared horizontal lengths of the edges of ``faces (f, 3)`` over ``xyz (v, 3)`` (shared edges twice)."""
    f = faces.shape[0]
    out = np.empty(3 * f)
    for t in range(f):
        for j in range(3):
            a, b = faces[t, j], faces[t, (j + 1) % 3]
            dx, dy = xyz[a, 0] - xyz[b, 0], xyz[a, 1] - xyz[b, 1]
            out[3 * t + j] = dx * dx + dy * dy
    return out


@njit(cache=True)
def in_boxes(x, y, slot, boxes):
    """(n,) bool: whether point ``(x[i], y[i])`` lies in the closed box ``boxes[slot[i]]`` (rows ``x0, y0, x1, y1``)."""
    n = x.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        b = slot[i]
        out[i] = boxes[b, 0] <= x[i] <= boxes[b, 2] and boxes[b, 1] <= y[i] <= boxes[b, 3]
    return out
