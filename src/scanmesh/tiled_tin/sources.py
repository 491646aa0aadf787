"""Point sources: the points of a file, read by range in file order, for the TIN's Dask workers.

:func:`open_sources` checks every file and returns one :class:`Source` per file. A source
is small (a path, counts, byte offsets: a few hundred bytes pickled; a text file's row
index adds 32 KB at most, a LAZ's chunk table 16 bytes a chunk) and reads on its own:
``source.read(start, count)`` opens the file and returns points ``start`` to
``start + count - 1`` as ``(count, 3) float64`` x, y, z, bit for bit the rows
``scanmesh.read(path).points`` holds for them. So a task carries a source, not points.
(An organized PCD's NaN pixels, which ``scanmesh.read`` drops, make the read that meets
them raise: point numbers here are the file's.)

How each kind reads a range:

- ``las`` (.las .laz, COPC .copc.laz): uncompressed, one read of the records' X Y Z and
  ``x = X * scale + offset`` in float64, as laspy computes it. LAZ: the chunks that hold
  the range are read and decoded by lazrs (``decompress_points_with_chunk_table``, only
  the x y z layers for point formats 6-10), the range cut out of them; the chunk table
  is read at open. Not ``laspy``'s ``reader.seek``: with lazrs 0.8 it lands on the wrong
  points in a LAZ of variable-size chunks, which every COPC file is. lazrs holds the GIL
  while it decodes but spreads the chunks over its own threads (``RAYON_NUM_THREADS``;
  start Dask workers by spawn, the default, not fork). COPC files are read in file
  order, as plain LAZ: the octree is not used.
- ``ply``: binary (either byte order), the vertex records' x y z in one read, whatever
  elements come before. ASCII: a row index (see below), rows parsed by
  :mod:`scanmesh.io.ply`'s tokenizer; each vertex row on a line of its own.
- ``xyz`` (.xyz .txt .pts .csv .asc): the tables :mod:`scanmesh.io.xyz` reads: column
  names line, ``.pts`` count line, commas; x y z the named columns, else the first three.
- ``pcd``: binary, records; ascii, row index. ``binary_compressed`` (LZF over the whole
  cloud) cannot be cut: each read decodes the file and slices it, so such files are taken
  only up to :data:`MAX_COMPRESSED_POINTS` points (those PCL writes are small).

Text kinds are indexed at open in one streaming pass (16 MiB blocks): the byte offset and
line number of every k-th row, k doubled whenever the index would pass
:data:`INDEX_ROWS`. A read parses from the row before it at most k rows away.

What open checks: the header (reusing the in-core readers' checks), that the points fit
in the file, the first row of a table, the row count of text files. What a read finds,
it raises: NaN/Inf (naming the point), a bad row (naming the line), a LAZ that ends
before its header's count. The CRS policy is :func:`open_sources`'.

Speed, reading 1e6 of 2e6 points from the page cache on one core (``taskset``,
``RAYON_NUM_THREADS=1``) of a 2-vCPU machine other jobs kept at load 4-6 (best of 9, two
runs; 2026-12-24): LAS 54-73 Mpts/s, binary PLY 92-103, binary PCD 87-157, LAZ 1.5-2.6
(point format 3) and 2.6-3.5 (format 6), ASCII PLY 6, XYZ 3.4-4.3, ASCII PCD 4.2-4.8 (as
fast as the in-core readers); binary_compressed PCD 5-6 (the whole file decoded each time).
Indexing a text file at open: 200-250 MB/s.
"""

from __future__ import annotations

import mmap
import os
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

from ..errors import FormatError, InvalidDataError, MissingDependencyError, ScanmeshError, UnsupportedFormatError
from ..io import las, pcd, ply
from ..io.registry import FORMATS, _reading, extension
from ..io.text import first_lines, is_space, load_bytes, table
from ..io.validate import check_fits
from ..io.xyz import _header_names, _is_header

KINDS = {".las": "las", ".laz": "las", ".ply": "ply", ".pcd": "pcd",
         ".xyz": "xyz", ".txt": "xyz", ".pts": "xyz", ".csv": "xyz", ".asc": "xyz"}
MAX_COMPRESSED_POINTS = 20_000_000  # binary_compressed PCD is decoded whole at every read
INDEX_ROWS = 2048  # rows of a text file's index, at most (plus its end)
_BLOCK = 1 << 24  # bytes a streaming pass reads at a time
_HEAD = 1 << 20  # bytes in which a text table's column line and first row must end
_LINE = 1 << 26  # the longest line a text file may have
_DONE, _FULL, _LONE_CR = 0, 1, 2  # _walk_rows status


@dataclass(frozen=True)
class Source:
    """The points of one file, read by range.

    ``path`` absolute; ``count`` points in the file; ``crs`` the WKT of the file's CRS
    (LAS/LAZ, via pyproj's ``to_wkt()``; None when the file has none, and for the other
    kinds); ``bounds`` ``(xmin, ymin, xmax, ymax)`` from a LAS header, else None;
    ``kind`` "las", "ply", "xyz" or "pcd".
    """

    path: str
    count: int
    crs: str | None
    bounds: tuple[float, float, float, float] | None
    kind: str
    _layout: _Records | _Laz | _Text | _Compressed = field(repr=False, compare=False)

    def read(self, start: int, count: int) -> np.ndarray:
        """Points ``start .. start + count - 1`` in file order: ``(count, 3) float64`` x, y, z
        in the file's coordinates and units (no shift).

        Raises :class:`IndexError` for a range outside ``0 .. self.count``,
        :class:`InvalidDataError` naming the first point with a NaN or Inf coordinate,
        :class:`FormatError` for what the file holds wrong in the range.
        """
        start, count = int(start), int(count)
        if start < 0 or count < 0 or start + count > self.count:
            raise IndexError(f"{self.path}: points {start:,} to {start + count - 1:,} are outside 0 to {self.count - 1:,}")
        if count == 0:
            return np.empty((0, 3))
        points = _reading(self.path, self._layout.read, start=start, count=count)
        _check_finite(self.path, points, start)
        return points

    @property
    def decoding(self) -> bool:
        """Whether a read decodes (LAZ, text, binary_compressed PCD) rather than taking fixed-size
        records from the page cache: a run keeps such a range's points once read instead of reading it again."""
        return not isinstance(self._layout, _Records)


def open_sources(paths) -> list[Source]:
    """A :class:`Source` for each of ``paths`` (one path or several), in the order given.

    Every file is checked before any source is returned; the first problem raises its
    :class:`~scanmesh.errors.ScanmeshError`. CRS policy: the files carrying a CRS must
    all carry the same one (equivalent under pyproj, axis order aside: the same CRS as
    GeoTIFF keys and as WKT passes), and a file without one cannot join files with one, since nothing says it
    is in theirs; files of which none carries a CRS are taken as they are. The same
    file given twice is refused (its points would count twice).
    """
    paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not paths:
        raise ScanmeshError("no input files", hint="give the point files of the data set")
    sources, seen = [], {}
    for path in paths:
        source = _reading(os.fspath(path), _open)
        real = os.path.realpath(source.path)
        if real in seen:
            raise InvalidDataError(f"the same file as {seen[real]} (given twice)", path=os.fspath(path),
                                   hint="give each file once")
        seen[real] = os.fspath(path)
        sources.append(source)
    _check_crs(sources, [os.fspath(p) for p in paths])
    return sources


def _open(path: str) -> Source:
    ext = extension(path)
    kind = KINDS.get(ext)
    if kind is None:
        what = f"scanmesh.tiled_tin cannot read {ext} files by range" if ext in FORMATS else f"unknown file extension {ext!r}"
        raise UnsupportedFormatError(what, path=path, hint=f"point files: {' '.join(sorted(KINDS))}")
    if os.path.getsize(path) == 0:
        raise InvalidDataError("the file is empty: no points", path=path)
    source = {"las": _open_las, "ply": _open_ply, "xyz": _open_xyz, "pcd": _open_pcd}[kind](path)
    return replace(source, path=os.path.abspath(path))  # a worker may start elsewhere


def _no_points(path: str) -> InvalidDataError:
    return InvalidDataError("the file holds no points", path=path, hint="nothing to triangulate")


def _check_finite(path: str, points: np.ndarray, start: int) -> None:
    """Raise naming the first point of ``points (n, 3)`` (number ``start`` in the file) with a NaN or Inf."""
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.add.reduce(points, axis=None)):  # a finite sum has no NaN/Inf term
            return
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        first = start + int(np.flatnonzero(bad)[0])
        raise InvalidDataError(f"point {first:,} has NaN or Inf coordinates ({int(bad.sum()):,} such in points "
                               f"{start:,} to {start + len(points) - 1:,})", path=path,
                               hint="a TIN needs finite points: remove those from the file first")


def _read_bytes(path: str, offset: int, size: int) -> np.ndarray:
    """Bytes ``offset .. offset + size - 1`` of the file: a writable ``(size,) uint8`` array."""
    out = np.empty(size, np.uint8)
    view, got = memoryview(out), 0
    with open(path, "rb", buffering=0) as handle:
        handle.seek(offset)
        while got < size:
            n = handle.readinto(view[got:])
            if not n:
                raise FormatError(f"the file ends at byte {offset + got:,}, before the points to read",
                                  path=path, hint="it changed since it was opened")
            got += n
    return out


def _map(path: str):
    """The file memory-mapped (read-only): ``(mmap, (size,) uint8 view)``."""
    with open(path, "rb") as handle:
        mm = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    return mm, np.frombuffer(mm, np.uint8)


# --------------------------------------------------------------------------- records


@dataclass(frozen=True, eq=False)
class _Records:
    """Fixed-size records from byte ``offset``, ``stride`` bytes each; x y z at ``fields``
    ((byte offset in the record, numpy dtype string) each). LAS (``scales`` given): the
    int32 X Y Z at bytes 0, 4, 8, and ``x = X * scale + offset`` (:func:`_scaled`)."""

    offset: int
    stride: int
    fields: tuple[tuple[int, str], ...]
    scales: tuple[float, float, float] | None = None
    shifts: tuple[float, float, float] | None = None

    def read(self, path: str, *, start: int, count: int) -> np.ndarray:
        _, buf = _map(path)  # the records are read where the page cache holds them: no copy
        first = self.offset + start * self.stride
        if first + count * self.stride > len(buf):
            raise FormatError(f"the file ends at byte {len(buf):,}, before point {start + count - 1:,}",
                              path=path, hint="it changed since it was opened")
        return self.decode(buf, first, count)

    def decode(self, raw: np.ndarray, first: int, count: int) -> np.ndarray:
        """x y z of the ``count`` records from byte ``first`` of ``raw (n,) uint8``: ``(count, 3) float64``."""
        if self.scales is not None:
            points = np.empty((count, 3))
            _scaled(raw, first, self.stride, np.array(self.scales), np.array(self.shifts), points)
            return points
        dtype = np.dtype({"names": ["x", "y", "z"], "formats": [d for _, d in self.fields],
                          "offsets": [o for o, _ in self.fields], "itemsize": self.stride})
        rows = np.frombuffer(raw, dtype, count, first)
        return ply._matrix([rows["x"], rows["y"], rows["z"]])


@njit(cache=True)
def _scaled(raw, first, stride, scales, shifts, out):
    """LAS coordinates: ``out[i, j] = float64(X_j) * scales[j] + shifts[j]`` (laspy's arithmetic, no FMA),
    ``X_j`` the little-endian int32 at byte ``4 j`` of record ``i`` of ``raw``, which start at byte
    ``first``, ``stride`` bytes each."""
    for i in range(out.shape[0]):
        at = first + i * stride
        for j in range(3):
            o = at + 4 * j
            v = np.int64(raw[o]) | (np.int64(raw[o + 1]) << 8) | (np.int64(raw[o + 2]) << 16) | (np.int64(raw[o + 3]) << 24)
            if v >= 2147483648:
                v -= 4294967296
            out[i, j] = np.float64(v) * scales[j] + shifts[j]


# --------------------------------------------------------------------------- LAS / LAZ


def _open_las(path: str) -> Source:
    laspy = las._laspy(path)
    chunks = las._check_header(path)  # sizes, VLRs, and for LAZ the chunk table, against the file
    try:
        with open(path, "rb") as handle:
            header = laspy.LasHeader.read_from(handle, read_evlrs=True)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception:  # noqa: BLE001 - laspy raises many types; all mean "not a readable header"
        raise FormatError("not a readable LAS header", path=path, hint="the file is truncated or corrupt") from None
    if header.point_count == 0:
        raise _no_points(path)
    scales = tuple(float(s) for s in header.scales)
    shifts = tuple(float(s) for s in header.offsets)
    record = header.point_format.size
    if chunks is None:
        layout = _Records(header.offset_to_point_data, record, ((0, "<i4"), (4, "<i4"), (8, "<i4")), scales, shifts)
    else:
        points = np.array([p for p, _ in chunks.table], np.int64)
        sizes = np.array([b for _, b in chunks.table], np.int64)
        table = np.stack([np.concatenate([[0], np.cumsum(points)]), chunks.start + np.concatenate([[0], np.cumsum(sizes)])], 1)
        layout = _Laz(chunks.vlr, _Records(0, record, ((0, "<i4"), (4, "<i4"), (8, "<i4")), scales, shifts),
                      table, header.point_format.id >= 6)
    bounds = (float(header.mins[0]), float(header.mins[1]), float(header.maxs[0]), float(header.maxs[1]))
    return Source(path, int(header.point_count), _las_crs(path, header), bounds, "las", layout)


def _las_crs(path: str, header) -> str | None:
    """The WKT of the CRS in the header's (E)VLRs (pyproj's ``to_wkt()``); None without CRS records,
    or when laspy understands none of them (GeoTIFF keys without an EPSG code)."""
    records = list(header.vlrs.get_by_id("LASF_Projection"))
    records += list(header.evlrs.get_by_id("LASF_Projection")) if header.evlrs is not None else []
    if not any(r.record_id in (2112, 34735) for r in records):  # OGC WKT, GeoTIFF key directory
        return None
    try:
        import pyproj  # noqa: F401 - laspy's parse_crs needs it
    except ImportError:
        raise MissingDependencyError("the file has a CRS, and reading it needs pyproj", path=path,
                                     hint="pip install pyproj") from None
    try:
        crs = header.parse_crs()
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception:  # noqa: BLE001 - pyproj's CRSError and laspy's parsing errors alike
        raise FormatError("its CRS record (WKT or GeoTIFF keys) is not a valid CRS", path=path,
                          hint="rewrite the CRS, e.g. with pdal translate --writers.las.a_srs") from None
    return None if crs is None else crs.to_wkt()


@dataclass(frozen=True, eq=False)
class _Laz:
    """LAZ chunks: the laszip VLR's record, the point ``records`` (X Y Z at offset 0), and
    ``table (m + 1, 2) int64``: each chunk's first point and byte offset, the last row the
    header's count and the chunks' end. ``layered``: point formats 6-10 (x y z layers alone)."""

    vlr: bytes
    records: _Records
    table: np.ndarray
    layered: bool

    def read(self, path: str, *, start: int, count: int) -> np.ndarray:
        first = self.table[:, 0]
        a = int(np.searchsorted(first, start, "right")) - 1
        b = int(np.searchsorted(first, start + count, "left"))
        try:
            raw = self.decode(path, a, b)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # noqa: BLE001 - lazrs's own errors, or a Rust panic: the data is damaged
            raise self.damage(path, a, b, exc) from None
        return self.records.decode(raw, (start - int(first[a])) * self.records.stride, count)

    def decode(self, path: str, a: int, b: int, last: int | None = None) -> np.ndarray:
        """The point records of chunks ``a .. b - 1`` (of the last one, only ``last`` points when given)."""
        import lazrs

        first, at = self.table[:, 0], self.table[:, 1]
        points = np.diff(first[a:b + 1])
        if last is not None:
            points[-1] = last
        chunks = [(int(p), int(s)) for p, s in zip(points, np.diff(at[a:b + 1]))]
        data = _read_bytes(path, int(at[a]), int(at[b] - at[a]))
        out = np.empty(int(points.sum()) * self.records.stride, np.uint8)
        flags = lazrs.SELECTIVE_DECOMPRESS_XY_RETURNS_CHANNEL | lazrs.SELECTIVE_DECOMPRESS_Z
        selection = lazrs.DecompressionSelection(flags) if self.layered else None
        lazrs.decompress_points_with_chunk_table(data, self.vlr, out, chunks, selection)
        return out

    def damage(self, path: str, a: int, b: int, exc: BaseException) -> FormatError:
        """The error for chunks ``a .. b - 1`` that did not decode: the first bad chunk, or, when
        the data runs out in the file's last chunk, the header's count against what it holds."""
        first, m = self.table[:, 0], len(self.table) - 1
        bad = next((k for k in range(a, b) if not self.decodes(path, k)), b - 1)
        if bad == m - 1 and "fill whole buffer" in str(exc).lower():
            lo, hi = 0, int(first[m] - first[bad])  # the last chunk decodes lo points, not hi
            while hi - lo > 1:
                mid = (lo + hi) // 2
                lo, hi = (mid, hi) if self.decodes(path, bad, mid) else (lo, mid)
            return FormatError(f"header claims {int(first[m]):,} points but the file holds only {int(first[bad]) + lo:,}",
                               path=path, hint="the file is truncated or its header is wrong")
        return FormatError(f"LAZ chunk {bad + 1:,} of {m:,} (points {int(first[bad]):,} to {int(first[bad + 1]) - 1:,}) "
                           f"cannot be decompressed: {las._cause(exc)}", path=path, offset=int(self.table[bad, 1]),
                           hint="the file is truncated or corrupt")

    def decodes(self, path: str, k: int, last: int | None = None) -> bool:
        """Whether chunk ``k`` (its first ``last`` points) decodes."""
        try:
            self.decode(path, k, k + 1, last)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException:  # noqa: BLE001 - as in read
            return False
        return True


# --------------------------------------------------------------------------- PLY


def _open_ply(path: str) -> Source:
    mm, buf = _map(path)
    hdr = ply._parse_header(mm, path)
    ply._check_header(hdr, len(buf), path)  # x y z scalars; element counts against the bytes left
    vertex = hdr.element("vertex")
    if vertex.count == 0:
        raise _no_points(path)
    before = hdr.elements[:hdr.elements.index(vertex)]
    if hdr.encoding == "ascii":
        line = hdr.lines + 1
        at = hdr.body
        if before:  # rows of earlier elements, one a line
            skipped, _, _, line = _index_rows(path, at, line, stop=sum(e.count for e in before), comments=False)
            at = int(skipped[-1, 0])
        index, every, rows, _ = _index_rows(path, at, line, stop=vertex.count, comments=False)
        if rows < vertex.count:
            raise FormatError(f"the header declares {vertex.count:,} vertices but the file ends after {rows:,} rows",
                              path=path, hint="the file is truncated or its header counts are wrong")
        return Source(path, vertex.count, None, None, "ply", _Text(index, every, len(vertex.props), (0, 1, 2), False, vertex))
    if vertex.lists():
        raise UnsupportedFormatError("binary PLY whose vertex element has list properties cannot be read by range",
                                     path=path, line=vertex.line, hint="write the vertices without list properties")
    big = hdr.encoding == "binary_big_endian"
    at = hdr.body
    for el in before:
        _, at = ply._binary_element(buf, at, el, big, path, False)
    stride = sum(p.dtype.itemsize for p in vertex.props)
    check_fits(path, count=vertex.count, item_bytes=stride, available=len(buf) - at, what="vertices", offset=at)
    offsets = dict(zip([p.name for p in vertex.props], np.cumsum([0] + [p.dtype.itemsize for p in vertex.props]).tolist()))
    order = ">" if big else "<"
    fields = tuple((int(offsets[a]), vertex.prop(a).dtype.newbyteorder(order).str) for a in "xyz")
    return Source(path, vertex.count, None, None, "ply", _Records(at, stride, fields))


# --------------------------------------------------------------------------- text tables


@njit(cache=True)
def _walk_rows(buf, pos, line, rows, stop, every, comments, index, nindex, base):
    """Walk the lines of ``buf (n,) uint8`` from byte ``pos`` (a line start; line number ``line``).

    Data rows are lines neither blank nor (``comments``) ``#`` comments; they are counted
    on from ``rows``. With ``every`` > 0, the ``(base + byte, line)`` of the start of each
    row whose number is a multiple of ``every`` goes to ``index[nindex]``. Stops at the
    start of row ``stop`` (-1: none), at the end of ``buf``, when the index is full, or at
    a carriage return not followed by a line feed. Returns ``(pos, line, rows, nindex,
    status)``: ``_DONE``, ``_FULL`` (at the row not recorded) or ``_LONE_CR`` (``pos`` its byte).
    """
    n = len(buf)
    while pos < n:
        k, first = pos, -1
        while k < n and buf[k] != 10:
            if buf[k] == 13 and k + 1 < n and buf[k + 1] != 10:
                return k, line, rows, nindex, _LONE_CR
            if first < 0 and not is_space(buf[k]):
                first = k
            k += 1
        if first >= 0 and not (comments and buf[first] == 35):
            if rows == stop:
                return pos, line, rows, nindex, _DONE
            if every > 0 and rows % every == 0:
                if nindex == len(index):
                    return pos, line, rows, nindex, _FULL
                index[nindex, 0] = base + pos
                index[nindex, 1] = line
                nindex += 1
            rows += 1
        pos = k + 1 if k < n else n
        line += 1
    return pos, line, rows, nindex, _DONE


def _index_rows(path: str, start: int, line: int, *, stop: int = -1, comments: bool):
    """Index the rows of the file from byte ``start`` (line ``line``) in one streaming pass.

    Returns ``(index (m + 1, 2) int64, every, rows, line)``: ``index[j]`` the byte and line
    where row ``j * every`` starts, the last entry (byte, line) where the rows end (the end
    of the file, or the start of row ``stop``); ``rows`` the rows counted (at most ``stop``).
    Memory: the index, and a block of :data:`_BLOCK` bytes with the line it cuts.
    """
    index = np.empty((INDEX_ROWS, 2), np.int64)
    nindex, every, rows, base, carry = 0, 1, 0, start, b""
    with open(path, "rb") as handle:
        handle.seek(start)
        while True:
            block = handle.read(_BLOCK)
            data = carry + block
            cut = data.rfind(b"\n") + 1 if block else len(data)
            if block and cut == 0:
                carry = data  # a line longer than a block
                if len(carry) > _LINE:
                    what = "carriage returns but no line feeds (old Mac OS line ends)" if b"\r" in carry else "no line end"
                    raise FormatError(f"{len(carry):,} bytes with {what}", path=path, offset=base,
                                      hint="not a text point file, or convert its line ends to LF")
                continue
            piece, carry = np.frombuffer(bytearray(data[:cut]), np.uint8), data[cut:]
            pos = 0
            while True:
                pos, line, rows, nindex, status = _walk_rows(piece, pos, line, rows, stop, every, comments, index, nindex, base)
                if status == _FULL:  # keep rows 0, 2k, 4k ...
                    nindex = (nindex + 1) // 2
                    index[:nindex] = index[0 : 2 * nindex : 2]
                    every *= 2
                    continue
                if status == _LONE_CR:
                    raise FormatError("a carriage return without a line feed ends a line (old Mac OS line ends)",
                                      path=path, line=int(line), hint="convert the line ends to LF or CRLF")
                break
            if pos < len(piece) or not block:
                end = base + pos
                break
            base += len(piece)
    return np.concatenate([index[:nindex], [[end, line]]]), every, int(rows), int(line)


@dataclass(frozen=True, eq=False)
class _Text:
    """Rows of text: ``index`` and ``every`` from :func:`_index_rows`; ``ncols`` numbers a row,
    x y z in ``columns``; ``commas`` separate them. ``vertex``: a PLY ASCII body's vertex element
    (its property types), parsed by :mod:`scanmesh.io.ply`; None: a table (:func:`scanmesh.io.text.table`)."""

    index: np.ndarray
    every: int
    ncols: int
    columns: tuple[int, int, int]
    commas: bool
    vertex: ply._Element | None = None

    def read(self, path: str, *, start: int, count: int) -> np.ndarray:
        a = start // self.every
        b = min(-(-(start + count) // self.every), len(self.index) - 1)
        at, line = (int(v) for v in self.index[a])
        buf = _read_bytes(path, at, int(self.index[b, 0]) - at)
        pos, line = self.skip(buf, 0, line, start - a * self.every)
        if self.vertex is None:
            values, _, _ = table(path, buf, pos, line, max_rows=count, ncols=self.ncols, commas=self.commas, what="point")
            return values[:, list(self.columns)]
        end, _ = self.skip(buf, pos, line, count)
        return self.ply_rows(path, buf[pos:end], line, start, count)

    def skip(self, buf: np.ndarray, pos: int, line: int, rows: int) -> tuple[int, int]:
        """Byte and line where the row ``rows`` rows on from ``pos`` starts."""
        comments = self.vertex is None
        pos, line, _, _, _ = _walk_rows(buf, pos, line, 0, rows, 0, comments, np.empty((0, 2), np.int64), 0, 0)
        return int(pos), int(line)

    def ply_rows(self, path: str, body: np.ndarray, line: int, start: int, count: int) -> np.ndarray:
        body = body.view()
        body.flags.writeable = False  # the type the in-core reader's kernels are compiled for
        tokens = ply._Ascii(body, ply._Header("ascii", [self.vertex], [], {}, 0, line - 1), path)
        if not self.vertex.lists() and tokens.ntok != count * self.ncols:
            raise FormatError(f"vertices {start:,} to {start + count - 1:,} hold {tokens.ntok:,} values for "
                              f"{count * self.ncols:,}: not one vertex a line", path=path, line=line,
                              hint="the file is corrupt, or write it again one vertex a line")
        columns, used = tokens.element(0, replace(self.vertex, count=count), True)
        if used != tokens.ntok:
            raise FormatError(f"vertices {start:,} to {start + count - 1:,} are not one a line", path=path, line=line)
        return ply._matrix([columns[a] for a in "xyz"])


def _open_xyz(path: str) -> Source:
    with open(path, "rb") as handle:
        head = np.frombuffer(bytearray(handle.read(_HEAD)), np.uint8)
    if 0 in head:
        raise FormatError("binary data (NUL bytes) in a text table", path=path, hint="not a text point file")
    lines = first_lines(head, 2)
    if not lines:
        raise _no_points(path)
    start, end, line = lines[0]
    first = bytes(head[start:end])
    second = bytes(head[lines[1][0]:lines[1][1]]) if len(lines) > 1 else b""
    commas = any(c in first for c in b",;") or b"," in second  # as scanmesh.io.xyz decides
    names, expected, pos = None, -1, start
    if _is_header(first):
        names, pos, line = _header_names(first), end + 1, line + 1
    elif extension(path) == ".pts" and second and first.strip().isdigit():
        expected, pos, line = int(first), end + 1, line + 1
    row = first_lines(head[pos:], 1) if pos < len(head) else []
    if not row:
        raise _no_points(path)
    if row[0][1] == len(head) - pos and os.path.getsize(path) > len(head):
        raise FormatError(f"the first row runs past {_HEAD:,} bytes", path=path, line=line, hint="not a point table")
    ncols = table(path, head, pos, line, max_rows=1, commas=commas, what="point")[0].shape[1]
    if ncols < 3:
        raise FormatError(f"rows have {ncols} numbers; need at least x y z", path=path, line=line)
    columns = (0, 1, 2)
    if names is not None:
        if len(names) != ncols or len(set(names)) != ncols or not {"x", "y", "z"} <= set(names):
            raise FormatError(f"column names {' '.join(names)} for rows of {ncols} numbers: need x y z once each",
                              path=path, line=line - 1)
        columns = tuple(names.index(a) for a in "xyz")
    index, every, rows, _ = _index_rows(path, pos, line, comments=True)
    if expected >= 0 and rows != expected:
        raise FormatError(f"the count line says {expected:,} points but the file holds {rows:,} rows", path=path,
                          line=line - 1, hint="the file is truncated or its count line is wrong")
    return Source(path, rows, None, None, "xyz", _Text(index, every, ncols, columns, commas))


# --------------------------------------------------------------------------- PCD


def _open_pcd(path: str) -> Source:
    _, buf = _map(path)
    h = pcd.parse_header(path, buf)
    single = [f for f, c in zip(h.fields, h.counts) if c == 1]
    if any(a not in single for a in "xyz"):
        raise FormatError(f"no x y z fields among {' '.join(h.fields)}", path=path, hint="scanmesh needs point coordinates")
    if h.points == 0:
        raise _no_points(path)
    where = [h.fields.index(a) for a in "xyz"]
    if h.encoding == "binary":
        pcd._binary_columns(path, buf, h)  # the records fit the file, nothing after them
        offsets = np.cumsum([0] + [d.itemsize * c for d, c in zip(h.dtypes, h.counts)]).tolist()
        layout = _Records(h.data_start, h.record_size, tuple((int(offsets[i]), h.dtypes[i].str) for i in where))
    elif h.encoding == "ascii":
        index, every, rows, _ = _index_rows(path, h.data_start, h.data_line + 1, comments=True)
        if rows != h.points:
            what = "more rows than" if rows > h.points else f"only {rows:,} rows for"
            raise FormatError(f"the file holds {what} the {h.points:,} points POINTS announces", path=path,
                              hint="the file is truncated or its header's POINTS is wrong")
        columns = tuple(int(np.sum(h.counts[:i])) for i in where)
        layout = _Text(index, every, int(sum(h.counts)), columns, False)
    else:
        if h.points > MAX_COMPRESSED_POINTS:
            raise UnsupportedFormatError(
                f"binary_compressed PCD of {h.points:,} points: it cannot be read by range, and is decoded whole "
                f"at every read up to {MAX_COMPRESSED_POINTS:,} points", path=path,
                hint="write it as binary PCD (or LAZ) first")
        layout = _Compressed(tuple(where))
        layout.columns(path)  # decodes: the sizes and the LZF data are checked
    return Source(path, h.points, None, None, "pcd", layout)


@dataclass(frozen=True, eq=False)
class _Compressed:
    """A binary_compressed PCD: decoded whole at each read (its LZF stream has no entry points); x y z the fields ``where``."""

    where: tuple[int, int, int]

    def columns(self, path: str) -> list[np.ndarray]:
        buf = load_bytes(path)
        return pcd._compressed_columns(path, buf, pcd.parse_header(path, buf))

    def read(self, path: str, *, start: int, count: int) -> np.ndarray:
        columns = self.columns(path)
        return ply._matrix([columns[i][start:start + count] for i in self.where])


# --------------------------------------------------------------------------- CRS


def _check_crs(sources: list[Source], given: list[str]) -> None:
    """Raise unless the sources that carry a CRS carry one CRS and none lacks it (see :func:`open_sources`)."""
    carrying = [k for k, s in enumerate(sources) if s.crs is not None]
    if not carrying:
        return
    import pyproj

    ref = carrying[0]
    ref_crs = pyproj.CRS.from_wkt(sources[ref].crs)
    lacking = next((k for k, s in enumerate(sources) if s.crs is None), None)
    if lacking is not None:
        raise InvalidDataError(f"{given[ref]} is {_crs_name(ref_crs)} but {given[lacking]} has no CRS",
                               hint="give every file of the data set its CRS, or none of them")
    for k in carrying[1:]:
        if sources[k].crs != sources[ref].crs:
            other = pyproj.CRS.from_wkt(sources[k].crs)
            if not other.equals(ref_crs, ignore_axis_order=True):  # x is east in LAS whatever the WKT's axis order
                raise InvalidDataError(f"{given[ref]} is {_crs_name(ref_crs)} but {given[k]} is {_crs_name(other)}",
                                       hint="reproject them to one CRS first")


def _crs_name(crs) -> str:
    """``EPSG:32632`` when pyproj finds the code, else the CRS's name."""
    code = crs.to_epsg()
    return f"EPSG:{code}" if code is not None else repr(crs.name)
