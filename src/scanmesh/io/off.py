"""Geomview OFF (ASCII): ``[ST][C][N]OFF`` header, counts, vertex rows, polygon rows.

A vertex row is ``x y z [nx ny nz] [r g b [a]] [s t]`` as the header prefixes say
(``N`` normals, ``C`` colours in 0..1 or 0..255, ``ST`` texture coordinates, skipped).
A face row is ``k i1 .. ik [colour]`` with 0-based indices; polygons are
fan-triangulated ``(0, i, i+1)`` and face colours are skipped. ``#`` starts a comment.
Binary OFF and the ``4OFF`` / ``nOFF`` dimensions are not supported.
"""

from __future__ import annotations

import re

import numpy as np
from numba import njit

from ..errors import FormatError, InvalidDataError, UnsupportedFormatError
from .atomic import atomic_output
from .text import BAD, colors_to_uint8, is_space, line_text, load_bytes, parse_int, skip_blank, skip_line, table, write_rows
from .validate import check_fits, finish

E_TOKEN, E_FEW, E_MISSING, E_RANGE, E_SHORT = range(1, 6)
_KEYWORD = re.compile(rb"(ST)?(C)?(N)?(4)?(n)?OFF")


@njit(cache=True)
def _faces(buf, pos, line, nf, nv, fill, F):
    """Parse ``nf`` face rows from ``buf[pos:]``; count triangles (``fill`` False) or store them in ``F``.

    Returns ``(triangles, polygons_split, pos, line, err, err_line, err_pos, err_value)``.
    """
    n = len(buf)
    nt = 0
    npoly = 0
    done = 0
    while done < nf:
        i = skip_blank(buf, pos, n)
        if i >= n:
            return nt, npoly, pos, line, E_SHORT, line, pos, done
        if buf[i] == 10 or buf[i] == 35:
            pos = skip_line(buf, i, n)
            line += 1
            continue
        k, j, status = parse_int(buf, i, n)
        if status == BAD or not (j >= n or is_space(buf[j]) or buf[j] == 10):
            return nt, npoly, pos, line, E_TOKEN, line, i, 0
        if k < 3:
            return nt, npoly, pos, line, E_FEW, line, i, k
        v0 = vprev = 0
        for c in range(k):
            p = skip_blank(buf, j, n)
            if p >= n or buf[p] == 10 or buf[p] == 35:
                return nt, npoly, pos, line, E_MISSING, line, p, c
            v, j, status = parse_int(buf, p, n)
            if status == BAD or not (j >= n or is_space(buf[j]) or buf[j] == 10 or buf[j] == 35):
                return nt, npoly, pos, line, E_TOKEN, line, p, 0
            if v < 0 or v >= nv:
                return nt, npoly, pos, line, E_RANGE, line, p, v
            if c == 0:
                v0 = v
            elif c >= 2:
                if fill:
                    F[nt, 0], F[nt, 1], F[nt, 2] = v0, vprev, v
                nt += 1
            vprev = v
        if k > 3:
            npoly += 1
        done += 1
        pos = skip_line(buf, j, n)
        line += 1
    return nt, npoly, pos, line, 0, 0, 0, 0


def _significant_lines(data: bytes, pos: int, line: int):
    """Yield ``(tokens, start, next_pos, line)`` for lines with content, comments stripped."""
    while pos < len(data):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        tokens = data[pos:end].split(b"#", 1)[0].split()
        if tokens:
            yield tokens, pos, end + 1, line
        pos, line = end + 1, line + 1


def _header(path, buf: np.ndarray):
    """``(flags, nv, nf, body_pos, line)`` from the header; ``flags`` a set of "C", "N", "ST"."""
    data = bytes(buf[: min(len(buf), 65536)])
    lines = _significant_lines(data, 0, 1)
    first = next(lines, None)
    if first is None:
        raise FormatError("empty file: no OFF header", path=path)
    tokens, _, pos, line = first
    flags: set[str] = set()
    match = _KEYWORD.fullmatch(tokens[0])
    if match:
        st, c, nrm, four, ndim = match.groups()
        if four or ndim:
            raise UnsupportedFormatError(f"{tokens[0].decode()} (other than 3-D) is not supported", path=path, line=line)
        flags = {name for name, on in (("ST", st), ("C", c), ("N", nrm)) if on}
        tokens = tokens[1:]
        if tokens and tokens[0].upper() == b"BINARY":
            raise UnsupportedFormatError("binary OFF is not supported", path=path, line=line, hint="convert it to ASCII OFF or PLY")
        if not tokens:
            nxt = next(lines, None)
            if nxt is None:
                raise FormatError("no vertex/face counts after the OFF keyword", path=path)
            tokens, _, pos, line = nxt
    elif tokens[0].endswith(b"OFF"):
        raise UnsupportedFormatError(f"OFF variant {tokens[0].decode('latin-1')!r} is not supported", path=path, line=line)
    if len(tokens) not in (2, 3) or not all(t.isdigit() for t in tokens):
        shown = b" ".join(tokens).decode("latin-1")[:60]
        raise FormatError(f"expected the counts 'vertices faces [edges]', got {shown!r}", path=path, line=line)
    return flags, int(tokens[0]), int(tokens[1]), pos, line + 1


def read(path, *, drop_invalid: bool = False):
    """Read an ASCII OFF file: a :class:`~scanmesh.geometry.Mesh` (or a PointCloud with 0 faces).

    ``metadata``: ``format`` "off", ``encoding`` "ascii", ``header`` (e.g. "COFF"),
    ``polygons_split`` when polygons were fan-triangulated.
    """
    buf = load_bytes(path)
    flags, nv, nf, pos, line = _header(path, buf)
    # "0 0 0\n" and "3 0 1 2\n" are the shortest rows (the last may lack its newline)
    check_fits(path, count=nv, item_bytes=6, available=len(buf) - pos + 1, what="vertices")
    check_fits(path, count=nf, item_bytes=8, available=len(buf) - pos - 6 * nv + 1, what="faces")
    values, pos, line = table(path, buf, pos, line, max_rows=nv, what="vertex")
    base = 3 + 3 * ("N" in flags) + 2 * ("ST" in flags)
    ncols = values.shape[1] if nv else base
    ncolor = ncols - base
    if ("C" in flags and ncolor not in (3, 4)) or ("C" not in flags and ncolor != 0):
        header = "".join(f for f in ("ST", "C", "N") if f in flags) + "OFF"
        expect = f"{base} or {base + 3}/{base + 4} with colours" if "C" in flags else str(base)
        raise FormatError(
            f"vertex rows have {ncols} numbers but a {header} header means {expect}",
            path=path,
            hint="COFF adds colours, NOFF normals: check the header keyword",
        )
    empty = np.empty((0, 3), np.int64)
    nt, _, _, _, err, err_line, err_pos, value = _faces(buf, pos, line, nf, nv, False, empty)
    if err:
        messages = {
            E_TOKEN: f"expected an integer, got {line_text(buf, err_pos)!r}",
            E_FEW: f"face has {value} corner(s); a face needs at least 3",
            E_MISSING: f"face row ends after {value} of its indices",
            E_RANGE: f"vertex index {value} outside 0..{nv - 1}",
            E_SHORT: f"header says {nf:,} faces but the file ends after {value:,}",
        }
        cls = InvalidDataError if err == E_RANGE else FormatError
        raise cls(messages[err], path=path, line=None if err == E_SHORT else err_line)
    faces = np.empty((nt, 3), np.int64)
    _, npoly, pos, line, _, _, _, _ = _faces(buf, pos, line, nf, nv, True, faces)
    rest = bytes(buf[pos:])
    extra = next(_significant_lines(rest, 0, line), None)
    if extra is not None:
        raise FormatError(f"data after the {nf:,} faces the header announces", path=path, line=extra[3],
                          hint="the header's face count is wrong")
    i = 3
    normals = colors = None
    if "N" in flags:
        normals, i = values[:, 3:6], 6
    if ncolor:
        colors = colors_to_uint8(values[:, i : i + ncolor])
    metadata = {"format": "off", "encoding": "ascii", "header": "".join(f for f in ("ST", "C", "N") if f in flags) + "OFF"}
    if npoly:
        metadata["polygons_split"] = npoly
    return finish(path, values[:, :3], faces=faces if nt else None, normals=normals, colors=colors,
                  metadata=metadata, drop_invalid=drop_invalid)


def write(path, obj, *, ascii: bool = False) -> None:
    """Write OFF (``NOFF`` with normals, ``COFF`` with 0..255 colours, ``CNOFF`` with both).

    A PointCloud is written with 0 faces. Floats use the shortest exact text.
    """
    points = np.asarray(obj.points, dtype=np.float64)
    faces = getattr(obj, "faces", None)
    faces = np.empty((0, 3), np.int64) if faces is None else np.asarray(faces, dtype=np.int64)
    parts, fmt, keyword = [points], "%r %r %r", "OFF"
    if obj.normals is not None:
        parts.append(np.asarray(obj.normals, dtype=np.float64))
        fmt += " %r %r %r"
        keyword = "N" + keyword
    if obj.colors is not None:
        parts.append(obj.colors.astype(np.float64))
        fmt += " %d" * obj.colors.shape[1]
        keyword = "C" + keyword
    with atomic_output(path) as handle:
        handle.write(f"{keyword}\n{len(points)} {len(faces)} 0\n".encode("ascii"))
        write_rows(handle, fmt + "\n", np.hstack(parts))
        write_rows(handle, "3 %d %d %d\n", faces)
