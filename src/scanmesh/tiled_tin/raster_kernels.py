"""Rasterise a TIN's triangles into a block of a north-up grid: linear interpolation at cell centres.

Grid conventions: the cell in global row ``i`` and column ``j`` has its centre at
``x = (ix0 + j + 0.5) * cell``, ``y = (iy1 - i - 0.5) * cell`` (metres; rows grow
southwards), ``ix0 = floor(xmin / cell)`` and ``iy1 = ceil(ymax / cell)`` being the
grid's integer origin. The centre is always computed by that one formula, so a cell
gets the same coordinates in whichever block it is rasterised.

A centre belongs to a triangle when it lies in the *closed* triangle, decided by exact
orientation tests (:func:`scanmesh.predicates.orient2d_xy`), never by a tolerance. A
centre on an edge or vertex belongs to every triangle there, and each computes the
same bits for it: on a vertex its ``z``; on an edge the interpolation between the edge's
two ends taken in lexicographic ``(x, y)`` order; strictly inside (one triangle), the
plane of the triangle from its lexicographically smallest vertex, however its face row
is rotated. So the value of a cell does
not depend on the order of the triangles, tiles or blocks. Killed triangles write
nothing: a kept triangle always wins over a killed one sharing an edge or vertex.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..predicates import orient2d_xy


@njit(cache=True, inline="always")
def _before(ax, ay, bx, by):
    """``(ax, ay) < (bx, by)`` lexicographically."""
    return ax < bx or (ax == bx and ay < by)


@njit(cache=True, inline="always")
def _on_edge(px, py, ax, ay, az, bx, by, bz):
    """z at ``(px, py)`` on segment ``a b`` by linear interpolation from its lexicographically first end."""
    if _before(bx, by, ax, ay):
        ax, ay, az, bx, by, bz = bx, by, bz, ax, ay, az
    dx = bx - ax
    dy = by - ay
    t = (px - ax) / dx if abs(dx) >= abs(dy) else (py - ay) / dy
    return az + t * (bz - az)


@njit(cache=True, inline="always")
def _centre_range(lo, hi, origin, cell, inv):
    """``(k_lo, k_hi)``: the first and last ``k`` whose centre ``(origin + k + 0.5) * cell``
    lies in ``[lo, hi]``, computed by that formula (empty when ``k_lo > k_hi``);
    ``inv = 1 / cell`` only guesses them."""
    k_lo = math.floor(lo * inv - 0.5) - origin
    while (origin + k_lo + 0.5) * cell < lo:
        k_lo += 1
    while (origin + k_lo - 0.5) * cell >= lo:
        k_lo -= 1
    k_hi = math.floor(hi * inv - 0.5) - origin
    while (origin + k_hi + 1.5) * cell <= hi:
        k_hi += 1
    while (origin + k_hi + 0.5) * cell > hi:
        k_hi -= 1
    return k_lo, k_hi


@njit(cache=True, error_model="numpy")
def rasterise(xyz, faces, limit2, cell, ix0, iy1, row0, col0, out):
    """Write the interpolated ``z`` of every cell centre of ``out`` inside a kept triangle.

    Parameters
    ----------
    xyz : (V, 3) float64 vertex coordinates, metres.
    faces : (F, 3) int64 rows of ``xyz``, counter-clockwise seen from +z.
    limit2 : the square of the longest horizontal edge a kept triangle may have
        (``inf`` keeps all); longer triangles are killed and write nothing.
    cell : the cell size, metres.
    ix0, iy1 : the grid's integer origin (module docstring).
    row0, col0 : the global row and column of ``out[0, 0]``.
    out : (h, w) float32 block, updated in place; cells no kept triangle contains are left as they are.
    """
    h, w = out.shape
    inv = 1.0 / cell
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        xa, ya = xyz[a, 0], xyz[a, 1]
        xb, yb = xyz[b, 0], xyz[b, 1]
        xc, yc = xyz[c, 0], xyz[c, 1]
        j_lo, j_hi = _centre_range(min(xa, xb, xc), max(xa, xb, xc), ix0, cell, inv)
        j_lo, j_hi = max(j_lo, col0), min(j_hi, col0 + w - 1)
        if j_lo > j_hi:
            continue
        # rows count down from iy1: row i's centre is -(-iy1 + i + 0.5) * cell
        i_lo, i_hi = _centre_range(-max(ya, yb, yc), -min(ya, yb, yc), -iy1, cell, inv)
        i_lo, i_hi = max(i_lo, row0), min(i_hi, row0 + h - 1)
        if i_lo > i_hi:
            continue
        if max((xb - xa) ** 2 + (yb - ya) ** 2, (xc - xb) ** 2 + (yc - yb) ** 2, (xa - xc) ** 2 + (ya - yc) ** 2) > limit2:
            continue
        if orient2d_xy(xa, ya, xb, yb, xc, yc) <= 0.0:
            continue  # flat (or clockwise): no centre is strictly inside, and it must not claim its edges
        plane = False  # the interpolating plane, set up at the first centre strictly inside
        for i in range(i_lo, i_hi + 1):
            py = (iy1 - i - 0.5) * cell
            for j in range(j_lo, j_hi + 1):
                px = (ix0 + j + 0.5) * cell
                # all three, then one branch: whether a centre is inside is unpredictable
                oa = orient2d_xy(xb, yb, xc, yc, px, py)
                ob = orient2d_xy(xc, yc, xa, ya, px, py)
                oc = orient2d_xy(xa, ya, xb, yb, px, py)
                lowest = min(oa, ob, oc)
                if lowest < 0.0:
                    continue
                if lowest > 0.0:
                    if not plane:
                        x0, y0, z0, gx, gy = _plane(xyz, a, b, c)
                        plane = True
                    z = z0 + (gx * (px - x0) + gy * (py - y0))
                elif ob == 0.0 and oc == 0.0:
                    z = xyz[a, 2]
                elif oc == 0.0 and oa == 0.0:
                    z = xyz[b, 2]
                elif oa == 0.0 and ob == 0.0:
                    z = xyz[c, 2]
                elif oa == 0.0:
                    z = _on_edge(px, py, xb, yb, xyz[b, 2], xc, yc, xyz[c, 2])
                elif ob == 0.0:
                    z = _on_edge(px, py, xc, yc, xyz[c, 2], xa, ya, xyz[a, 2])
                else:
                    z = _on_edge(px, py, xa, ya, xyz[a, 2], xb, yb, xyz[b, 2])
                out[i - row0, j - col0] = np.float32(z)


@njit(cache=True, inline="always", error_model="numpy")
def _plane(xyz, a, b, c):
    """``(x0, y0, z0, gx, gy)``: the plane through triangle ``a, b, c`` as ``z0 + gx (x - x0) + gy (y - y0)``,
    ``(x0, y0, z0)`` its lexicographically smallest vertex (so the plane does not depend on the rotation)."""
    if _before(xyz[b, 0], xyz[b, 1], xyz[a, 0], xyz[a, 1]) and _before(xyz[b, 0], xyz[b, 1], xyz[c, 0], xyz[c, 1]):
        a, b, c = b, c, a
    elif _before(xyz[c, 0], xyz[c, 1], xyz[a, 0], xyz[a, 1]) and _before(xyz[c, 0], xyz[c, 1], xyz[b, 0], xyz[b, 1]):
        a, b, c = c, a, b
    x0, y0, z0 = xyz[a, 0], xyz[a, 1], xyz[a, 2]
    bx, by, bz = xyz[b, 0] - x0, xyz[b, 1] - y0, xyz[b, 2] - z0
    cx, cy, cz = xyz[c, 0] - x0, xyz[c, 1] - y0, xyz[c, 2] - z0
    area2 = bx * cy - by * cx
    return x0, y0, z0, (bz * cy - cz * by) / area2, (bx * cz - cx * bz) / area2
