"""Exact geometric predicates: orient2d, incircle, orient3d (Shewchuk's adaptive arithmetic).

Each predicate returns a float64 whose *sign* is exact for float64 inputs (the value is
an approximation of the determinant). A floating-point filter with a forward error
bound answers almost every call; only when the bound cannot certify the sign does the
predicate fall back to expansion arithmetic (:mod:`scanmesh.expansion`), in stages of
increasing cost for orient2d and incircle, and the exact evaluation last. incircle has
two cheap stages of its own before Shewchuk's stage B, both for exactly representable
coordinate differences: the float evaluation redone with every rounding error measured
(none: the value is exact, as on integer grids), then a double-double evaluation with a
proven error bound (nearly cocircular points, e.g. on a circle). All slow-path scratch
space lives on the stack (:func:`scanmesh.expansion.scratch`), nothing is heap-allocated.
All stages assume no underflow or overflow; :func:`scanmesh.delaunay2d.prepare.prepare`
scales point sets by a power of two to guarantee that.

Sign conventions:

- ``orient2d(a, b, c) > 0`` iff ``a, b, c`` are counter-clockwise, ``< 0`` clockwise,
  ``0`` collinear (twice the signed area of the triangle).
- ``incircle(a, b, c, d) > 0`` iff ``d`` lies strictly inside the circle through the
  counter-clockwise ``a, b, c`` (negated if ``a, b, c`` are clockwise), ``0`` if cocircular.
  ``incircle_perturbed`` breaks those ties by a symbolic perturbation of the lift keyed
  on the points' lexicographic order (the rule of the Delaunay engine), and
  ``incircle_keyed_xy`` by one keyed on integers the caller gives; both share one
  resolver, :func:`incircle_tie`.
- ``orient3d(a, b, c, d) > 0`` iff ``d`` lies below the plane through ``a, b, c``, where
  "below" means ``a, b, c`` appear counter-clockwise seen from above; this is
  ``det[a - d, b - d, c - d]``.

The ``*_xy`` / ``*_xyz`` kernels take scalar coordinates and are ``njit`` functions for
use inside other numba code; :func:`orient2d`, :func:`incircle`, :func:`incircle_perturbed`
and :func:`orient3d` are the Python-callable, broadcasting wrappers. Nothing here is compiled with ``fastmath``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanmesh.expansion import (
    EPSILON,
    estimate,
    fma,
    scale_zeroelim,
    scratch,
    sum_zeroelim,
    two_diff,
    two_diff_tail,
    two_product,
    two_sum,
    two_two_diff,
)

_RESULT_ERR = (3.0 + 8.0 * EPSILON) * EPSILON
_CCW_ERR_A = (3.0 + 16.0 * EPSILON) * EPSILON
_CCW_ERR_B = (2.0 + 12.0 * EPSILON) * EPSILON
_CCW_ERR_C = (9.0 + 64.0 * EPSILON) * EPSILON * EPSILON
_O3D_ERR_A = (7.0 + 56.0 * EPSILON) * EPSILON
_ICC_ERR_A = (10.0 + 96.0 * EPSILON) * EPSILON
_ICC_ERR_B = (4.0 + 48.0 * EPSILON) * EPSILON
_ICC_ERR_C = (44.0 + 576.0 * EPSILON) * EPSILON * EPSILON
_ICC_ERR_DD = 64.0 * EPSILON * EPSILON  # error of _incircle_dd is below 53 eps² permanent


# ---------------------------------------------------------------- orient2d


@njit(cache=True)
def _put4(h, i, four):
    """Store the 4-tuple ``four`` at ``h[i:i + 4]``; returns 4."""
    h[i], h[i + 1], h[i + 2], h[i + 3] = four
    return 4


@njit(cache=True)
def _orient2d_adapt(ax, ay, bx, by, cx, cy, detsum):
    acx = ax - cx
    bcx = bx - cx
    acy = ay - cy
    bcy = by - cy
    s1, s0 = two_product(acx, bcy)
    t1, t0 = two_product(acy, bcx)
    b0, b1, b2, b3 = two_two_diff(s1, s0, t1, t0)
    det = ((b0 + b1) + b2) + b3
    errbound = _CCW_ERR_B * detsum
    if det >= errbound or -det >= errbound:
        return det

    acxtail = two_diff_tail(ax, cx, acx)
    bcxtail = two_diff_tail(bx, cx, bcx)
    acytail = two_diff_tail(ay, cy, acy)
    bcytail = two_diff_tail(by, cy, bcy)
    if acxtail == 0.0 and acytail == 0.0 and bcxtail == 0.0 and bcytail == 0.0:
        return det

    errbound = _CCW_ERR_C * detsum + _RESULT_ERR * abs(det)
    det += (acx * bcytail + bcy * acxtail) - (acy * bcxtail + bcx * acytail)
    if det >= errbound or -det >= errbound:
        return det

    w = scratch(44)  # b, u, c1, c2, d
    b = w[0:4]
    u = w[4:8]
    c1 = w[8:16]
    c2 = w[16:28]
    d = w[28:44]
    _put4(b, 0, (b0, b1, b2, b3))
    s1, s0 = two_product(acxtail, bcy)
    t1, t0 = two_product(acytail, bcx)
    _put4(u, 0, two_two_diff(s1, s0, t1, t0))
    c1len = sum_zeroelim(b, 4, u, 4, c1)
    s1, s0 = two_product(acx, bcytail)
    t1, t0 = two_product(acy, bcxtail)
    _put4(u, 0, two_two_diff(s1, s0, t1, t0))
    c2len = sum_zeroelim(c1, c1len, u, 4, c2)
    s1, s0 = two_product(acxtail, bcytail)
    t1, t0 = two_product(acytail, bcxtail)
    _put4(u, 0, two_two_diff(s1, s0, t1, t0))
    dlen = sum_zeroelim(c2, c2len, u, 4, d)
    return d[dlen - 1]


@njit(cache=True, inline="always")
def orient2d_xy(ax, ay, bx, by, cx, cy):
    """Exact-sign orientation of ``(a, b, c)``: > 0 counter-clockwise, < 0 clockwise, 0 collinear."""
    detleft = (ax - cx) * (by - cy)
    detright = (ay - cy) * (bx - cx)
    det = detleft - detright
    # |detleft| + |detright| bounds the error for either sign pattern (Shewchuk returns
    # early on opposite signs; one predictable branch is faster than his three)
    detsum = abs(detleft) + abs(detright)
    if abs(det) >= _CCW_ERR_A * detsum:
        return det
    return _orient2d_adapt(ax, ay, bx, by, cx, cy, detsum)


# ------------------------------------------------- exact 4x4 "lifted" determinants


@njit(cache=True)
def _cross(ax, ay, bx, by, h):
    """``h = ax*by - bx*ay`` exactly (4 components); returns 4."""
    s1, s0 = two_product(ax, by)
    t1, t0 = two_product(bx, ay)
    return _put4(h, 0, two_two_diff(s1, s0, t1, t0))


@njit(cache=True)
def _three_minors(ax, ay, bx, by, cx, cy, dx, dy, m):
    """The four 3x3 minors ``|p 1; q 1; r 1|`` of ``bcd, cda, dab, abc`` as expansions.

    Writes them to ``m[12 * i : 12 * i + 12]`` (rows bcd, cda, dab, abc; ``m`` holds 48
    floats) and returns their four lengths.
    """
    w = scratch(36)
    ab = w[0:4]
    bc = w[4:8]
    cd = w[8:12]
    da = w[12:16]
    ac = w[16:20]
    bd = w[20:24]
    neg = w[24:28]
    tmp = w[28:36]
    _cross(ax, ay, bx, by, ab)
    _cross(bx, by, cx, cy, bc)
    _cross(cx, cy, dx, dy, cd)
    _cross(dx, dy, ax, ay, da)
    _cross(ax, ay, cx, cy, ac)
    _cross(bx, by, dx, dy, bd)
    # bcd = bc + cd - bd
    for k in range(4):
        neg[k] = -bd[k]
    n = sum_zeroelim(bc, 4, cd, 4, tmp)
    len0 = sum_zeroelim(tmp, n, neg, 4, m[0:12])
    # cda = cd + da + ac
    n = sum_zeroelim(cd, 4, da, 4, tmp)
    len1 = sum_zeroelim(tmp, n, ac, 4, m[12:24])
    # dab = da + ab + bd
    n = sum_zeroelim(da, 4, ab, 4, tmp)
    len2 = sum_zeroelim(tmp, n, bd, 4, m[24:36])
    # abc = ab + bc - ac
    for k in range(4):
        neg[k] = -ac[k]
    n = sum_zeroelim(ab, 4, bc, 4, tmp)
    len3 = sum_zeroelim(tmp, n, neg, 4, m[36:48])
    return len0, len1, len2, len3


@njit(cache=True)
def _incircle_exact(ax, ay, bx, by, cx, cy, dx, dy):
    """The exact sign of ``|x y x²+y² 1|`` over rows a, b, c, d (= incircle), as a float."""
    w = scratch(48 + 24 + 48 + 48 + 96 + 384 + 384)
    m = w[0:48]
    t1 = w[48:72]
    t2 = w[72:120]
    t3 = w[120:168]
    term = w[168:264]
    acc = w[264:648]
    nxt = w[648:1032]
    mlen = _three_minors(ax, ay, bx, by, cx, cy, dx, dy, m)
    xs = (ax, bx, cx, dx)
    ys = (ay, by, cy, dy)
    acclen = 0
    for i in range(4):
        sgn = 1.0 if i % 2 == 0 else -1.0
        mi = m[12 * i : 12 * i + 12]
        n1 = scale_zeroelim(mi, mlen[i], xs[i], t1)
        n2 = scale_zeroelim(t1, n1, sgn * xs[i], t2)
        n1 = scale_zeroelim(mi, mlen[i], ys[i], t1)
        n3 = scale_zeroelim(t1, n1, sgn * ys[i], t3)
        nt = sum_zeroelim(t2, n2, t3, n3, term)
        acclen = sum_zeroelim(acc, acclen, term, nt, nxt)
        acc, nxt = nxt, acc
    return acc[acclen - 1]


@njit(cache=True)
def _orient3d_exact(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):
    """The exact sign of ``det[a - d, b - d, c - d]`` (= orient3d), as a float."""
    w = scratch(48 + 24 + 96 + 96)
    m = w[0:48]
    term = w[48:72]
    acc = w[72:168]
    nxt = w[168:264]
    mlen = _three_minors(ax, ay, bx, by, cx, cy, dx, dy, m)
    zs = (az, -bz, cz, -dz)
    acclen = 0
    for i in range(4):
        nt = scale_zeroelim(m[12 * i : 12 * i + 12], mlen[i], zs[i], term)
        acclen = sum_zeroelim(acc, acclen, term, nt, nxt)
        acc, nxt = nxt, acc
    return acc[acclen - 1]


# ---------------------------------------------------------------- incircle


@njit(cache=True)
def _lifted_term(px, py, qx, qy, rx, ry, out, w):
    """``out = (qx*ry - rx*qy) * (px² + py²)`` for rounded differences; returns its length (<= 32).

    ``w`` is scratch space of 44 floats.
    """
    cr = w[0:4]
    t1 = w[4:12]
    t2 = w[12:28]
    t3 = w[28:44]
    _cross(qx, qy, rx, ry, cr)
    n1 = scale_zeroelim(cr, 4, px, t1)
    n2 = scale_zeroelim(t1, n1, px, t2)
    n1 = scale_zeroelim(cr, 4, py, t1)
    n3 = scale_zeroelim(t1, n1, py, t3)
    return sum_zeroelim(t2, n2, t3, n3, out)


@njit(cache=True)
def _cross_rounding(ax, ay, bx, by):
    """``(fl(fl(ax*by) - fl(bx*ay)), r)`` with ``r >= 0`` and ``r == 0`` iff nothing was rounded."""
    p = ax * by
    q = bx * ay
    d = p - q
    return d, abs(fma(ax, by, -p)) + abs(fma(bx, ay, -q)) + abs(two_diff_tail(p, q, d))


@njit(cache=True)
def _lift_rounding(x, y):
    """``(fl(fl(x*x) + fl(y*y)), r)`` with ``r >= 0`` and ``r == 0`` iff nothing was rounded."""
    xx = x * x
    yy = y * y
    s, tail = two_sum(xx, yy)
    return s, abs(fma(x, x, -xx)) + abs(fma(y, y, -yy)) + abs(tail)


@njit(cache=True)
def _dd_diff_of_products(a, b, c, d):
    """``a*b - c*d`` as an unevaluated pair ``(hi, lo)``; error <= 3.01 eps² (|fl(ab)| + |fl(cd)|)."""
    p1, p0 = two_product(a, b)
    q1, q0 = two_product(c, d)
    s, t = two_diff(p1, q1)
    return s, t + (p0 - q0)


@njit(cache=True)
def _dd_sum_of_squares(x, y):
    """``x² + y²`` as an unevaluated pair ``(hi, lo)``; error <= 3.01 eps² (fl(x²) + fl(y²))."""
    a1, a0 = two_product(x, x)
    b1, b0 = two_product(y, y)
    s, t = two_sum(a1, b1)
    return s, t + (a0 + b0)


@njit(cache=True)
def _dd_lifted(px, py, qx, qy, rx, ry):
    """``(px² + py²) * (qx*ry - rx*qy)`` as a pair ``(hi, lo)`` (the low-order cross term dropped)."""
    l1, l0 = _dd_sum_of_squares(px, py)
    s, r = _dd_diff_of_products(qx, ry, rx, qy)
    h1, h0 = two_product(l1, s)
    return h1, h0 + (l1 * r + l0 * s)


@njit(cache=True)
def _incircle_dd(adx, ady, bdx, bdy, cdx, cdy):
    """The incircle determinant of exact differences in double-double arithmetic.

    Rounding analysis (eps = 2^-53, no underflow): each lifted term is within 23 eps² of
    lift * (|fl(xy)| + |fl(x'y')|), the final low-order sum adds at most 28 eps² of the
    same permanent, so the error is below 53 eps² times the filter's ``permanent``.
    """
    ah, al = _dd_lifted(adx, ady, bdx, bdy, cdx, cdy)
    bh, bl = _dd_lifted(bdx, bdy, cdx, cdy, adx, ady)
    ch, cl = _dd_lifted(cdx, cdy, adx, ady, bdx, bdy)
    x, e1 = two_sum(ah, bh)
    y, e2 = two_sum(x, ch)
    return y + ((((e1 + e2) + al) + bl) + cl)


@njit(cache=True)
def _incircle_adapt(ax, ay, bx, by, cx, cy, dx, dy, permanent):
    adx = ax - dx
    bdx = bx - dx
    cdx = cx - dx
    ady = ay - dy
    bdy = by - dy
    cdy = cy - dy
    adxtail = two_diff_tail(ax, dx, adx)
    adytail = two_diff_tail(ay, dy, ady)
    bdxtail = two_diff_tail(bx, dx, bdx)
    bdytail = two_diff_tail(by, dy, bdy)
    cdxtail = two_diff_tail(cx, dx, cdx)
    cdytail = two_diff_tail(cy, dy, cdy)
    exact_diffs = (
        adxtail == 0.0
        and bdxtail == 0.0
        and cdxtail == 0.0
        and adytail == 0.0
        and bdytail == 0.0
        and cdytail == 0.0
    )
    if exact_diffs:
        # the float evaluation redone with every rounding error measured: if none occurred
        # (small integers, coarse grids) it is the exact determinant
        acr, ea = _cross_rounding(bdx, bdy, cdx, cdy)
        bcr, eb = _cross_rounding(cdx, cdy, adx, ady)
        ccr, ec = _cross_rounding(adx, ady, bdx, bdy)
        alift, la = _lift_rounding(adx, ady)
        blift, lb = _lift_rounding(bdx, bdy)
        clift, lc = _lift_rounding(cdx, cdy)
        ta = alift * acr
        tb = blift * bcr
        tc = clift * ccr
        sab, eab = two_sum(ta, tb)
        det, efin = two_sum(sab, tc)
        err = (ea + eb + ec) + (la + lb + lc) + (abs(eab) + abs(efin))
        err += abs(fma(alift, acr, -ta)) + abs(fma(blift, bcr, -tb)) + abs(fma(clift, ccr, -tc))
        if err == 0.0:
            return det
        det = _incircle_dd(adx, ady, bdx, bdy, cdx, cdy)
        if abs(det) > _ICC_ERR_DD * permanent:
            return det

    w = scratch(300)  # all stage-B expansions
    adet = w[0:32]
    bdet = w[32:64]
    cdet = w[64:96]
    ab = w[96:160]
    fin = w[160:256]
    tmp = w[256:300]
    alen = _lifted_term(adx, ady, bdx, bdy, cdx, cdy, adet, tmp)
    blen = _lifted_term(bdx, bdy, cdx, cdy, adx, ady, bdet, tmp)
    clen = _lifted_term(cdx, cdy, adx, ady, bdx, bdy, cdet, tmp)
    ablen = sum_zeroelim(adet, alen, bdet, blen, ab)
    finlen = sum_zeroelim(ab, ablen, cdet, clen, fin)
    det = estimate(fin, finlen)
    errbound = _ICC_ERR_B * permanent
    if det >= errbound or -det >= errbound:
        return det

    if exact_diffs:
        return det

    errbound = _ICC_ERR_C * permanent + _RESULT_ERR * abs(det)
    det += (
        (adx * adx + ady * ady) * ((bdx * cdytail + cdy * bdxtail) - (bdy * cdxtail + cdx * bdytail))
        + 2.0 * (adx * adxtail + ady * adytail) * (bdx * cdy - bdy * cdx)
    ) + (
        (bdx * bdx + bdy * bdy) * ((cdx * adytail + ady * cdxtail) - (cdy * adxtail + adx * cdytail))
        + 2.0 * (bdx * bdxtail + bdy * bdytail) * (cdx * ady - cdy * adx)
    ) + (
        (cdx * cdx + cdy * cdy) * ((adx * bdytail + bdy * adxtail) - (ady * bdxtail + bdx * adytail))
        + 2.0 * (cdx * cdxtail + cdy * cdytail) * (adx * bdy - ady * bdx)
    )
    if det >= errbound or -det >= errbound:
        return det
    return _incircle_exact(ax, ay, bx, by, cx, cy, dx, dy)


@njit(cache=True, inline="always")
def _incircle_filter(ax, ay, bx, by, cx, cy, dx, dy):
    """The float incircle determinant and its permanent, from which the filter's error bound
    follows (shared by :func:`incircle_xy` and :func:`incircle_perturbed_xy`)."""
    adx = ax - dx
    bdx = bx - dx
    cdx = cx - dx
    ady = ay - dy
    bdy = by - dy
    cdy = cy - dy
    bdxcdy = bdx * cdy
    cdxbdy = cdx * bdy
    alift = adx * adx + ady * ady
    cdxady = cdx * ady
    adxcdy = adx * cdy
    blift = bdx * bdx + bdy * bdy
    adxbdy = adx * bdy
    bdxady = bdx * ady
    clift = cdx * cdx + cdy * cdy
    det = alift * (bdxcdy - cdxbdy) + blift * (cdxady - adxcdy) + clift * (adxbdy - bdxady)
    permanent = (
        (abs(bdxcdy) + abs(cdxbdy)) * alift
        + (abs(cdxady) + abs(adxcdy)) * blift
        + (abs(adxbdy) + abs(bdxady)) * clift
    )
    return det, permanent


@njit(cache=True, inline="always")
def incircle_xy(ax, ay, bx, by, cx, cy, dx, dy):
    """Exact-sign in-circle test: > 0 iff ``d`` is inside the circle through CCW ``a, b, c``."""
    det, permanent = _incircle_filter(ax, ay, bx, by, cx, cy, dx, dy)
    if abs(det) > _ICC_ERR_A * permanent:
        return det
    return _incircle_adapt(ax, ay, bx, by, cx, cy, dx, dy, permanent)


# ------------------------------------- in-circle ties broken by perturbing the lift


@njit(cache=True, inline="always")
def _lift_cofactor(ax, ay, bx, by, cx, cy, dx, dy, r):
    """The cofactor of row ``r``'s lift in ``det[x, y, x² + y², 1]`` over rows a, b, c, d:
    ``(-1)^r`` times the orientation of the other three rows, in order."""
    if r == 0:
        return orient2d_xy(bx, by, cx, cy, dx, dy)
    if r == 1:
        return -orient2d_xy(ax, ay, cx, cy, dx, dy)
    if r == 2:
        return orient2d_xy(ax, ay, bx, by, dx, dy)
    return -orient2d_xy(ax, ay, bx, by, cx, cy)


@njit(cache=True, inline="always")
def _tie_by_keys(ax, ay, bx, by, cx, cy, dx, dy, ka, kb, kc, kd):
    """The in-circle sign of cocircular ``a, b, c, d`` when each lift ``x² + y²`` is raised by
    ``eps^(1 + key)`` (``eps > 0`` infinitesimal), the keys ``ka, kb, kc, kd`` being integers.

    The raised determinant is ``incircle + sum_r eps^(1 + k_r) cofactor_r`` (two raised rows
    never meet in one term: they share the column), so its sign is that of the non-zero
    cofactor of the lowest key, then the next one, ... (:func:`_lift_cofactor`); 0 when all
    four vanish (the four points on one line). Equal keys name the same point, whose two
    rows make the raised determinant 0 too. The magnitude is the cofactor's (an
    orientation), not the determinant's. Called through :func:`incircle_tie` and
    :func:`_incircle_adapt_perturbed`, both out of line.
    """
    # rows sorted by key (a sorting network on (key, row) pairs)
    k0, r0, k1, r1, k2, r2, k3, r3 = ka, 0, kb, 1, kc, 2, kd, 3
    if k1 < k0:
        k0, r0, k1, r1 = k1, r1, k0, r0
    if k3 < k2:
        k2, r2, k3, r3 = k3, r3, k2, r2
    if k2 < k0:
        k0, r0, k2, r2 = k2, r2, k0, r0
    if k3 < k1:
        k1, r1, k3, r3 = k3, r3, k1, r1
    if k2 < k1:
        k1, r1, k2, r2 = k2, r2, k1, r1
    if k0 == k1 or k1 == k2 or k2 == k3:
        return 0.0
    for r in (r0, r1, r2, r3):
        m = _lift_cofactor(ax, ay, bx, by, cx, cy, dx, dy, r)
        if m != 0.0:
            return m
    return 0.0


@njit(cache=True)
def incircle_tie(ax, ay, bx, by, cx, cy, dx, dy, ka, kb, kc, kd):
    """:func:`_tie_by_keys`, the sign of cocircular ``a, b, c, d`` with lifts raised by
    ``eps^(1 + key)``, lowest key perturbed most. Out of line: ties are rare, and inlined its
    four orientation tests would be compiled into every call site."""
    return _tie_by_keys(ax, ay, bx, by, cx, cy, dx, dy, ka, kb, kc, kd)


@njit(cache=True, inline="always")
def incircle_keyed_xy(ax, ay, bx, by, cx, cy, dx, dy, ka, kb, kc, kd):
    """:func:`incircle_xy` with its ties broken by the integer keys of the four points (lowest
    key perturbed most, :func:`incircle_tie`); 0 only for equal keys or four collinear points."""
    det = incircle_xy(ax, ay, bx, by, cx, cy, dx, dy)
    if det != 0.0:
        return det
    return incircle_tie(ax, ay, bx, by, cx, cy, dx, dy, ka, kb, kc, kd)


@njit(cache=True, inline="always")
def _lex_before(px, py, qx, qy):
    """1 if ``p`` is before ``q`` in lexicographic (x, then y) order, else 0 (no branches)."""
    return np.int64((px < qx) | ((px == qx) & (py < qy)))


@njit(cache=True)
def _incircle_adapt_perturbed(ax, ay, bx, by, cx, cy, dx, dy, permanent):
    """:func:`incircle_xy`'s slow path; where it gives 0, the tie resolver keyed by the four
    points' ranks in lexicographic (x, y) order. Out of line, and with the resolver inlined
    too big for LLVM to inline into the callers: their fast path stays that of incircle_xy."""
    det = _incircle_adapt(ax, ay, bx, by, cx, cy, dx, dy, permanent)
    if det != 0.0:
        return det
    if (ax == bx and ay == by) or (ax == cx and ay == cy) or (ax == dx and ay == dy):
        return 0.0
    if (bx == cx and by == cy) or (bx == dx and by == dy) or (cx == dx and cy == dy):
        return 0.0
    # distinct points: of p and q, exactly one is before the other
    ab = _lex_before(ax, ay, bx, by)
    ac = _lex_before(ax, ay, cx, cy)
    ad = _lex_before(ax, ay, dx, dy)
    bc = _lex_before(bx, by, cx, cy)
    bd = _lex_before(bx, by, dx, dy)
    cd = _lex_before(cx, cy, dx, dy)
    ka = 3 - ab - ac - ad
    kb = ab + 2 - bc - bd
    kc = ac + bc + 1 - cd
    kd = ad + bd + cd
    return _tie_by_keys(ax, ay, bx, by, cx, cy, dx, dy, ka, kb, kc, kd)


@njit(cache=True, inline="always")
def incircle_perturbed_xy(ax, ay, bx, by, cx, cy, dx, dy):
    """:func:`incircle_xy` with its ties broken by symbolic perturbation keyed on the coordinates.

    Each point's lift ``x² + y²`` is raised by ``eps^(1 + rank)``, ``rank`` its place in the
    lexicographic (x, then y) order of the point set (Devillers & Teillaud's perturbation, as in
    CGAL's perturbed ``side_of_oriented_circle``): where ``incircle_xy`` is 0 the sign is that
    of the lift cofactor of the lexicographically smallest of the four whose cofactor is
    non-zero, then the next (:func:`incircle_tie`). For four distinct cocircular points (no
    three of them collinear) that is the smallest one, taken to lie just outside the circle
    through the other three. Only the four points' own order matters, so every subset and
    every ordering of a point set decides alike. 0 only when the four points are collinear or
    two of them are equal; otherwise d is strictly inside or outside.

    The filter is :func:`incircle_xy`'s, so where it decides (almost always) this costs the
    same; ties are looked for only behind it, out of line (:func:`_incircle_adapt_perturbed`).
    """
    det, permanent = _incircle_filter(ax, ay, bx, by, cx, cy, dx, dy)
    if abs(det) > _ICC_ERR_A * permanent:
        return det
    return _incircle_adapt_perturbed(ax, ay, bx, by, cx, cy, dx, dy, permanent)


# ---------------------------------------------------------------- orient3d


@njit(cache=True, inline="always")
def orient3d_xyz(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):
    """Exact-sign ``det[a - d, b - d, c - d]``: > 0 iff ``d`` is below the plane of CCW ``a, b, c``.

    A floating-point filter, then the exact expansion evaluation when it cannot decide.
    """
    adx = ax - dx
    bdx = bx - dx
    cdx = cx - dx
    ady = ay - dy
    bdy = by - dy
    cdy = cy - dy
    adz = az - dz
    bdz = bz - dz
    cdz = cz - dz
    bdxcdy = bdx * cdy
    cdxbdy = cdx * bdy
    cdxady = cdx * ady
    adxcdy = adx * cdy
    adxbdy = adx * bdy
    bdxady = bdx * ady
    det = adz * (bdxcdy - cdxbdy) + bdz * (cdxady - adxcdy) + cdz * (adxbdy - bdxady)
    permanent = (
        (abs(bdxcdy) + abs(cdxbdy)) * abs(adz)
        + (abs(cdxady) + abs(adxcdy)) * abs(bdz)
        + (abs(adxbdy) + abs(bdxady)) * abs(cdz)
    )
    if abs(det) > _O3D_ERR_A * permanent:
        return det
    return _orient3d_exact(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz)


# ------------------------------------------------------- Python-callable wrappers


@njit(cache=True)
def _orient2d_many(a, b, c, out):
    for i in range(out.shape[0]):
        out[i] = orient2d_xy(a[i, 0], a[i, 1], b[i, 0], b[i, 1], c[i, 0], c[i, 1])


@njit(cache=True)
def _incircle_many(a, b, c, d, out):
    for i in range(out.shape[0]):
        out[i] = incircle_xy(a[i, 0], a[i, 1], b[i, 0], b[i, 1], c[i, 0], c[i, 1], d[i, 0], d[i, 1])


@njit(cache=True)
def _incircle_perturbed_many(a, b, c, d, out):
    for i in range(out.shape[0]):
        out[i] = incircle_perturbed_xy(a[i, 0], a[i, 1], b[i, 0], b[i, 1], c[i, 0], c[i, 1], d[i, 0], d[i, 1])


@njit(cache=True)
def _orient3d_many(a, b, c, d, out):
    for i in range(out.shape[0]):
        out[i] = orient3d_xyz(
            a[i, 0], a[i, 1], a[i, 2], b[i, 0], b[i, 1], b[i, 2],
            c[i, 0], c[i, 1], c[i, 2], d[i, 0], d[i, 1], d[i, 2],
        )  # fmt: skip


def _broadcast_points(args, dim: int):
    """Broadcast point arguments of shape (dim,) or (..., dim) to flat (k, dim) float64 arrays."""
    arrays = [np.asarray(a, dtype=np.float64) for a in args]
    for a in arrays:
        if a.ndim == 0 or a.shape[-1] != dim:
            raise ValueError(f"expected points with {dim} coordinates in the last axis, got shape {a.shape}")
    arrays = np.broadcast_arrays(*arrays)
    shape = arrays[0].shape[:-1]
    flat = [np.ascontiguousarray(a.reshape(-1, dim)) for a in arrays]
    return flat, shape


def _finish(out: np.ndarray, shape: tuple):
    return float(out[0]) if shape == () else out.reshape(shape)


def orient2d(a, b, c):
    """Exact-sign orientation of triangles ``(a, b, c)``.

    ``a, b, c``: points of shape (2,) or broadcastable arrays of shape (..., 2), any real
    dtype (converted to float64 exactly for float32/float64/small integers). Returns a
    float (for single points) or a float64 array of shape (...): > 0 counter-clockwise,
    < 0 clockwise, 0 collinear — the sign is exact, the magnitude approximates twice the
    signed area.
    """
    (a, b, c), shape = _broadcast_points((a, b, c), 2)
    out = np.empty(a.shape[0])
    _orient2d_many(a, b, c, out)
    return _finish(out, shape)


def incircle(a, b, c, d):
    """Exact-sign in-circle test: > 0 iff ``d`` is strictly inside the circle through CCW ``a, b, c``.

    Shapes as in :func:`orient2d`. The result is negated when ``a, b, c`` are clockwise
    and is 0 when the four points are cocircular (or ``a, b, c`` collinear and ``d`` on
    their line).
    """
    (a, b, c, d), shape = _broadcast_points((a, b, c, d), 2)
    out = np.empty(a.shape[0])
    _incircle_many(a, b, c, d, out)
    return _finish(out, shape)


def incircle_perturbed(a, b, c, d):
    """:func:`incircle` with exact ties (cocircular points) broken by the symbolic perturbation
    the Delaunay engine uses (:func:`incircle_perturbed_xy`): non-zero unless the four points
    are collinear or two of them are equal. Shapes as in :func:`orient2d`.
    """
    (a, b, c, d), shape = _broadcast_points((a, b, c, d), 2)
    out = np.empty(a.shape[0])
    _incircle_perturbed_many(a, b, c, d, out)
    return _finish(out, shape)


def orient3d(a, b, c, d):
    """Exact-sign ``det[a - d, b - d, c - d]`` for points of shape (3,) or (..., 3).

    > 0 iff ``d`` lies below the plane through ``a, b, c`` (those appearing
    counter-clockwise seen from above), < 0 above, 0 coplanar.
    """
    (a, b, c, d), shape = _broadcast_points((a, b, c, d), 3)
    out = np.empty(a.shape[0])
    _orient3d_many(a, b, c, d, out)
    return _finish(out, shape)
