"""PCD, the Point Cloud Library's format: header versions 0.5 and 0.7; DATA ascii, binary, binary_compressed.

The header names the fields (``FIELDS``), their byte sizes, types (``I`` signed, ``U``
unsigned, ``F`` float) and element counts, the cloud's ``WIDTH`` x ``HEIGHT``, the
sensor ``VIEWPOINT tx ty tz qw qx qy qz`` and the ``DATA`` encoding. ``binary`` stores
one record a point (little-endian, fields in order); ``binary_compressed`` stores two
little-endian uint32 (compressed and uncompressed size) and then LZF data that expands
to the fields one after another (all points' ``x``, then all ``y``, ...).

Reading maps ``x y z`` to points (float64, in file coordinates: no shift),
``normal_x normal_y normal_z`` to normals, packed ``rgb`` / ``rgba`` (or ``r g b``
fields) to colours, other single-element fields (``curvature``, ``intensity`` ...) to
attributes in their file dtype; fields of several elements (``COUNT`` > 1, e.g. FPFH
histograms) are skipped and named in ``metadata["skipped_fields"]``. An organized cloud
(``HEIGHT`` > 1) keeps only its finite points and gets ``grid (HEIGHT, WIDTH)`` with -1
where a pixel had no return (NaN); NaN points of an unorganized cloud follow
``drop_invalid``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FormatError, InvalidDataError
from ..transforms import matrix_to_quaternion, quaternion_to_matrix, rigid
from . import lzf
from .atomic import atomic_output
from .conf import pose_numbers, scaled_quaternion
from .text import colors_to_uint8, load_bytes, table, write_rows
from .validate import check_fits, finish

_TYPES = {
    ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
    ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8",
    ("F", 4): "<f4", ("F", 8): "<f8",
}
_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_ENCODINGS = ("ascii", "binary", "binary_compressed")
_HEADER_LIMIT = 1 << 16
_NORMALS = ("normal_x", "normal_y", "normal_z")


@dataclass(frozen=True)
class Header:
    """What a PCD header says. ``dtypes`` are little-endian numpy dtypes, one a field."""

    version: str
    fields: tuple[str, ...]
    dtypes: tuple[np.dtype, ...]
    counts: tuple[int, ...]
    width: int
    height: int
    points: int
    viewpoint: np.ndarray | None
    encoding: str
    data_start: int
    data_line: int

    @property
    def record_size(self) -> int:
        """Bytes a point takes: the sum of size x count over the fields."""
        return sum(d.itemsize * c for d, c in zip(self.dtypes, self.counts))


def _header_lines(path, buf: np.ndarray):
    """``({KEY: (values, line)}, data_start, data_line)`` up to and including the DATA line."""
    data = bytes(buf[: min(len(buf), _HEADER_LIMIT)])
    entries: dict[str, tuple[list[str], int]] = {}
    pos, line = 0, 0
    while "DATA" not in entries:
        if pos >= len(data):
            raise FormatError("no DATA line: not a PCD header (or a header over 64 KiB)", path=path)
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        line += 1
        text = data[pos:end].strip()
        pos = end + 1
        if not text or text.startswith(b"#"):
            continue
        try:
            parts = text.decode("ascii").split()
        except UnicodeDecodeError:
            raise FormatError("non-ASCII bytes in the header: not a PCD file", path=path, line=line) from None
        key = "FIELDS" if parts[0].upper() == "COLUMNS" else parts[0].upper()
        if key not in _KEYS:
            raise FormatError(f"unknown header entry {parts[0]!r}", path=path, line=line)
        if key in entries:
            raise FormatError(f"header entry {key} appears twice", path=path, line=line)
        entries[key] = (parts[1:], line)
    return entries, min(pos, len(buf)), line


def _ints(path, entries, key, *, default=None, length=None) -> list[int]:
    if key not in entries:
        if default is None:
            raise FormatError(f"header has no {key} line", path=path)
        return default
    values, line = entries[key]
    if not values or not all(v.isdigit() for v in values):
        raise FormatError(f"{key} needs non-negative integers, got {' '.join(values)!r}", path=path, line=line)
    if length is not None and len(values) != length:
        raise FormatError(f"{key} has {len(values)} entries for {length} fields", path=path, line=line)
    return [int(v) for v in values]


def parse_header(path, buf: np.ndarray) -> Header:
    """Parse and check the header at the start of ``buf``; raises :class:`FormatError` naming the line."""
    entries, data_start, data_line = _header_lines(path, buf)
    if "FIELDS" not in entries or not entries["FIELDS"][0]:
        raise FormatError("header has no FIELDS", path=path)
    fields, fields_line = entries["FIELDS"]
    nf = len(fields)
    sizes = _ints(path, entries, "SIZE", length=nf)
    if "TYPE" not in entries:
        raise FormatError("header has no TYPE line", path=path)
    types, type_line = entries["TYPE"]
    if len(types) != nf:
        raise FormatError(f"TYPE has {len(types)} entries for {nf} fields", path=path, line=type_line)
    counts = _ints(path, entries, "COUNT", default=[1] * nf, length=nf)
    dtypes = []
    for name, t, size, count in zip(fields, types, sizes, counts):
        code = _TYPES.get((t.upper(), size))
        if code is None:
            raise FormatError(f"field {name!r}: TYPE {t} with SIZE {size} is not a PCD type", path=path, line=type_line)
        if count < 1:
            raise FormatError(f"field {name!r} has COUNT {count}", path=path, line=entries["COUNT"][1])
        dtypes.append(np.dtype(code))
    (width,) = _ints(path, entries, "WIDTH", length=1)
    (height,) = _ints(path, entries, "HEIGHT", default=[1], length=1)
    (points,) = _ints(path, entries, "POINTS", default=[width * height], length=1)
    if points != width * height:
        raise FormatError(f"POINTS {points:,} but WIDTH x HEIGHT = {width:,} x {height:,}", path=path,
                          line=entries["POINTS"][1], hint="the header counts disagree")
    viewpoint = None
    if "VIEWPOINT" in entries:
        values, line = entries["VIEWPOINT"]
        numbers = pose_numbers(values) if len(values) == 7 else None  # plain finite decimals: float() took 'nan', '1_0'
        q = None if numbers is None else scaled_quaternion(numbers[[4, 5, 6, 3]])
        if q is None:
            raise FormatError(f"VIEWPOINT needs tx ty tz qw qx qy qz (finite, a non-zero quaternion), got {' '.join(values)!r}",
                              path=path, line=line)
        viewpoint = rigid(quaternion_to_matrix(q), numbers[:3])
    values, line = entries["DATA"]
    encoding = values[0].lower() if len(values) == 1 else ""
    if encoding not in _ENCODINGS:
        raise FormatError(f"DATA {' '.join(values)!r}: expected ascii, binary or binary_compressed", path=path, line=line)
    version = entries["VERSION"][0][0] if entries.get("VERSION", ([], 0))[0] else ""
    if len({f for f in fields if f != "_"}) != len([f for f in fields if f != "_"]):
        raise FormatError("a field name appears twice in FIELDS", path=path, line=fields_line)
    return Header(version, tuple(fields), tuple(dtypes), tuple(counts), width, height, points, viewpoint,
                  encoding, data_start, data_line)


def _binary_columns(path, buf: np.ndarray, h: Header) -> list[np.ndarray]:
    available = len(buf) - h.data_start
    size = h.record_size
    check_fits(path, count=h.points, item_bytes=size, available=available, what="points", offset=h.data_start)
    if size and available - h.points * size >= size:
        raise FormatError(f"{available - h.points * size:,} bytes after the {h.points:,} points POINTS announces",
                          path=path, offset=h.data_start + h.points * size, hint="the header's POINTS is wrong")
    record = np.dtype({
        "names": [f"f{i}" for i in range(len(h.fields))],
        "formats": [(d, (c,)) if c > 1 else d for d, c in zip(h.dtypes, h.counts)],
        "itemsize": size,
    })
    records = np.frombuffer(buf, dtype=record, count=h.points, offset=h.data_start)
    return [records[f"f{i}"] for i in range(len(h.fields))]


def _compressed_columns(path, buf: np.ndarray, h: Header) -> list[np.ndarray]:
    start = h.data_start
    if len(buf) - start < 8:
        raise FormatError("binary_compressed data ends before its two size words", path=path, offset=start,
                          hint="the file is truncated")
    compressed, expanded = (int(v) for v in buf[start : start + 8].view("<u4"))
    if compressed > len(buf) - start - 8:
        raise FormatError(f"compressed size {compressed:,} but only {len(buf) - start - 8:,} bytes follow",
                          path=path, offset=start, hint="the file is truncated")
    need = h.points * h.record_size
    if expanded != need:
        raise FormatError(f"uncompressed size {expanded:,} but {h.points:,} points of {h.record_size} bytes need {need:,}",
                          path=path, offset=start + 4, hint="the header and the data disagree")
    raw = lzf.decompress(buf[start + 8 : start + 8 + compressed], expanded, path=path, offset=start + 8)
    columns, offset = [], 0
    for d, c in zip(h.dtypes, h.counts):
        column = np.frombuffer(raw, dtype=d, count=h.points * c, offset=offset)
        columns.append(column.reshape(h.points, c) if c > 1 else column)
        offset += h.points * c * d.itemsize
    return columns


def _ascii_columns(path, buf: np.ndarray, h: Header) -> list[np.ndarray]:
    ncols = sum(h.counts)
    values, pos, line = table(path, buf, h.data_start, h.data_line + 1, max_rows=h.points, ncols=ncols, what="point")
    rest = bytes(buf[pos:]).strip()
    if rest:
        raise FormatError(f"more rows after the {h.points:,} points POINTS announces", path=path, line=line,
                          hint="the header's POINTS is wrong")
    columns, col = [], 0
    for name, d, c in zip(h.fields, h.dtypes, h.counts):
        block = values[:, col : col + c] if c > 1 else values[:, col]
        col += c
        if name in ("rgb", "rgba") and c == 1 and d.itemsize == 4:
            columns.append(_packed_from_text(block))
        elif d.kind in "iu":
            info = np.iinfo(d)
            if not (np.array_equal(block, np.floor(block)) and (block.min(initial=0) >= info.min) and (block.max(initial=0) <= info.max)):
                raise FormatError(f"field {name!r} ({d.kind}{d.itemsize * 8}) holds values that are not such integers",
                                  path=path, line=h.data_line + 1)
            columns.append(block.astype(d))
        elif name in ("x", "y", "z") or name in _NORMALS:
            columns.append(block)  # keep the decimal's float64, not its float32 rounding
        else:
            columns.append(block.astype(d))
    return columns


def _packed_from_text(values: np.ndarray) -> np.ndarray:
    """Packed colours as uint32 from ASCII: PCL writes the integer; older writers the float of the same bits."""
    integral = np.isfinite(values) & (values == np.floor(values)) & (values >= 0) & (values < 2**32)
    out = np.where(integral, values, 0).astype(np.uint32)
    floats = ~integral
    with np.errstate(over="ignore", invalid="ignore"):  # out-of-range text gives inf bits, as a C cast would
        out[floats] = values[floats].astype(np.float32).view(np.uint32)
    return out


def _colors(columns: dict[str, np.ndarray]):
    """``(colors (n, 3|4) uint8 or None, names of the fields used)`` from packed rgb/rgba or r g b fields."""
    for name, channels in (("rgba", 4), ("rgb", 3)):
        packed = columns.get(name)
        if packed is not None and packed.ndim == 1 and packed.dtype.itemsize == 4:
            bits = packed.view(np.uint32) if packed.dtype.kind == "f" else packed.astype(np.uint32)
            shifts = (16, 8, 0, 24)[:channels]
            return np.stack([(bits >> np.uint32(s)) & np.uint32(255) for s in shifts], axis=1).astype(np.uint8), (name,)
    if all(c in columns and columns[c].ndim == 1 for c in "rgb"):
        return colors_to_uint8(np.stack([columns[c] for c in "rgb"], axis=1)), ("r", "g", "b")
    return None, ()


def read(path, *, drop_invalid: bool = False):
    """Read a PCD file: a :class:`~scanmesh.geometry.PointCloud` (see the module doc for the mapping).

    ``viewpoint`` is the 4x4 sensor pose ``[[R(q), t], [0, 0, 0, 1]]`` from VIEWPOINT
    (None when the header has none). ``metadata``: ``format`` "pcd", ``encoding``,
    ``version``, ``fields``, ``skipped_fields`` (when any).
    """
    buf = load_bytes(path)
    h = parse_header(path, buf)
    reader = {"ascii": _ascii_columns, "binary": _binary_columns, "binary_compressed": _compressed_columns}[h.encoding]
    columns = {name: col for name, col in zip(h.fields, reader(path, buf, h)) if name != "_"}
    multi = [name for name, col in columns.items() if col.ndim > 1]
    if any(axis not in columns or axis in multi for axis in "xyz"):
        raise FormatError(f"no x y z fields among {' '.join(h.fields)}", path=path, hint="scanmesh needs point coordinates")
    with np.errstate(invalid="ignore"):  # signalling NaNs become quiet ones; finish() reports them
        points = np.stack([columns[a].astype(np.float64) for a in "xyz"], axis=1)
    normals = None
    if all(c in columns and c not in multi for c in _NORMALS):
        normals = np.stack([columns[c].astype(np.float64) for c in _NORMALS], axis=1)
    colors, color_fields = _colors(columns)
    used = {"x", "y", "z", *(_NORMALS if normals is not None else ()), *color_fields}
    attributes = {name: col for name, col in columns.items() if name not in used and name not in multi}
    metadata = {"format": "pcd", "encoding": h.encoding, "version": h.version,
                "fields": [f for f in h.fields if f != "_"]}
    if multi:
        metadata["skipped_fields"] = multi
    grid = None
    if h.height > 1:
        finite = np.isfinite(points).all(axis=1)
        index = np.full(h.points, -1, dtype=np.int32)
        index[finite] = np.arange(int(finite.sum()), dtype=np.int32)
        grid = index.reshape(h.height, h.width)
        points = points[finite]
        normals = None if normals is None else normals[finite]
        colors = None if colors is None else colors[finite]
        attributes = {k: v[finite] for k, v in attributes.items()}
    return finish(path, points, normals=normals, colors=colors, attributes=attributes, grid=grid,
                  viewpoint=h.viewpoint, metadata=metadata, drop_invalid=drop_invalid)


# --- writing ---------------------------------------------------------------------------


def _float_field(values: np.ndarray) -> np.ndarray:
    """``values`` as float32 when that is exact (NaN kept), else float64."""
    as32 = values.astype(np.float32)
    same = (as32.astype(np.float64) == values) | np.isnan(values)
    return as32 if same.all() else values.astype(np.float64)


def _layout(obj):
    """``(index (N,) int64, holes (N,) bool, width, height)``: the order points are written in.

    An organized cloud whose grid holds every point exactly once is written with its
    grid (holes as NaN); anything else as one row.
    """
    n = len(obj.points)
    grid = getattr(obj, "grid", None)
    if grid is not None:
        cells = grid.ravel().astype(np.int64)
        filled = cells[cells >= 0]
        if len(filled) == n and np.array_equal(np.bincount(filled, minlength=n), np.ones(n, np.int64)):
            holes = cells < 0
            return np.where(holes, 0, cells), holes, grid.shape[1], grid.shape[0]
    return np.arange(n), np.zeros(n, bool), n, 1


def _fields(path, obj, index: np.ndarray, holes: np.ndarray):
    """``[(name, dtype, count, values (N,) or (N, count))]`` in file order."""

    def take(values, fill):
        out = np.asarray(values)[index]
        if holes.any():
            out[holes] = fill
        return out

    fields = []
    points = take(obj.points, np.nan)
    fields += [(axis, v.dtype, 1, v) for axis, v in zip("xyz", _float_field(points).T)]
    if obj.normals is not None:
        normals = _float_field(take(obj.normals, np.nan))
        fields += [(name, v.dtype, 1, v) for name, v in zip(_NORMALS, normals.T)]
    if obj.colors is not None:
        c = take(obj.colors, 0).astype(np.uint32)
        bits = (c[:, 0] << np.uint32(16)) | (c[:, 1] << np.uint32(8)) | c[:, 2]
        if c.shape[1] == 4:
            fields.append(("rgba", np.dtype("<u4"), 1, bits | (c[:, 3] << np.uint32(24))))
        else:
            fields.append(("rgb", np.dtype("<f4"), 1, bits.view(np.float32)))
    taken = {f[0] for f in fields} | {"rgb", "rgba"}
    for name, values in obj.attributes.items():
        values = np.asarray(values)
        if not name or any(ch.isspace() for ch in name) or name in taken:
            raise InvalidDataError(f"attribute name {name!r} cannot be a PCD field", path=str(path),
                                   hint="rename the attribute")
        if values.dtype.kind == "b":
            values = values.astype(np.uint8)
        elif values.dtype.kind == "f" and values.dtype.itemsize < 4:
            values = values.astype(np.float32)
        if values.dtype.kind not in "iuf" or values.ndim > 2:
            raise InvalidDataError(f"attribute {name!r} of dtype {values.dtype} cannot be a PCD field", path=str(path))
        values = take(values, np.nan if values.dtype.kind == "f" else 0)
        fields.append((name, values.dtype.newbyteorder("<"), 1 if values.ndim == 1 else values.shape[1], values))
    return fields


def _header_text(fields, width: int, height: int, viewpoint, encoding: str) -> bytes:
    if viewpoint is None:
        vp = "0 0 0 1 0 0 0"
    else:
        qx, qy, qz, qw = matrix_to_quaternion(viewpoint)
        vp = " ".join(repr(float(v)) for v in (*np.asarray(viewpoint)[:3, 3], qw, qx, qy, qz))
    lines = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS " + " ".join(f[0] for f in fields),
        "SIZE " + " ".join(str(f[1].itemsize) for f in fields),
        "TYPE " + " ".join({"i": "I", "u": "U", "f": "F"}[f[1].kind] for f in fields),
        "COUNT " + " ".join(str(f[2]) for f in fields),
        f"WIDTH {width}",
        f"HEIGHT {height}",
        f"VIEWPOINT {vp}",
        f"POINTS {width * height}",
        f"DATA {encoding}",
    ]
    return ("\n".join(lines) + "\n").encode("ascii")


def write(path, obj, *, ascii: bool = False, compressed: bool = False) -> None:
    """Write a PointCloud (or a Mesh's vertices; faces are not stored) as PCD v0.7.

    ``binary`` by default, ``ascii`` when asked, ``binary_compressed`` (LZF) with
    ``compressed=True``. Coordinates and normals are written as float32 when that is
    exact, else float64; RGB colours as packed ``rgb`` (F 4), RGBA as ``rgba`` (U 4);
    attributes keep their dtype. An organized cloud keeps its grid (holes as NaN).
    """
    index, holes, width, height = _layout(obj)
    viewpoint = getattr(obj, "viewpoint", None)
    if viewpoint is not None:
        try:
            matrix_to_quaternion(viewpoint)
        except ValueError:
            raise InvalidDataError("viewpoint is not a rigid transform", path=str(path)) from None
    fields = _fields(path, obj, index, holes)
    encoding = "ascii" if ascii else "binary_compressed" if compressed else "binary"
    header = _header_text(fields, width, height, viewpoint, encoding)
    with atomic_output(path) as handle:
        handle.write(header)
        if ascii:
            columns, fmt = [], []
            for name, dtype, count, values in fields:
                block = values.reshape(len(values), count)
                if name == "rgb":
                    block = block.view(np.uint32)
                for j in range(count):
                    columns.append(block[:, j])
                    fmt.append("%r" if dtype.kind == "f" and name != "rgb" else "%d")
            write_rows(handle, " ".join(fmt) + "\n", columns)
        elif compressed:
            raw = b"".join(np.ascontiguousarray(values, dtype=dtype).tobytes() for _, dtype, _, values in fields)
            packed = lzf.compress(raw)
            handle.write(np.array([len(packed), len(raw)], dtype="<u4").tobytes())
            handle.write(packed.tobytes())
        else:
            record = np.dtype([(f"f{i}", (d, (c,)) if c > 1 else d) for i, (_, d, c, _) in enumerate(fields)])
            rows = np.empty(len(index), dtype=record)
            for i, (_, _, _, values) in enumerate(fields):
                rows[f"f{i}"] = values
            handle.write(rows.tobytes())
