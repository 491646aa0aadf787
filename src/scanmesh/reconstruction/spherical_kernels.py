"""numba kernels of the 360-degree reconstruction (flat arrays in, flat arrays out).

Written for speed: the same steps in numpy took 28 s of 37 on a 1.35-million-point room
(7.8 million directed edges, each through several temporary arrays); these take about 1 s.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def adjacency(faces, n):
    """CSR adjacency ``(indptr (n+1,), indices)`` of ``faces (m, 3)``: each face's two other
    corners under each corner (an edge shared by two faces is listed twice)."""
    counts = np.zeros(n + 1, np.int64)
    for f in range(faces.shape[0]):
        for k in range(3):
            counts[faces[f, k] + 1] += 2
    for i in range(n):
        counts[i + 1] += counts[i]
    indices = np.empty(counts[n], np.int64)
    fill = counts[:-1].copy()
    for f in range(faces.shape[0]):
        for k in range(3):
            a = faces[f, k]
            indices[fill[a]] = faces[f, (k + 1) % 3]
            indices[fill[a] + 1] = faces[f, (k + 2) % 3]
            fill[a] += 2
    return counts, indices


@njit(cache=True, inline="always")
def _angle(d, a, b):
    """The angle between unit vectors ``d[a]`` and ``d[b]`` (radians, accurate when small)."""
    x = d[a, 0] - d[b, 0]
    y = d[a, 1] - d[b, 1]
    z = d[a, 2] - d[b, 2]
    half = 0.5 * np.sqrt(x * x + y * y + z * z)
    return 2.0 * np.arcsin(min(half, 1.0))


@njit(cache=True, inline="always")
def _tangent(d, a, b, out):
    """``out`` = the unit tangent at ``d[a]`` towards ``d[b]``; False when they coincide."""
    dot = d[a, 0] * d[b, 0] + d[a, 1] * d[b, 1] + d[a, 2] * d[b, 2]
    norm = 0.0
    for c in range(3):
        out[c] = d[b, c] - dot * d[a, c]
        norm += out[c] * out[c]
    if norm == 0.0:
        return False
    norm = np.sqrt(norm)
    for c in range(3):
        out[c] /= norm
    return True


@njit(cache=True)
def steps(d, r, indptr, indices, across_cos, short, long_, axis, residual):
    """Each point's sampling steps on the sphere and its range residual.

    ``d (n, 3)`` unit directions, ``r (n,)`` ranges, the CSR adjacency. Out: ``short[i]``
    its shortest edge (radians), ``axis[i]`` the unit tangent along it, ``long_[i]`` its
    shortest edge more than ``arccos(across_cos)`` from that one (``short`` when none),
    ``residual[i]`` its range minus the range interpolated between the neighbour along the
    short step and the nearest neighbour on the opposite side (NaN when it has none): the
    second difference whose spread is the range noise. NaN everywhere for a point in no face.
    """
    n = d.shape[0]
    t = np.empty(3)
    for i in range(n):
        lo, hi = indptr[i], indptr[i + 1]
        short[i] = np.nan
        long_[i] = np.nan
        residual[i] = np.nan
        axis[i, :] = np.nan
        if lo == hi:
            continue
        best, best_j = np.inf, -1
        for e in range(lo, hi):
            length = _angle(d, i, indices[e])
            if 0.0 < length < best:
                best, best_j = length, indices[e]
        if best_j < 0:
            continue
        short[i] = best
        _tangent(d, i, best_j, t)
        axis[i, 0], axis[i, 1], axis[i, 2] = t[0], t[1], t[2]
        across, back, back_j = np.inf, np.inf, -1
        u = np.empty(3)
        for e in range(lo, hi):
            j = indices[e]
            if not _tangent(d, i, j, u):
                continue
            cos = u[0] * t[0] + u[1] * t[1] + u[2] * t[2]
            length = _angle(d, i, j)
            if abs(cos) < across_cos and length < across:
                across = length
            if cos < -across_cos and length < back:
                back, back_j = length, j
        long_[i] = across if across < np.inf else best
        if back_j >= 0:
            residual[i] = r[i] - (r[best_j] * back + r[back_j] * best) / (best + back)


@njit(cache=True)
def ring_medians(values, indptr, indices, out):
    """``out[i]``: the median of ``values`` over point ``i`` and its neighbours (the CSR
    adjacency; NaN values left out, NaN when all are)."""
    n = values.shape[0]
    buf = np.empty(1 + int(np.max(indptr[1:] - indptr[:-1])) if n else 1)
    for i in range(n):
        k = 0
        if not np.isnan(values[i]):
            buf[k] = values[i]
            k += 1
        for e in range(indptr[i], indptr[i + 1]):
            v = values[indices[e]]
            if not np.isnan(v):
                buf[k] = v
                k += 1
        out[i] = np.median(buf[:k]) if k else np.nan


@njit(cache=True)
def carve(d, r, faces, short, long_, axis, edge_factor, tan_angle, depth_noise, long_edge, depth_jump):
    """Per face ``(m,)``: ``long_edge[f]`` when, seen from either end, an edge goes farther
    across the sampling lines than ``edge_factor`` line steps (``long_``), or farther along
    them (``axis``) than ``edge_factor`` times a point step (``short``) that grows to a line
    step as the edge crosses to the next line;
    ``depth_jump[f]`` when its corners' ranges spread more than ``tan_angle`` times its
    nearest range times its longest edge on the sphere, plus ``depth_noise``: steeper than
    the angle by more than the range noise explains."""
    u = np.empty(3)
    for f in range(faces.shape[0]):
        too_long = False
        longest = 0.0
        for k in range(3):
            a, b = faces[f, k], faces[f, (k + 1) % 3]
            length = _angle(d, a, b)
            longest = max(longest, length)
            for p, q in ((a, b), (b, a)):
                if np.isnan(short[p]) or not _tangent(d, p, q, u):
                    too_long = True
                    continue
                cos = abs(u[0] * axis[p, 0] + u[1] * axis[p, 1] + u[2] * axis[p, 2])
                along, across = length * cos, length * np.sqrt(max(0.0, 1.0 - cos * cos))
                s, l = short[p], long_[p]
                # across the lines: one line step; along them: one point step, growing to a
                # line step for an edge that also crosses to the next line
                allowed = s + (l - s) * min(1.0, across / l)
                if not (across <= edge_factor * l and along <= edge_factor * allowed):
                    too_long = True
        long_edge[f] = too_long
        r0, r1, r2 = r[faces[f, 0]], r[faces[f, 1]], r[faces[f, 2]]
        near = min(r0, min(r1, r2))
        spread = max(r0, max(r1, r2)) - near
        depth_jump[f] = spread > tan_angle * near * longest + depth_noise
