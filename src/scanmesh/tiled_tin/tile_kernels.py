"""Numba kernels of a tile's output: which triangles it owns, their face records (each starting at its lowest vertex), their edge lengths."""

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
def touching(T, flag):
    """(m,) bool: the rows of ``T (m, 3)`` with a vertex where ``flag (n,) bool`` is set."""
    m = T.shape[0]
    out = np.empty(m, np.bool_)
    for t in range(m):
        out[t] = flag[T[t, 0]] or flag[T[t, 1]] or flag[T[t, 2]]
    return out


@njit(cache=True, inline="always")
def _put_face(out, at, a, b, c):
    """One ``list uchar uint`` face record (13 bytes, little-endian) at byte ``at`` of ``out``."""
    out[at] = 3
    for j, v in enumerate((a, b, c)):
        for k in range(4):
            out[at + 1 + 4 * j + k] = (v >> (8 * k)) & 0xFF


@njit(cache=True)
def pack_faces(F, rank, ids, X, Y, local, merged, squared):
    """Pack the triangles ``F (f, 3)`` (local rows with global ``ids``) as face records, each
    rotated to start at its lowest-id vertex, orientation kept: into ``local (13 f,) uint8``
    as ``rank`` (the row of each vertex in the tile file), and into ``merged`` (the same size,
    or empty to skip) as global ids. ``squared (3 f,)`` gets the squared horizontal lengths
    (metres², over ``X, Y``) of each triangle's edges (shared edges twice)."""
    f = F.shape[0]
    both = merged.shape[0] > 0
    for t in range(f):
        a, b, c = F[t, 0], F[t, 1], F[t, 2]
        if ids[b] < ids[a] and ids[b] < ids[c]:
            a, b, c = b, c, a
        elif ids[c] < ids[a] and ids[c] < ids[b]:
            a, b, c = c, a, b
        _put_face(local, 13 * t, rank[a], rank[b], rank[c])
        if both:
            _put_face(merged, 13 * t, ids[a], ids[b], ids[c])
        for j, (p, q) in enumerate(((a, b), (b, c), (c, a))):
            dx, dy = X[p] - X[q], Y[p] - Y[q]
            squared[3 * t + j] = dx * dx + dy * dy


@njit(cache=True)
def in_boxes(x, y, slot, boxes):
    """(n,) bool: whether point ``(x[i], y[i])`` lies in the closed box ``boxes[slot[i]]`` (rows ``x0, y0, x1, y1``)."""
    n = x.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        b = slot[i]
        out[i] = boxes[b, 0] <= x[i] <= boxes[b, 2] and boxes[b, 1] <= y[i] <= boxes[b, 3]
    return out
