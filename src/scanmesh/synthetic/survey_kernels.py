"""Numba kernels of the synthetic airborne survey (:mod:`.survey`): hashing, fractal ground, one scan line's returns.

Every random number of a return is a hash of ``(seed, strip, line, pulse)``, never the
state of a generator consumed in order, so a point's content does not depend on how the
stream is cut into chunks. Coordinates are metres (UTM-like, float64); the records are
LAS point format 6 (:data:`RECORD`), quantised at 0.01 m against the survey's offsets.
The helpers a pulse calls that take arrays are compiled without numba's reference
counting (:data:`_leaf`): they allocate nothing, and counting each array passed in and
out (atomic operations) cost 50 ns a call of the water test, 25 times the test
itself (measured on 1e6 points, most in cells with no water).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# a kernel that takes arrays and allocates nothing: no reference counting of its arguments
_leaf = njit(cache=True, nogil=True, _nrt=False)

# LAS 1.4 point format 6, field for field (30 bytes, the names laspy gives them): X, Y, Z
# scaled integers; return number (bits 0-3) and number of returns (bits 4-7); flags
# (bits 0-3 classification flags, 4-5 scanner channel, 6 scan direction, 7 edge of flight
# line); scan angle in 0.006 degree steps; the strip as point source; adjusted GPS seconds.
RECORD = np.dtype([
    ("X", "<i4"), ("Y", "<i4"), ("Z", "<i4"), ("intensity", "<u2"), ("bit_fields", "u1"),
    ("classification_flags", "u1"), ("classification", "u1"), ("user_data", "u1"),
    ("scan_angle", "<i2"), ("point_source_id", "<u2"), ("gps_time", "<f8"),
])
SCALE = 0.01  # metres per LAS unit, x, y and z
MAX_RETURNS = 15  # the most returns of one pulse point format 6 can number

# ground: gradient noise octaves from 2048 m down to 8 m wavelength, amplitude 45 m at the
# longest, times 0.45 per octave (0.08 m at 8 m); around 420 m above sea level
GROUND_BASE = 420.0
GROUND_WAVELENGTH = 2048.0
GROUND_AMPLITUDE = 45.0
GROUND_PERSISTENCE = 0.45
GROUND_OCTAVES = 9
FOREST_THRESHOLD = 0.22  # forest where the 3-octave forest field exceeds this (about a fifth of the land)
WALL_STEP = 0.5  # metres between the returns of a wall column
RANGE_NOISE = 0.02  # metres, standard deviation of every return's height
XY_NOISE = 0.03  # metres, half-width of the uniform jitter of a pulse's footprint

# what an index cell holds (flags, uint8): water throughout; a water polygon's edge; a building's band
WET, SHORE, BUILT = 1, 2, 4
# columns of the strip table (float64, one row per strip)
S_CX, S_DIR, S_Y0, S_V0, S_ALPHA, S_OMEGA, S_PHI, S_DT, S_TANMAX, S_H, S_T0, S_BAND = range(12)
S_FIELDS = 12
# columns of the building table (float64, one row per building)
B_CX, B_CY, B_COS, B_SIN, B_A, B_B, B_BASE, B_EAVE, B_RISE, B_ALBEDO = range(10)
B_FIELDS = 10

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_P1 = np.uint64(0x8CB92BA72F3D8DD7)
_P2 = np.uint64(0xD6E8FEB86659FD93)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_S16, _S32, _S48, _S61, _LOW16 = np.uint64(16), np.uint64(32), np.uint64(48), np.uint64(61), np.uint64(0xFFFF)
_UNIT = 1.0 / 9007199254740992.0  # 2**-53
_GRAD = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0],
                  [0.7071067811865476, 0.7071067811865476], [-0.7071067811865476, 0.7071067811865476],
                  [0.7071067811865476, -0.7071067811865476], [-0.7071067811865476, -0.7071067811865476]])
_FOREST = GROUND_OCTAVES  # salts[_FOREST : _FOREST + 3]: the forest field's octaves
_ALBEDO = GROUND_OCTAVES + 3  # salts[_ALBEDO]: the ground's albedo
SLOTS = GROUND_OCTAVES + 4  # noise salts: one per octave of the ground and the forest, and the albedo's


@njit(cache=True, nogil=True)
def mix(h):
    """splitmix64's finaliser: a uint64 whose bits all depend on every bit of ``h``."""
    h ^= h >> _S30
    h *= _M1
    h ^= h >> _S27
    h *= _M2
    h ^= h >> _S31
    return h


@njit(cache=True, nogil=True)
def key(seed, a, b, c):
    """The hash of ``(seed, a, b, c)``, non-negative integers, as a uint64."""
    h = mix(np.uint64(seed) + _GOLDEN)
    h = mix(h ^ np.uint64(a))
    h = mix(h ^ np.uint64(b))
    return mix(h ^ np.uint64(c))


@njit(cache=True, nogil=True)
def uniform(h, k):
    """The ``k``-th uniform number in [0, 1) drawn from the hash ``h``."""
    return np.float64(mix(h + np.uint64(k) * _GOLDEN) >> _S11) * _UNIT


@njit(cache=True, nogil=True)
def _corner(hx, hy, fx, fy):
    """The dot product of the gradient hashed from a corner's ``hx ^ hy`` with the offset ``(fx, fy)`` from it."""
    h = (hx ^ hy) * _M1
    h ^= h >> _S32
    g = np.int64((h * _M2) >> _S61)
    return _GRAD[g, 0] * fx + _GRAD[g, 1] * fy


@njit(cache=True, nogil=True)
def gradient_noise(x, y, salt):
    """Perlin gradient noise at ``(x, y)`` in lattice units (non-negative), about -0.7..0.7."""
    fx0, fy0 = np.floor(x), np.floor(y)
    hx0 = np.uint64(np.int64(fx0)) * _P1
    hy0 = (np.uint64(np.int64(fy0)) * _P2) ^ salt
    hx1, hy1 = hx0 + _P1, ((np.uint64(np.int64(fy0)) + np.uint64(1)) * _P2) ^ salt
    fx, fy = x - fx0, y - fy0
    n00 = _corner(hx0, hy0, fx, fy)
    n10 = _corner(hx1, hy0, fx - 1.0, fy)
    n01 = _corner(hx0, hy1, fx, fy - 1.0)
    n11 = _corner(hx1, hy1, fx - 1.0, fy - 1.0)
    u = fx * fx * fx * (fx * (fx * 6.0 - 15.0) + 10.0)
    v = fy * fy * fy * (fy * (fy * 6.0 - 15.0) + 10.0)
    a = n00 + u * (n10 - n00)
    b = n01 + u * (n11 - n01)
    return a + v * (b - a)


@_leaf
def ground(x, y, salts):
    """The ground's height (m) at ``(x, y)`` (m): :data:`GROUND_OCTAVES` octaves of gradient noise (``salts[k]``, see :func:`salts`)."""
    z = 0.0
    inv = 1.0 / GROUND_WAVELENGTH
    amp = GROUND_AMPLITUDE
    for k in range(GROUND_OCTAVES):
        z += amp * gradient_noise(x * inv, y * inv, salts[k])
        inv *= 2.0
        amp *= GROUND_PERSISTENCE
    return GROUND_BASE + z


@_leaf
def forest(x, y, salts):
    """The forest field at ``(x, y)``: 3 octaves from 600 m; forest where it exceeds :data:`FOREST_THRESHOLD`."""
    inv = 1.0 / 600.0
    f = gradient_noise(x * inv, y * inv, salts[_FOREST])
    f += 0.5 * gradient_noise(x * inv * 2.0, y * inv * 2.0, salts[_FOREST + 1])
    f += 0.25 * gradient_noise(x * inv * 4.0, y * inv * 4.0, salts[_FOREST + 2])
    return f


@njit(cache=True, nogil=True)
def salts(seed):
    """The noise salts of a survey: ``(SLOTS,)`` uint64, ground octaves, forest octaves, albedo."""
    out = np.empty(SLOTS, dtype=np.uint64)
    for k in range(SLOTS):
        out[k] = key(seed, 1, k, 0)
    return out


@_leaf
def in_polygon(x, y, verts, lo, hi):
    """Whether ``(x, y)`` is inside the polygon ``verts[lo:hi]`` (even-odd rule, edges half-open)."""
    inside = False
    j = hi - 1
    for i in range(lo, hi):
        xi, yi = verts[i, 0], verts[i, 1]
        xj, yj = verts[j, 0], verts[j, 1]
        if (yi > y) != (yj > y):
            xc = (xj - xi) * (y - yi) / (yj - yi) + xi
            if x < xc:
                inside = not inside
        j = i
    return inside


@_leaf
def _cell(x, y, grid, nx, ny):
    """The index cell of ``(x, y)``, or -1 outside the grid ``(x0, y0, 1 / cell)``."""
    cx = (x - grid[0]) * grid[2]
    cy = (y - grid[1]) * grid[2]
    if cx < 0.0 or cy < 0.0 or cx >= nx or cy >= ny:
        return -1
    return np.int64(cy) * nx + np.int64(cx)


@_leaf
def in_water(x, y, grid, nx, ny, flags, verts, starts, boxes, cell_start, cell_items):
    """Whether ``(x, y)`` is inside any water polygon ``p`` (``verts[starts[p]:starts[p + 1]]``, bbox ``boxes[p]``).

    A cell flagged :data:`WET` is water throughout, one not flagged :data:`SHORE` (no
    polygon edge meets it) dry throughout; in the others the polygons of the cell are tested.
    """
    c = _cell(x, y, grid, nx, ny)
    if c < 0:
        return False
    f = flags[c]
    if f & WET:
        return True
    if not f & SHORE:
        return False
    for t in range(cell_start[c], cell_start[c + 1]):
        p = cell_items[t]
        if boxes[p, 0] <= x <= boxes[p, 2] and boxes[p, 1] <= y <= boxes[p, 3] and in_polygon(x, y, verts, starts[p], starts[p + 1]):
            return True
    return False


@_leaf
def _building(x, y, band, grid, nx, ny, flags, bld, cell_start, cell_items):
    """The building whose footprint grown by ``band`` holds ``(x, y)``, and ``(u, v)`` in its frame; -1 for none."""
    c = _cell(x, y, grid, nx, ny)
    if c >= 0 and flags[c] & BUILT:
        for t in range(cell_start[c], cell_start[c + 1]):
            b = cell_items[t]
            dx, dy = x - bld[b, B_CX], y - bld[b, B_CY]
            u = dx * bld[b, B_COS] + dy * bld[b, B_SIN]
            v = -dx * bld[b, B_SIN] + dy * bld[b, B_COS]
            if abs(u) <= bld[b, B_A] + band and abs(v) <= bld[b, B_B] + band:
                return b, u, v
    return -1, 0.0, 0.0


@_leaf
def _roof(bld, b, v):
    """The roof's height (m) of building ``b`` at ``v`` across its ridge (flat when its rise is 0)."""
    return bld[b, B_BASE] + bld[b, B_EAVE] + bld[b, B_RISE] * (1.0 - abs(v) / bld[b, B_B])


@njit(cache=True, nogil=True)
def _gauss(h, k):
    """An approximately standard normal number from the hash ``h``: the sum of the four 16-bit
    uniforms of its ``k``-th draw, centred and scaled to unit variance."""
    g = mix(h + np.uint64(k) * _GOLDEN)
    total = np.float64(g & _LOW16) + np.float64((g >> _S16) & _LOW16) + np.float64((g >> _S32) & _LOW16) + np.float64(g >> _S48)
    return (total * (1.0 / 65536.0) - 2.0) * 1.7320508075688772


@_leaf
def _put(out, i, X, Y, z, oz, intensity, r, n, cls, bits, angle, source, t):
    """Record ``i``: return ``r`` of ``n``, class ``cls``, at ``X, Y`` (LAS units) and height ``z`` (m, quantised here)."""
    out[i]["X"] = X
    out[i]["Y"] = Y
    out[i]["Z"] = np.int32(np.rint((z - oz) / SCALE))
    out[i]["intensity"] = np.uint16(min(max(intensity, 1.0), 65535.0))
    out[i]["bit_fields"] = np.uint8(r | (n << 4))
    out[i]["classification_flags"] = np.uint8(bits)
    out[i]["classification"] = np.uint8(cls)
    out[i]["user_data"] = np.uint8(0)
    out[i]["scan_angle"] = np.int16(angle)
    out[i]["point_source_id"] = np.uint16(source)
    out[i]["gps_time"] = t


@njit(cache=True, nogil=True)
def _line(out, pos, s, j, scene):
    """Write the returns of scan line ``j`` of strip ``s`` into ``out[pos:]``; the new ``pos``.

    The mirror sweeps ``-tanmax .. tanmax`` on even lines and back on odd ones, one pulse
    every ``dt / n`` seconds, the aircraft at speed ``v0 (1 + alpha sin(omega t + phi))``
    along ``y`` (``dir`` +1 north, -1 south). A pulse into water returns nothing; into a
    building's roof one return (class 6); into the band just outside its footprint a wall
    column: every :data:`WALL_STEP` m from the roof's edge down to the ground, all at the
    wall's one ``x, y`` (class 6, the foot class 2); into forest up to 4 returns along the
    ray (classes 5, 4, 3 by height, the last on the ground, class 2); else ground (class 2).
    """
    seed, salt, strips, counts, offsets, grid, nx, ny, flags, wv, ws, wb, wcs, wci, bld, bcs, bci = scene
    n = counts[s, 0]
    cx, d, y0, v0 = strips[s, S_CX], strips[s, S_DIR], strips[s, S_Y0], strips[s, S_V0]
    alpha, omega, phi, dt = strips[s, S_ALPHA], strips[s, S_OMEGA], strips[s, S_PHI], strips[s, S_DT]
    tanmax, height, band = strips[s, S_TANMAX], strips[s, S_H], strips[s, S_BAND]
    ox, oy, oz = offsets[0], offsets[1], offsets[2]
    t_line = j * dt
    along = v0 * t_line - v0 * alpha / omega * (np.cos(omega * t_line + phi) - np.cos(phi))
    speed = v0 * (1.0 + alpha * np.sin(omega * t_line + phi))
    odd = j & 1
    source = s + 1
    zs = np.empty(MAX_RETURNS)
    Xs = np.empty(MAX_RETURNS, dtype=np.int32)
    cl = np.empty(MAX_RETURNS, dtype=np.int64)
    line_key = key(seed, 16 + s, j, 0)
    angles = np.empty(n)  # the scan angle of pulse kk across the swath, in 0.006 degree steps
    for kk in range(n):
        angles[kk] = np.rint(np.degrees(np.arctan(tanmax * (2.0 * (kk + 0.5) / n - 1.0))) / 0.006)
    for k in range(n):
        kk = n - 1 - k if odd else k
        tan = tanmax * (2.0 * (kk + 0.5) / n - 1.0)
        tp = t_line + k * dt / n
        h = mix(line_key + np.uint64(k) * _P1)
        x = cx + d * height * tan + (uniform(h, 0) - 0.5) * 2.0 * XY_NOISE
        y = y0 + d * (along + speed * (tp - t_line)) + (uniform(h, 1) - 0.5) * 2.0 * XY_NOISE
        X = np.int32(np.rint((x - ox) / SCALE))
        Y = np.int32(np.rint((y - oy) / SCALE))
        xq, yq = X * SCALE + ox, Y * SCALE + oy
        if in_water(xq, yq, grid, nx, ny, flags, wv, ws, wb, wcs, wci):
            continue
        bits = (64 if odd == 0 else 0) | (128 if k == 0 or k == n - 1 else 0)
        angle = angles[kk]
        t = strips[s, S_T0] + tp
        cos2 = 1.0 / (1.0 + tan * tan)  # the falloff of intensity with range, (H / range)^2
        b, u, v = _building(xq, yq, band, grid, nx, ny, flags, bld, bcs, bci)
        if b >= 0 and abs(u) <= bld[b, B_A] and abs(v) <= bld[b, B_B]:
            z = _roof(bld, b, v) + RANGE_NOISE * _gauss(h, 2)
            _put(out, pos, X, Y, z, oz, 30000.0 * bld[b, B_ALBEDO] * cos2 * (1.0 + 0.1 * _gauss(h, 5)), 1, 1, 6, bits, angle, source, t)
            pos += 1
            continue
        if b >= 0:  # the wall band: snap to the footprint's edge, a column of returns down the wall
            uc = min(max(u, -bld[b, B_A]), bld[b, B_A])
            vc = min(max(v, -bld[b, B_B]), bld[b, B_B])
            wx = bld[b, B_CX] + uc * bld[b, B_COS] - vc * bld[b, B_SIN]
            wy = bld[b, B_CY] + uc * bld[b, B_SIN] + vc * bld[b, B_COS]
            X = np.int32(np.rint((wx - ox) / SCALE))
            Y = np.int32(np.rint((wy - oy) / SCALE))
            xq, yq = X * SCALE + ox, Y * SCALE + oy
            if in_water(xq, yq, grid, nx, ny, flags, wv, ws, wb, wcs, wci):
                continue
            top = _roof(bld, b, vc)
            foot = min(ground(xq, yq, salt), top - 1.0)
            m = min(max(np.int64((top - foot) / WALL_STEP) + 1, 3), MAX_RETURNS)
            for r in range(m):
                z = top - (top - foot) * r / (m - 1) + RANGE_NOISE * _gauss(h, 20 + r)
                share = 0.6 if r == 0 else 0.4 / (m - 1)
                _put(out, pos, X, Y, z, oz, 30000.0 * 0.3 * cos2 * share * (1.0 + 0.1 * _gauss(h, 50 + r)),
                     r + 1, m, 2 if r == m - 1 else 6, bits, angle, source, t)
                pos += 1
            continue
        zg = ground(xq, yq, salt)
        albedo = 0.4 + 0.3 * gradient_noise(xq * (1.0 / 40.0), yq * (1.0 / 40.0), salt[_ALBEDO])
        f = forest(xq, yq, salt)
        if f <= FOREST_THRESHOLD or uniform(h, 3) < 0.2:  # open ground, or a gap in the canopy
            z = zg + RANGE_NOISE * _gauss(h, 5)
            _put(out, pos, X, Y, z, oz, 30000.0 * albedo * cos2 * (1.0 + 0.1 * _gauss(h, 8)), 1, 1, 2, bits, angle, source, t)
            pos += 1
            continue
        # forest: the canopy's top, maybe one or two returns inside it, then the ground, along the ray
        canopy = min(8.0 + 80.0 * (f - FOREST_THRESHOLD), 35.0) * (0.8 + 0.2 * uniform(h, 4))
        q = uniform(h, 5)
        m = 2 if q < 0.5 else (3 if q < 0.875 else 4)
        above = canopy * (0.85 + 0.15 * uniform(h, 6))
        kept = 0
        for r in range(m):
            if r == m - 1:
                above = 0.0
            elif r > 0:
                above *= 0.2 + 0.6 * uniform(h, 6 + r)
                if above < 0.3:
                    continue
            Xs[kept] = np.int32(np.rint((xq - d * above * tan - ox) / SCALE))  # towards the aircraft, up the ray
            if r < m - 1 and in_water(Xs[kept] * SCALE + ox, yq, grid, nx, ny, flags, wv, ws, wb, wcs, wci):
                continue
            zs[kept] = zg + above + RANGE_NOISE * _gauss(h, 10 + r)
            cl[kept] = 2 if r == m - 1 else (5 if above > 5.0 else (4 if above > 2.0 else 3))
            kept += 1
        for r in range(kept):
            share = 0.5 if r == 0 else 0.5 / (kept - 1)
            light = 30000.0 * (0.25 if r < kept - 1 else albedo) * cos2 * share * (1.0 + 0.1 * _gauss(h, 30 + r))
            _put(out, pos, Xs[r], Y, zs[r], oz, light, r + 1, kept, cl[r], bits, angle, source, t)
            pos += 1
    return pos


@njit(cache=True, nogil=True)
def fill(out, pos, s, j, end, scene):
    """Write scan lines ``j .. end - 1`` of strip ``s`` into ``out[pos:]``, whole lines, while one more fits.

    Lines past the strip's count (``counts[s, 1]``) go on along its course: the last strip
    flies on until the survey has its points. Returns ``(pos, j)``: where the next line
    goes, and which it is (``end`` when all were written). A line takes at most
    ``counts[s, 0] * MAX_RETURNS`` records.
    """
    room = scene[3][s, 0] * MAX_RETURNS
    while j < end and pos + room <= out.shape[0]:
        pos = _line(out, pos, s, j, scene)
        j += 1
    return pos, j


@njit(cache=True, nogil=True)
def count_lines(out, s, lines, scene):
    """The returns of the scan lines ``lines`` of strip ``s`` together (``out`` holds one line: scratch)."""
    total = 0
    for j in lines:
        total += _line(out, 0, s, j, scene)
    return total


@njit(cache=True, nogil=True)
def ground_at(x, y, salt):
    """:func:`ground` at each of the points ``x, y`` ``(n,)`` (m); ``(n,)`` float64."""
    z = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        z[i] = ground(x[i], y[i], salt)
    return z


@njit(cache=True, nogil=True)
def water_at(x, y, grid, nx, ny, flags, wv, ws, wb, wcs, wci):
    """:func:`in_water` at each of the points ``x, y`` ``(n,)``; ``(n,)`` bool."""
    w = np.empty(x.shape[0], dtype=np.bool_)
    for i in range(x.shape[0]):
        w[i] = in_water(x[i], y[i], grid, nx, ny, flags, wv, ws, wb, wcs, wci)
    return w
