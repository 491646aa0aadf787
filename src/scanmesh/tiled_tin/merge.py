"""``--merge``: one PLY of a TIN's every point and triangle, written without holding it in memory."""

from __future__ import annotations

import os

import numpy as np

from ..errors import ScanmeshError
from ..io.atomic import atomic_output
from .tile_files import read_tile

_BLOCK = 1 << 26  # bytes copied at a time


def merge_tiles(folder: str, index: dict, vertices: str, out_path: str) -> None:
    """Write ``out_path``: every input point as a vertex (``double x y z``, input order, the
    input's own coordinates, duplicates included), then the tiles' triangles as
    ``list uchar uint`` rows of global ids, tile after tile. ``vertices`` is the flat float64
    file of the input points the run wrote."""
    n, m = int(index["points"]), int(index["triangles"])
    if n >= 2**32:
        raise ScanmeshError(f"a merged PLY indexes at most 2^32 - 1 vertices; this survey has {n}", path=out_path, hint="use the tiles")
    if os.path.getsize(vertices) != 24 * n:
        raise ScanmeshError(f"the run's vertex file holds {os.path.getsize(vertices)} bytes, not {24 * n}", path=vertices)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment scanmesh tin\n"
        f"element vertex {n}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {m}\nproperty list uchar uint vertex_indices\nend_header\n"
    ).encode("ascii")
    with atomic_output(out_path) as handle:
        handle.write(header)
        handle.flush()
        copy_bytes(vertices, handle.fileno(), 24 * n, len(header))
        handle.seek(len(header) + 24 * n)
        for entry in index["tiles"]:
            ids, _, faces = read_tile(os.path.join(folder, entry["file"]))
            packed = np.empty(len(faces), [("n", "u1"), ("v", "<u4", (3,))])
            packed["n"] = 3
            packed["v"] = ids[faces]
            handle.write(packed)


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
