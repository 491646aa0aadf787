"""Wavefront OBJ: vertices (``v``, optionally with colour), normals (``vn``) and faces (``f``).

Read: ``v x y z [w]`` (``w`` ignored) or ``v x y z r g b`` (colours in 0..1 or 0..255);
``vn``; ``f`` corners as ``a``, ``a/b``, ``a/b/c`` or ``a//c`` with 1-based or negative
(relative) indices; polygons are fan-triangulated ``(0, i, i+1)``. Texture coordinates,
groups, smoothing, materials, lines, points and the free-form statements are skipped;
any other statement is an error. Per-vertex normals are kept when every face corner
maps a vertex to one normal consistently, or when there are as many ``vn`` as ``v``
and the faces do not say otherwise.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import FormatError, InvalidDataError
from .atomic import atomic_output
from .text import (
    BAD,
    SLOW,
    colors_to_uint8,
    exact_floats,
    is_space,
    line_text,
    load_bytes,
    parse_float,
    parse_int,
    record_slow,
    skip_blank,
    skip_line,
    write_rows,
)
from .validate import finish

E_TOKEN, E_STATEMENT, E_VCOUNT, E_VNCOUNT, E_FEW, E_ZERO, E_RANGE, E_NRANGE = range(1, 9)

# statements of the OBJ specification that carry nothing scanmesh reads
_SKIPPED = np.frombuffer(
    b" vt vp l p g o s mg usemtl mtllib usemap maplib lod bevel c_interp d_interp shadow_obj trace_obj"
    b" ctech stech cstype deg bmat step curv curv2 surf parm trim hole scrv sp end con call csh ",
    dtype=np.uint8,
)


@njit(cache=True)
def _skippable(buf, j, k):
    """True when ``buf[j:k]`` is one of the words in ``_SKIPPED``."""
    m = len(_SKIPPED)
    width = k - j
    for s in range(m - width - 1):
        if _SKIPPED[s] != 32 or _SKIPPED[s + width + 1] != 32:
            continue
        same = True
        for t in range(width):
            if _SKIPPED[s + 1 + t] != buf[j + t]:
                same = False
                break
        if same:
            return True
    return False


@njit(cache=True)
def _token_end(buf, q, n):
    return q >= n or is_space(buf[q]) or buf[q] == 10 or buf[q] == 35


@njit(cache=True)
def _scan(buf, fill, nv_total, nvn_total, V, C, N, F, FN, slow):
    """One pass over an OBJ file: counts only (``fill`` False) or stores (``fill`` True).

    ``V (nv, 3)``, ``C (nv, 3)`` (or ``(0, 3)``: no colours), ``N (nvn, 3)`` float64;
    ``F (nt, 3)`` vertex and ``FN (nt, 3)`` normal indices (``-1`` = none), int64, sized
    by the counting pass, which also counts the slow tokens so ``slow`` can be sized
    for the filling pass (see :func:`~scanmesh.io.text.record_slow`). Returns ``(nv, nvn,
    nt, ncolored, npoly, nslow, err, err_line, err_pos, err_value)``; slow-token slots
    are ``flat_index * 4 + target`` (0 = V, 1 = C, 2 = N).
    """
    n = len(buf)
    i = 0
    line = 1
    nv = nvn = nt = ncolored = npoly = 0
    nslow = 0
    vals = np.empty(7, np.float64)
    starts = np.empty(7, np.int64)
    ends = np.empty(7, np.int64)
    stat = np.empty(7, np.int64)
    while i < n:
        j = skip_blank(buf, i, n)
        if j >= n:
            break
        c = buf[j]
        if c == 10 or c == 35:
            i = skip_line(buf, j, n)
            line += 1
            continue
        k = j
        while k < n and not is_space(buf[k]) and buf[k] != 10 and buf[k] != 35:
            k += 1
        width = k - j
        if c == 118 and (width == 1 or (width == 2 and buf[j + 1] == 110)):
            is_normal = width == 2
            count = 0
            p = skip_blank(buf, k, n)
            while p < n and buf[p] != 10 and buf[p] != 35:
                if count == 7:
                    return nv, nvn, nt, ncolored, npoly, nslow, (E_VNCOUNT if is_normal else E_VCOUNT), line, j, count + 1
                v, q, status = parse_float(buf, p, n)
                if status == BAD or not _token_end(buf, q, n):
                    return nv, nvn, nt, ncolored, npoly, nslow, E_TOKEN, line, p, 0
                vals[count] = v
                starts[count] = p
                ends[count] = q
                stat[count] = status
                count += 1
                p = skip_blank(buf, q, n)
            if is_normal:
                if count != 3:
                    return nv, nvn, nt, ncolored, npoly, nslow, E_VNCOUNT, line, j, count
                for t in range(3):
                    if fill:
                        N[nvn, t] = vals[t]
                    if stat[t] == SLOW:
                        nslow = record_slow(slow, nslow, starts[t], ends[t], (nvn * 3 + t) * 4 + 2)
                nvn += 1
            else:
                if count != 3 and count != 4 and count != 6:
                    return nv, nvn, nt, ncolored, npoly, nslow, E_VCOUNT, line, j, count
                for t in range(3):
                    if fill:
                        V[nv, t] = vals[t]
                    if stat[t] == SLOW:
                        nslow = record_slow(slow, nslow, starts[t], ends[t], (nv * 3 + t) * 4)
                if count == 6 and (len(C) or not fill):
                    for t in range(3):
                        if fill:
                            C[nv, t] = vals[3 + t]
                        if stat[3 + t] == SLOW:
                            nslow = record_slow(slow, nslow, starts[3 + t], ends[3 + t], (nv * 3 + t) * 4 + 1)
                if count == 6:
                    ncolored += 1
                nv += 1
            i = skip_line(buf, p, n)
            line += 1
            continue
        if c == 102 and (width == 1 or (width == 2 and buf[j + 1] == 111)):
            corners = 0
            v0 = n0 = vprev = nprev = 0
            p = skip_blank(buf, k, n)
            while p < n and buf[p] != 10 and buf[p] != 35:
                vi, q, status = parse_int(buf, p, n)
                if status == BAD:
                    return nv, nvn, nt, ncolored, npoly, nslow, E_TOKEN, line, p, 0
                ni = 0
                has_n = False
                if q < n and buf[q] == 47:
                    q += 1
                    if q < n and buf[q] != 47 and not _token_end(buf, q, n):
                        _, q, status = parse_int(buf, q, n)
                        if status == BAD:
                            return nv, nvn, nt, ncolored, npoly, nslow, E_TOKEN, line, p, 0
                    if q < n and buf[q] == 47:
                        ni, q, status = parse_int(buf, q + 1, n)
                        has_n = True
                        if status == BAD:
                            return nv, nvn, nt, ncolored, npoly, nslow, E_TOKEN, line, p, 0
                if not _token_end(buf, q, n):
                    return nv, nvn, nt, ncolored, npoly, nslow, E_TOKEN, line, p, 0
                if vi == 0 or (has_n and ni == 0):
                    return nv, nvn, nt, ncolored, npoly, nslow, E_ZERO, line, p, 0
                vv = vi - 1 if vi > 0 else nv + vi
                if vv < 0 or (fill and vv >= nv_total):
                    return nv, nvn, nt, ncolored, npoly, nslow, E_RANGE, line, p, vi
                nn = -1
                if has_n:
                    nn = ni - 1 if ni > 0 else nvn + ni
                    if nn < 0 or (fill and nn >= nvn_total):
                        return nv, nvn, nt, ncolored, npoly, nslow, E_NRANGE, line, p, ni
                corners += 1
                if corners == 1:
                    v0, n0 = vv, nn
                elif corners >= 3:
                    if fill:
                        F[nt, 0], F[nt, 1], F[nt, 2] = v0, vprev, vv
                        FN[nt, 0], FN[nt, 1], FN[nt, 2] = n0, nprev, nn
                    nt += 1
                vprev, nprev = vv, nn
                p = skip_blank(buf, q, n)
            if corners < 3:
                return nv, nvn, nt, ncolored, npoly, nslow, E_FEW, line, j, corners
            if corners > 3:
                npoly += 1
            i = skip_line(buf, p, n)
            line += 1
            continue
        if not _skippable(buf, j, k):
            return nv, nvn, nt, ncolored, npoly, nslow, E_STATEMENT, line, j, 0
        i = skip_line(buf, k, n)
        line += 1
    return nv, nvn, nt, ncolored, npoly, nslow, 0, 0, 0, 0


def _raise(path, buf, err, line, pos, value):
    token = line_text(buf, pos)
    messages = {
        E_TOKEN: f"bad token {token!r}",
        E_STATEMENT: f"unknown statement {token!r}",
        E_VCOUNT: f"'v' has {value} numbers; expected 3 (x y z), 4 (x y z w) or 6 (x y z r g b)",
        E_VNCOUNT: f"'vn' has {value} numbers; expected 3",
        E_FEW: f"face has {value} corner(s); a face needs at least 3",
        E_ZERO: f"index 0 in {token!r}; OBJ indices start at 1 (or count back from -1)",
        E_RANGE: f"vertex index {value} in {token!r} refers to no vertex",
        E_NRANGE: f"normal index {value} in {token!r} refers to no 'vn'",
    }
    cls = InvalidDataError if err in (E_RANGE, E_NRANGE) else FormatError
    raise cls(messages[err], path=path, line=line)


def _vertex_normals(nv: int, normals: np.ndarray, faces: np.ndarray, face_normals: np.ndarray):
    """Per-vertex normals ``(nv, 3)`` from the corner mapping, or ``None`` when there is none.

    Corners that name a normal must name the same one for the same vertex; vertices
    no corner maps take ``vn`` of the same index when the counts agree.
    """
    if not len(normals):
        return None
    corner_v, corner_n = faces.ravel(), face_normals.ravel()
    has = corner_n >= 0
    mapping = np.full(nv, -1, dtype=np.int64)
    mapping[corner_v[has]] = corner_n[has]
    if not np.array_equal(mapping[corner_v[has]], corner_n[has]):
        return None  # per-corner normals: a vertex has several
    unmapped = mapping < 0
    if unmapped.any():
        if len(normals) != nv:
            return None
        mapping[unmapped] = np.flatnonzero(unmapped)
    return normals[mapping]


def read(path, *, drop_invalid: bool = False):
    """Read an OBJ file: a :class:`~scanmesh.geometry.Mesh`, or a PointCloud when it has no faces.

    ``metadata``: ``format`` "obj", ``encoding`` "ascii", ``polygons_split`` (faces with
    more than three corners, fan-triangulated) and ``normals`` ("per-vertex",
    "per-corner (not kept)" or absent).
    """
    buf = load_bytes(path)
    empty2 = np.empty((0, 3), np.float64)
    emptyi = np.empty((0, 3), np.int64)
    noslow = np.empty((0, 3), np.int64)
    nv, nvn, nt, ncolored, _, nslow, err, line, pos, value = _scan(buf, False, 0, 0, empty2, empty2, empty2, emptyi, emptyi, noslow)
    if err:
        _raise(path, buf, err, line, pos, value)
    V = np.empty((nv, 3))
    C = np.empty((nv if ncolored == nv else 0, 3))
    N = np.empty((nvn, 3))
    F = np.empty((nt, 3), np.int64)
    FN = np.empty((nt, 3), np.int64)
    slow = np.empty((nslow, 3), np.int64)  # the counting pass counted colour tokens even if colours are dropped
    _, _, _, _, npoly, nslow, err, line, pos, value = _scan(buf, True, nv, nvn, V, C, N, F, FN, slow)
    if err:
        _raise(path, buf, err, line, pos, value)
    slow = slow[:nslow]
    for target, array in enumerate((V, C, N)):
        pick = slow[(slow[:, 2] & 3) == target]
        if len(pick):
            array.reshape(-1)[pick[:, 2] >> 2] = exact_floats(buf, pick)
    metadata = {"format": "obj", "encoding": "ascii"}
    if npoly:
        metadata["polygons_split"] = npoly
    normals = _vertex_normals(nv, N, F, FN)
    if nvn:
        metadata["normals"] = "per-vertex" if normals is not None else "per-corner (not kept)"
    colors = colors_to_uint8(C) if len(C) else None
    return finish(path, V, faces=F if nt else None, normals=normals, colors=colors, metadata=metadata, drop_invalid=drop_invalid)


def write(path, obj, *, ascii: bool = False) -> None:
    """Write ``v`` (with ``r g b`` in 0..1 when coloured), ``vn`` when there are normals, ``f`` (1-based).

    Faces are ``f a//a b//b c//c`` when there are normals, else ``f a b c``. Floats are
    written with the shortest text that reads back as the same float64.
    """
    points = np.asarray(obj.points, dtype=np.float64)
    faces = getattr(obj, "faces", None)
    with atomic_output(path) as handle:
        handle.write(b"# written by scanmesh\n")
        if obj.colors is not None:
            write_rows(handle, "v %r %r %r %r %r %r\n", np.hstack([points, obj.colors[:, :3] / 255.0]))
        else:
            write_rows(handle, "v %r %r %r\n", points)
        if obj.normals is not None:
            write_rows(handle, "vn %r %r %r\n", np.asarray(obj.normals, dtype=np.float64))
        if faces is not None and len(faces):
            one = np.asarray(faces, dtype=np.int64) + 1
            if obj.normals is not None:
                write_rows(handle, "f %d//%d %d//%d %d//%d\n", np.repeat(one, 2, axis=1))
            else:
                write_rows(handle, "f %d %d %d\n", one)
