"""trimesh: ``trimesh.Trimesh`` <-> :class:`~scanmesh.geometry.Mesh`, ``trimesh.PointCloud`` <->
:class:`~scanmesh.geometry.PointCloud` (extra ``scanmesh[trimesh]``).

trimesh merges duplicate vertices and drops degenerate and repeated faces by default;
these conversions build with ``process=False, validate=False``, so vertices and faces
stay exactly as they are. trimesh stores faces as int64 and colours as RGBA; a colour
array whose alpha is 255 everywhere comes back as RGB. Per-vertex attributes map to
``vertex_attributes`` and ``metadata`` to ``metadata``; face colours, textures and the
normals trimesh would compute (``vertex_normals`` is taken only when the Trimesh holds
normals, the test trimesh's own PLY exporter uses) are not carried over.
``trimesh.PointCloud`` has no place for normals or attributes: they are dropped, as are
a cloud's grid and viewpoint.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Mesh, PointCloud
from . import foreign_type_error, require


def _trimesh():
    return require("trimesh", "converting to and from trimesh")


def _rgb_if_opaque(colors: np.ndarray) -> np.ndarray:
    return colors[:, :3] if (colors[:, 3] == 255).all() else colors


def mesh_to_trimesh(mesh: Mesh):
    """``mesh`` as a ``trimesh.Trimesh``. Zero-copy: vertices and normals (read-only in
    trimesh too: an in-place edit raises; assign a copy first to edit). Copies: faces
    (to int64), colours (to RGBA)."""
    trimesh = _trimesh()
    return trimesh.Trimesh(
        vertices=mesh.vertices,
        faces=mesh.faces,
        vertex_normals=mesh.normals,
        vertex_colors=mesh.colors,
        vertex_attributes=dict(mesh.attributes),
        metadata=dict(mesh.metadata),
        process=False,
        validate=False,
    )


def mesh_from_trimesh(obj) -> Mesh:
    """A ``trimesh.Trimesh`` as a :class:`Mesh`. Zero-copy: vertices, normals, attributes,
    RGBA colours. Copies: faces (int64 -> int32), colours whose alpha is all 255 (to RGB)."""
    trimesh = _trimesh()
    if not isinstance(obj, trimesh.Trimesh):
        raise foreign_type_error("Mesh.from_trimesh", "a trimesh.Trimesh", obj)
    n = len(obj.vertices)
    normals = obj.vertex_normals if "vertex_normals" in obj._cache else None
    colors = _rgb_if_opaque(obj.visual.vertex_colors) if obj.visual.kind == "vertex" and n else None
    attributes = {k: v for k, v in obj.vertex_attributes.items() if len(v) == n}
    return Mesh(obj.vertices, obj.faces, normals, colors, attributes, metadata=obj.metadata)


def cloud_to_trimesh(cloud: PointCloud):
    """``cloud`` as a ``trimesh.PointCloud``. Zero-copy: points (read-only in trimesh too).
    Copies: colours (to RGBA). Dropped: normals, attributes, grid, viewpoint."""
    trimesh = _trimesh()
    return trimesh.PointCloud(cloud.points, colors=cloud.colors, metadata=dict(cloud.metadata))


def cloud_from_trimesh(obj) -> PointCloud:
    """A ``trimesh.PointCloud`` as a :class:`PointCloud`. Zero-copy: points, RGBA colours.
    Copies: colours whose alpha is all 255 (to RGB)."""
    trimesh = _trimesh()
    if not isinstance(obj, trimesh.PointCloud):
        raise foreign_type_error("PointCloud.from_trimesh", "a trimesh.PointCloud", obj)
    colors = obj.colors
    return PointCloud(obj.vertices, colors=_rgb_if_opaque(colors) if len(colors) and len(colors) == len(obj.vertices) else None, metadata=obj.metadata)


def native(obj):
    """:func:`scanmesh.interop.coerce` for trimesh objects."""
    trimesh = _trimesh()
    if isinstance(obj, trimesh.Trimesh):
        return mesh_from_trimesh(obj)
    if isinstance(obj, trimesh.PointCloud):
        return cloud_from_trimesh(obj)
    if isinstance(obj, trimesh.Scene):  # what trimesh.load gives for many files: its geometry, placed and joined
        return native(obj.to_geometry())
    return obj
