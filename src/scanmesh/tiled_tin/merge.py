"""``--merge``: stream a TIN's tiles into one PLY without holding it in memory."""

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
    with atomic_output(out_path) as handle, open(vertices, "rb") as src:
        handle.write(header)
        while block := src.read(_BLOCK):
            handle.write(block)
        for entry in index["tiles"]:
            ids, _, faces = read_tile(os.path.join(folder, entry["file"]))
            packed = np.empty(len(faces), [("n", "u1"), ("v", "<u4", (3,))])
            packed["n"] = 3
            packed["v"] = ids[faces]
            handle.write(packed.tobytes())
