"""numba kernels of the 360-degree reconstruction (flat arrays in, flat arrays out).

Written for speed: the same steps in numpy took 28 s of 37 on a 1.35-million-point room
(7.8 million directed edges, each through several temporary arrays); these take about 1 s.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def vertex_faces(faces, n, drop):
    """CSR ``(start (n+1,), around)`` of the faces of ``faces (m, 3)`` at each point, in face
    order, leaving out those marked in ``drop (m,)``."""
    m = faces.shape[0]
    start = np.zeros(n + 1, np.int64)
    for f in range(m):
        if not drop[f]:
            for k in range(3):
                start[faces[f, k] + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    around = np.empty(start[n], np.int64)
    fill = start[:-1].copy()
    for f in range(m):
        if not drop[f]:
            for k in range(3):
                v = faces[f, k]
                around[fill[v]] = f
                fill[v] += 1
    return start, around


@njit(cache=True)
def adjacency(faces, n):
    """CSR adjacency ``(indptr (n+1,), indices)`` of ``faces (m, 3)``: each face's two other
    corners under each corner (an edge shared by two faces is listed twice)."""
    start, around = vertex_faces(faces, n, np.zeros(faces.shape[0], np.bool_))
    indices = np.empty(2 * around.shape[0], np.int64)
    for v in range(n):
        for i in range(start[v], start[v + 1]):
            f = around[i]
            k = 0 if faces[f, 0] == v else (1 if faces[f, 1] == v else 2)
            indices[2 * i] = faces[f, (k + 1) % 3]
            indices[2 * i + 1] = faces[f, (k + 2) % 3]
    return 2 * start, indices


@njit(cache=True)
def _angle(d, a, b):
    """The angle between unit vectors ``d[a]`` and ``d[b]`` (radians, accurate when small)."""
    x = d[a, 0] - d[b, 0]
    y = d[a, 1] - d[b, 1]
    z = d[a, 2] - d[b, 2]
    half = 0.5 * np.sqrt(x * x + y * y + z * z)
    return 2.0 * np.arcsin(min(half, 1.0))


@njit(cache=True)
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


@njit(cache=True)
def side_slopes(d, w, indptr, indices, across_cos, only, slope, noise, reach):
    """For every CSR entry ``e`` (an edge from point ``a`` to ``b = indices[e]``): ``slope[e]``
    the gradient of ``w`` at ``a`` along the tangent towards ``b`` (per radian) from the
    plane fitted over the neighbours of ``a`` more than ``arccos(across_cos)`` from that
    direction (``a``'s own side of the edge), ``noise[e]`` the factor by which its
    standard deviation exceeds one point's noise in ``w``, ``reach[e]`` the largest chord
    to those neighbours; NaN slope when they leave the gradient undetermined.

    The fit is exact for a plane: its ``w`` is ``q . u`` over unit directions ``u``, and
    with ``q = w_a d_a + G`` (``G`` tangent at ``a``) a neighbour ``j`` has
    ``w_j - w_a + w_a (1 - d_a . d_j) = G . d_j``, linear in the tangent components of
    ``d_j``; ``1 - d_a . d_j`` is half the squared chord, free of cancellation. Only the
    points marked in ``only (n,) bool`` are fitted; the entries of the others are left as
    they are."""
    n = d.shape[0]
    width = int(np.max(indptr[1:] - indptr[:-1])) if n else 0
    ring = np.empty(width, np.int64)
    tangent = np.empty((width, 3))
    lift = np.empty(width)
    chord = np.empty(width)
    for a in range(n):
        if not only[a]:
            continue
        k = 0
        wa = w[a]
        for e in range(indptr[a], indptr[a + 1]):
            j = indices[e]
            seen = False
            for q in range(k):
                seen = seen or ring[q] == j
            if seen or not _tangent(d, a, j, tangent[k]):
                continue
            ring[k] = j
            c2 = (d[a, 0] - d[j, 0]) ** 2 + (d[a, 1] - d[j, 1]) ** 2 + (d[a, 2] - d[j, 2]) ** 2
            chord[k] = np.sqrt(c2)
            lift[k] = w[j] - wa + wa * 0.5 * c2
            k += 1
        for e in range(indptr[a], indptr[a + 1]):
            slope[e], noise[e], reach[e] = np.nan, 0.0, 0.0
        for own in range(k):
            t0, t1, t2 = tangent[own, 0], tangent[own, 1], tangent[own, 2]
            # the second tangent axis: d[a] x t
            s0 = d[a, 1] * t2 - d[a, 2] * t1
            s1 = d[a, 2] * t0 - d[a, 0] * t2
            s2 = d[a, 0] * t1 - d[a, 1] * t0
            sxx = sxy = syy = sxw = syw = 0.0
            farthest = 0.0
            for q in range(k):
                if q == own or tangent[q, 0] * t0 + tangent[q, 1] * t1 + tangent[q, 2] * t2 >= across_cos:
                    continue
                j = ring[q]
                x = d[j, 0] * t0 + d[j, 1] * t1 + d[j, 2] * t2
                y = d[j, 0] * s0 + d[j, 1] * s1 + d[j, 2] * s2
                sxx += x * x
                sxy += x * y
                syy += y * y
                sxw += x * lift[q]
                syw += y * lift[q]
                farthest = max(farthest, chord[q])
            det = sxx * syy - sxy * sxy
            if not det > 1e-3 * (sxx + syy) ** 2:
                continue
            for e in range(indptr[a], indptr[a + 1]):
                if indices[e] == ring[own]:
                    slope[e] = (sxw * syy - syw * sxy) / det
                    # the neighbours' noise, and a's own (it shifts every difference alike)
                    noise[e] = np.sqrt(2.0 * syy / det)
                    reach[e] = farthest


@njit(cache=True)
def copy_rows(indptr, values, into_indptr, into, rows):
    """``into``'s CSR row of each point marked in ``rows`` set to ``values``' row of it (rows of equal length)."""
    for a in range(rows.shape[0]):
        if rows[a]:
            start = into_indptr[a]
            for e in range(indptr[a], indptr[a + 1]):
                into[start + e - indptr[a]] = values[e]


@njit(cache=True)
def _entry(indptr, indices, a, b):
    """The CSR entry of the edge from ``a`` to ``b`` (-1 when there is none)."""
    for e in range(indptr[a], indptr[a + 1]):
        if indices[e] == b:
            return e
    return -1


@njit(cache=True)
def range_steps(d, r, faces, indptr, indices, slope, noise, reach, allowance, bend, min_jump, out):
    """``out[f]`` when an edge of face ``f`` steps in inverse range (``w = 1 / r``) by more
    than the surfaces on either side of it explain.

    ``w`` of a plane is linear in the direction, at any angle to the ray, so the chord
    slope ``(w_b - w_a) / sin(theta)`` of an edge ``a -> b`` equals what each end's own side
    (:func:`side_slopes`, less the turning ``w (1 - cos theta) / sin theta`` of a plane over
    the edge) predicts on one surface, and lies between the two predictions across a crease
    and over a surface that bends one way. An edge outside that interval, and steeper than
    both sides, by more than the noise allows joins two surfaces, one hidden behind the
    other. (Steeper: where each side is itself a step, as on a surface one sampling line
    wide, the edge is not judged.) The allowance: ``allowance`` (6 standard deviations of the
    range noise, in range) times ``w^2`` (a range error ``e`` moves ``w`` by ``e w^2``) for the
    slopes' noise, plus ``bend`` times ``w`` times the angle spanned (curved surfaces).
    Edges whose ends' ranges differ by at most ``min_jump`` of the nearer, and edges with
    either end's side undetermined, are not judged. Each edge is judged once, from its
    lower end. ``slope``, ``noise``, ``reach``: :func:`side_slopes` of ``w``."""
    w = 1.0 / r
    n = d.shape[0]
    m = indices.shape[0]
    step = np.zeros(m, np.bool_)
    for a in range(n):
        for ea in range(indptr[a], indptr[a + 1]):
            b = indices[ea]
            if b < a or np.isnan(slope[ea]) or _entry(indptr, indices, a, b) != ea:
                continue
            eb = _entry(indptr, indices, b, a)
            if eb < 0 or np.isnan(slope[eb]):
                continue
            c2 = (d[a, 0] - d[b, 0]) ** 2 + (d[a, 1] - d[b, 1]) ** 2 + (d[a, 2] - d[b, 2]) ** 2
            if c2 == 0.0 or abs(r[b] - r[a]) <= min_jump * min(r[a], r[b]):
                continue
            # sin(theta) and (1 - cos(theta)) / sin(theta) from the chord
            sin = np.sqrt(c2 * (1.0 - 0.25 * c2))
            turn = 0.5 * c2 / sin
            g = (w[b] - w[a]) / sin
            ga, gb = slope[ea] - w[a] * turn, -slope[eb] + w[b] * turn
            top = max(w[a], w[b])
            margin = allowance * top * top * (np.sqrt(2.0) / sin + max(noise[ea], noise[eb])) + bend * top * (reach[ea] + np.sqrt(c2) + reach[eb])
            if (g < min(ga, gb) - margin or g > max(ga, gb) + margin) and abs(g) > max(abs(ga), abs(gb)) + margin:
                step[ea] = True
    for f in range(faces.shape[0]):
        out[f] = False
        for k in range(3):
            a, b = faces[f, k], faces[f, (k + 1) % 3]
            e = _entry(indptr, indices, min(a, b), max(a, b))
            if e >= 0 and step[e]:
                out[f] = True
                break


@njit(cache=True)
def _corner(d, r, a, b, sa, sb, turn_cos, min_offset, out):
    """The corner on the edge ``a -> b`` of the planes whose inverse-range slopes leaving ``a``
    towards ``b`` and ``b`` towards ``a`` are ``sa`` and ``sb`` (see :func:`crease_corners`)
    into ``out (3,)``, relative to the sensor; whether there is one."""
    c2 = (d[a, 0] - d[b, 0]) ** 2 + (d[a, 1] - d[b, 1]) ** 2 + (d[a, 2] - d[b, 2]) ** 2
    if c2 == 0.0 or np.isnan(sa) or np.isnan(sb):
        return False
    sin_t = np.sqrt(c2 * (1.0 - 0.25 * c2))
    cos_t = 1.0 - 0.5 * c2
    wa, wb = 1.0 / r[a], 1.0 / r[b]
    dot = 0.0
    la = lb = 0.0
    for i in range(3):
        ta = (d[b, i] - d[a, i] * cos_t) / sin_t
        tb = (d[a, i] - d[b, i] * cos_t) / sin_t
        va = ta * wa - d[a, i] * sa  # the trace of a's plane, leaving a towards b
        vb = tb * wb - d[b, i] * sb  # and of b's, leaving b towards a
        dot += va * vb
        la += va * va
        lb += vb * vb
    if la == 0.0 or lb == 0.0 or -dot / np.sqrt(la * lb) >= turn_cos:
        return False
    t = np.arctan2(wa - wb * cos_t - sb * sin_t, wb * sin_t - sb * cos_t - sa)
    if t < 0.0:
        t += np.pi
    if not (0.0 < t < np.arctan2(sin_t, cos_t)):
        return False
    wc = wa * np.cos(t) + sa * np.sin(t)
    if not wc > 0.0:
        return False
    ab2 = ac2 = bc2 = cross2 = 0.0
    for i in range(3):
        out[i] = (d[a, i] * np.cos(t) + (d[b, i] - d[a, i] * cos_t) / sin_t * np.sin(t)) / wc
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        abj, abk = d[b, j] * r[b] - d[a, j] * r[a], d[b, k] * r[b] - d[a, k] * r[a]
        acj, ack = out[j] - d[a, j] * r[a], out[k] - d[a, k] * r[a]
        cross2 += (acj * abk - ack * abj) ** 2
        ab2 += (d[b, i] * r[b] - d[a, i] * r[a]) ** 2
        ac2 += (out[i] - d[a, i] * r[a]) ** 2
        bc2 += (out[i] - d[b, i] * r[b]) ** 2
    # within the edge's reach of both ends and at most half its length off it (a right angle's most)
    return min_offset ** 2 < cross2 / ab2 <= 0.25 * ab2 and ac2 <= ab2 and bc2 <= ab2


@njit(cache=True)
def crease_corners(d, r, faces, indptr, indices, slope, turn_cos, min_offset, split, ends, corner):
    """The corners of the edges of ``faces (m, 3)`` that cross a crease; returns their count
    ``k``: ``ends[:k] (k, 2)`` each edge's points, lower first, ``corner[:k] (k, 3)`` its
    corner relative to the sensor (the points' units), and ``split (m, 3)`` the row of the
    corner on the edge from corner ``q`` to ``q + 1`` of each face (-1 for none).

    Along the arc from ``a`` to ``b`` (angle ``T``), each end's own side (its
    :func:`side_slopes`) is a plane whose inverse range is ``w_a cos t + s_a sin t`` at the
    angle ``t`` from ``a`` (and likewise from ``b``); the corner is where the two agree. An
    edge crosses a crease when that point lies strictly inside the arc, the two planes'
    traces in the arc's plane turn by more than ``arccos(turn_cos)`` there, and the corner
    lies more than ``min_offset`` off the edge, at most half the edge's length off it (a right
    angle's most) and within that length of both ends."""
    row = np.full(indices.shape[0], -2, np.int64)  # per CSR entry (lower end): -2 not judged, -1 no corner
    k = 0
    for f in range(faces.shape[0]):
        for q in range(3):
            a, b = faces[f, q], faces[f, (q + 1) % 3]
            if b < a:
                a, b = b, a
            ea = _entry(indptr, indices, a, b)
            split[f, q] = -1
            if ea < 0:
                continue
            if row[ea] == -2:
                eb = _entry(indptr, indices, b, a)
                row[ea] = -1
                if eb >= 0 and _corner(d, r, a, b, slope[ea], slope[eb], turn_cos, min_offset, corner[k]):
                    ends[k, 0], ends[k, 1] = a, b
                    row[ea] = k
                    k += 1
            split[f, q] = row[ea]
    return k


@njit(cache=True)
def split_faces(faces, split, xyz, out):
    """Split each face of ``faces (m, 3)`` at the new points ``split (m, 3)`` on its edges
    (``split[f, q]`` on the edge from corner ``q`` to ``q + 1``, -1 for none) into ``out (4 m,
    3)``, orientation kept, a quad left by two splits cut along its shorter diagonal (over
    ``xyz``); returns the number of faces written."""
    k = 0
    for f in range(faces.shape[0]):
        cuts = (split[f, 0] >= 0) + (split[f, 1] >= 0) + (split[f, 2] >= 0)
        if cuts == 0:
            out[k] = faces[f]
            k += 1
            continue
        # rotate so that the first edge is split and, with two splits, the last is not
        q = 0
        while not (split[f, q] >= 0 and (cuts != 2 or split[f, (q + 2) % 3] < 0)):
            q += 1
        v0, v1, v2 = faces[f, q], faces[f, (q + 1) % 3], faces[f, (q + 2) % 3]
        s0, s1, s2 = split[f, q], split[f, (q + 1) % 3], split[f, (q + 2) % 3]
        if cuts == 1:
            out[k, 0], out[k, 1], out[k, 2] = v0, s0, v2
            out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = s0, v1, v2
            k += 2
        elif cuts == 2:
            out[k, 0], out[k, 1], out[k, 2] = s0, v1, s1
            if np.sum((xyz[v0] - xyz[s1]) ** 2) <= np.sum((xyz[s0] - xyz[v2]) ** 2):
                out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = v0, s0, s1
                out[k + 2, 0], out[k + 2, 1], out[k + 2, 2] = v0, s1, v2
            else:
                out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = v0, s0, v2
                out[k + 2, 0], out[k + 2, 1], out[k + 2, 2] = s0, s1, v2
            k += 3
        else:
            out[k, 0], out[k, 1], out[k, 2] = v0, s0, s2
            out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = s0, v1, s1
            out[k + 2, 0], out[k + 2, 1], out[k + 2, 2] = s2, s1, v2
            out[k + 3, 0], out[k + 3, 1], out[k + 3, 2] = s0, s1, s2
            k += 4
    return k


@njit(cache=True)
def _fans(faces, v, live, k, root, size):
    """Group the faces ``live[:k]`` at point ``v`` into fans (joined through the edges at ``v``
    that two of them share): ``root[i]`` the first face of face ``i``'s fan, ``size[r]`` the
    faces of the fan whose first face is ``r``. Returns the number of fans."""
    for i in range(k):
        root[i] = i
    for i in range(k):
        fi = live[i]
        for j in range(i + 1, k):
            fj = live[j]
            shared = False
            for a in range(3):
                x = faces[fi, a]
                if x == v:
                    continue
                for b in range(3):
                    shared = shared or faces[fj, b] == x
            if shared:
                ri, rj = i, j
                while root[ri] != ri:
                    ri = root[ri]
                while root[rj] != rj:
                    rj = root[rj]
                if ri != rj:
                    root[max(ri, rj)] = min(ri, rj)
    count = 0
    for i in range(k):
        r = i
        while root[r] != r:
            r = root[r]
        root[i] = r
        size[i] = 0
        if r == i:
            count += 1
    for i in range(k):
        size[root[i]] += 1
    return count


@njit(cache=True)
def hanging_fans(faces, n, largest_dropped, drop):
    """Marks in ``drop (m,)`` the faces of ``faces (m, 3)`` not yet marked that lie in a fan of
    at most ``largest_dropped`` faces at a point with another fan at least as large (of
    equal fans, the one holding the lowest face stays); returns how many it marked. A fan:
    the faces at a point joined through the edges at it that two of them share."""
    start, around = vertex_faces(faces, n, drop)
    width = int(np.max(start[1:] - start[:-1])) if n else 0
    live = np.empty(width, np.int64)
    root = np.empty(width, np.int64)
    size = np.empty(width, np.int64)
    marked = 0
    for v in range(n):
        # the faces at v, less those this pass has dropped already
        k = 0
        for e in range(start[v], start[v + 1]):
            if not drop[around[e]]:
                live[k] = around[e]
                k += 1
        if k < 2 or _fans(faces, v, live, k, root, size) == 1:
            continue
        best = 0
        for i in range(k):
            if root[i] == i and size[i] > size[best]:
                best = i
        for i in range(k):
            if root[i] != best and size[root[i]] <= largest_dropped:
                drop[live[i]] = True
                marked += 1
    return marked


@njit(cache=True)
def _several_fans(faces, v, start, around, kept, live, root, size):
    """Whether the faces of ``kept`` at point ``v`` (CSR ``start, around``) form several fans."""
    k = 0
    for e in range(start[v], start[v + 1]):
        if kept[around[e]]:
            live[k] = around[e]
            k += 1
    return k > 1 and _fans(faces, v, live, k, root, size) > 1


@njit(cache=True)
def rejoin_patches(faces, n, kept, ptr, members):
    """Put back patches of dropped faces: patch ``p`` is the faces ``members[ptr[p]:ptr[p+1]]``
    of ``faces (m, 3)``; it is set in ``kept (m,) bool`` when that leaves fewer of its corners
    whose kept faces form several fans and none that did not. Patches are tried in order,
    again until none is set; returns how many faces were set."""
    m = faces.shape[0]
    start, around = vertex_faces(faces, n, np.zeros(m, np.bool_))
    width = int(np.max(start[1:] - start[:-1])) if n else 0
    live = np.empty(width, np.int64)
    root = np.empty(width, np.int64)
    size = np.empty(width, np.int64)
    stamp = np.full(n, -1, np.int64)
    corners = np.empty(3 * (int(np.max(ptr[1:] - ptr[:-1])) if len(ptr) > 1 else 0), np.int64)
    was = np.empty(corners.shape[0], np.bool_)
    fresh = np.empty(corners.shape[0] // 3, np.bool_)
    total = 0
    changed = True
    while changed:
        changed = False
        for p in range(len(ptr) - 1):
            lo, hi = ptr[p], ptr[p + 1]
            c = 0
            for e in range(lo, hi):
                f = members[e]
                fresh[e - lo] = not kept[f]
                for a in range(3):
                    v = faces[f, a]
                    if stamp[v] != p:
                        stamp[v] = p
                        corners[c] = v
                        c += 1
            if not fresh[: hi - lo].any():
                continue
            before = 0
            for i in range(c):
                was[i] = _several_fans(faces, corners[i], start, around, kept, live, root, size)
                before += was[i]
            for e in range(lo, hi):
                kept[members[e]] = True
            after, new_pinch = 0, False
            for i in range(c):
                now = _several_fans(faces, corners[i], start, around, kept, live, root, size)
                after += now
                new_pinch = new_pinch or (now and not was[i])
            if after < before and not new_pinch:
                changed = True
                for e in range(lo, hi):
                    total += fresh[e - lo]
            else:
                for e in range(lo, hi):
                    if fresh[e - lo]:
                        kept[members[e]] = False
        stamp[:] = -1  # a patch tried again in the next pass sees its corners afresh
    return total
