"""Numba kernels of the analytic shapes: implicit functions, ray casting, closest points.

Every shape is a ``kind`` code and a flat ``params`` float64 array (laid out by the
classes in :mod:`scanmesh.synthetic.shapes`, which are the public face of these kernels):

- ``SPHERE``:  ``[R]``; centre at the origin.
- ``TORUS``:   ``[R, r]``; axis z, centre at the origin.
- ``BLOB``:    ``[r0, slope, K, (cx, cy, cz, a, kappa) * K]``; the star-shaped surface
  ``|p| = r(u)`` with ``u = p / |p|`` and ``r(u) = r0 (1 + sum_k a_k exp(kappa_k (u.c_k - 1)))``;
  ``slope`` bounds the tangential gradient of ``r`` on the unit sphere.
- ``TERRAIN``: ``[h, zlo, zhi, hx, hy, hr, tx, ty, K, (cx, cy, a, s) * K]``; the height field
  ``z = f(x, y) = tx x + ty y + sum_k a_k exp(-|(x, y) - c_k|^2 / (2 s_k^2))`` over the
  square ``|x|, |y| <= h`` minus the disk of radius ``hr`` around ``(hx, hy)``; its values
  lie in ``[zlo, zhi]``.

The implicit function ``F`` is negative inside (closed shapes) or below (terrain):
the signed distance for the sphere and the torus, ``|p| - r(u)`` for the blob and
``z - f(x, y)`` for the terrain. ``|F|`` is an upper bound on the distance to the
surface for all four, and ``|F| / lip`` a lower bound, ``lip`` being the Lipschitz
constant of ``F`` outside the blob / anywhere for the others.

Ray casting (:func:`cast`) marches each ray with Lipschitz steps ``|F| / L`` (``L``
bounding ``|grad F|`` near the current point), which can never pass a zero of ``F``.
Near the surface it also tries Newton steps of at most ``1e-3`` of the shape's size;
once one crosses the surface the bracket is refined by safeguarded Newton-bisection to
an ulp or two. Accuracy: hit points satisfy ``|F| <= 1e-15 * size`` (in practice a few
1e-16), so lie within that distance of the surface. The hit is the first one along the
ray except where a Newton step jumps a surface feature shorter than ``1e-3 * size``
along the ray, i.e. a graze of depth about ``1e-6 * size`` or less.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SPHERE, TORUS, BLOB, TERRAIN = 0, 1, 2, 3

_MAX_STEPS = 200_000
_PROBE = 1e-3  # longest Newton probe, relative to the shape's size
_TOL = 1e-15  # |F| accepted as a hit without a sign change, relative to size


@njit(cache=True)
def _blob(params, x, y, z):
    rho = math.sqrt(x * x + y * y + z * z)
    if rho == 0.0:
        return -params[0], 0.0, 0.0, 0.0
    ux, uy, uz = x / rho, y / rho, z / rho
    r0 = params[0]
    r = 1.0
    gx = gy = gz = 0.0  # gradient of r(u) / r0 taken in R^3 before projection to the sphere
    for k in range(int(params[2])):
        o = 3 + 5 * k
        cx, cy, cz, a, kappa = params[o], params[o + 1], params[o + 2], params[o + 3], params[o + 4]
        e = a * math.exp(kappa * (ux * cx + uy * cy + uz * cz - 1.0))
        r += e
        gx += e * kappa * cx
        gy += e * kappa * cy
        gz += e * kappa * cz
    gu = gx * ux + gy * uy + gz * uz
    s = r0 / rho
    return rho - r0 * r, ux - s * (gx - gu * ux), uy - s * (gy - gu * uy), uz - s * (gz - gu * uz)


@njit(cache=True)
def _height(params, x, y):
    """``f(x, y)`` and its gradient for the terrain."""
    f = params[6] * x + params[7] * y
    fx, fy = params[6], params[7]
    for k in range(int(params[8])):
        o = 9 + 4 * k
        dx, dy, a, s = x - params[o], y - params[o + 1], params[o + 2], params[o + 3]
        e = a * math.exp(-(dx * dx + dy * dy) / (2.0 * s * s))
        f += e
        fx -= e * dx / (s * s)
        fy -= e * dy / (s * s)
    return f, fx, fy


@njit(cache=True)
def field(kind, params, x, y, z):
    """``(F, dF/dx, dF/dy, dF/dz)`` at one point."""
    if kind == SPHERE:
        rho = math.sqrt(x * x + y * y + z * z)
        if rho == 0.0:
            return -params[0], 0.0, 0.0, 1.0
        return rho - params[0], x / rho, y / rho, z / rho
    if kind == TORUS:
        rho = math.sqrt(x * x + y * y)
        a = rho - params[0]
        q = math.sqrt(a * a + z * z)
        if q == 0.0:
            return -params[1], 0.0, 0.0, 1.0
        cx, cy = (x / rho, y / rho) if rho > 0.0 else (0.0, 0.0)
        return q - params[1], a / q * cx, a / q * cy, z / q
    if kind == BLOB:
        return _blob(params, x, y, z)
    f, fx, fy = _height(params, x, y)
    return z - f, -fx, -fy, 1.0


@njit(cache=True)
def evaluate(kind, params, points):
    """``F (n,)`` and its gradient ``(n, 3)`` at ``points (n, 3)``."""
    n = points.shape[0]
    values = np.empty(n)
    grads = np.empty((n, 3))
    for i in range(n):
        f, gx, gy, gz = field(kind, params, points[i, 0], points[i, 1], points[i, 2])
        values[i] = f
        grads[i, 0], grads[i, 1], grads[i, 2] = gx, gy, gz
    return values, grads


@njit(cache=True)
def _in_domain(params, x, y):
    h = params[0]
    dx, dy = x - params[3], y - params[4]
    return abs(x) <= h and abs(y) <= h and dx * dx + dy * dy >= params[5] * params[5]


@njit(cache=True)
def in_domain(params, points):
    """``(n,)`` bool: is each point's ``(x, y)`` over the terrain (square minus hole)?"""
    out = np.empty(points.shape[0], np.bool_)
    for i in range(points.shape[0]):
        out[i] = _in_domain(params, points[i, 0], points[i, 1])
    return out


@njit(cache=True)
def _sphere_span(radius, o, d):
    """Parameter interval where the ray ``o + t d`` (``|d| = 1``) is inside the ball; empty if a > b."""
    b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2]
    px, py, pz = o[0] - b * d[0], o[1] - b * d[1], o[2] - b * d[2]
    h2 = px * px + py * py + pz * pz
    if h2 > radius * radius:
        return 1.0, 0.0
    w = math.sqrt((radius - math.sqrt(h2)) * (radius + math.sqrt(h2)))
    return -b - w, -b + w


@njit(cache=True)
def _terrain_spans(params, o, d):
    """Up to two parameter intervals where the ray is over the terrain's domain and z range."""
    lo, hi = 0.0, np.inf
    h = params[0]
    bounds = ((-h, h), (-h, h), (params[1], params[2]))
    for axis in range(3):
        blo, bhi = bounds[axis]
        if d[axis] == 0.0:
            if o[axis] < blo or o[axis] > bhi:
                return 0, 1.0, 0.0, 1.0, 0.0
        else:
            t0, t1 = (blo - o[axis]) / d[axis], (bhi - o[axis]) / d[axis]
            lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
    if lo > hi:
        return 0, 1.0, 0.0, 1.0, 0.0
    # the ray's xy path inside the hole's disk
    ex, ey = o[0] - params[3], o[1] - params[4]
    a = d[0] * d[0] + d[1] * d[1]
    c = ex * ex + ey * ey - params[5] * params[5]
    if a == 0.0:
        return (0, 1.0, 0.0, 1.0, 0.0) if c < 0.0 else (1, lo, hi, 1.0, 0.0)
    b = (ex * d[0] + ey * d[1]) / a
    disc = b * b - c / a
    if disc <= 0.0:
        return 1, lo, hi, 1.0, 0.0
    w = math.sqrt(disc)
    c0, c1 = -b - w, -b + w
    if c1 <= lo or c0 >= hi:
        return 1, lo, hi, 1.0, 0.0
    if c0 > lo and c1 < hi:
        return 2, lo, c0, c1, hi
    if c0 > lo:
        return 1, lo, c0, 1.0, 0.0
    if c1 < hi:
        return 1, c1, hi, 1.0, 0.0
    return 0, 1.0, 0.0, 1.0, 0.0


@njit(cache=True)
def _along(kind, params, o, d, t):
    f, gx, gy, gz = field(kind, params, o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2])
    return f, gx * d[0] + gy * d[1] + gz * d[2]


@njit(cache=True)
def _refine(kind, params, o, d, a, b, fa):
    """Root of ``F`` along the ray in ``[a, b]`` where ``F(a)`` and ``F(b)`` differ in sign."""
    t = 0.5 * (a + b)
    for _ in range(200):
        f, slope = _along(kind, params, o, d, t)
        if f == 0.0:
            return t
        if (f > 0.0) == (fa > 0.0):
            a = t
        else:
            b = t
        mid = 0.5 * (a + b)
        if mid <= a or mid >= b:
            break
        t_new = t - f / slope if slope != 0.0 else mid
        if not a < t_new < b:
            t_new = mid
        if t_new == t:
            break
        t = t_new
    fa_now = abs(_along(kind, params, o, d, a)[0])
    fb_now = abs(_along(kind, params, o, d, b)[0])
    return a if fa_now <= fb_now else b


@njit(cache=True)
def _safe_step(kind, params, lip, o, d, t, af):
    """A step along the ray that cannot pass a zero of ``F``: ``|F| / L`` with ``L`` bounding
    ``|grad F|`` on the ball of radius ``|F|`` around the current point."""
    if kind != BLOB:
        return af / lip
    # outside the blob |grad F|^2 <= 1 + (slope / |p|)^2, and within |F| of p, |p'| >= |p| - |F| = r(u)
    x, y, z = o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]
    r = math.sqrt(x * x + y * y + z * z) - af
    return af / math.sqrt(1.0 + (params[1] / r) ** 2)


@njit(cache=True)
def _first_root(kind, params, o, d, t0, t1, lip, size):
    """First zero of ``F(o + t d)`` in ``[t0, t1]``, or NaN."""
    t = t0
    for _ in range(_MAX_STEPS):
        f, slope = _along(kind, params, o, d, t)
        af = abs(f)
        if af <= _TOL * size:
            return t
        t_next = t + _safe_step(kind, params, lip, o, d, t, af)
        if f * slope < 0.0:
            tn = t - f / slope
            if tn - t <= _PROBE * size and tn <= t1:
                fn = _along(kind, params, o, d, tn)[0]
                if fn == 0.0:
                    return tn
                if (fn > 0.0) != (f > 0.0):
                    return _refine(kind, params, o, d, t, tn, f)
                t_next = max(t_next, tn)
        if t_next == t:  # |F| below the rounding of t: a tangent hit
            return t
        t = t_next
        if t > t1:
            break
    return np.nan


@njit(cache=True)
def _sphere_hit(radius, o, d):
    t0, t1 = _sphere_span(radius, o, d)
    if t0 > t1 or t1 < 0.0:
        return np.nan
    t = t0 if t0 >= 0.0 else t1
    # one Newton step on |o + t d| - R polishes the closed form to an ulp or two
    x, y, z = o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]
    rho = math.sqrt(x * x + y * y + z * z)
    slope = (x * d[0] + y * d[1] + z * d[2]) / rho
    return t - (rho - radius) / slope if slope != 0.0 else t


@njit(cache=True)
def cast(kind, params, lip, size, bound, origins, directions):
    """Ray parameters ``t (n,)`` of the first hit with ``t >= 0`` (NaN = no hit).

    ``origins, directions (n, 3) float64``; directions must be unit vectors, so ``t`` is
    the range (distance from the origin). ``bound`` is the radius of a ball around the
    origin holding a closed shape (ignored for the terrain), ``lip`` the Lipschitz
    constant of ``F``, ``size`` the shape's scale for the relative tolerances.
    """
    n = origins.shape[0]
    out = np.empty(n)
    for i in range(n):
        o, d = origins[i], directions[i]
        if kind == SPHERE:
            out[i] = _sphere_hit(params[0], o, d)
            continue
        t = np.nan
        if kind == TERRAIN:
            count, a0, b0, a1, b1 = _terrain_spans(params, o, d)
            if count >= 1:
                t = _first_root(kind, params, o, d, a0, b0, lip, size)
            if count == 2 and np.isnan(t):
                t = _first_root(kind, params, o, d, a1, b1, lip, size)
        else:
            a0, b0 = _sphere_span(bound, o, d)
            if a0 <= b0 and b0 >= 0.0:
                t = _first_root(kind, params, o, d, max(a0, 0.0), b0, lip, size)
        out[i] = t
    return out


@njit(cache=True)
def _blob_point(params, ux, uy, uz):
    """Surface point ``r(u) u`` and the sphere gradient ``g`` of ``r`` (tangential part)."""
    f, gx, gy, gz = _blob(params, ux, uy, uz)
    r = 1.0 - f  # F(u) = |u| - r(u)
    # grad F at |p| = 1 is u - g_t, with g_t the tangential gradient of r
    tx, ty, tz = ux - gx, uy - gy, uz - gz
    return r, tx, ty, tz


@njit(cache=True)
def _closest_blob(params, q):
    n = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2)
    ux, uy, uz = (q[0] / n, q[1] / n, q[2] / n) if n > 0.0 else (0.0, 0.0, 1.0)
    best = (np.inf, 0.0, 0.0, 0.0)
    for _ in range(60):
        r, tx, ty, tz = _blob_point(params, ux, uy, uz)
        sx, sy, sz = r * ux - q[0], r * uy - q[1], r * uz - q[2]
        dist = math.sqrt(sx * sx + sy * sy + sz * sz)
        if dist < best[0]:
            best = (dist, r * ux, r * uy, r * uz)
        # tangent frame (e1, e2) at u
        ax, ay, az = (1.0, 0.0, 0.0) if abs(ux) < 0.9 else (0.0, 1.0, 0.0)
        dot = ax * ux + ay * uy + az * uz
        e1x, e1y, e1z = ax - dot * ux, ay - dot * uy, az - dot * uz
        l1 = math.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
        e1x, e1y, e1z = e1x / l1, e1y / l1, e1z / l1
        e2x, e2y, e2z = uy * e1z - uz * e1y, uz * e1x - ux * e1z, ux * e1y - uy * e1x
        g1, g2 = tx * e1x + ty * e1y + tz * e1z, tx * e2x + ty * e2y + tz * e2z
        # columns of the Jacobian of S(u) = r(u) u along e1, e2
        j1 = (g1 * ux + r * e1x, g1 * uy + r * e1y, g1 * uz + r * e1z)
        j2 = (g2 * ux + r * e2x, g2 * uy + r * e2y, g2 * uz + r * e2z)
        a11 = j1[0] ** 2 + j1[1] ** 2 + j1[2] ** 2
        a12 = j1[0] * j2[0] + j1[1] * j2[1] + j1[2] * j2[2]
        a22 = j2[0] ** 2 + j2[1] ** 2 + j2[2] ** 2
        b1 = -(j1[0] * sx + j1[1] * sy + j1[2] * sz)
        b2 = -(j2[0] * sx + j2[1] * sy + j2[2] * sz)
        det = a11 * a22 - a12 * a12
        if det == 0.0:
            break
        da, db = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
        if abs(da) + abs(db) < 1e-16:
            break
        step = max(1.0, 4.0 * math.sqrt(da * da + db * db))  # at most a quarter radian per step
        ux, uy, uz = ux + (da * e1x + db * e2x) / step, uy + (da * e1y + db * e2y) / step, uz + (da * e1z + db * e2z) / step
        nu = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / nu, uy / nu, uz / nu
    return best


@njit(cache=True)
def _to_domain(params, x, y):
    h = params[0]
    x, y = min(max(x, -h), h), min(max(y, -h), h)
    dx, dy = x - params[3], y - params[4]
    rr = math.sqrt(dx * dx + dy * dy)
    if rr < params[5]:
        if rr == 0.0:
            dx, dy, rr = 1.0, 0.0, 1.0
        x, y = params[3] + dx * params[5] / rr, params[4] + dy * params[5] / rr
    return x, y


@njit(cache=True)
def _closest_terrain(params, q):
    x, y = _to_domain(params, q[0], q[1])
    best = (np.inf, 0.0, 0.0, 0.0)
    for _ in range(60):
        f, fx, fy = _height(params, x, y)
        sx, sy, sz = x - q[0], y - q[1], f - q[2]
        dist = math.sqrt(sx * sx + sy * sy + sz * sz)
        if dist < best[0]:
            best = (dist, x, y, f)
        # Gauss-Newton on |S(x, y) - q|^2 with J = [[1, 0], [0, 1], [fx, fy]]
        a11, a12, a22 = 1.0 + fx * fx, fx * fy, 1.0 + fy * fy
        b1, b2 = -(sx + fx * sz), -(sy + fy * sz)
        det = a11 * a22 - a12 * a12
        dx, dy = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
        nx, ny = _to_domain(params, x + dx, y + dy)
        if abs(nx - x) + abs(ny - y) < 1e-16:
            break
        x, y = nx, ny
    return best


@njit(cache=True)
def closest(kind, params, points):
    """Closest surface points ``(n, 3)`` and distances ``(n,)`` to ``points (n, 3)``.

    Exact for the sphere and the torus. For the blob and the terrain a Gauss-Newton
    descent from the radial / vertical foot point: a local minimum of the distance,
    exact to rounding for points within the surface's reach, and always the distance to
    a true surface point (an upper bound).
    """
    n = points.shape[0]
    foot = np.empty((n, 3))
    dist = np.empty(n)
    for i in range(n):
        q = points[i]
        if kind == SPHERE or kind == TORUS:
            if kind == SPHERE:
                cx = cy = cz = 0.0
                radius = params[0]
            else:
                rho = math.sqrt(q[0] * q[0] + q[1] * q[1])
                ax, ay = (q[0] / rho, q[1] / rho) if rho > 0.0 else (1.0, 0.0)
                cx, cy, cz = params[0] * ax, params[0] * ay, 0.0
                radius = params[1]
            vx, vy, vz = q[0] - cx, q[1] - cy, q[2] - cz
            lv = math.sqrt(vx * vx + vy * vy + vz * vz)
            if lv == 0.0:
                vx, vy, vz, lv = 0.0, 0.0, 1.0, 1.0
            foot[i, 0], foot[i, 1], foot[i, 2] = cx + radius * vx / lv, cy + radius * vy / lv, cz + radius * vz / lv
            dist[i] = abs(lv - radius)
            continue
        best = _closest_blob(params, q) if kind == BLOB else _closest_terrain(params, q)
        dist[i] = best[0]
        foot[i, 0], foot[i, 1], foot[i, 2] = best[1], best[2], best[3]
    return foot, dist
