"""Fast Point Feature Histograms (FPFH; Rusu, Blodow and Beetz, ICRA 2009).

Each point gets a 33-bin descriptor of the local surface shape, invariant to rigid
motion: for every neighbour pair, three angles of the Darboux frame built on the
points and their normals, binned 11 ways each (the simplified point feature
histogram, SPFH), then the point's own SPFH plus the distance-weighted mean of its
neighbours' SPFHs. Normals must be consistently oriented (see :func:`orient_towards`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from ..normals import orient_normals

N_BINS = 11
#: Length of an FPFH descriptor: three angle histograms of :data:`N_BINS` bins.
FPFH_LENGTH = 3 * N_BINS


def fpfh(points: np.ndarray, normals: np.ndarray, *, radius: float, tree: cKDTree | None = None) -> np.ndarray:
    """FPFH descriptors ``(n, 33) float64`` of ``points (n, 3)`` with oriented unit ``normals (n, 3)``.

    Neighbours: all points within ``radius`` (points' units), found with ``tree`` (a
    cKDTree on ``points``, built when None). Each of the three 11-bin histograms (angle
    theta, then alpha, then phi, in Rusu's notation) of a point's SPFH sums to 100 (0
    without neighbours); the descriptor adds the inverse-distance weighted mean of the
    neighbours' SPFHs, so it sums to at most 600.
    """
    if tree is None:
        tree = cKDTree(points)
    # the pair feature does not depend on the order of the pair: evaluate each once
    pairs = tree.query_pairs(radius, output_type="ndarray").astype(np.int64, copy=False)
    return _fpfh_kernel(points, normals, pairs.reshape(-1, 2))


def orient_towards(points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray | None) -> np.ndarray:
    """``normals (n, 3)`` flipped to face the sensor: towards the position ``viewpoint[:3, 3]``
    of a 4x4 sensor pose, or, when ``viewpoint`` is None, towards +z (a scanner looking
    along -z of the cloud's frame, as in Stanford range scans). A new array."""
    if viewpoint is not None:
        return orient_normals(points, normals, viewpoint=np.asarray(viewpoint, dtype=np.float64)[:3, 3])
    return np.where((normals[:, 2] < 0)[:, None], -normals, normals)


@njit(cache=True)
def _bin(value, lo, hi):
    b = math.floor(N_BINS * (value - lo) / (hi - lo))
    return min(max(b, 0), N_BINS - 1)


@njit(cache=True)
def _pair_bins(p1, n1, p2, n2):
    """The three bins (theta, alpha, phi) of the pair feature of (p1, n1) and (p2, n2), or -1s
    when the pair has no frame (coincident points, or a normal along the connecting line)."""
    dx, dy, dz = p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist == 0.0:
        return -1, -1, -1
    dx, dy, dz = dx / dist, dy / dist, dz / dist
    c1 = n1[0] * dx + n1[1] * dy + n1[2] * dz
    c2 = n2[0] * dx + n2[1] * dy + n2[2] * dz
    # the frame sits on the point whose normal is closer to the connecting line (Rusu)
    if abs(c1) >= abs(c2):
        ux, uy, uz = n1[0], n1[1], n1[2]
        tx, ty, tz = n2[0], n2[1], n2[2]
        phi = c1
    else:
        ux, uy, uz = n2[0], n2[1], n2[2]
        tx, ty, tz = n1[0], n1[1], n1[2]
        dx, dy, dz = -dx, -dy, -dz
        phi = -c2
    vx, vy, vz = uy * dz - uz * dy, uz * dx - ux * dz, ux * dy - uy * dx
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vn == 0.0:
        return -1, -1, -1
    vx, vy, vz = vx / vn, vy / vn, vz / vn
    wx, wy, wz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    alpha = vx * tx + vy * ty + vz * tz
    theta = math.atan2(wx * tx + wy * ty + wz * tz, ux * tx + uy * ty + uz * tz)
    return _bin(theta, -math.pi, math.pi), N_BINS + _bin(alpha, -1.0, 1.0), 2 * N_BINS + _bin(phi, -1.0, 1.0)


@njit(cache=True)
def _fpfh_kernel(points, normals, pairs):
    n = points.shape[0]
    f = 3 * N_BINS
    spfh = np.zeros((n, f))
    count = np.zeros(n)
    m = pairs.shape[0]
    weight = np.zeros(m)  # 0 for coincident points: not neighbours
    for e in range(m):
        i, j = pairs[e, 0], pairs[e, 1]
        d2 = 0.0
        for k in range(3):
            d2 += (points[i, k] - points[j, k]) ** 2
        if d2 == 0.0:
            continue
        weight[e] = 1.0 / math.sqrt(d2)
        a, b, c = _pair_bins(points[i], normals[i], points[j], normals[j])
        if a < 0:
            continue
        for v in (i, j):
            spfh[v, a] += 1.0
            spfh[v, b] += 1.0
            spfh[v, c] += 1.0
            count[v] += 1.0
    for v in range(n):
        if count[v] > 0:
            for k in range(f):
                spfh[v, k] *= 100.0 / count[v]
    acc = np.zeros((n, f))
    total = np.zeros(n)
    for e in range(m):
        w = weight[e]
        if w == 0.0:
            continue
        i, j = pairs[e, 0], pairs[e, 1]
        for k in range(f):
            acc[i, k] += w * spfh[j, k]
            acc[j, k] += w * spfh[i, k]
        total[i] += w
        total[j] += w
    for v in range(n):
        if total[v] > 0:
            for k in range(f):
                spfh[v, k] += acc[v, k] / total[v]
    return spfh
