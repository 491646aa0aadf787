"""Several scans from inside a scene, each meshed on its own, merged into one mesh.

Scans of one scene from several stations overlap: where two see the same surface, each
has its own faces there. :func:`merge_scan_meshes` keeps, of overlapping faces, those of
the scan that saw them from nearer (its samples are denser and its range noise smaller
there): a face of scan ``k`` is dropped when another scan ``j`` has surface within the
face's own size (its longest edge) of its centroid and ``j``'s sensor is nearer to that
centroid than ``k``'s (on a tie, the earlier scan keeps it). The meshes are joined, not
stitched: where one scan's faces give way to another's the surfaces meet edge to edge
within a face's size, each scan's points stay its own vertices, and no edge is shared
between scans, so the merge adds no non-manifold edge.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Mesh, index_dtype, join_clouds


def merge_scan_meshes(meshes: list[Mesh], sensors) -> Mesh:
    """One mesh of ``meshes`` (in one frame, each from the sensor at ``sensors[k] (3,)``).

    Vertices: every mesh's vertices, in order (:func:`~scanmesh.geometry.join_clouds`: their
    normals, colours and attributes when every mesh has them); faces: each mesh's kept faces, in order. ``metadata``: ``scans``,
    ``faces_per_scan`` (kept), ``overlap_dropped`` (faces per scan given way to a nearer
    scan's).
    """
    from ..metrics.distance import point_to_mesh_distance

    sensors = np.asarray(sensors, dtype=np.float64).reshape(len(meshes), 3)
    keep = []
    for k, mesh in enumerate(meshes):
        tri = mesh.vertices[mesh.faces]
        centroid = tri.mean(axis=1)
        size = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
        own = np.linalg.norm(centroid - sensors[k], axis=1)
        kept = np.ones(len(mesh.faces), bool)
        for j, other in enumerate(meshes):
            if j == k or not len(other.faces) or not kept.any():
                continue
            theirs = np.linalg.norm(centroid - sensors[j], axis=1)
            nearer = (theirs < own) | ((theirs == own) & (j < k))
            ask = np.flatnonzero(kept & nearer)
            if len(ask):
                distance = point_to_mesh_distance(centroid[ask], other)[0]
                kept[ask[distance <= size[ask]]] = False
        keep.append(kept)
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    n = int(offsets[-1])
    faces = np.concatenate([m.faces[kept].astype(np.int64) + offsets[k] for k, (m, kept) in enumerate(zip(meshes, keep))])

    vertices = join_clouds([m.to_cloud() for m in meshes])
    metadata = {
        "method": "spherical",
        "scans": len(meshes),
        "faces_per_scan": [int(k.sum()) for k in keep],
        "overlap_dropped": [int((~k).sum()) for k in keep],
    }
    return Mesh(vertices.points, faces.astype(index_dtype(n)), normals=vertices.normals, colors=vertices.colors,
                attributes=vertices.attributes, metadata=metadata)
