"""Exact k nearest neighbours of 3-D surface samples on a uniform voxel grid.

:class:`PointIndex` answers ``query(x, k, workers)`` like ``scipy.spatial.cKDTree`` does
(same shapes, dtypes, padding and the same distances, bit for bit), with a deterministic
tie rule. It exists because cKDTree was measured too slow for the reconstruction's
neighbour table: on the bunny's 34,834 vertices, build 12 ms + ``query(k=17)`` 65 ms on two
threads (105 ms on one), the largest single stage of a ~190 ms reconstruction. Scan and
mesh points are nearly uniform samples of a 2-manifold, so a uniform grid reaches each
point's neighbours in a few rows of cells without walking a tree: measured with
``benchmarks/bench_knn.py`` (bunny, build + query k = 17, medians of 7, load 1.3),
38.5 ms against cKDTree's 70.1 ms on two threads, 61.9 against 106.7 ms on one (0.55x,
0.58x; BENCHMARKS.md).

Layout: points sorted by cell (a stable counting sort, so a cell lists its points by
ascending index), cells numbered ``(ix * ny + iy) * nz + iz`` so the cells of a z-row are
contiguous in the sorted points, and a dense ``start`` array of ``n_cells + 1`` offsets.
Queries run in cell order; each one bounds its k-th distance by its distances to the
previous (nearby) query's k neighbours, so it scans only the rows of cells that bound
reaches, cut to the cells it reaches.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from .geometry import check_finite, real_points
from .row_threads import rows_worth_splitting, split_rows

# Cell size: aim at TARGET_OCCUPANCY points in a point's own cell, averaged over the points
# (sum of squared cell counts / n); see _grid. Measured on the bunny, one thread, medians
# (ms): query of all points k = 17: 3 -> 87, 5 -> 67, 8 -> 63, 12 -> 57, 16 -> 58, 24 -> 67;
# 5,000 of them k = 33: 3 -> 25, 5 -> 23, 8 -> 20, 12 -> 17, 16 -> 16, 24 -> 17.
TARGET_OCCUPANCY = 12.0
# Above this (after the one adjustment) most of the points crowd into few cells (clusters
# and a far outlier, a huge bounding box for a dense cloud): a query would scan hundreds
# of points, so the index uses a cKDTree instead.
MAX_OCCUPANCY = 64.0
# Below this many points a tree is faster (build + query k = 17 of points on a sphere:
# 32 points, grid 81 us, cKDTree 56 us; 64 points, 125 us both; 256, 455 and 637 us).
MIN_POINTS = 64
# The dense cell-start array holds at most CELLS_PER_POINT * n + CELLS_FLOOR cells.
CELLS_PER_POINT = 8
CELLS_FLOOR = 4096
# Rounding slack of the cell coordinates, relative to their magnitude in cells: floating
# point cell coordinates err by a few ulps; searches stop and prune on bounds shrunk by it.
_SLACK = 1e-12
# Squared distances of coordinates beyond these magnitudes over- or underflow: cells smaller
# than _MIN_CELL make no grid, and queries farther than _FAR from the grid go to a cKDTree.
_MIN_CELL = 1e-140
_FAR = 1e150


@njit(cache=True, nogil=True)
def _cell_keys(points, origin, inv_h, dims, keys):
    """Cell number ``(ix * ny + iy) * nz + iz`` of each row of ``points (m, 3)`` into ``keys
    (m,)`` (an integer type that holds the cell count), returned; cell coordinates ``floor((x -
    origin) * inv_h)`` clipped into the grid (clipped as floats first, so a far point cannot
    overflow the integer)."""
    for i in range(len(points)):
        key = 0
        for a in range(3):
            u = (points[i, a] - origin[a]) * inv_h
            c = min(u, dims[a] - 1.0) if u > 0.0 else 0.0
            key = key * dims[a] + int(c)
        keys[i] = key
    return keys


@njit(cache=True, nogil=True)
def _squared_cell_counts(keys, counts):
    """Count the points of each cell into ``counts (n_cells,)`` (zeros on entry); return the
    sum of the squared counts (an int64, whatever the counts' type)."""
    total = 0
    for key in keys:
        total += 2 * np.int64(counts[key]) + 1
        counts[key] += 1
    return total


@njit(cache=True, nogil=True)
def _counting_sort(keys, start, order):
    """Fill ``start (n_cells + 1,)`` (zeros on entry) and ``order (m,)`` so that cell ``c``
    holds ``order[start[c]:start[c + 1]]``, ascending (a stable sort)."""
    n_cells = start.shape[0] - 1
    for key in keys:
        start[key + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    # each cell's slot runs from its start to the next one's; shifted back afterwards
    for i in range(len(keys)):
        order[start[keys[i]]] = i
        start[keys[i]] += 1
    for c in range(n_cells, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0


@njit(cache=True, nogil=True)
def _scan(xs, order, a, b, qx, qy, qz, best_d, best_i, count, k, tau):
    """Offer the sorted points ``a .. b - 1`` to the buffer ``best_d`` (squared distances,
    ascending) / ``best_i`` holding ``count`` of at most ``k``; return the new count. The
    order is (squared distance, index): an equal distance goes after lower indices. Points
    farther than ``tau`` (squared) are not taken, so ``tau`` must bound the k-th distance."""
    for s in range(a, b):
        dx = qx - xs[s, 0]
        dy = qy - xs[s, 1]
        dz = qz - xs[s, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if count == k:
            worst = best_d[k - 1]
            if d2 > worst:
                continue
            i = order[s]
            if d2 == worst and i > best_i[k - 1]:
                continue
            t = k - 1
        else:
            if d2 > tau:
                continue
            i = order[s]
            t = count
            count += 1
        while t > 0 and (best_d[t - 1] > d2 or (best_d[t - 1] == d2 and best_i[t - 1] > i)):
            best_d[t] = best_d[t - 1]
            best_i[t] = best_i[t - 1]
            t -= 1
        best_d[t] = d2
        best_i[t] = i
    return count


@njit(cache=True, nogil=True)
def _gap(u, lo, hi):
    """Distance, in cells, from the cell coordinate ``u`` to the cells ``lo .. hi`` (0 inside)."""
    if u < lo:
        return lo - u
    if u > hi + 1:
        return u - (hi + 1)
    return 0.0


@njit(cache=True, nogil=True)
def _scan_cells(xs, order, start, ny, nz, ix, iy, z0, z1, gxy, uz, h, slack, qx, qy, qz, best_d, best_i, count, k):
    """Offer the points of cells ``(ix, iy, z0 .. z1)`` unless the buffer is full and the
    cells' lower bound (``gxy``: the squared x, y gaps, in the points' unit) exceeds its worst."""
    if count == k:
        gz = max(_gap(uz, z0, z1) - slack, 0.0) * h
        if gxy + gz * gz > best_d[k - 1]:
            return count
    row = (ix * ny + iy) * nz
    return _scan(xs, order, start[row + z0], start[row + z1 + 1], qx, qy, qz, best_d, best_i, count, k, np.inf)


@njit(cache=True, nogil=True)
def _face(u, lo, hi, n):
    """Distance, in cells, from ``u`` to the outside of cells ``lo .. hi`` of ``0 .. n - 1``
    along one axis (infinite on a side where the block reaches the grid's end)."""
    d = np.inf
    if lo > 0:
        d = u - lo
    if hi < n - 1:
        d = min(d, hi + 1 - u)
    return d


@njit(cache=True, nogil=True)
def _shells(xs, order, start, dims, h, qx, qy, qz, ux, uy, uz, cx, cy, cz, slack, best_d, best_i, k):
    """Fill the buffer with the ``k`` nearest by Chebyshev shells r = 0, 1, ... of cells around
    ``(cx, cy, cz)``, until the k-th distance is within the searched block (or it is the grid)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    count = np.int64(0)  # not a literal 0: numba would compile the callees for that type too
    r = 0
    while True:
        x_lo, x_hi, y_lo, y_hi, z_lo, z_hi = cx - r, cx + r, cy - r, cy + r, cz - r, cz + r
        z0, z1 = max(z_lo, 0), min(z_hi, nz - 1)
        z_ends = z_lo >= 0 or z_hi <= nz - 1
        for ix in range(max(x_lo, 0), min(x_hi, nx - 1) + 1):
            gx = max(_gap(ux, ix, ix) - slack, 0.0) * h
            x_edge = ix == x_lo or ix == x_hi
            iy = max(y_lo, 0)
            while iy <= min(y_hi, ny - 1):
                gy = max(_gap(uy, iy, iy) - slack, 0.0) * h
                gxy = gx * gx + gy * gy
                if x_edge or iy == y_lo or iy == y_hi:
                    count = _scan_cells(
                        xs, order, start, ny, nz, ix, iy, z0, z1, gxy, uz, h, slack, qx, qy, qz, best_d, best_i, count, k
                    )
                elif z_ends:
                    if z_lo >= 0:
                        count = _scan_cells(
                            xs, order, start, ny, nz, ix, iy, z_lo, z_lo, gxy, uz, h, slack, qx, qy, qz, best_d, best_i, count, k
                        )
                    if z_hi <= nz - 1:
                        count = _scan_cells(
                            xs, order, start, ny, nz, ix, iy, z_hi, z_hi, gxy, uz, h, slack, qx, qy, qz, best_d, best_i, count, k
                        )
                else:
                    iy = y_hi  # the shell's interior rows hold no cell of the grid
                    continue
                iy += 1
        if x_lo <= 0 and y_lo <= 0 and z_lo <= 0 and x_hi >= nx - 1 and y_hi >= ny - 1 and z_hi >= nz - 1:
            return
        if count == k:
            reach = min(_face(ux, x_lo, x_hi, nx), _face(uy, y_lo, y_hi, ny), _face(uz, z_lo, z_hi, nz)) - slack
            if reach > 0.0 and best_d[k - 1] <= (reach * h) * (reach * h):
                return
        r += 1


@njit(cache=True, nogil=True)
def _reach(u, c, n, t):
    """``(below, above)``: cells to search on each side of cell ``c`` (of ``0 .. n - 1``) so
    the block reaches ``t`` cells beyond ``u`` (or the grid's end)."""
    below = min(float(c), max(0.0, np.ceil(t - (u - c))))
    above = min(float(n - 1 - c), max(0.0, np.ceil(t - (c + 1 - u))))
    return c - int(below), c + int(above)


@njit(cache=True, nogil=True)
def _ball(xs, order, start, dims, h, qx, qy, qz, ux, uy, uz, cx, cy, cz, slack, tau, best_d, best_i, k):
    """Fill the buffer with the ``k`` nearest, given ``tau`` (squared) >= the k-th distance:
    the rows of cells of the block that holds the ball of radius ``sqrt(tau)``, each cut to
    the cells the ball reaches."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    t = math.sqrt(tau) / h + slack
    x0, x1 = _reach(ux, cx, nx, t)
    y0, y1 = _reach(uy, cy, ny, t)
    z0, z1 = _reach(uz, cz, nz, t)
    count = np.int64(0)  # not a literal 0: numba would compile _scan_cells for that type too
    # rows from the centre out, so the buffer fills with near points first
    for a in range(2 * max(cx - x0, x1 - cx) + 1):
        ix = cx - (a + 1) // 2 if a % 2 else cx + a // 2
        if ix < x0 or ix > x1:
            continue
        gx = max(_gap(ux, ix, ix) - slack, 0.0) * h
        for b in range(2 * max(cy - y0, y1 - cy) + 1):
            iy = cy - (b + 1) // 2 if b % 2 else cy + b // 2
            if iy < y0 or iy > y1:
                continue
            gy = max(_gap(uy, iy, iy) - slack, 0.0) * h
            bound = tau if count < k else best_d[k - 1]
            rest = bound - (gx * gx + gy * gy)
            if rest < 0.0:
                continue
            w = math.sqrt(rest) / h + slack
            lo = int(min(max(np.ceil(uz - w - 1.0), z0), z1 + 1.0))
            hi = int(max(min(np.floor(uz + w), z1), z0 - 1.0))
            if lo > hi:
                continue
            row = (ix * ny + iy) * nz
            count = _scan(xs, order, start[row + lo], start[row + hi + 1], qx, qy, qz, best_d, best_i, count, k, tau)


@njit(cache=True, nogil=True)
def _knn_rows(data, xs, order, start, dims, origin, h, inv_h, queries, qorder, k, out_d, out_i, lo, hi):
    """Rows ``qorder[lo:hi]`` of ``out_d`` / ``out_i`` (first ``k`` columns): the ``k`` nearest
    of the points ``data`` (``xs`` sorted by cell) to each query. The first query of a run
    searches by shells; a next one within twice the previous one's k-th distance of it
    bounds its own k-th distance by its farthest of the previous one's k neighbours
    (computed as every distance is, so the bound holds exactly) and searches that ball."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    big = max(nx, ny, nz)
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    px = py = pz = 0.0
    kth = -1.0  # the previous query's k-th distance (none yet)
    for j in range(lo, hi):
        q = qorder[j]
        qx, qy, qz = queries[q, 0], queries[q, 1], queries[q, 2]
        ux = (qx - origin[0]) * inv_h
        uy = (qy - origin[1]) * inv_h
        uz = (qz - origin[2]) * inv_h
        cx = int(min(max(ux, 0.0), nx - 1.0))
        cy = int(min(max(uy, 0.0), ny - 1.0))
        cz = int(min(max(uz, 0.0), nz - 1.0))
        slack = _SLACK * (big + abs(ux) + abs(uy) + abs(uz) + 1.0)
        step = math.sqrt((qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2)
        if step <= 2.0 * kth:
            # the previous query's k neighbours are k points within tau of this one
            tau = 0.0
            for t in range(k):
                p = best_i[t]
                dx, dy, dz = qx - data[p, 0], qy - data[p, 1], qz - data[p, 2]
                tau = max(tau, dx * dx + dy * dy + dz * dz)
            _ball(xs, order, start, dims, h, qx, qy, qz, ux, uy, uz, cx, cy, cz, slack, tau, best_d, best_i, k)
        else:
            _shells(xs, order, start, dims, h, qx, qy, qz, ux, uy, uz, cx, cy, cz, slack, best_d, best_i, k)
        px, py, pz = qx, qy, qz
        kth = math.sqrt(best_d[k - 1])
        for t in range(k):
            out_d[q, t] = math.sqrt(best_d[t])
            out_i[q, t] = best_i[t]


def _grid(points, lo, extent, n):
    """``(h, dims, keys)`` of the grid for ``points``, or None when no grid suits them.

    Rule: assume a surface of area ``ex*ey + ey*ez + ez*ex`` (half the bounding box's; a
    sphere's is 1.05 times that, a terrain's about 1), so ``h = sqrt(area * TARGET / n)``;
    cap the cell count; measure the occupancy a point sees (``sum(count**2) / n``, the
    points in its own cell) and rescale ``h`` once by ``sqrt(TARGET / seen)`` (occupancy
    grows as ``h**2`` on a surface). None when the rescaled grid still has more than
    MAX_OCCUPANCY, when the box's extent overflows, or when a cell would be smaller than
    ``_MIN_CELL``. Measured (first guess -> after
    the rescale, TARGET 12): bunny 12.8 -> 12.0, horse 18.8 -> 12.0, dragon 11.7 -> 12.1.
    """
    e = np.sort(extent)[::-1]
    area = e[0] * e[1] + e[1] * e[2] + e[2] * e[0]
    if not math.isfinite(area):
        return None  # a box past the float range
    if area > 0:
        h = math.sqrt(area * TARGET_OCCUPANCY / n)
    elif e[0] > 0:
        h = e[0] * TARGET_OCCUPANCY / n  # collinear points
    else:
        return None  # all points equal
    max_cells = CELLS_PER_POINT * n + CELLS_FLOOR
    h, dims = _capped(extent, h, max_cells)
    if h < _MIN_CELL:
        return None  # tiny coordinates: squared distances would underflow
    keys, seen = _occupancy(points, lo, h, dims)
    h, dims = _capped(extent, h * math.sqrt(TARGET_OCCUPANCY / seen), max_cells)
    if h < _MIN_CELL:
        return None
    keys, seen = _occupancy(points, lo, h, dims)
    if seen > MAX_OCCUPANCY:
        return None
    return h, dims, keys


def _occupancy(points, lo, h, dims):
    """``(keys, seen)``: the cell of each point and the mean count of its cell's points."""
    n_cells = int(np.prod(dims))
    kind = _offset_type(n_cells, len(points))
    keys = _cell_keys(points, lo, 1.0 / h, dims, np.empty(len(points), kind))
    return keys, _squared_cell_counts(keys, np.zeros(n_cells, kind)) / len(points)


def _offset_type(n_cells: int, n: int):
    """int32 for cell numbers, offsets and point indices while they fit (half the memory of
    the cell offsets, the grid's largest array), else int64."""
    return np.int32 if max(n_cells, n) < 2**31 - 1 else np.int64


def _capped(extent, h, max_cells):
    """``(h, dims)``: ``h`` grown until the grid over ``extent`` has at most ``max_cells``
    cells (computed in floats first, so a huge box cannot overflow or allocate)."""
    for _ in range(64):
        cells = np.floor(extent / h) + 1.0
        if float(np.prod(cells)) <= max_cells:
            return h, cells.astype(np.int64)
        h *= max(1.01, (float(np.prod(cells)) / max_cells) ** (1.0 / 3.0))
    raise AssertionError("unreachable: the cell size grows geometrically")


def _ties_by_index(dist, idx):
    """cKDTree's answer with equal distances of a row put in ascending index order."""
    if dist.ndim == 1:
        return dist, idx
    order = np.lexsort((idx, dist), axis=1)
    return np.take_along_axis(dist, order, axis=1), np.take_along_axis(idx, order, axis=1)


class PointIndex:
    """Exact k-nearest-neighbour index over ``points (n, 3)`` (any real dtype, converted to
    float64 once; not copied when already C-contiguous float64; never modified).

    A drop-in for ``scipy.spatial.cKDTree`` in ``query(x, k=..., workers=...)``. Built on a
    uniform voxel grid (``backend == "grid"``) sized from the data (see :func:`_grid`);
    when no grid suits the points (fewer than :data:`MIN_POINTS`, all points equal, or
    most of them crowded into few cells, e.g. by a far outlier that stretches the box) it
    silently uses a cKDTree (``backend == "kdtree"``), whose results agree up to the order
    of tied neighbours. Raises :class:`~scanmesh.errors.InvalidDataError` on a non-finite
    point, ``ValueError`` on a wrong shape or dtype.

    Attributes: ``data`` the ``(n, 3) float64`` points, ``n``, ``backend``, and for the
    grid ``cell_size`` (same unit as the points) and ``dims`` (cells along x, y, z).

    Memory of the grid: a sorted copy of the points and their order (28 bytes a point) and
    the cell offsets, 4 bytes a cell for up to ``CELLS_PER_POINT * n + CELLS_FLOOR`` cells
    (int32 while they fit, else int64). Measured with tracemalloc on 2e6 points of a sphere
    (48 MB): 107 MB kept, 115 MB at the peak of the build (int64 offsets: 167 and 237 MB).
    Queries farther than 1e150 from the points are answered by a cKDTree built for them.
    """

    def __init__(self, points):
        self.data = real_points(points, dims=(3,), caller="PointIndex")
        self.n = len(self.data)
        check_finite(self.data, "PointIndex")
        self.backend = "kdtree"
        self.cell_size = None
        self.dims = None
        grid = None
        if self.n >= MIN_POINTS:
            lo = self.data.min(axis=0)
            with np.errstate(over="ignore"):  # an extent past the float range: no grid
                extent = self.data.max(axis=0) - lo
            grid = _grid(self.data, lo, extent, self.n)
        if grid is None:
            self._tree = cKDTree(self.data)
            return
        self.backend = "grid"
        self.cell_size, self.dims, keys = grid
        self._origin = lo
        self._start = np.zeros(int(np.prod(self.dims)) + 1, keys.dtype)
        self._order = np.empty(self.n, keys.dtype)
        _counting_sort(keys, self._start, self._order)
        self._sorted = self.data[self._order]

    def query(self, x, k: int = 1, workers: int = 1):
        """``(dist, idx)``: the ``k`` nearest points to each row of ``x (m, 3)``.

        ``dist (m, k) float64`` ascending Euclidean distances ``sqrt(dx*dx + dy*dy + dz*dz)``
        (in the points' unit, equal to cKDTree's bit for bit), ``idx (m, k) int64`` row
        numbers of ``data``; an int ``k == 1`` gives shapes ``(m,)``, like cKDTree. Past the
        ``n`` points, columns are padded with ``inf`` / ``n``. Ties: among points at the same
        squared distance the lower index comes first, and is the one kept at the k-th
        place (the kdtree backend orders ties by index too, but which of the points tied
        at the k-th place it keeps is scipy's choice). ``workers``: 1 one
        thread; -1 or >= 2 the two halves of the queries on two threads when there are
        enough of them (``row_threads.rows_worth_splitting(k)``).
        """
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
            raise ValueError(f"PointIndex.query needs an integer k >= 1, got {k!r}")
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or (workers != -1 and workers < 1):
            raise ValueError(f"PointIndex.query: invalid number of workers {workers}, must be -1 or > 0")
        k = int(k)
        same = x is self.data  # the points themselves: checked at the build, inside the grid
        if not same:
            x = real_points(x, dims=(3,), caller="PointIndex.query")
            check_finite(x, "PointIndex.query")
        if self.backend == "kdtree":
            return _ties_by_index(*self._tree.query(x, k=k, workers=workers))
        if not same and len(x) and np.abs(x - self._origin).max() > _FAR:
            # squared distances to these would overflow; a tree on the side answers them all
            return _ties_by_index(*cKDTree(self.data).query(x, k=k, workers=workers))
        m = len(x)
        kk = min(k, self.n)
        dist = np.empty((m, k))
        idx = np.empty((m, k), np.int64)
        if kk < k:
            dist[:, kk:] = np.inf
            idx[:, kk:] = self.n
        if same:
            qorder = self._order
        else:
            keys = _cell_keys(x, self._origin, 1.0 / self.cell_size, self.dims, np.empty(m, self._start.dtype))
            qorder = np.argsort(keys, kind="stable")
        args = (self.data, self._sorted, self._order, self._start, self.dims, self._origin, self.cell_size, 1.0 / self.cell_size)
        if workers == 1:
            _knn_rows(*args, x, qorder, kk, dist, idx, 0, m)
        else:
            split_rows(_knn_rows, m, *args, x, qorder, kk, dist, idx, minimum=rows_worth_splitting(kk))
        if k == 1:
            return dist[:, 0], idx[:, 0]
        return dist, idx
