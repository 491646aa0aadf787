"""Meshes and point clouds for the WebGL viewer: reduced when huge, written as a small script.

Chromium refuses ``fetch()`` of ``file://`` URLs, so the viewer cannot load mesh files
from an offline page; a ``<script src="mesh/NAME.js">`` (or an inline script) is allowed,
so each mesh or cloud is a script that hands its buffers to ``scanmeshViewer.receive``:
base64 of little-endian float32 positions, uint32 indices (meshes), uint8 RGB colours
and int8 normals (clouds; the viewer computes a mesh's normals from its faces), when
the object has them.
"""

from __future__ import annotations

import base64
import json
import os
from importlib import resources

import numpy as np

from ..distinct import sorted_unique
from ..geometry import Mesh, PointCloud
from ..io.atomic import atomic_output


def viewer_source() -> str:
    """The text of ``viewer.js``, the viewer every page of the report and ``scanmesh view`` runs."""
    return resources.files(__package__).joinpath("viewer.js").read_text(encoding="utf-8")


def clusters(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering to a face budget: ``(label (n,) int64, faces (f, 3) int64)``, ``f <= max_faces``.

    ``label[i]``: the cluster of vertex ``i``; the faces are over clusters. A mesh within
    the budget is its own clustering (every vertex its own cluster, the faces as given).
    Otherwise vertices are snapped to a cubic grid (one cluster per occupied cell), faces
    whose corners fall in fewer than three cells are dropped, and repeated faces are kept
    once. The cell starts at the median nearest-neighbour spacing times
    sqrt(2 vertices / max_faces), both of the distinct vertex positions used by faces, and
    grows (at most 3 times, by 1.25 each) until the face budget is met; a mesh of long
    crossing faces (the generic Delaunay of a whole object) that still has too many then
    keeps an evenly spaced subset of them.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    if len(F) <= max_faces:
        return np.arange(len(V), dtype=np.int64), F
    from scipy.spatial import cKDTree

    from ..distinct import distinct_points

    # on a surface sampled every s, cells of h keep about n (s / h)^2 vertices, twice as many faces;
    # n and s of the distinct positions: an unwelded mesh (one vertex per face corner) repeats each vertex
    used, _ = distinct_points(V[sorted_unique(F)])
    sample = used[:: max(1, len(used) // 5000)]
    spacing = float(np.median(cKDTree(used).query(sample, k=2)[0][:, 1])) if len(used) > 1 else 0.0
    cell = (spacing or float(np.ptp(used, axis=0).max()) or 1.0) * np.sqrt(2.0 * len(used) / max_faces)
    lo = V.min(axis=0)
    for attempt in range(4):
        keys = np.floor((V - lo) / cell).astype(np.int64)
        _, label = np.unique(keys, axis=0, return_inverse=True)
        label = label.reshape(-1)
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
    return label, G


def cluster_means(values: np.ndarray, label: np.ndarray) -> np.ndarray:
    """``(k, d) float64``: the mean of the rows of ``values (n, d)`` in each cluster ``0 .. k-1`` of ``label (n,)``."""
    counts = np.bincount(label)
    return np.stack([np.bincount(label, values[:, a], minlength=len(counts)) for a in range(values.shape[1])], axis=1) / counts[:, None]


def cluster_decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation: ``(vertices (k, 3) float64, faces (f, 3) int64)`` with ``f <= max_faces``.

    Only vertices used by a face are kept, in their order; each cluster of
    :func:`clusters` becomes the mean of its vertices. Good enough for a preview; not a
    topology-preserving simplification.
    """
    V = np.asarray(vertices, dtype=np.float64)
    label, G = clusters(V, faces, max_faces)
    used, F = _compact(G)
    return cluster_means(V, label)[used], F


def _compact(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(used, faces)``: the vertices ``F`` uses, ascending, and ``F`` renumbered over them."""
    used = sorted_unique(F)
    remap = np.full(int(used[-1]) + 1 if len(used) else 0, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return used, remap[F]


# rotations taking each render "up" axis to the viewer's +y, keeping the front view in front
_TO_Y_UP = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "x": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}


def _b64(array: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def viewer_data(
    obj: Mesh | PointCloud,
    label: str,
    *,
    max_faces: int,
    max_points: int,
    display: np.ndarray | None = None,
    up: str = "y",
    view: tuple[float, float] = (35.0, 25.0),
) -> dict:
    """What the viewer's ``receive`` takes for ``obj``: a JSON-ready dict.

    A :class:`Mesh` with faces is drawn as triangles, decimated to ``max_faces``
    (:func:`cluster_decimate`; its colours averaged over each cluster); a
    :class:`PointCloud` (or a mesh without faces: its vertices) as points, at most
    about ``max_points`` of them (:func:`~scanmesh.report.datasets.subsample`: every
    s-th row and column of an organized cloud, else a seeded random subset in order),
    with its colours and normals. ``display (3, 3)``: rotation applied first; ``up``,
    ``view``: as for :func:`scanmesh.render`. Coordinates are centred on the bounding
    box before the float32 conversion.

    The dict has ``label``, ``kind`` ("mesh" or "points"), ``view``, the base64 buffers
    (``positions``; ``indices`` for a mesh; ``colors``, ``normals`` when there are any),
    and the counts: ``vertices``, ``faces``, ``decimated_from`` (faces before decimation,
    or None) for a mesh; ``points``, ``sampled_from`` (points before sampling, or None)
    for a cloud.
    """
    rotation = _TO_Y_UP[up] @ (np.eye(3) if display is None else np.asarray(display, dtype=np.float64))
    colors = normals = indices = None
    if isinstance(obj, Mesh) and len(obj.faces):
        label_of, G = clusters(obj.vertices, obj.faces, max_faces)
        used, F = _compact(G)
        V = cluster_means(obj.vertices, label_of)[used]
        if obj.colors is not None:
            colors = np.rint(cluster_means(obj.colors[:, :3].astype(np.float64), label_of)[used])
        indices = _b64(F, "<u4")
        counts = {"vertices": len(V), "faces": len(F), "decimated_from": len(obj.faces) if len(F) < len(obj.faces) else None}
    else:
        from .datasets import subsample

        cloud = obj if isinstance(obj, PointCloud) else obj.to_cloud()
        shown = subsample(cloud, max_points)
        V, colors = shown.points, None if shown.colors is None else shown.colors[:, :3]
        if shown.normals is not None:
            # NaN normals (PCD files store them for points with none) become zero: the viewer shades those by depth
            normals = np.clip(np.rint(127 * np.nan_to_num(shown.normals @ rotation.T)), -127, 127)
        counts = {"points": len(V), "sampled_from": len(cloud) if len(V) < len(cloud) else None}
    V = V @ rotation.T
    centre = 0.5 * (V.min(axis=0) + V.max(axis=0)) if len(V) else np.zeros(3)
    data = {"label": label, "kind": "mesh" if indices is not None else "points", **counts,
            "view": [float(view[0]), float(view[1])], "positions": _b64(V - centre, "<f4")}
    if indices is not None:
        data["indices"] = indices
    if colors is not None:
        data["colors"] = _b64(colors, "u1")
    if normals is not None:
        data["normals"] = _b64(normals, "i1")
    return data


def receive_script(key: str, data: dict) -> str:
    """The JavaScript that hands ``data`` (:func:`viewer_data`) to the viewer as mesh ``key``;
    safe inside an HTML ``<script>`` element (no ``</``)."""
    return f"scanmeshViewer.receive({json.dumps(key)}, {json.dumps(data)});\n".replace("</", "<\\/")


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
    ``display``, ``up``, ``view``: as for :func:`viewer_data`, so the viewer opens on
    the same view as the pictures. The result dict has ``vertices``, ``faces`` (as
    written) and ``decimated_from`` (faces before decimation, or None).
    """
    data = viewer_data(mesh, label, max_faces=max_faces, max_points=len(mesh.vertices), display=display, up=up, view=view)
    with atomic_output(path) as handle:
        handle.write(receive_script(key, data).encode("ascii"))
    return {name: data[name] for name in ("vertices", "faces", "decimated_from")}
