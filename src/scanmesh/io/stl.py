"""STL triangle soups, binary and ASCII, merged into an indexed mesh.

STL stores each triangle with its own three corners. Reading merges corners with
identical coordinates (exact comparison of the stored values; ``-0.0`` equals ``0.0``)
into one vertex, numbered in order of first use, and returns the map
``metadata["inverse"]`` ``(3m,) int64``: corner ``k`` of the file (triangle ``k // 3``)
is vertex ``inverse[k]``, so ``vertices[inverse].reshape(m, 3, 3)`` gives back the
file's triangles. Facet normals and binary attribute bytes are not kept.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import FormatError, InvalidDataError, UnsupportedFormatError
from ..geometry import Mesh
from .atomic import atomic_output
from .text import BAD, SLOW, SLOW_ROOM, fill_slow, is_space, line_text, load_bytes, parse_float, record_slow, write_rows
from .validate import finish

_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])

E_EXPECTED, E_TOKEN, E_LOOP, E_EOF = range(1, 5)
# keyword ids, in the order of _WORDS
K_SOLID, K_FACET, K_NORMAL, K_OUTER, K_LOOP, K_VERTEX, K_ENDLOOP, K_ENDFACET, K_ENDSOLID = range(9)
_WORDS = ("solid", "facet", "normal", "outer", "loop", "vertex", "endloop", "endfacet", "endsolid")
_WORD_BYTES = np.frombuffer(b"".join(w.encode().ljust(8, b" ") for w in _WORDS), dtype=np.uint8).reshape(-1, 8)
_WORD_LENGTHS = np.array([len(w) for w in _WORDS], dtype=np.int64)


@njit(cache=True)
def _next_word(buf, i, line):
    """``(start, end, line)`` of the next whitespace-delimited word at or after ``i``."""
    n = len(buf)
    while i < n and (is_space(buf[i]) or buf[i] == 10):
        if buf[i] == 10:
            line += 1
        i += 1
    j = i
    while j < n and not (is_space(buf[j]) or buf[j] == 10):
        j += 1
    return i, j, line


@njit(cache=True)
def _keyword(buf, i, j):
    """The id of the keyword ``buf[i:j]`` (any case), or -1."""
    for w in range(len(_WORD_LENGTHS)):
        if _WORD_LENGTHS[w] != j - i:
            continue
        same = True
        for t in range(j - i):
            if (buf[i + t] | 32) != _WORD_BYTES[w, t]:
                same = False
                break
        if same:
            return w
    return -1


@njit(cache=True)
def _rest_of_line(buf, i):
    n = len(buf)
    while i < n and buf[i] != 10:
        i += 1
    return i


@njit(cache=True)
def _ascii(buf, slow):
    """Parse ASCII STL: ``(corners (3m * 3,) float64 buffer, 3m, nslow, err, line, pos, value)``.

    Slow tokens go to ``slow`` (see :func:`~scanmesh.io.text.record_slow`).
    ``E_EXPECTED``: keyword ``value`` expected at ``pos``; ``E_TOKEN``: bad number;
    ``E_LOOP``: a loop with ``value`` vertices; ``E_EOF``: the file ends inside a solid.
    """
    n = len(buf)
    out = np.empty(3 * 3 * 64, np.float64)
    count = 0  # corners stored
    nslow = 0
    i, j, line = _next_word(buf, 0, 1)
    if _keyword(buf, i, j) != K_SOLID:
        return out, 0, nslow, E_EXPECTED, line, i, K_SOLID
    i = _rest_of_line(buf, j)
    while True:
        i, j, line = _next_word(buf, i, line)
        if i >= n:
            return out, count, nslow, E_EOF, line, i, K_ENDSOLID
        word = _keyword(buf, i, j)
        if word == K_ENDSOLID:
            i, j, line = _next_word(buf, _rest_of_line(buf, j), line)
            if i >= n:
                break
            if _keyword(buf, i, j) != K_SOLID:
                return out, count, nslow, E_EXPECTED, line, i, K_SOLID
            i = _rest_of_line(buf, j)
            continue
        if word != K_FACET:
            return out, count, nslow, E_EXPECTED, line, i, K_FACET
        for expect in (K_NORMAL, -1, -1, -1, K_OUTER, K_LOOP):
            i, j, line = _next_word(buf, j, line)
            if expect >= 0 and _keyword(buf, i, j) != expect:
                return out, count, nslow, E_EXPECTED, line, i, expect
        vertices = 0
        while True:
            i, j, line = _next_word(buf, j, line)
            word = _keyword(buf, i, j)
            if word == K_ENDLOOP:
                break
            if word != K_VERTEX:
                return out, count, nslow, E_EXPECTED, line, i, K_VERTEX
            if vertices == 3:
                return out, count, nslow, E_LOOP, line, i, 4
            if 3 * count + 3 > len(out):
                bigger = np.empty(2 * len(out), np.float64)
                bigger[: 3 * count] = out[: 3 * count]
                out = bigger
            for axis in range(3):
                i, j, line = _next_word(buf, j, line)
                v, end, status = parse_float(buf, i, j)
                if status == BAD or end != j:
                    return out, count, nslow, E_TOKEN, line, i, 0
                out[3 * count + axis] = v
                if status == SLOW:
                    nslow = record_slow(slow, nslow, i, j, 3 * count + axis)
            count += 1
            vertices += 1
        if vertices != 3:
            return out, count, nslow, E_LOOP, line, i, vertices
        i, j, line = _next_word(buf, j, line)
        if _keyword(buf, i, j) != K_ENDFACET:
            return out, count, nslow, E_EXPECTED, line, i, K_ENDFACET
        i = j
    return out, count, nslow, 0, 0, 0, 0


@njit(cache=True)
def _merge_bits(bits):
    """First-appearance ids of equal rows of ``bits (k, 3) uint64``: ``(first (n,), inverse (k,))``.

    Open addressing on a table of twice the rows, so the probe sequences stay short.
    """
    k = len(bits)
    size = 16
    while size < 2 * k:
        size *= 2
    mask = size - 1
    table = np.full(size, -1, np.int64)
    first = np.empty(k, np.int64)
    inverse = np.empty(k, np.int64)
    n = 0
    for i in range(k):
        h = bits[i, 0] * np.uint64(0x9E3779B97F4A7C15)
        h = (h ^ (h >> np.uint64(29)) ^ bits[i, 1]) * np.uint64(0xBF58476D1CE4E5B9)
        h = (h ^ (h >> np.uint64(31)) ^ bits[i, 2]) * np.uint64(0x94D049BB133111EB)
        slot = np.int64((h ^ (h >> np.uint64(32))) & np.uint64(mask))
        while True:
            v = table[slot]
            if v < 0:
                table[slot] = n
                first[n] = i
                inverse[i] = n
                n += 1
                break
            f = first[v]
            if bits[f, 0] == bits[i, 0] and bits[f, 1] == bits[i, 1] and bits[f, 2] == bits[i, 2]:
                inverse[i] = v
                break
            slot = (slot + 1) & mask
    return first[:n], inverse


def merge_corners(corners: np.ndarray):
    """Merge identical rows of ``corners (k, 3) float64``: ``(vertices (n, 3), inverse (k,) int64)``.

    Exact comparison of the values (``-0.0`` equals ``0.0``); vertices are numbered in
    order of first appearance, so ``vertices[inverse] == corners``.
    """
    c = np.ascontiguousarray(corners, dtype=np.float64) + 0.0  # turns -0.0 into 0.0
    first, inverse = _merge_bits(c.view(np.uint64))
    return c[first], inverse


def _ascii_error(path, buf, err, line, pos, value):
    if err == E_EXPECTED:
        got = line_text(buf, pos) if pos < len(buf) else "end of file"
        return FormatError(f"expected '{_WORDS[value]}', got {got!r}", path=path, line=line)
    if err == E_TOKEN:
        return FormatError(f"expected a number, got {line_text(buf, pos)!r}", path=path, line=line)
    if err == E_LOOP:
        return FormatError(f"facet loop has {value} vertices; STL facets are triangles", path=path, line=line)
    return FormatError("the file ends inside a solid (no 'endsolid')", path=path, line=line, hint="the file is truncated")


def _is_binary(buf: np.ndarray) -> bool:
    if len(buf) >= 84:
        count = int(buf[80:84].view("<u4")[0])
        if 84 + 50 * count == len(buf):
            return True
    head = bytes(buf[:512])
    return b"\0" in head or not head.lstrip().lower().startswith(b"solid")


def read(path, *, drop_invalid: bool = False):
    """Read binary or ASCII STL: a :class:`~scanmesh.geometry.Mesh` with merged vertices.

    Binary is recognised by its size (``84 + 50 * count`` bytes) or by not starting
    with ``solid``. ``metadata``: ``format`` "stl", ``encoding``, ``inverse`` (see the module doc).
    """
    buf = load_bytes(path)
    if _is_binary(buf):
        if len(buf) < 84:
            raise FormatError(f"{len(buf)} bytes: too short for binary STL (84-byte header) and not ASCII STL", path=path)
        count = int(buf[80:84].view("<u4")[0])
        if 84 + 50 * count != len(buf):
            raise FormatError(
                f"binary STL header says {count:,} triangles ({84 + 50 * count:,} bytes) but the file has {len(buf):,} bytes",
                path=path,
                hint="the file is truncated or not an STL file",
            )
        records = np.frombuffer(buf, dtype=_RECORD, count=count, offset=84)
        with np.errstate(invalid="ignore"):  # signalling NaNs become quiet ones; finish() reports them
            corners = records["corners"].reshape(-1, 3).astype(np.float64)
        encoding = "binary"
    else:
        slow = np.empty((SLOW_ROOM, 3), np.int64)
        flat, count3, nslow, err, line, pos, value = _ascii(buf, slow)
        if not err and nslow > len(slow):
            slow = np.empty((nslow, 3), np.int64)
            flat, count3, nslow, err, line, pos, value = _ascii(buf, slow)
        if err:
            raise _ascii_error(path, buf, err, line, pos, value)
        flat = flat[: 3 * count3]
        fill_slow(buf, flat, slow[:nslow])
        corners = flat.reshape(-1, 3)
        encoding = "ascii"
    vertices, inverse = merge_corners(corners)
    faces = inverse.reshape(-1, 3)
    metadata = {"format": "stl", "encoding": encoding, "inverse": inverse}
    return finish(path, vertices, faces=faces, metadata=metadata, drop_invalid=drop_invalid)


def facet_normals(triangles: np.ndarray) -> np.ndarray:
    """Unit normals ``(m, 3)`` of ``triangles (m, 3, 3)`` by the right-hand rule; zero for degenerate ones."""
    cross = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(cross, axis=1, keepdims=True)
    return np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)


def write(path, obj, *, ascii: bool = False) -> None:
    """Write a Mesh as binary STL (float32 coordinates), or ASCII STL (exact float64 text) when ``ascii``.

    Raises :class:`UnsupportedFormatError` for a point cloud (STL holds triangles only)
    and :class:`InvalidDataError` when binary output cannot represent a coordinate.
    """
    if not isinstance(obj, Mesh) or not len(obj.faces):
        raise UnsupportedFormatError("STL stores triangles only and this has no faces", path=str(path),
                                     hint="write a point format (.ply .xyz .pcd) instead")
    triangles = obj.vertices[obj.faces]
    normals = facet_normals(triangles)
    if ascii:
        block = "facet normal %r %r %r\n outer loop\n" + "  vertex %r %r %r\n" * 3 + " endloop\nendfacet\n"
        with atomic_output(path) as handle:
            handle.write(b"solid scanmesh\n")
            write_rows(handle, block, np.hstack([normals, triangles.reshape(-1, 9)]))
            handle.write(b"endsolid scanmesh\n")
        return
    if not (np.isfinite(triangles).all() and np.abs(triangles).max() <= np.finfo(np.float32).max):
        raise InvalidDataError("coordinates are not finite or exceed float32 range; binary STL cannot hold them",
                               path=str(path), hint="write ASCII STL (ascii=True) or PLY")
    records = np.zeros(len(triangles), dtype=_RECORD)
    records["normal"] = normals
    records["corners"] = triangles
    header = b"binary STL written by scanmesh".ljust(80, b" ")
    with atomic_output(path) as handle:
        handle.write(header)
        handle.write(np.array([len(records)], dtype="<u4").tobytes())
        handle.write(records.tobytes())
