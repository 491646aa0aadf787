"""The paper's slab-sampling hull, made exact: a conservative filter, then the monotone chain.

1. **Sample and bin.** Every ``stride``-th point (at most ``SAMPLE`` points, at most
   every ``STRIDE``-th) is binned into ``SLABS`` vertical and ``SLABS`` horizontal slabs
   spanning the sample's bounding box, plus one open-ended slab on each side for points
   beyond it. The lowest and highest point of each vertical slab and the leftmost and
   rightmost of each horizontal slab are the candidates (the paper's "extremes of each
   sample").
2. **Filter polygon.** The exact strict hull of the candidates. It is a hull of input
   points, so it lies inside the true hull, and a point strictly inside it can be
   neither a hull vertex nor on a hull edge. (The candidates alone are *not* the hull.)
   Sampling only costs efficiency: any subset of the points gives a valid polygon.
3. **Cheap certificates**, each proven (exact orient2d) to lie strictly inside the
   polygon: an octagon with horizontal, vertical and diagonal edges, or just a
   rectangle when that leaves hardly more points to the slower tests (:func:`octagon`),
   and per vertical and per horizontal slab two chords, under the polygon's upper chain
   and above its lower chain, over an interval certified to hold every coordinate that
   maps to the slab (:func:`chords`).
4. **One pass over all points** (:func:`_filter`), per block of ``BLOCK`` points: the
   octagon (rectangle) test, vectorized — comparisons of floats and rounded sums against
   float bounds, exact because rounding is monotone; for the points outside it the
   chord test, vectorized, with Shewchuk's orient2d error bound (it certifies or
   declines); the exact point-in-polygon test for what the chords decline. Points not
   strictly inside survive.
5. **Exact monotone chain** (:mod:`.monotone`) on the survivors: the result is
   identical to the monotone chain on all points.

The filter gives up, and the monotone chain runs on all points, when it cannot help:
fewer than ``MIN_POINTS`` points; a polygon with fewer than 3 vertices; an extent too
small against the coordinates' magnitude to bin reliably; more than a quarter of a
probe of ``PROBE`` spread-out points not strictly inside the polygon (points on a
circle: sample, polygon and probe cost about 4% of the chain there); or more than half
of all points surviving the pass. NaN and infinite coordinates pass no test, so they
always survive (the caller checks the survivors).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.expansion import EPSILON
from scanmesh.hull.monotone import monotone_hull
from scanmesh.predicates import orient2d_xy

SLABS = 128  # vertical (and horizontal) slabs over the sample's bounding box
SAMPLE = 1 << 17  # points binned, at most about this many (every stride-th point) ...
STRIDE = 8  # ... and at most every 8th point
MIN_POINTS = 1 << 12  # below this the monotone chain alone is faster
PROBE = 256  # points of the give-up test
# Flags passed to kernels as np.bool_, not True/False: numba compiles a kernel once per
# literal argument value, so a literal pair means two compiled copies.
_STRICT = _DOWN = np.bool_(True)
_CLOSED = _UP = np.bool_(False)
BLOCK = 256  # points per vectorized block of the pass
_ERR = (3.0 + 16.0 * EPSILON) * EPSILON  # Shewchuk's orient2d error bound A (relative to |l| + |r|)
_TINY = 2.0**-1069  # absolute bound on what underflow in the two products can add to that error
_MIN_REL_WIDTH = 2.0**-40  # slab width against coordinate magnitude below which binning is not trusted


# ------------------------------------------------------------------ exact polygon tests


@njit(cache=True)
def inside_convex(px, py, hx, hy, m, strict):
    """Is ``(px, py)`` inside the strictly convex CCW polygon ``hx, hy`` (m >= 3, vertex 0 leftmost-lowest)?

    ``strict``: strictly inside (on the boundary counts as outside); else the closed
    polygon. Exact: O(log m) orient2d on a fan from vertex 0.
    """
    o1 = orient2d_xy(hx[0], hy[0], hx[1], hy[1], px, py)
    o2 = orient2d_xy(hx[0], hy[0], hx[m - 1], hy[m - 1], px, py)
    if strict:
        if not (o1 > 0.0 and o2 < 0.0):
            return False
    elif not (o1 >= 0.0 and o2 <= 0.0):
        return False
    lo = 1
    hi = m - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if orient2d_xy(hx[0], hy[0], hx[mid], hy[mid], px, py) >= 0.0:
            lo = mid
        else:
            hi = mid
    o3 = orient2d_xy(hx[lo], hy[lo], hx[hi], hy[hi], px, py)
    return o3 > 0.0 if strict else o3 >= 0.0


# ------------------------------------------------------------------ sample, bins, candidates


@njit(cache=True)
def _sample_box(P, stride):
    x0 = np.inf
    x1 = -np.inf
    y0 = np.inf
    y1 = -np.inf
    for i in range(0, P.shape[0], stride):
        x = P[i, 0]
        y = P[i, 1]
        x0 = min(x0, x)
        x1 = max(x1, x)
        y0 = min(y0, y)
        y1 = max(y1, y)
    return x0, x1, y0, y1


@njit(cache=True, inline="always")
def _slab(v, v0, scale, last):
    """The slab of coordinate ``v`` in [0, last]; NaN goes to 0. Unsigned: numba indexes with it without wraparound."""
    t = (v - v0) * scale
    t = t if t > 0.0 else 0.0  # a comparison sends NaN to 0; min/max need not
    return np.uint64(t if t < last else last)


@njit(cache=True)
def _candidates(P, stride, x0, sx, y0, sy, T):
    """Indices of the extreme points of the sample in each vertical and horizontal slab (-1: empty)."""
    best = np.full((4, T), np.inf)  # per slab: lowest y, -highest y, lowest x, -highest x
    ids = np.full((4, T), -1, dtype=np.int64)
    last = T - 1.0
    for i in range(0, P.shape[0], stride):
        x = P[i, 0]
        y = P[i, 1]
        b = _slab(x, x0, sx, last)
        c = _slab(y, y0, sy, last)
        for r, slab, v in ((0, b, y), (1, b, -y), (2, c, x), (3, c, -x)):
            if v < best[r, slab]:
                best[r, slab] = v
                ids[r, slab] = i
    return ids.ravel()


# ------------------------------------------------------------------ inscribed octagon


@njit(cache=True)
def _octagon_inside(q, hx, hy, m):
    """Do all vertices of the octagon ``q`` lie strictly inside the polygon? (exact)

    ``q`` = (XL, XR, YB, YT, S1, S2, D1, D2): the set XL <= x <= XR, YB <= y <= YT,
    S1 <= x + y <= S2, D1 <= x - y <= D2, its values on a grid fine enough and coarse
    enough that every sum below is exact. Its vertices are the pairwise intersections of
    the eight lines that satisfy all eight constraints.
    """
    for i in range(8):
        for j in range(i + 1, 8):
            ki = i // 2
            kj = j // 2
            if ki == kj:
                continue
            a = q[i]
            b = q[j]
            if ki == 0:
                x = a
                y = b if kj == 1 else (b - a if kj == 2 else a - b)
            elif ki == 1:
                y = a
                x = b - a if kj == 2 else b + a
            else:
                x = (a + b) * 0.5
                y = (a - b) * 0.5
            vertex = q[0] <= x <= q[1] and q[2] <= y <= q[3] and q[4] <= x + y <= q[5] and q[6] <= x - y <= q[7]
            if vertex and not inside_convex(x, y, hx, hy, m, _STRICT):
                return False
    return True


@njit(cache=True)
def octagon(hx, hy, m, diagonals):
    """A large octagon strictly inside the polygon, with edges horizontal, vertical and diagonal.

    Returns (XL, XR, YB, YT, S1, S2, D1, D2) as in :func:`_octagon_inside`: the polygon's
    bounding octagon shrunk about the vertex mean by the largest factor found by
    bisection whose (grid-rounded) octagon passes the exact check; an empty octagon
    (XL = +inf) if none does. ``diagonals=False``: a rectangle (S and D bounds infinite).
    The float test ``XL < x < XR and ... S1 < fl(x + y) < S2`` implies the exact one,
    because rounding is monotone and the bounds are floats.
    """
    cx = 0.0
    cy = 0.0
    size = 0.0
    for i in range(m):
        cx += hx[i]
        cy += hy[i]
        size = max(size, abs(hx[i]), abs(hy[i]))
    cx /= m
    cy /= m
    centre = np.array([cx, cx, cy, cy, cx + cy, cx + cy, cx - cy, cx - cy])
    support = np.array([np.inf, -np.inf, np.inf, -np.inf, np.inf, -np.inf, np.inf, -np.inf])
    for i in range(m):
        for t, v in enumerate((hx[i], hy[i], hx[i] + hy[i], hx[i] - hy[i])):
            support[2 * t] = min(support[2 * t], v)
            support[2 * t + 1] = max(support[2 * t + 1], v)
    g = 2.0 ** (np.ceil(np.log2(size)) - 48.0)
    best = np.full(8, np.inf)
    q = np.empty(8)
    lo = 0.0
    hi = 1.0
    for step in range(16):
        lam = lo if step == 0 else 0.5 * (lo + hi)
        for t in range(8):
            v = (centre[t] + lam * (support[t] - centre[t])) / g
            q[t] = (np.ceil(v) if t % 2 == 0 else np.floor(v)) * g
            if t >= 4 and not diagonals:
                q[t] = -np.inf if t % 2 == 0 else np.inf
        if _octagon_inside(q, hx, hy, m):
            best[:] = q
            lo = lam
        elif step == 0:
            break
        else:
            hi = lam
    return best


# ------------------------------------------------------------------ chords


@njit(cache=True)
def _chain_at(cx, cy, X):
    """The float y of the x-monotone chain ``cx`` (increasing), ``cy`` at ``cx[0] < X < cx[-1]``,
    and a magnitude for its rounding error."""
    lo = 0
    hi = cx.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if cx[mid] <= X:
            lo = mid
        else:
            hi = mid
    ya = cy[lo]
    yb = cy[hi]
    return ya + (X - cx[lo]) * ((yb - ya) / (cx[hi] - cx[lo])), abs(ya) + abs(yb)


@njit(cache=True)
def _inward(hx, hy, m, X, Y, size, down):
    """``Y`` moved by a margin (``down``: below, else above) so that ``(X, y)`` is proven (exactly)
    to lie in the closed polygon; NaN if eight growing margins all fail."""
    margin = max(size * 2.0**-46, 1e-300)
    for _ in range(8):
        y = Y - margin if down else Y + margin
        if inside_convex(X, y, hx, hy, m, _CLOSED):
            return y
        margin *= 64.0
    return np.nan


@njit(cache=True)
def chords(hx, hy, m, k, x0, w, T):
    """Per vertical slab, the chord end points ``(X1, X2, UY1, UY2, LY1, LY2)``, arrays of length T.

    Slab ``b`` holds the points with ``b <= (x - x0) / w < b + 1`` (slabs 0 and T-1 are
    open-ended: their chords are empty). The upper chord runs from ``(X1, UY1)`` to
    ``(X2, UY2)``, the lower from ``(X1, LY1)`` to ``(X2, LY2)``, all four end points in the
    closed polygon (vertex ``k`` is its rightmost-highest vertex). Every x that maps to an
    inner slab lies in [x0 + (b - 1/8) w, x0 + (b + 9/8) w] (rounding moves it far less
    than w/8, given the width check of :func:`_binning`); the chords span that interval,
    or start (end) at the polygon's leftmost (rightmost) vertex when it lies inside it.
    Between the chords, within the interval, is then strictly inside the polygon. An
    empty chord (all zeros) makes every point of its slab fail the float test.
    """
    X1 = np.zeros(T)
    X2 = np.zeros(T)
    UY1 = np.zeros(T)
    UY2 = np.zeros(T)
    LY1 = np.zeros(T)
    LY2 = np.zeros(T)
    lx = hx[: k + 1]
    ly = hy[: k + 1]
    ux = np.empty(m - k + 1)
    uy = np.empty(m - k + 1)
    ux[0] = hx[0]
    uy[0] = hy[0]
    for i in range(m - k):
        ux[1 + i] = hx[m - 1 - i]
        uy[1 + i] = hy[m - 1 - i]
    xmin = hx[0]
    xmax = hx[k]
    for b in range(1, T - 1):
        XL = x0 + (b - 0.125) * w
        XR = x0 + (b + 1.125) * w
        left = xmin >= XL
        right = xmax <= XR
        if xmin >= XR or xmax <= XL or (left and right):
            continue
        if left:
            a1, au1, al1 = xmin, hy[0], hy[0]
        else:
            yu, su = _chain_at(ux, uy, XL)
            yl, sl = _chain_at(lx, ly, XL)
            a1, au1, al1 = XL, _inward(hx, hy, m, XL, yu, su, _DOWN), _inward(hx, hy, m, XL, yl, sl, _UP)
        if right:
            a2, au2, al2 = xmax, hy[k], hy[k]
        else:
            yu, su = _chain_at(ux, uy, XR)
            yl, sl = _chain_at(lx, ly, XR)
            a2, au2, al2 = XR, _inward(hx, hy, m, XR, yu, su, _DOWN), _inward(hx, hy, m, XR, yl, sl, _UP)
        if np.isnan(au1) or np.isnan(al1) or np.isnan(au2) or np.isnan(al2):
            continue
        # through an apex the chords must open towards the polygon, or the region between
        # them would continue on the far side of the apex, outside the polygon
        if (left and au2 < al2) or (right and au1 < al1):
            continue
        X1[b], X2[b], UY1[b], UY2[b], LY1[b], LY2[b] = a1, a2, au1, au2, al1, al2
    return X1, X2, UY1, UY2, LY1, LY2


# ------------------------------------------------------------------ the pass


@njit(cache=True, inline="always")
def _between_chords(px, py, b, X1, X2, UY1, UY2, LY1, LY2):
    """True only if ``(px, py)`` is certainly strictly below the upper and above the lower chord of slab ``b``."""
    dx1 = X1[b] - px
    dx2 = X2[b] - px
    lu = dx1 * (UY2[b] - py)
    ru = (UY1[b] - py) * dx2
    ll = dx1 * (LY2[b] - py)
    rl = (LY1[b] - py) * dx2
    du = lu - ru
    dl = ll - rl
    return (-du > _ERR * (abs(lu) + abs(ru)) + _TINY) & (dl > _ERR * (abs(ll) + abs(rl)) + _TINY)


@njit(cache=True, inline="always")
def _sure_inside(px, py, x0, sx, lastx, X1, X2, UY1, UY2, LY1, LY2, y0, sy, lasty, Y1, Y2, RX1, RX2, LX1, LX2):
    """True only if ``(px, py)`` is certainly strictly inside, by its vertical or its horizontal slab's chords.

    The arguments after the point are the two frames of :func:`_frame` (the horizontal
    one in the frame with x and y swapped), unpacked: numba vectorizes the loops that call
    this only when the tuples are unpacked outside them.
    """
    b = _slab(px, x0, sx, lastx)
    c = _slab(py, y0, sy, lasty)
    return _between_chords(px, py, b, X1, X2, UY1, UY2, LY1, LY2) | _between_chords(py, px, c, Y1, Y2, RX1, RX2, LX1, LX2)


@njit(cache=True, inline="always")
def _in_octagon(x, y, q, diagonals):
    box = ((x > q[0]) & (x < q[1])) & ((y > q[2]) & (y < q[3]))
    if not diagonals:
        return box
    u = x + y
    v = x - y
    return box & (((u > q[4]) & (u < q[5])) & ((v > q[6]) & (v < q[7])))


@njit(cache=True)
def _outside(P, stride, q, diagonals):
    """How many of the points ``P[::stride]`` the octagon ``q`` leaves to the slower tests."""
    count = 0
    for i in range(0, P.shape[0], stride):
        count += not _in_octagon(P[i, 0], P[i, 1], q, diagonals)
    return count


@njit(cache=True)
def _probe(P, stride, hx, hy, m):
    """How many of the points ``P[::stride]`` are not strictly inside the polygon (exact test only)."""
    count = 0
    for i in range(0, P.shape[0], stride):
        x = P[i, 0]
        y = P[i, 1]
        count += not (np.isfinite(x) and np.isfinite(y) and inside_convex(x, y, hx, hy, m, _STRICT))
    return count


@njit(cache=True)
def _filter(F, q, diagonals, fx, fy, hx, hy, m, out, limit):
    """Write the indices of the points not strictly inside the polygon to ``out``.

    Returns their count, or -1 as soon as it passes ``limit``. ``F`` is the (2n,) flat
    view of the points, ``q`` the octagon (a rectangle unless ``diagonals``). Per block of
    ``BLOCK`` points: a vectorized loop sets one flag byte per point outside it (unsigned
    indices keep numba from adding negative-index wraparound, which would turn the loads
    into gathers); the flags,
    scanned eight at a time, list the flagged points; a second vectorized loop runs the
    chord test on the list, 64 at a time into a bit mask; the exact test runs on what the
    chords leave.
    """
    x0, sx, lastx, X1, X2, UY1, UY2, LY1, LY2 = fx
    y0, sy, lasty, Y1, Y2, RX1, RX2, LX1, LX2 = fy
    k = 0
    flags = np.zeros(BLOCK, dtype=np.uint8)
    words = flags.view(np.uint64)
    listed = np.empty(BLOCK, dtype=np.int64)
    px = np.empty(BLOCK)
    py = np.empty(BLOCK)
    one = np.uint8(1)
    low = np.empty(2 * BLOCK)
    high = np.empty(2 * BLOCK)
    low[0::2] = q[0]
    low[1::2] = q[2]
    high[0::2] = q[1]
    high[1::2] = q[3]
    inside = np.zeros(2 * BLOCK, dtype=np.uint8)
    pairs = inside.view(np.uint16)
    n = F.shape[0] // 2
    for s in range(0, n, BLOCK):
        size = min(BLOCK, n - s)
        if size < BLOCK:
            flags[:] = 0
        base = np.uint64(2 * s)
        if diagonals:
            for j in range(size):
                u = np.uint64(j)
                t = base + np.uint64(2) * u
                flags[u] = one ^ np.uint8(_in_octagon(F[t], F[t + np.uint64(1)], q, True))
        else:
            # the rectangle coordinate by coordinate, against bounds laid out like the data
            # (no de-interleaving), then a point is in when both its bytes are 1
            for j in range(2 * size):
                u = np.uint64(j)
                v = F[base + u]
                inside[u] = np.uint8((v > low[u]) & (v < high[u]))
            for j in range(size):
                u = np.uint64(j)
                flags[u] = np.uint8(pairs[u] != np.uint16(0x0101))
        c = 0
        for w in range(BLOCK // 8):
            if words[np.uint64(w)] != 0:
                for j in range(8 * w, 8 * w + 8):
                    i = s + j
                    listed[c] = i
                    px[c] = F[2 * i]
                    py[c] = F[2 * i + 1]
                    c += flags[np.uint64(j)]
        for c0 in range(0, c, 64):
            c1 = min(c0 + 64, c)
            mask = np.uint64(0)
            for t in range(c0, c1):
                sure = _sure_inside(px[t], py[t], x0, sx, lastx, X1, X2, UY1, UY2, LY1, LY2, y0, sy, lasty, Y1, Y2, RX1, RX2, LX1, LX2)
                mask |= np.uint64(not sure) << np.uint64(t - c0)
            if mask == 0:
                continue
            for t in range(c0, c1):
                if (mask >> np.uint64(t - c0)) & np.uint64(1) and not (
                    np.isfinite(px[t]) and np.isfinite(py[t]) and inside_convex(px[t], py[t], hx, hy, m, _STRICT)
                ):
                    out[k] = listed[t]
                    k += 1
        if k > limit:
            return -1
    return k


# ------------------------------------------------------------------ driver


def _binning(lo: float, hi: float, slabs: int) -> tuple[float, float, float] | None:
    """(origin, width, 1/width) of ``slabs`` slabs over [lo, hi] with one open slab each side; None if unreliable."""
    w = (hi - lo) / slabs
    origin = lo - w
    if not (np.isfinite(w) and w > _MIN_REL_WIDTH * max(abs(lo), abs(hi))):
        return None
    return origin, w, 1.0 / w


def _frame(hx, hy, binning, slabs):
    """The float-filter tuple of one slab direction for the CCW polygon ``hx, hy`` (vertex 0 lexicographically first)."""
    m = len(hx)
    k = int(np.lexsort((hy, hx))[-1])
    origin, w, scale = binning
    T = slabs + 2
    return (origin, scale, T - 1.0) + chords(hx, hy, m, k, origin, w, T)


def filter_survivors(
    P: np.ndarray,
    *,
    slabs: int = SLABS,
    sample: int = SAMPLE,
    min_points: int = MIN_POINTS,
    give_up: float = 0.25,
) -> np.ndarray | None:
    """Indices (int64, increasing) of the points of ``P`` not strictly inside the slab-sampled polygon.

    P : (n, 2) float64 C-contiguous. Returns None when the filter gives up (see the
    module docstring; ``give_up`` is the surviving fraction of the probe that stops it,
    ``min_points`` the smallest input it runs on). Otherwise every hull vertex, every
    point on a hull edge — and every point with a NaN or infinite coordinate (no test
    passes them), so checking the survivors for finiteness checks the whole input — is
    among the survivors.
    """
    n = len(P)
    if n < max(min_points, 1):
        return None
    stride = max(1, n // sample, STRIDE)
    xa, xb, ya, yb = _sample_box(P, stride)
    bx = _binning(xa, xb, slabs)
    by = _binning(ya, yb, slabs)
    if bx is None or by is None:
        return None
    ids = _candidates(P, stride, bx[0], bx[2], by[0], by[2], slabs + 2)
    poly = monotone_hull(P[:, 0], P[:, 1], np.unique(ids[ids >= 0]))
    m = len(poly)
    if m < 3:
        return None
    hx = np.ascontiguousarray(P[poly, 0])
    hy = np.ascontiguousarray(P[poly, 1])
    probe_stride = max(1, n // PROBE)
    if _probe(P, probe_stride, hx, hy, m) > give_up * ((n + probe_stride - 1) // probe_stride):
        return None
    # the polygon mirrored in the diagonal, CCW again and from its own first vertex
    first = int(np.lexsort((hx, hy))[0])
    mirror = np.roll(np.arange(m)[::-1], first + 1)
    fx = _frame(hx, hy, bx, slabs)
    fy = _frame(hy[mirror], hx[mirror], by, slabs)
    # the rectangle is a cheaper first test; worth it unless it leaves many more points to the rest
    q = octagon(hx, hy, m, True)
    box = octagon(hx, hy, m, False)
    spread = max(1, n // 4096)
    diagonals = _outside(P, spread, box, False) - _outside(P, spread, q, True) > 0.02 * (n // spread)
    if not diagonals:
        q = box
    out = np.empty(n, dtype=np.int64)
    count = _filter(P.reshape(-1), q, diagonals, fx, fy, hx, hy, m, out, n // 2)
    return None if count < 0 else out[:count]


