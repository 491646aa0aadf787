"""LAS / LAZ airborne and terrestrial LiDAR point clouds, read through laspy (extra ``scanmesh[las]``).

Points are float64 from the scaled integers, ``x = X * scale_x + offset_x`` (laspy
computes exactly that), in the file's coordinates (no shift). ``intensity``,
``classification``, ``return_number``, ``number_of_returns`` (and ``gps_time`` when the
point format has it) become attributes; RGB, stored as 16-bit, becomes 8-bit colours
(``round(v * 255 / 65535)``; files that store 8-bit values in the 16-bit fields, all
<= 255, are taken as they are).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import FormatError, MissingDependencyError
from .validate import finish

_ATTRIBUTES = ("intensity", "classification", "return_number", "number_of_returns", "gps_time")
_HINT = "pip install scanmesh[las]"


def _laspy(path):
    try:
        import laspy
    except ImportError:
        raise MissingDependencyError("reading LAS/LAZ needs laspy (and lazrs for LAZ)", path=path, hint=_HINT) from None
    return laspy


# Minimum point record sizes of LAS point formats 0..10 (bytes).
_RECORD = (20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67)
_HEADER = {0: 227, 1: 227, 2: 227, 3: 235, 4: 375}  # the header's size by minor version
_VLR, _EVLR = 54, 60  # bytes of a VLR / extended VLR header
# The most points LASzip fits in one compressed byte: 566 measured here (identical points,
# 1e6-point chunks; 148 with the default 50,000-point chunks). A chunk table or chunk size
# that needs more is corrupt, and is refused before the decoder allocates for it.
MAX_POINTS_PER_BYTE = 1024


def _u(data: bytes, at: int, size: int) -> int:
    return int.from_bytes(data[at:at + size], "little")


def _bad(path, message: str, *, offset: int | None = None):
    return FormatError(message, path=path, offset=offset, hint="the file is truncated or corrupt")


def _check_header(path) -> _Chunks | None:
    """Check the LAS header, its VLRs and EVLRs, and for LAZ the chunk table, before laspy reads them.

    For LAZ, the chunks to decode (:class:`_Chunks`); None for uncompressed data.
    Everything laspy and lazrs size an allocation or a loop by is checked against the
    file's size first: the header and VLR sizes, the point offset, the VLR and EVLR
    counts and lengths, the point count times the record size (LAS), and for LAZ the
    laszip VLR, the chunk table's offset and chunk count, and each chunk's bytes and
    points (see :func:`_check_chunks`).
    """
    size = os.path.getsize(path)
    with open(path, "rb") as handle:
        head = handle.read(375)
        if head[:4] != b"LASF":
            raise FormatError("not a LAS file (it does not start with the LASF signature)", path=path)
        if len(head) < 227:
            raise FormatError(f"LAS header truncated: {len(head)} bytes, a LAS header has at least 227", path=path,
                              hint="the file is truncated")
        major, minor = head[24], head[25]
        if major != 1 or minor not in _HEADER:
            raise _bad(path, f"LAS version {major}.{minor} in the header; scanmesh reads LAS 1.0 to 1.4", offset=24)
        header_size, offset, n_vlrs = _u(head, 94, 2), _u(head, 96, 4), _u(head, 100, 4)
        if len(head) < _HEADER[minor]:
            raise _bad(path, f"LAS {major}.{minor} header truncated: {len(head)} bytes of {_HEADER[minor]}")
        if not _HEADER[minor] <= header_size <= offset <= size:
            raise _bad(path, f"header size {header_size:,} and point data offset {offset:,} do not fit a LAS "
                             f"{major}.{minor} file of {size:,} bytes (header at least {_HEADER[minor]})", offset=94)
        point_format, record = head[104], _u(head, 105, 2)
        compressed = bool(point_format & 0x80) or bool(point_format & 0x40)
        fmt_id = point_format & 0x3F
        if fmt_id >= len(_RECORD) or record < _RECORD[fmt_id]:
            raise _bad(path, f"point format {fmt_id} with {record}-byte records is not a LAS point format", offset=104)
        count = _u(head, 247, 8) if minor >= 4 else _u(head, 107, 4)  # what laspy takes
        handle.seek(header_size)
        vlrs = handle.read(offset - header_size)
        laszip = _walk_vlrs(path, vlrs, n_vlrs, header_size)
        if minor >= 4:
            _check_evlrs(path, handle, _u(head, 235, 8), _u(head, 243, 4), offset, size)
        if not compressed:
            if offset + count * record > size:
                raise FormatError(
                    f"header claims {count:,} points of {record} bytes after byte {offset:,} but the file has {size:,} bytes",
                    path=path,
                    hint="the file is truncated",
                )
            return None
        if laszip is None:
            raise _bad(path, "compressed points but no laszip VLR describing them")
        return _check_chunks(path, handle, laszip, record=record, count=count, offset=offset, size=size)


def _walk_vlrs(path, vlrs: bytes, n_vlrs: int, start: int) -> tuple[bytes, int] | None:
    """Walk ``n_vlrs`` VLRs in the bytes between the header and the points; the laszip VLR's record and offset."""
    at, laszip = 0, None
    for k in range(n_vlrs):
        if at + _VLR > len(vlrs):
            raise _bad(path, f"header claims {n_vlrs:,} VLRs but VLR {k + 1} does not fit before the point data "
                             f"at byte {start + len(vlrs):,}", offset=start + at)
        length = _u(vlrs, at + 20, 2)
        if at + _VLR + length > len(vlrs):
            raise _bad(path, f"VLR {k + 1} of {n_vlrs:,} ({length:,} bytes) runs past the start of the point data "
                             f"at byte {start + len(vlrs):,}", offset=start + at + 20)
        if vlrs[at + 2:at + 18].rstrip(b"\0") == b"laszip encoded" and _u(vlrs, at + 18, 2) == 22204:
            laszip = (vlrs[at + _VLR:at + _VLR + length], start + at + _VLR)
        at += _VLR + length
    return laszip


# Bytes of the laszip item types of fixed size: Point10, GpsTime, RGB12, Wavepacket13, Point14,
# RGB14, RGBNIR14, Wavepacket14 (Byte and Byte14, types 0 and 14, take the size the VLR gives).
_ITEM_SIZE = {6: 20, 7: 8, 8: 6, 9: 29, 10: 30, 11: 6, 12: 8, 13: 29}
# Layers per laszip item in a layered (LAS 1.4, compressor 3) chunk, by item type:
# Point14 9 (channel/returns/xy, z, classification, flags, intensity, scan angle, user
# data, point source, gps time), RGB14 1, RGBNIR14 2, Wavepacket14 1, Byte14 one per byte.
_LAYERS = {10: 9, 11: 1, 12: 2, 13: 1}


def _check_layers(path, handle, vlr: bytes, n_items: int, *, record: int, start: int, chunk_bytes: list[int]) -> None:
    """Check each layered chunk's layer sizes against the chunk's bytes (lazrs allocates each layer's size).

    A layered chunk holds its first point raw (``record`` bytes), the chunk's point
    count (uint32), one uint32 size per layer of every item, then the layers.
    """
    layers = 0
    for i in range(n_items):
        kind, size = _u(vlr, 34 + 6 * i, 2), _u(vlr, 34 + 6 * i + 2, 2)
        if kind == 14:
            layers += size
        elif kind in _LAYERS:
            layers += _LAYERS[kind]
        else:
            return  # not a layered item: lazrs refuses the file before reading any layer
    head = record + 4 + 4 * layers
    at = start
    for k, size in enumerate(chunk_bytes):
        if size < head:
            raise _bad(path, f"LAZ chunk {k + 1} of {len(chunk_bytes):,} has {size:,} bytes, too few for its "
                             f"{layers} layer sizes", offset=at)
        handle.seek(at + record + 4)
        sizes = np.frombuffer(handle.read(4 * layers), dtype="<u4")
        if len(sizes) < layers or head + int(sizes.sum(dtype=np.int64)) > size:
            raise _bad(path, f"LAZ chunk {k + 1} of {len(chunk_bytes):,}: its layers claim "
                             f"{int(sizes.sum(dtype=np.int64)):,} bytes in a {size:,}-byte chunk", offset=at + record + 4)
        at += size


def _check_evlrs(path, handle, first: int, n: int, offset: int, size: int) -> None:
    at = first
    for k in range(n):
        if at < offset or at + _EVLR > size:
            raise _bad(path, f"header claims {n:,} extended VLRs from byte {first:,} but EVLR {k + 1} "
                             f"does not fit in the file's {size:,} bytes", offset=235)
        handle.seek(at + 20)
        length = _u(handle.read(8), 0, 8)
        if at + _EVLR + length > size:
            raise _bad(path, f"extended VLR {k + 1} of {n:,} claims {length:,} bytes past the end of the file", offset=at + 20)
        at += _EVLR + length


@dataclass(frozen=True)
class _Chunks:
    """What lazrs decodes: the laszip VLR's record, the first chunk's byte offset, and each chunk's
    ``(points, bytes)`` up to the header's point count (the last one holds what remains of it)."""

    vlr: bytes
    start: int
    table: list[tuple[int, int]]

    @property
    def points(self) -> int:
        return sum(p for p, _ in self.table)


def _check_chunks(path, handle, laszip: tuple[bytes, int], *, record: int, count: int, offset: int, size: int) -> _Chunks:
    """Check the laszip VLR and the chunk table against the file before lazrs reads them.

    The laszip VLR: compressor (2 pointwise-chunked, 3 layered-chunked: the ones lazrs
    decodes), chunk size (points per chunk, or 2^32-1 for variable-sized chunks), the
    items, whose sizes add up to the point record. The point data starts with the
    chunk table's offset (int64; when it does not point past itself, the file's last 8
    bytes hold it, as a streaming writer leaves it); the table has a version (uint32), a
    chunk count (uint32) and arithmetic-coded entries (bytes, and points for variable
    chunks). lazrs sizes its table by the chunk count and its buffers by the entries and
    the chunk size, so: every chunk takes at least a byte, the chunks' bytes fit between
    the offset and the table, no chunk holds more than MAX_POINTS_PER_BYTE points per
    byte, and the chunks hold the header's point count.
    """
    vlr, at = laszip
    if len(vlr) < 34:
        raise _bad(path, f"laszip VLR of {len(vlr)} bytes; it has at least 34", offset=at)
    compressor, chunk_size, n_items = _u(vlr, 0, 2), _u(vlr, 12, 4), _u(vlr, 32, 2)
    if compressor not in (2, 3):
        raise _bad(path, f"laszip compressor {compressor}; scanmesh decodes chunked LAZ (compressor 2 or 3)", offset=at)
    if len(vlr) < 34 + 6 * n_items or n_items == 0:
        raise _bad(path, f"laszip VLR lists {n_items:,} items in {len(vlr)} bytes", offset=at + 32)
    for i in range(n_items):  # lazrs sizes each item by its type, not by the size the VLR gives
        kind, item_size = _u(vlr, 34 + 6 * i, 2), _u(vlr, 34 + 6 * i + 2, 2)
        if _ITEM_SIZE.get(kind, item_size) != item_size or item_size == 0:
            raise _bad(path, f"laszip item {i + 1} (type {kind}) of {item_size} bytes; that type has "
                             f"{_ITEM_SIZE.get(kind, 'at least 1')}", offset=at + 34 + 6 * i)
    item_bytes = sum(_u(vlr, 34 + 6 * i + 2, 2) for i in range(n_items))
    if item_bytes != record:
        raise _bad(path, f"laszip items of {item_bytes} bytes for {record}-byte point records", offset=at + 34)
    variable = chunk_size == 0xFFFFFFFF
    if chunk_size == 0:
        raise _bad(path, "laszip chunk size 0", offset=at + 12)
    if offset + 8 > size:
        raise _bad(path, f"no room for the chunk table offset after byte {offset:,}", offset=offset)
    handle.seek(offset)
    table = int.from_bytes(handle.read(8), "little", signed=True)
    if table <= offset:
        handle.seek(size - 8)
        table = int.from_bytes(handle.read(8), "little", signed=True)
    start = offset + 8  # the first chunk
    if not start <= table <= size - 8:
        raise _bad(path, f"LAZ chunk table offset {table:,} is outside the point data (bytes {start:,} to {size - 8:,})",
                   offset=offset)
    handle.seek(table)
    n_chunks = _u(handle.read(8), 4, 4)
    available = table - start
    if n_chunks > available or (n_chunks == 0 and count > 0):
        raise _bad(path, f"LAZ chunk table lists {n_chunks:,} chunks for {count:,} points in {available:,} bytes",
                   offset=table + 4)
    if n_chunks == 0:
        return _Chunks(vlr, offset + 8, [])
    try:
        import lazrs
    except ImportError:
        raise MissingDependencyError("reading LAZ needs a LAZ backend (lazrs)", path=path, hint=_HINT) from None
    handle.seek(offset)
    try:
        entries = lazrs.read_chunk_table(handle, lazrs.LazVlr(vlr))
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:  # noqa: BLE001 - lazrs's own error types, or a Rust panic; all mean "damaged"
        raise _bad(path, "its LAZ chunk table does not decode", offset=table) from None
    chunk_bytes = [b for _, b in entries]
    points = [p for p, _ in entries]
    if len(entries) != n_chunks or min(chunk_bytes) < 1 or sum(chunk_bytes) > available:
        raise _bad(path, f"LAZ chunk table: {len(entries):,} chunks of {sum(chunk_bytes):,} bytes "
                         f"in {available:,} bytes of point data", offset=table)
    if variable:
        if any(p > MAX_POINTS_PER_BYTE * b for p, b in entries):
            raise _bad(path, "LAZ chunk table: a chunk holds more points than its bytes can encode", offset=table)
        held = sum(points)
    else:
        if chunk_size > MAX_POINTS_PER_BYTE * sum(chunk_bytes):
            raise _bad(path, f"laszip chunk size {chunk_size:,} points for {sum(chunk_bytes):,} bytes of chunks",
                       offset=at + 12)
        held = chunk_size * n_chunks
    if compressor == 3:
        _check_layers(path, handle, vlr, n_items, record=record, start=start, chunk_bytes=chunk_bytes)
    most = min(held, MAX_POINTS_PER_BYTE * sum(chunk_bytes))
    if count > most:
        raise FormatError(f"header claims {count:,} points but the LAZ chunks hold at most {most:,}",
                          path=path, hint="the file is truncated or its header is wrong")
    # The header's count, chunk by chunk: lazrs then decodes each chunk's points exactly into
    # the output (its streaming reader also sized a buffer by the whole chunk size).
    decode, left = [], count
    for p, b in entries:
        if left == 0:
            break
        decode.append((min(p if variable else chunk_size, left), b))
        left -= decode[-1][0]
    return _Chunks(vlr, start, decode)


_CHUNK = 1_000_000  # LAS points read at a time


def _cause(exc: BaseException) -> str:
    """Our words for what a laspy/lazrs exception means (their text is not shown)."""
    text = str(exc).lower()
    if "fill whole buffer" in text or "eof" in text or "end of" in text or "truncat" in text:
        return "the point data ends before the header's point count"
    if "chunk" in text:
        return "its chunk table is damaged"
    return "the data does not decode"


def _colors(las) -> np.ndarray | None:
    names = set(las.point_format.dimension_names)
    if not {"red", "green", "blue"} <= names:
        return None
    rgb = np.stack([np.asarray(las[c], dtype=np.uint32) for c in ("red", "green", "blue")], axis=1)
    if rgb.size and rgb.max() > 255:
        rgb = (rgb * 255 + 32767) // 65535
    return rgb.astype(np.uint8)


def _decode_laz(path, laspy, chunks: _Chunks):
    """The LAS header and the decoded point records (a structured array) of a checked LAZ file.

    The chunks' bytes are read at once and lazrs decodes them on all cores into an output
    of exactly the header's point count (as fast as laspy's reader: 0.38 s for 1e6
    points here, and no buffer sized by the chunk size).
    """
    import lazrs

    with open(path, "rb") as handle:
        header = laspy.LasHeader.read_from(handle)
        handle.seek(chunks.start)
        data = handle.read(sum(b for _, b in chunks.table))
    record = header.point_format.size
    out = np.empty(chunks.points * record, dtype=np.uint8)
    if chunks.table:
        lazrs.decompress_points_with_chunk_table(data, chunks.vlr, out, chunks.table)
    return header, laspy.PackedPointRecord.from_buffer(out, header.point_format).array


def read(path, *, drop_invalid: bool = False):
    """Read a LAS or LAZ file: a :class:`~scanmesh.geometry.PointCloud`.

    ``metadata``: ``format`` "las"/"laz", ``encoding`` "binary"/"laz", ``version``,
    ``point_format``, ``scales``, ``offsets``. Raises :class:`MissingDependencyError`
    without laspy and :class:`FormatError` for an unreadable file.
    """
    laspy = _laspy(path)
    chunks = _check_header(path)
    compressed = chunks is not None
    try:
        if compressed:
            header, array = _decode_laz(path, laspy, chunks)
        else:
            # Chunked, so a header that lies about its point count costs memory only for points read.
            with laspy.open(path) as reader:
                header = reader.header
                array = np.concatenate([c.array for c in reader.chunk_iterator(_CHUNK)] or [np.empty(0)])
    except MemoryError:
        raise FormatError("not enough memory to decode the points", path=path) from None
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - laspy and lazrs raise many types (a Rust panic is a BaseException); all mean "cannot read"
        if isinstance(exc, laspy.errors.LazError) and "backend" in str(exc).lower():
            raise MissingDependencyError("reading LAZ needs a LAZ backend (lazrs)", path=path, hint=_HINT) from None
        what = "LAZ point data cannot be decompressed" if compressed else "not a readable LAS file"
        raise FormatError(f"{what}: {_cause(exc)}", path=path, hint="the file is truncated or corrupt") from None
    if not len(array):
        raise FormatError("the file holds no points", path=path)
    las = laspy.ScaleAwarePointRecord(array, header.point_format, header.scales, header.offsets)
    points = np.stack([np.asarray(las.x, dtype=np.float64), np.asarray(las.y, dtype=np.float64),
                       np.asarray(las.z, dtype=np.float64)], axis=1)
    names = set(las.point_format.dimension_names)
    attributes = {name: np.asarray(las[name]) for name in _ATTRIBUTES if name in names}
    metadata = {
        "format": "laz" if compressed else "las",
        "encoding": "laz" if compressed else "binary",
        "version": f"{header.version.major}.{header.version.minor}",
        "point_format": int(header.point_format.id),
        "scales": np.asarray(header.scales, dtype=np.float64).tolist(),
        "offsets": np.asarray(header.offsets, dtype=np.float64).tolist(),
    }
    return finish(path, points, colors=_colors(las), attributes=attributes, metadata=metadata, drop_invalid=drop_invalid)
