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

from ..normals import orient_by_tree, orient_normals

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


def orient_towards(points: np.ndarray, normals: np.ndarray, sensor: tuple[np.ndarray, bool] | None, nbr: np.ndarray) -> np.ndarray:
    """``normals (n, 3)`` of ``points (n, 3)`` with consistent signs, a new array.

    ``sensor`` ``(pose (4, 4), orthographic)`` (from :func:`shared_sensors`): turned towards
    the pose's position, or, for an orthographic scanner (parallel rays along the pose's
    -z), towards its +z axis. None: propagated along the neighbour graph ``nbr (n, k)
    int64`` (rows: each point's nearest points) and turned outward
    (:func:`scanmesh.normals.orient_by_tree`). That rule moves with the points, so that two
    views of a surface in any relative pose get the same signs on their overlap: a fixed
    direction such as +z (a scanner looking along -z, as in Stanford range scans) does not,
    and registration of bare views turned over then fails (measured on 25 pairs of partial
    views each of the bunny and the dragon, overlap 30-70%, random rotations, noise 0.5
    spacing per axis: 13 and 11 registered within 1 degree with +z, 24 and 21 with this rule).
    """
    if sensor is None:
        return orient_by_tree(points, normals, nbr)
    pose, orthographic = np.asarray(sensor[0], dtype=np.float64), sensor[1]
    if orthographic:
        return np.where((normals @ pose[:3, 2] < 0)[:, None], -normals, normals)
    return orient_normals(points, normals, viewpoint=pose[:3, 3])


def sensor_of(cloud) -> tuple[np.ndarray, bool] | None:
    """``(viewpoint (4, 4), orthographic)`` of a PointCloud with a viewpoint, else None."""
    from ..geometry import PointCloud

    if not isinstance(cloud, PointCloud) or cloud.viewpoint is None:
        return None
    return cloud.viewpoint, cloud.is_orthographic


def shared_sensors(clouds) -> list:
    """:func:`sensor_of` each of ``clouds`` when every one has a sensor, else None for all:
    two clouds whose normals follow different rules (one faces its sensor, one is oriented
    along its graph) disagree on the signs of their overlap, and their descriptors then
    match nothing (measured: PCL's bun4.pcd, no VIEWPOINT, onto bun0.pcd, identity
    VIEWPOINT, 164 degrees off)."""
    sensors = [sensor_of(c) for c in clouds]
    return sensors if all(x is not None for x in sensors) else [None] * len(sensors)


@njit(cache=True, nogil=True)
def _bin(value, lo, hi):
    b = math.floor(N_BINS * (value - lo) / (hi - lo))
    return min(max(b, 0), N_BINS - 1)


@njit(cache=True, nogil=True)
def _fpfh_kernel(points, normals, pairs):
    # the pair feature inline, with no row views per pair: 1.6x faster on the bunny (measured)
    n = points.shape[0]
    f = 3 * N_BINS
    spfh = np.zeros((n, f))
    count = np.zeros(n)
    m = pairs.shape[0]
    weight = np.zeros(m)  # 0 for coincident points: not neighbours
    for e in range(m):
        i, j = pairs[e, 0], pairs[e, 1]
        dx, dy, dz = points[j, 0] - points[i, 0], points[j, 1] - points[i, 1], points[j, 2] - points[i, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 == 0.0:
            continue
        dist = math.sqrt(d2)
        weight[e] = 1.0 / dist
        dx, dy, dz = dx / dist, dy / dist, dz / dist
        c1 = normals[i, 0] * dx + normals[i, 1] * dy + normals[i, 2] * dz
        c2 = normals[j, 0] * dx + normals[j, 1] * dy + normals[j, 2] * dz
        # the Darboux frame sits on the point whose normal is closer to the connecting line (Rusu)
        if abs(c1) >= abs(c2):
            s, t = i, j
            phi = c1
        else:
            s, t = j, i
            dx, dy, dz = -dx, -dy, -dz
            phi = -c2
        ux, uy, uz = normals[s, 0], normals[s, 1], normals[s, 2]
        tx, ty, tz = normals[t, 0], normals[t, 1], normals[t, 2]
        vx, vy, vz = uy * dz - uz * dy, uz * dx - ux * dz, ux * dy - uy * dx
        vn = math.sqrt(vx * vx + vy * vy + vz * vz)
        if vn == 0.0:  # a normal along the connecting line: the pair has no frame
            continue
        vx, vy, vz = vx / vn, vy / vn, vz / vn
        wx, wy, wz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        alpha = vx * tx + vy * ty + vz * tz
        theta = math.atan2(wx * tx + wy * ty + wz * tz, ux * tx + uy * ty + uz * tz)
        a = _bin(theta, -math.pi, math.pi)
        b = N_BINS + _bin(alpha, -1.0, 1.0)
        c = 2 * N_BINS + _bin(phi, -1.0, 1.0)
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
