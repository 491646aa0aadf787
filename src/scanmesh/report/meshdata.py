"""Meshes for the report's WebGL viewer: decimated when huge, written as a small script.

Chromium refuses ``fetch()`` of ``file://`` URLs, so the viewer cannot load mesh files
from an offline report; a ``<script src="mesh/NAME.js">`` is allowed, so each mesh is a
script that hands its buffers (base64 of little-endian float32 positions and uint32
indices) to ``scanmeshViewer.receive``.
"""

from __future__ import annotations

import base64
import json
import os

import numpy as np

from ..geometry import Mesh
from ..io.atomic import atomic_output


def cluster_decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation: ``(vertices (k, 3) float64, faces (f, 3) int64)`` with ``f <= max_faces``.

    Only vertices used by a face are kept, in their order. Vertices are snapped to a cubic grid (each occupied cell becomes the mean of its
    vertices), faces whose corners fall in fewer than three cells are dropped, and
    repeated faces are kept once. The cell starts at the median nearest-neighbour spacing
    times sqrt(2 vertices / max_faces), both of the distinct vertex positions, and grows
    (at most 3 times, by 1.25 each) until the face
    budget is met; a mesh of long crossing faces (the generic Delaunay of a whole
    object) that still has too many then keeps an evenly spaced subset of them. Good
    enough for a preview; not a topology-preserving simplification.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    if len(F) <= max_faces:
        return _compact(V, F)
    from scipy.spatial import cKDTree

    from ..distinct import distinct_points

    # on a surface sampled every s, cells of h keep about n (s / h)^2 vertices, twice as many faces;
    # n and s of the distinct positions: an unwelded mesh (one vertex per face corner) repeats each vertex
    used, _ = distinct_points(V[np.unique(F)])
    sample = used[:: max(1, len(used) // 5000)]
    spacing = float(np.median(cKDTree(used).query(sample, k=2)[0][:, 1])) if len(used) > 1 else 0.0
    cell = (spacing or float(np.ptp(used, axis=0).max()) or 1.0) * np.sqrt(2.0 * len(used) / max_faces)
    lo = V.min(axis=0)
    for attempt in range(4):
        keys = np.floor((V - lo) / cell).astype(np.int64)
        _, label, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        label = label.reshape(-1)
        centres = np.stack([np.bincount(label, V[:, a], minlength=len(counts)) for a in range(3)], axis=1) / counts[:, None]
        G = label[F]
        good = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
        G = G[good]
        # one face per vertex set and orientation: rotate each face to start at its smallest index
        start = np.argmin(G, axis=1)
        G = np.take_along_axis(G, (start[:, None] + np.arange(3)) % 3, axis=1)
        G = np.unique(G, axis=0)
        if len(G) <= max_faces or attempt == 3:
            break
        cell *= 1.25
    if len(G) > max_faces:
        G = G[np.linspace(0, len(G) - 1, max_faces).astype(np.int64)]
    return _compact(centres, G)


def _compact(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    used = np.unique(F)
    remap = np.full(len(V), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[F]


# rotations taking each render "up" axis to the viewer's +y, keeping the front view in front
_TO_Y_UP = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "x": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}


def write_mesh_script(
    path: str | os.PathLike,
    mesh: Mesh,
    key: str,
    label: str,
    *,
    max_faces: int,
    display: np.ndarray | None = None,
    up: str = "y",
    view: tuple[float, float] = (35.0, 25.0),
) -> dict:
    """Write ``mesh`` as a viewer script at ``path`` (atomically); return what was written.

    ``key``: the viewer's id for the mesh; ``label``: the text its menu shows;
    ``display (3, 3)``: rotation applied first; ``up``, ``view``: as for
    :func:`scanmesh.render`, so the viewer opens on the same view as the pictures.
    Coordinates are centred on the bounding box before the float32 conversion. The
    result dict has ``vertices``, ``faces`` (as written) and ``decimated_from`` (faces
    before decimation, or None).
    """
    rotation = _TO_Y_UP[up] @ (np.eye(3) if display is None else np.asarray(display, dtype=np.float64))
    V = mesh.vertices @ rotation.T
    V, F = cluster_decimate(V, mesh.faces, max_faces)
    centre = 0.5 * (V.min(axis=0) + V.max(axis=0)) if len(V) else np.zeros(3)
    positions = np.ascontiguousarray(V - centre, dtype="<f4")
    indices = np.ascontiguousarray(F, dtype="<u4")
    info = {
        "vertices": len(positions),
        "faces": len(indices),
        "decimated_from": len(mesh.faces) if len(indices) < len(mesh.faces) else None,
    }
    payload = {
        "label": label,
        **info,
        "view": [float(view[0]), float(view[1])],
        "positions": base64.b64encode(positions.tobytes()).decode("ascii"),
        "indices": base64.b64encode(indices.tobytes()).decode("ascii"),
    }
    with atomic_output(path) as handle:
        handle.write(f"scanmeshViewer.receive({json.dumps(key)}, {json.dumps(payload)});\n".encode("ascii"))
    return info
