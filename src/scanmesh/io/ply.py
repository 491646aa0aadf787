"""PLY (Stanford polygon file format): reader and writer for ASCII and binary (both byte orders).

Reading maps the file to a :class:`~scanmesh.geometry.PointCloud` or, when it has faces
or triangle strips, a :class:`~scanmesh.geometry.Mesh`:

- element ``vertex``: ``x y z`` (any scalar type) -> points ``(n, 3) float64``; ``nx ny nz``
  -> normals; ``red green blue [alpha]`` (or ``diffuse_red`` ...) -> colors ``(n, 3|4) uint8``
  when they are ``uchar``/``uint8`` (colours of other types stay attributes under their
  names); every other scalar -> ``attributes[name]`` in its own dtype; list properties of
  the vertex -> ``metadata["vertex_lists"]`` (with ``keep_elements``).
- element ``face``, list ``vertex_indices`` (or ``vertex_index``), any integer types: polygons
  with n > 3 vertices become the fan ``(v0, vk, vk+1)``, k = 1..n-2; a face with fewer than
  three vertices is an error. When there are n-gons, ``metadata["polygons"]`` and
  ``metadata["triangulated_polygons"]`` count the input faces and those with n > 3. Other
  face properties, per input polygon, go to ``metadata["face_properties"]`` (with
  ``keep_elements``).
- element ``tristrips``, list ``vertex_indices``: each row is decoded as triangle strips
  (-1 starts a new strip; with an unsigned index type the all-ones value counts as -1):
  triangle k of a strip s is ``(s[k], s[k+1], s[k+2])`` for even k and ``(s[k+1], s[k], s[k+2])``
  for odd k. ``metadata["strip_triangles"]`` counts them all; triangles repeating an index
  are dropped and counted in ``metadata["degenerate_dropped"]``.
- element ``range_grid`` (Stanford raw range scans) with header lines ``obj_info num_cols W``
  and ``obj_info num_rows H``: one list per cell, empty or one vertex index ->
  ``PointCloud.grid (H, W) int32``, -1 for an empty cell. Cell order is Stanford's (as
  scanalyze reads it): row-major, the column index fastest, ``grid[r, c]`` is cell
  ``r * W + c`` of the file, and row 0 is the *bottom* row of the range image (scanalyze
  builds its mesh with row r + 1 above row r; on the bunny scans world y grows with r and
  x with c). So ``PointCloud.grid_faces()`` is counter-clockwise seen from the scanner.
  A cell listing several vertices keeps the first (counted in
  ``metadata["grid_cells_with_several_points"]``). Without ``num_rows``/``num_cols`` the
  element is treated as an unknown one. With faces too (a Mesh has no grid) the grid is
  in ``metadata["grid"]``.
- any other element is parsed past (all three encodings, list properties included) and,
  with ``keep_elements``, kept in ``metadata["extra_elements"][name]`` as ``{property:
  array}`` (a list property as a :class:`PlyList`).

``metadata``: ``format`` ("ply"), ``encoding`` ("ascii", "binary_little_endian",
"binary_big_endian"), ``comments`` (the header's ``comment`` and ``obj_info`` lines, verbatim,
in order), ``elements`` ({name: count}, in file order), plus the entries named above and
``trailing_bytes`` (see below).

Validation: every header problem is a :class:`~scanmesh.errors.FormatError` with the
line number; the element counts are checked against the bytes that follow the header
before anything is allocated (ASCII: at least two bytes per value); a truncated binary body
reports the byte offset, a bad ASCII token or value the line. ASCII tokens are decimal
numbers (``[+-]digits[.digits][e[+-]digits]``) or ``inf``/``infinity``/``nan``; they are
converted correctly rounded to float64, then to the declared type (so a ``float`` property
reads the same from ASCII as from binary); integer properties must hold integers in range.
After the last element an ASCII file may hold only whitespace; a binary file may hold
only ASCII whitespace or NUL bytes (padding some writers add), counted in
``metadata["trailing_bytes"]``; anything else is an error, as it means the counts lie.

Speed: the file is memory-mapped; binary elements of fixed-size rows, and elements whose
list lengths all equal the first row's (the faces of a triangle mesh), are one structured
``np.frombuffer`` view; other binary rows, the ASCII tokenizer, polygon fans and strips
are numba kernels (:mod:`scanmesh.io.ply_kernels`, imported only when needed).

Writing (:func:`write`): binary little-endian by default, ASCII or big-endian on request;
see its docstring for the types chosen.
"""

from __future__ import annotations

import itertools
import mmap
import os
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..errors import FormatError, InvalidDataError, ScanmeshError
from .atomic import atomic_output
from .validate import check_fits, finish

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_WRITE_NAMES = {
    "i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort",
    "i4": "int", "u4": "uint", "f4": "float", "f8": "double",
}  # fmt: skip
_ENCODINGS = ("ascii", "binary_little_endian", "binary_big_endian")
_TYPE_HINT = "PLY types are char uchar short ushort int uint float double (or int8 uint8 ... float32 float64)"
_PADDING = np.zeros(256, dtype=bool)
_PADDING[[0, 9, 10, 11, 12, 13, 32]] = True
_COLOR_PREFIXES = ("", "diffuse_")
_CONSUMED = ("vertex", "face", "tristrips", "range_grid")
_INDEX_LISTS = {"face": ("vertex_indices", "vertex_index"), "tristrips": ("vertex_indices",)}


class PlyList(NamedTuple):
    """A list property of ``count`` rows, CSR style: row ``i`` is ``values[offsets[i]:offsets[i + 1]]``.

    ``offsets (count + 1,) int64``; ``values (offsets[-1],)`` in the property's item dtype.
    """

    offsets: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class _Prop:
    name: str
    dtype: np.dtype  # the scalar's type, or a list item's (native byte order)
    type_name: str  # as the header spells it, for messages
    count_dtype: np.dtype | None = None  # a list's length type; None for a scalar

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None


@dataclass
class _Element:
    name: str
    count: int
    line: int
    props: list[_Prop] = field(default_factory=list)

    def prop(self, *names: str) -> _Prop | None:
        for p in self.props:
            if p.name in names:
                return p
        return None

    def lists(self) -> list[_Prop]:
        return [p for p in self.props if p.is_list]


@dataclass
class _Header:
    encoding: str
    elements: list[_Element]
    comments: list[str]
    obj_info: dict[str, str]
    body: int  # byte offset where the body starts
    lines: int  # header lines, end_header included

    def element(self, name: str) -> _Element | None:
        return next((e for e in self.elements if e.name == name), None)


class _Rows(NamedTuple):
    """A decoded list property: ``values (count, width)`` when every row has ``width`` items,
    else ``values`` flat with ``lengths (count,)``."""

    lengths: np.ndarray | None
    values: np.ndarray
    width: int | None

    def flat(self) -> tuple[np.ndarray, np.ndarray]:
        if self.width is None:
            return self.lengths, self.values
        return np.full(len(self.values), self.width, np.int64), self.values.reshape(-1)


def _kernels():
    from . import ply_kernels

    return ply_kernels


# --------------------------------------------------------------------------- header


def _parse_header(mm: mmap.mmap, path: str) -> _Header:
    """Parse the header in ``mm`` (the whole file), validating every line."""
    size = len(mm)
    if mm[:3] != b"ply" or mm[3:4] not in (b"\n", b"\r", b""):
        raise FormatError("not a PLY file: the first line is not 'ply'", path=path, line=1)
    encoding = None
    elements: list[_Element] = []
    comments: list[str] = []
    obj_info: dict[str, str] = {}
    pos, lineno = mm.find(b"\n") + 1, 1
    while True:
        if pos <= 0 or pos >= size:
            raise FormatError(
                "the header has no 'end_header' line", path=path, line=lineno, hint="the file is truncated or not PLY"
            )
        end = mm.find(b"\n", pos)
        end = size if end < 0 else end
        raw = mm[pos:end].rstrip(b"\r")
        pos, lineno = end + 1, lineno + 1
        words = raw.split()
        if not words:
            continue
        key = words[0]
        if key == b"end_header" and len(words) == 1:
            break
        if key in (b"comment", b"obj_info"):
            comments.append(raw.decode("utf-8", "replace"))
            if key == b"obj_info" and len(words) >= 3:
                obj_info[words[1].decode("latin-1")] = b" ".join(words[2:]).decode("latin-1")
        elif key == b"format":
            encoding = _format_line(words, encoding, path, lineno)
        elif key == b"element":
            elements.append(_element_line(words, elements, path, lineno))
        elif key == b"property":
            if not elements:
                raise FormatError("'property' line before any 'element' line", path=path, line=lineno)
            elements[-1].props.append(_property_line(words, elements[-1], path, lineno))
        else:
            text = raw[:40].decode("latin-1")
            raise FormatError(f"unknown header line {text!r}", path=path, line=lineno, hint="not a valid PLY header")
    if encoding is None:
        raise FormatError("the header has no 'format' line", path=path, line=lineno)
    return _Header(encoding, elements, comments, obj_info, min(pos, size), lineno)


def _format_line(words: list[bytes], previous, path: str, lineno: int) -> str:
    if previous is not None:
        raise FormatError("a second 'format' line", path=path, line=lineno)
    encoding = words[1].decode("latin-1") if len(words) == 3 else None
    if encoding not in _ENCODINGS:
        raise FormatError(
            f"bad format line {b' '.join(words).decode('latin-1')!r}",
            path=path,
            line=lineno,
            hint="expected 'format ascii|binary_little_endian|binary_big_endian 1.0'",
        )
    return encoding


def _element_line(words: list[bytes], elements: list[_Element], path: str, lineno: int) -> _Element:
    if len(words) != 3 or not words[2].isdigit():
        text = b" ".join(words).decode("latin-1")
        raise FormatError(f"bad element line {text!r}", path=path, line=lineno, hint="expected 'element NAME COUNT'")
    name = words[1].decode("latin-1")
    if any(e.name == name for e in elements):
        raise FormatError(f"element '{name}' is declared twice", path=path, line=lineno)
    return _Element(name, int(words[2]), lineno)


def _scalar_type(word: bytes, path: str, lineno: int) -> np.dtype:
    code = _TYPES.get(word.decode("latin-1"))
    if code is None:
        raise FormatError(f"unknown property type {word.decode('latin-1')!r}", path=path, line=lineno, hint=_TYPE_HINT)
    return np.dtype(code)


def _property_line(words: list[bytes], element: _Element, path: str, lineno: int) -> _Prop:
    text = b" ".join(words).decode("latin-1")
    if len(words) == 3:
        prop = _Prop(words[2].decode("latin-1"), _scalar_type(words[1], path, lineno), words[1].decode("latin-1"))
    elif len(words) == 5 and words[1] == b"list":
        count = _scalar_type(words[2], path, lineno)
        if count.kind not in "iu":
            raise FormatError(f"list length type must be an integer type in {text!r}", path=path, line=lineno)
        item = _scalar_type(words[3], path, lineno)
        prop = _Prop(words[4].decode("latin-1"), item, words[3].decode("latin-1"), count)
    else:
        raise FormatError(
            f"bad property line {text!r}",
            path=path,
            line=lineno,
            hint="expected 'property TYPE NAME' or 'property list COUNT_TYPE ITEM_TYPE NAME'",
        )
    if element.prop(prop.name) is not None:
        raise FormatError(
            f"property '{prop.name}' of element '{element.name}' is declared twice", path=path, line=lineno
        )
    return prop


def _check_header(hdr: _Header, size: int, path: str) -> tuple[dict[str, str], tuple[int, int] | None]:
    """Check what the reader needs before touching the body.

    Returns the index list property to use per element (``face``, ``tristrips``,
    ``range_grid`` when it makes a grid) and the grid shape ``(rows, cols)`` or None.
    Counts are checked against the bytes left (a lower bound per row: its scalars and list
    lengths in binary, two characters per value in ASCII), so no allocation can exceed the file.
    """
    vertex = hdr.element("vertex")
    if vertex is None:
        raise FormatError("the file has no 'vertex' element", path=path, hint="nothing to read")
    for axis in "xyz":
        p = vertex.prop(axis)
        if p is None or p.is_list:
            raise FormatError(f"the vertex element has no scalar property '{axis}'", path=path, line=vertex.line)
    lists = {}
    for name, names in _INDEX_LISTS.items():
        el = hdr.element(name)
        if el is None:
            continue
        p = el.prop(*names)
        if p is None or not p.is_list or p.dtype.kind not in "iu":
            raise FormatError(f"element '{name}' needs an integer list property '{names[0]}'", path=path, line=el.line)
        lists[name] = p.name
    ascii = hdr.encoding == "ascii"
    remaining = size - hdr.body + (1 if ascii else 0)
    for el in hdr.elements:
        if ascii:
            row = 2 * len(el.props)
        else:
            row = sum((p.count_dtype if p.is_list else p.dtype).itemsize for p in el.props)
        what = f"'{el.name}' rows"
        check_fits(path, count=el.count, item_bytes=row, available=remaining, what=what, offset=hdr.body)
        remaining -= el.count * row
    shape = _grid_shape(hdr, path, lists)
    return lists, shape


def _grid_shape(hdr: _Header, path: str, lists: dict[str, str]) -> tuple[int, int] | None:
    """The ``(num_rows, num_cols)`` of a Stanford range grid (and its list in ``lists``), or None."""
    el = hdr.element("range_grid")
    if el is None or "num_rows" not in hdr.obj_info or "num_cols" not in hdr.obj_info:
        return None
    rows, cols = hdr.obj_info["num_rows"], hdr.obj_info["num_cols"]
    if not (rows.isascii() and rows.isdigit() and cols.isascii() and cols.isdigit()) or int(rows) * int(cols) != el.count:
        raise FormatError(
            f"range_grid has {el.count:,} cells but obj_info says num_rows {rows}, num_cols {cols}",
            path=path,
            line=el.line,
        )
    p = el.prop("vertex_indices") or next((q for q in el.props if q.is_list), None)
    if p is None or p.dtype.kind not in "iu":
        raise FormatError("range_grid needs an integer list property 'vertex_indices'", path=path, line=el.line)
    lists["range_grid"] = p.name
    return int(rows), int(cols)


# --------------------------------------------------------------------------- binary body


def _row_dtype(el: _Element, widths: list[int], order: str) -> np.dtype:
    """Structured dtype of one row when the list properties have ``widths`` items (fields ``n{i}``, ``f{i}``)."""
    fields, w = [], iter(widths)
    for i, p in enumerate(el.props):
        if p.is_list:
            fields.append((f"n{i}", p.count_dtype.newbyteorder(order)))
            fields.append((f"f{i}", p.dtype.newbyteorder(order), (next(w),)))
        else:
            fields.append((f"f{i}", p.dtype.newbyteorder(order)))
    return np.dtype(fields)


def _first_row_widths(buf: np.ndarray, pos: int, el: _Element, order: str) -> list[int] | None:
    """The list lengths of the element's first row, or None if they cannot be read."""
    widths = []
    for p in el.props:
        if not p.is_list:
            pos += p.dtype.itemsize
            continue
        size = p.count_dtype.itemsize
        if pos + size > len(buf):
            return None
        width = int(np.frombuffer(buf, p.count_dtype.newbyteorder(order), 1, pos)[0])
        if width < 0:
            return None
        widths.append(width)
        pos += size + width * p.dtype.itemsize
    return widths


def _binary_element(buf: np.ndarray, pos: int, el: _Element, big: bool, path: str, keep: bool):
    """Decode (``keep``) or skip one binary element at byte ``pos``: ``(columns or None, end)``.

    Rows of fixed size, or whose list lengths all equal the first row's (a triangle mesh's
    faces), are one structured ``np.frombuffer`` view; other rows go through the kernel.
    """
    order = ">" if big else "<"
    if el.count == 0 or not el.props:
        return ({p.name: _empty(p) for p in el.props} if keep else None), pos
    widths = _first_row_widths(buf, pos, el, order)
    if widths is not None:
        scalars = sum(p.dtype.itemsize for p in el.props if not p.is_list)
        lists = sum(p.count_dtype.itemsize + w * p.dtype.itemsize for p, w in zip(el.lists(), widths))
        end = pos + el.count * (scalars + lists)
        if end <= len(buf) and scalars + lists < 2**31:
            rows = np.frombuffer(buf, _row_dtype(el, widths, order), el.count, pos)
            lists = [i for i, p in enumerate(el.props) if p.is_list]
            if all((rows[f"n{i}"] == w).all() for i, w in zip(lists, widths)):
                if not keep:
                    return None, end
                cols = {}
                for i, p in enumerate(el.props):
                    cols[p.name] = _Rows(None, rows[f"f{i}"], rows[f"f{i}"].shape[1]) if p.is_list else rows[f"f{i}"]
                return cols, end
    return _binary_walk(buf, pos, el, big, path, keep)


def _walk(data: np.ndarray, pos: int, el: _Element, keep: bool, *, text: bool, big: bool = False):
    """Run :func:`ply_kernels.walk_rows` over the rows of ``el``: measure, then (``keep``) extract.

    ``data``: the file's bytes (binary) or the parsed tokens (``text``). A lone property is
    measured and extracted in one pass into an ``out`` as large as what is left of ``data``.
    Returns ``(status, row, prop, end, items, out, base, lens, starts)``: ``items[p]`` the
    number of values of property ``p``, stored from ``out[base[p]]`` (``out`` None unless
    extracted); ``starts[row]`` where each row began (ASCII only).
    """
    kernels = _kernels()
    unit = np.array([1 if text else p.dtype.itemsize for p in el.props], np.int64)
    layout = (
        np.array([p.is_list for p in el.props]),
        unit,
        np.array([(1 if text else p.count_dtype.itemsize) if p.is_list else 0 for p in el.props], np.int64),
        np.array([p.is_list and p.count_dtype.kind == "i" for p in el.props]),
        np.array([float(np.iinfo(p.count_dtype).max) if p.is_list else 0.0 for p in el.props]),
        text,
        big,
    )
    lens = np.empty((el.count if keep else 0, len(el.lists())), np.int64)
    starts = np.empty(el.count if keep and text else 0, np.int64)
    base = np.zeros(len(el.props), np.int64)

    def run(extract, out):
        return kernels.walk_rows(data, pos, el.count, *layout, extract, out, base, lens, starts)

    out = np.empty(len(data) - pos if keep and len(el.props) == 1 else 0, data.dtype)
    status, row, prop, end, totals = run(out.size > 0, out)
    items = np.where(layout[0], totals, el.count)
    if status == kernels.OK and keep and len(el.props) > 1:
        base = np.concatenate([[0], np.cumsum(items * unit)[:-1]]).astype(np.int64)
        out = np.empty(int((items * unit).sum()), data.dtype)
        run(True, out)
    return status, row, prop, end, items, out if keep else None, base, lens, starts


def _binary_walk(buf: np.ndarray, pos: int, el: _Element, big: bool, path: str, keep: bool):
    kernels = _kernels()
    status, row, p, end, items, out, base, lens, _ = _walk(buf, pos, el, keep, text=False, big=big)
    if status == kernels.TRUNCATED:
        raise FormatError(
            f"the file ends inside row {row:,} of element '{el.name}' (property '{el.props[p].name}'),"
            f" {el.count:,} rows declared",
            path=path,
            offset=int(end),
            hint="the file is truncated or its header counts are wrong",
        )
    if status != kernels.OK:
        raise FormatError(
            f"negative list length in row {row:,} of element '{el.name}' (property '{el.props[p].name}')",
            path=path,
            offset=int(end),
        )
    if not keep:
        return None, end
    order = ">" if big else "<"
    cols, column = {}, 0
    for i, p in enumerate(el.props):
        values = np.frombuffer(out, p.dtype.newbyteorder(order), int(items[i]), int(base[i]))
        if p.is_list:
            cols[p.name] = _Rows(np.ascontiguousarray(lens[:, column]), values, None)
            column += 1
        else:
            cols[p.name] = values
    return cols, end


def _empty(p: _Prop):
    return _Rows(np.zeros(0, np.int64), np.empty(0, p.dtype), None) if p.is_list else np.empty(0, p.dtype)


def _binary_body(buf: np.ndarray, hdr: _Header, path: str, keep_elements: bool) -> tuple[dict, int]:
    big = hdr.encoding == "binary_big_endian"
    pos, data = hdr.body, {}
    for el in hdr.elements:
        data[el.name], pos = _binary_element(buf, pos, el, big, path, keep_elements or el.name in _CONSUMED)
    rest = buf[pos:]
    if rest.size and not _PADDING[rest].all():
        raise FormatError(
            f"{rest.size:,} unexpected bytes after the last element",
            path=path,
            offset=int(pos),
            hint="the header's element counts are probably wrong",
        )
    return data, int(rest.size)


# --------------------------------------------------------------------------- ascii body


class _Ascii:
    """The tokens of an ASCII body and how to name where one of them is."""

    def __init__(self, body: np.ndarray, hdr: _Header, path: str) -> None:
        kernels = _kernels()
        self.body, self.hdr, self.path = body, hdr, path
        self.ntok = int(kernels.count_tokens(body))
        self.vals, status = kernels.parse_tokens(body, self.ntok)
        bad = np.flatnonzero(status == kernels.INVALID)
        if bad.size:
            raise FormatError(f"{self.text(int(bad[0]))!r} is not a number", path=path, line=self.line(int(bad[0])))
        slow = np.flatnonzero(status == kernels.SLOW)
        if slow.size:
            spans = kernels.token_spans(body, slow)
            self.vals[slow] = [float(body[s:e].tobytes()) for s, e in spans]

    def _span(self, tok: int) -> tuple[int, int]:
        start, end = _kernels().token_spans(self.body, np.array([tok], np.int64))[0]
        return int(start), int(end)

    def text(self, tok: int) -> str:
        start, end = self._span(tok)
        return self.body[start : min(end, start + 40)].tobytes().decode("utf-8", "replace")

    def line(self, tok: int) -> int:
        """1-based line number in the file of token ``tok`` (the last token when past the end)."""
        start = self._span(min(tok, self.ntok - 1))[0] if self.ntok else 0
        return self.hdr.lines + 1 + int(np.count_nonzero(self.body[:start] == 10))

    def element(self, tok: int, el: _Element, keep: bool):
        """Decode (``keep``) or skip element ``el`` starting at token ``tok``: ``(columns or None, next token)``."""
        if not el.lists():
            k = len(el.props)
            need = el.count * k
            if tok + need > self.ntok:
                self.truncated(el, (self.ntok - tok) // max(k, 1))
            block = self.vals[tok : tok + need].reshape(el.count, k)
            cols = None
            if keep:
                cols = {}
                for j, p in enumerate(el.props):
                    cols[p.name] = self.cast(block[:, j], el, p, lambda r, j=j: tok + r * k + j)
            return cols, tok + need
        return self.walk(tok, el, keep)

    def walk(self, tok: int, el: _Element, keep: bool):
        kernels = _kernels()
        status, row, p, end, items, out, base, lens, row_start = _walk(self.vals, tok, el, keep, text=True)
        if status == kernels.TRUNCATED:
            self.truncated(el, row)
        if status != kernels.OK:
            prop = el.props[p]
            raise FormatError(
                f"row {row:,} of element '{el.name}': list length {self.text(end)!r} of property '{prop.name}'"
                f" is not an integer in 0..{np.iinfo(prop.count_dtype).max}",
                path=self.path,
                line=self.line(end),
            )
        if not keep:
            return None, end
        cols, column = {}, 0
        for i, p in enumerate(el.props):
            values = out[base[i] : base[i] + items[i]]
            if p.is_list:
                lengths = np.ascontiguousarray(lens[:, column])
                ends = np.cumsum(lengths)
                row_of = lambda k, ends=ends: row_start[np.searchsorted(ends, k, "right")]  # noqa: E731
                cols[p.name] = _Rows(lengths, self.cast(values, el, p, row_of), None)
                column += 1
            else:
                cols[p.name] = self.cast(values, el, p, lambda r: row_start[r])
        return cols, end

    def cast(self, values: np.ndarray, el: _Element, p: _Prop, token_of) -> np.ndarray:
        """``values`` (float64) in ``p``'s type; a non-integer or out-of-range integer is an error
        at the line of token ``token_of(k)`` for value ``k``."""
        if p.dtype.kind == "f":
            with np.errstate(over="ignore"):
                return values.astype(p.dtype)
        info = np.iinfo(p.dtype)
        ok = (values >= info.min) & (values <= info.max) & (values == np.floor(values))
        if not ok.all():
            k = int(np.flatnonzero(~ok)[0])
            raise FormatError(
                f"element '{el.name}', property '{p.name}': {float(values[k])!r} is not a valid {p.type_name} value",
                path=self.path,
                line=self.line(int(token_of(k))),
            )
        return values.astype(p.dtype)

    def truncated(self, el: _Element, row: int):
        raise FormatError(
            f"the file ends inside row {row:,} of element '{el.name}', {el.count:,} rows declared",
            path=self.path,
            line=self.line(self.ntok),
            hint="the file is truncated or its header counts are wrong",
        )


def _ascii_body(buf: np.ndarray, hdr: _Header, path: str, keep_elements: bool) -> tuple[dict, int]:
    tokens = _Ascii(buf[hdr.body :], hdr, path)
    tok, data = 0, {}
    for el in hdr.elements:
        data[el.name], tok = tokens.element(tok, el, keep_elements or el.name in _CONSUMED)
    if tok < tokens.ntok:
        raise FormatError(
            f"unexpected data after the last element: {tokens.text(tok)!r}",
            path=path,
            line=tokens.line(tok),
            hint="the header's element counts are probably wrong",
        )
    return data, 0


# --------------------------------------------------------------------------- assembly


def _native(a: np.ndarray) -> np.ndarray:
    """An owned, contiguous, native-byte-order copy of ``a``."""
    return np.ascontiguousarray(a.astype(a.dtype.newbyteorder("=")))


def _plylist(rows: _Rows) -> PlyList:
    lengths, values = rows.flat()
    return PlyList(np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64), _native(values))


def _kept(cols: dict) -> dict:
    return {name: _plylist(c) if isinstance(c, _Rows) else _native(c) for name, c in cols.items()}


def _matrix(columns: list[np.ndarray]) -> np.ndarray:
    """The ``(n, k)`` float64 matrix of ``k`` columns, read in one pass when they sit side by side
    in memory in native byte order (consecutive fields of one dtype in a row, the usual ``x y z``;
    numpy's strided 2-D cast is slow for swapped bytes, so those go column by column).
    Signalling NaNs become quiet ones without a warning: :func:`finish` reports them."""
    with np.errstate(invalid="ignore"):
        return _float_matrix(columns)


def _float_matrix(columns: list[np.ndarray]) -> np.ndarray:
    first = columns[0]
    step = first.dtype.itemsize
    address = [c.__array_interface__["data"][0] for c in columns]
    if (
        first.dtype.isnative
        and all(c.dtype == first.dtype and c.strides == first.strides for c in columns)
        and all(b - a == step for a, b in itertools.pairwise(address))
    ):
        side_by_side = np.lib.stride_tricks.as_strided(
            first, shape=(len(first), len(columns)), strides=(first.strides[0], step), writeable=False
        )
        return side_by_side.astype(np.float64)
    out = np.empty((len(first), len(columns)))
    for j, c in enumerate(columns):
        out[:, j] = c
    return out


def _vertex_fields(cols: dict) -> dict:
    """points, normals, colors, attributes and list properties from the vertex columns."""
    points = _matrix([cols[a] for a in "xyz"])
    used = {"x", "y", "z"}
    normals = None
    if all(isinstance(cols.get(a), np.ndarray) for a in ("nx", "ny", "nz")):
        normals = _matrix([cols[a] for a in ("nx", "ny", "nz")])
        used |= {"nx", "ny", "nz"}
    colors = None
    for prefix in _COLOR_PREFIXES:
        names = [prefix + c for c in ("red", "green", "blue", "alpha")]
        present = [a for a in names if isinstance(cols.get(a), np.ndarray) and cols[a].dtype == np.uint8]
        if present[:3] == names[:3]:
            colors = np.stack([cols[a] for a in present], axis=1)
            used |= set(present)
            break
    scalars = {k: _native(v) for k, v in cols.items() if k not in used and not isinstance(v, _Rows)}
    lists = {k: _plylist(v) for k, v in cols.items() if isinstance(v, _Rows)}
    return {"points": points, "normals": normals, "colors": colors, "attributes": scalars, "lists": lists}


def _index_array(values: np.ndarray) -> np.ndarray:
    """Integer indices as int32, or int64 when the type can exceed int32 (uint32)."""
    return values.astype(np.int64 if values.dtype.itemsize >= 4 and values.dtype.kind == "u" else np.int32)


def _face_triangles(rows: _Rows, path: str, meta: dict) -> np.ndarray:
    if rows.width == 3:
        return _index_array(rows.values)
    lengths, values = rows.flat()
    if (lengths == 3).all():
        return _index_array(values).reshape(-1, 3)
    bad, tris = _kernels().fan_triangles(lengths, values.astype(np.int64))
    if bad >= 0:
        raise FormatError(f"face {bad:,} has {int(lengths[bad])} vertices; a face needs at least 3", path=path)
    meta["polygons"] = len(lengths)
    meta["triangulated_polygons"] = int(np.count_nonzero(lengths > 3))
    return tris


def _strip_triangles(rows: _Rows, path: str, meta: dict) -> np.ndarray:
    lengths, values = rows.flat()
    if values.dtype.kind == "u":
        values = values.view(values.dtype.str.replace("u", "i"))  # all ones (-1 as unsigned) restarts
    bad, total, tris = _kernels().strip_triangles(lengths, values.astype(np.int64))
    if bad >= 0:
        raise FormatError(
            f"triangle strip entry {bad:,} is {int(values[bad])}; only -1 (restart) may be negative", path=path
        )
    meta["strip_triangles"] = int(total)
    meta["degenerate_dropped"] = int(total - len(tris))
    return tris


def _range_grid(rows: _Rows, shape: tuple[int, int], n: int, path: str, meta: dict) -> np.ndarray:
    lengths, values = rows.flat()
    first = np.cumsum(lengths) - lengths
    filled = np.flatnonzero(lengths > 0)
    grid = np.full(len(lengths), -1, np.int64)
    grid[filled] = values[first[filled]]
    bad = filled[(grid[filled] < 0) | (grid[filled] >= n)]
    if bad.size:
        raise InvalidDataError(
            f"range_grid cell {int(bad[0]):,} refers to vertex {int(grid[bad[0]])}, outside 0..{n - 1}", path=path
        )
    several = int(np.count_nonzero(lengths > 1))
    if several:
        meta["grid_cells_with_several_points"] = several
    return grid.astype(np.int32).reshape(shape)


def _load(path: str) -> tuple[mmap.mmap, np.ndarray]:
    try:
        with open(path, "rb") as handle:
            if os.fstat(handle.fileno()).st_size == 0:
                raise FormatError("the file is empty", path=path, hint="not a PLY file")
            mm = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    except OSError as exc:
        raise ScanmeshError(f"cannot read: {exc.strerror or exc}", path=path) from None
    return mm, np.frombuffer(mm, np.uint8)


def read(path, *, drop_invalid: bool = False, keep_elements: bool = True):
    """Read a PLY file (ASCII or binary, either byte order) as a PointCloud or Mesh.

    ``drop_invalid``: drop points with NaN/Inf coordinates instead of raising (see
    :func:`scanmesh.io.validate.finish`). ``keep_elements``: keep unknown elements and extra
    face/vertex list properties in ``metadata`` (else they are parsed past and dropped).
    Returns a Mesh (``faces (m, 3)`` int32, int64 when needed) if the file has faces or
    triangle strips, else a PointCloud (with ``grid`` for a Stanford range scan). The module
    docstring lists how properties map to fields. Raises :class:`FormatError` (naming the
    line or byte offset) for malformed files and :class:`InvalidDataError` for indices that
    do not match the vertices.
    """
    path = os.fspath(path)
    mm, buf = _load(path)
    hdr = _parse_header(mm, path)
    lists, grid_shape = _check_header(hdr, len(buf), path)
    decode = _ascii_body if hdr.encoding == "ascii" else _binary_body
    data, trailing = decode(buf, hdr, path, keep_elements)
    meta: dict = {
        "format": "ply",
        "encoding": hdr.encoding,
        "comments": hdr.comments,
        "elements": {e.name: e.count for e in hdr.elements},
    }
    if trailing:
        meta["trailing_bytes"] = trailing
    n = hdr.element("vertex").count
    fields = _vertex_fields(data["vertex"])
    parts = []
    if "face" in lists:
        parts.append(_face_triangles(data["face"][lists["face"]], path, meta))
    if "tristrips" in lists:
        parts.append(_strip_triangles(data["tristrips"][lists["tristrips"]], path, meta))
    faces = None
    if parts:
        faces = parts[0] if len(parts) == 1 else np.concatenate([p.astype(np.int64) for p in parts])
    grid = None
    if grid_shape is not None:
        grid = _range_grid(data["range_grid"][lists["range_grid"]], grid_shape, n, path, meta)
        if faces is not None and len(faces):
            meta["grid"] = grid
    if keep_elements:
        extras = {e.name: _kept(data[e.name]) for e in hdr.elements if e.name not in lists and e.name != "vertex"}
        if extras:
            meta["extra_elements"] = extras
        if fields["lists"]:
            meta["vertex_lists"] = fields["lists"]
        if "face" in lists and len(data["face"]) > 1:
            meta["face_properties"] = _kept({k: v for k, v in data["face"].items() if k != lists["face"]})
    return finish(
        path,
        fields["points"],
        faces=faces,
        normals=fields["normals"],
        colors=fields["colors"],
        attributes=fields["attributes"],
        grid=grid,
        metadata=meta,
        drop_invalid=drop_invalid,
    )


# --------------------------------------------------------------------------- writing


def _coordinate_type(a: np.ndarray) -> np.dtype:
    """float32 when every value survives float32 exactly (NaN included), else float64."""
    with np.errstate(over="ignore"):
        exact = np.array_equal(a.astype(np.float32).astype(np.float64), a, equal_nan=True)
    return np.dtype(np.float32 if exact else np.float64)


def _attribute_column(name: str, a: np.ndarray, path: str) -> np.ndarray:
    """``a`` in a dtype PLY has: bool -> uint8, wide ints narrowed when their values fit, float16 -> float32."""
    if a.ndim != 1:
        raise InvalidDataError(f"attribute {name!r} has shape {a.shape}; PLY stores one value per point", path=path)
    if a.dtype == np.bool_:
        return a.astype(np.uint8)
    if a.dtype.kind + str(a.dtype.itemsize) in _WRITE_NAMES:
        return a
    if a.dtype == np.float16:
        return a.astype(np.float32)
    if a.dtype.kind in "iu":
        lo, hi = (int(a.min()), int(a.max())) if a.size else (0, 0)
        for target in (np.int32, np.uint32):
            info = np.iinfo(target)
            if info.min <= lo and hi <= info.max:
                return a.astype(target)
    raise InvalidDataError(
        f"attribute {name!r} ({a.dtype}) has no lossless PLY type",
        path=path,
        hint="convert it to float64 or int32 first",
    )


def _vertex_columns(obj, path: str) -> list[tuple[str, np.ndarray]]:
    from ..geometry import Mesh

    points = obj.vertices if isinstance(obj, Mesh) else obj.points
    kind = _coordinate_type(points)
    columns = [(axis, points[:, j].astype(kind)) for j, axis in enumerate("xyz")]
    if obj.normals is not None:
        kind = _coordinate_type(obj.normals)
        columns += [(a, obj.normals[:, j].astype(kind)) for j, a in enumerate(("nx", "ny", "nz"))]
    if obj.colors is not None:
        names = ("red", "green", "blue", "alpha")[: obj.colors.shape[1]]
        columns += [(a, obj.colors[:, j]) for j, a in enumerate(names)]
    taken = {name for name, _ in columns}
    for name, values in obj.attributes.items():
        if not name or any(ch.isspace() for ch in name) or not name.isascii() or name in taken:
            raise InvalidDataError(f"attribute name {name!r} cannot be a PLY property name", path=path)
        columns.append((name, _attribute_column(name, np.asarray(values), path)))
    return columns


def _header_text(elements: list[tuple[str, int, list[str]]], encoding: str, comments, grid) -> bytes:
    lines = ["ply", f"format {encoding} 1.0", "comment written by scanmesh"]
    lines += [f"comment {c}" for c in comments]
    if grid is not None:
        lines += [f"obj_info num_cols {grid.shape[1]}", f"obj_info num_rows {grid.shape[0]}"]
    for name, count, props in elements:
        lines.append(f"element {name} {count}")
        lines += [f"property {p}" for p in props]
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("utf-8")


def write(path, obj, *, ascii: bool = False, big_endian: bool = False, comments: tuple[str, ...] = ()) -> None:
    """Write a PointCloud or Mesh as PLY: binary little-endian by default, ASCII with
    ``ascii=True``, binary big-endian with ``big_endian=True``.

    Coordinates (and normals) are written as ``float`` when every value is exactly a
    float32, else as ``double``, so nothing is ever rounded (data read from a float PLY
    stays float; UTM-sized or computed coordinates become double). Colors -> ``uchar red
    green blue [alpha]``; attributes in their own type (bool as uchar, int64 as int/uint
    when the values fit, else an error); faces -> ``list uchar int vertex_indices`` (``uint``
    beyond 2**31 vertices); a PointCloud's grid -> Stanford ``range_grid`` plus ``obj_info
    num_cols/num_rows``. ``comments``: extra header comment lines. ASCII floats are written
    in the shortest form that reads back to the same value. Atomic: on error nothing is
    left at ``path``.
    """
    from ..geometry import Mesh

    path = os.fspath(path)
    for c in comments:
        if "\n" in c or "\r" in c:
            raise ScanmeshError("a PLY comment must be a single line", path=path)
    columns = _vertex_columns(obj, path)
    n = len(columns[0][1])
    faces = np.asarray(obj.faces) if isinstance(obj, Mesh) else None
    grid = None if isinstance(obj, Mesh) else obj.grid
    index = np.dtype(np.int32 if n < 2**31 else np.uint32)
    elements = [("vertex", n, [f"{_WRITE_NAMES[a.dtype.str[1:]]} {name}" for name, a in columns])]
    if faces is not None:
        elements.append(("face", len(faces), [f"list uchar {_WRITE_NAMES[index.str[1:]]} vertex_indices"]))
    if grid is not None:
        elements.append(("range_grid", grid.size, ["list uchar int vertex_indices"]))
    encoding = "ascii" if ascii else "binary_big_endian" if big_endian else "binary_little_endian"
    header = _header_text(elements, encoding, comments, grid)
    with atomic_output(path) as handle:
        handle.write(header)
        if ascii:
            _write_ascii(handle, columns, faces, grid)
        else:
            _write_binary(handle, columns, faces, grid, index, ">" if big_endian else "<")


def _write_binary(handle, columns, faces, grid, index: np.dtype, order: str) -> None:
    rows = np.empty(len(columns[0][1]), [(name, a.dtype.newbyteorder(order)) for name, a in columns])
    for name, a in columns:
        rows[name] = a
    handle.write(rows.view(np.uint8))
    if faces is not None:
        packed = np.empty(len(faces), [("n", "u1"), ("v", index.newbyteorder(order), (3,))])
        packed["n"] = 3
        packed["v"] = faces
        handle.write(packed.view(np.uint8))
    if grid is not None:
        flat = grid.reshape(-1)
        lengths = (flat >= 0).astype(np.uint8)
        starts = np.concatenate([[0], np.cumsum(1 + 4 * lengths.astype(np.int64))[:-1]])
        out = np.zeros(int(lengths.size + 4 * lengths.sum()), np.uint8)
        out[starts] = lengths
        filled = starts[lengths > 0]
        out[(filled[:, None] + np.arange(1, 5)).reshape(-1)] = flat[flat >= 0].astype(order + "i4").view(np.uint8)
        handle.write(out)


def _write_ascii(handle, columns, faces, grid) -> None:
    text = [col.astype(str) for _, col in columns]
    handle.write("".join(" ".join(row) + "\n" for row in zip(*text)).encode("ascii"))
    if faces is not None:
        handle.write("".join(f"3 {a} {b} {c}\n" for a, b, c in faces.tolist()).encode("ascii"))
    if grid is not None:
        handle.write("".join("0\n" if v < 0 else f"1 {v}\n" for v in grid.reshape(-1).tolist()).encode("ascii"))
