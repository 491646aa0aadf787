"""``--merge``: one PLY of a TIN's every point and triangle, written without holding it in memory."""

from __future__ import annotations

import os

from ..errors import ScanmeshError
from ..io.atomic import atomic_output
from .tile_files import FACE_BYTES

_BLOCK = 1 << 26  # bytes copied at a time


def check_mergeable(points: int, out_path) -> None:
    """ScanmeshError when a merged PLY cannot index ``points`` vertices (its ids are uint)."""
    if points >= 2**32:
        raise ScanmeshError(f"a merged PLY indexes at most 2^32 - 1 vertices; this survey has {points}", path=out_path, hint="use the tiles")


def merge_tiles(index: dict, vertices: str, pieces: list[str], out_path: str) -> None:
    """Write ``out_path``: every input point as a vertex (``double x y z``, input order, the
    input's own coordinates, duplicates included), then the tiles' triangles as
    ``list uchar uint`` rows of global ids, tile after tile. ``vertices`` is the flat float64
    file of the input points the run wrote; ``pieces`` the files of the tiles' face records
    in global ids, one per tile of the index, in its order. Both are copied, not decoded."""
    n, m = int(index["points"]), int(index["triangles"])
    check_mergeable(n, out_path)
    _check_size(vertices, 24 * n)
    for piece, entry in zip(pieces, index["tiles"], strict=True):
        _check_size(piece, FACE_BYTES * entry["triangles"])
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment scanmesh tin\n"
        f"element vertex {n}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {m}\nproperty list uchar uint vertex_indices\nend_header\n"
    ).encode("ascii")
    with atomic_output(out_path) as handle:
        handle.write(header)
        handle.flush()
        at = len(header)
        for name, size in [(vertices, 24 * n), *((p, FACE_BYTES * e["triangles"]) for p, e in zip(pieces, index["tiles"]))]:
            copy_bytes(name, handle.fileno(), size, at)
            at += size


def _check_size(path: str, size: int) -> None:
    if os.path.getsize(path) != size:
        raise ScanmeshError(f"the run's file holds {os.path.getsize(path)} bytes, not {size}", path=path)


def copy_bytes(src: str, fd: int, size: int, at: int) -> None:
    """Copy the first ``size`` bytes of the file ``src`` into the open file ``fd`` from byte ``at``
    (its offset unchanged): in the kernel (``copy_file_range``) where it can, else by blocks."""
    src_fd = os.open(src, os.O_RDONLY)
    try:
        done = 0
        while done < size:
            step = min(size - done, _BLOCK)
            try:
                k = os.copy_file_range(src_fd, fd, step, done, at + done)
            except (AttributeError, OSError):  # no such call here, or not between these file systems
                k = os.pwrite(fd, os.pread(src_fd, step, done), at + done)
            if k == 0:
                raise ScanmeshError(f"the file ends at byte {done:,}, before {size:,}", path=src)
            done += k
    finally:
        os.close(src_fd)
