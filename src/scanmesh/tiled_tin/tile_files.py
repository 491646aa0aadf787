"""The files a TIN run writes: one binary PLY per tile and the JSON index, written last.

Tile file (``tile_NNNNN.ply``, binary little-endian)::

    element vertex V     double x, double y, double z, uint id   (double id from 2^32 points)
    element face F       list uchar uint vertex_indices          (rows of this file's vertices)

The vertices are the distinct input points the tile's triangles use, in increasing global
id (the point's position in the input, counted across the input files in their order);
they may include points of neighbouring tiles. The faces are the tile's triangles,
counter-clockwise seen from +z and starting at their lowest-id vertex, each written by
exactly one tile.

Index (``index.json``): ``format``, ``version``, counts (``points``, ``distinct``,
``triangles``), ``crs`` (WKT or null), ``bounds`` [xmin, ymin, xmax, ymax], ``inputs``
and ``tiles`` — per tile its ``file``, ``region`` (the rectangle whose points it owns),
``bounds`` (of its triangles), ``vertices``, ``triangles`` and ``spacing`` (the median
horizontal edge length of its triangles, each shared edge counted twice, the upper of the
two middle lengths when their number is even; metres).
"""

from __future__ import annotations

import json
import os

import numpy as np

from ..errors import FormatError
from ..io.atomic import atomic_output

FORMAT = "scanmesh-tin"
VERSION = 1
INDEX_NAME = "index.json"
FACE_BYTES = 13  # one face record: a uchar count and three uint


def tile_name(k: int) -> str:
    return f"tile_{k:05d}.ply"


def id_dtype(points: int) -> np.dtype:
    """The dtype of the ``id`` property for a data set of ``points`` input points."""
    return np.dtype("<u4") if points < 2**32 else np.dtype("<f8")


def vertex_rows(count: int, points: int) -> np.ndarray:
    """An empty ``(count,)`` array of a tile file's vertex records (``x, y, z, id``), for a data set of ``points`` input points."""
    return np.empty(count, [("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("id", id_dtype(points))])


def write_tile(path, rows: np.ndarray, faces: np.ndarray) -> None:
    """Write one tile file atomically: the vertex records ``rows`` (:func:`vertex_rows`,
    increasing ``id``) and the packed face records ``faces (13 F,) uint8`` (``list uchar
    uint`` rows of ``rows``)."""
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment scanmesh tin tile\n"
        f"element vertex {len(rows)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"property {'uint' if rows.dtype['id'].kind == 'u' else 'double'} id\n"
        f"element face {len(faces) // FACE_BYTES}\nproperty list uchar uint vertex_indices\nend_header\n"
    ).encode("ascii")
    with atomic_output(path) as handle:
        handle.write(header)
        handle.write(rows.data)
        handle.write(faces.data)


def read_tile(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ids (V,) int64, xyz (V, 3) float64, faces (F, 3) int64)`` of a tile file (faces index ``ids``)."""
    path = os.fspath(path)
    with open(path, "rb") as handle:
        head = handle.read(4096)
    end = head.find(b"end_header\n")
    if not head.startswith(b"ply\n") or end < 0:
        raise FormatError("not a scanmesh tin tile (no PLY header)", path=path)
    words = [line.split() for line in head[:end].decode("ascii").splitlines()]
    counts = {w[1]: int(w[2]) for w in words if w[0] == "element"}
    idt = "<u4" if ["property", "uint", "id"] in words else "<f8"
    start = end + len(b"end_header\n")
    v, f = counts.get("vertex", 0), counts.get("face", 0)
    row = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("id", idt)])
    data = np.fromfile(path, np.uint8, offset=start)
    if data.size != v * row.itemsize + f * FACE_BYTES:
        raise FormatError(f"tile holds {data.size} bytes after its header, {v} vertices and {f} faces need {v * row.itemsize + f * FACE_BYTES}", path=path)
    rows = data[: v * row.itemsize].view(row)
    xyz = np.column_stack([rows["x"], rows["y"], rows["z"]])
    faces = data[v * row.itemsize :].reshape(f, FACE_BYTES)[:, 1:].copy().view("<u4").astype(np.int64)
    return rows["id"].astype(np.int64), xyz, faces


def write_index(folder, index: dict) -> None:
    """Write ``index.json`` into ``folder`` atomically; ``format`` and ``version`` are added."""
    body = {"format": FORMAT, "version": VERSION, **index}
    with atomic_output(os.path.join(os.fspath(folder), INDEX_NAME)) as handle:
        handle.write(json.dumps(body, indent=1).encode("utf-8") + b"\n")


def read_index(folder_or_file) -> dict:
    """The index of a TIN output folder (or the index file itself); FormatError when it is not one."""
    path = os.fspath(folder_or_file)
    if os.path.isdir(path):
        path = os.path.join(path, INDEX_NAME)
    try:
        with open(path, encoding="utf-8") as handle:
            index = json.load(handle)
    except FileNotFoundError:
        raise FormatError("no TIN index here (a run that failed or did not finish writes none)", path=path, hint="run scanmesh tin again") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"not a TIN index: {exc}", path=path) from None
    if not isinstance(index, dict) or index.get("format") != FORMAT:
        raise FormatError("not a scanmesh TIN index", path=path)
    if index.get("version") != VERSION:
        raise FormatError(f"TIN index version {index.get('version')} is not {VERSION}", path=path, hint="rerun with this scanmesh")
    return index
