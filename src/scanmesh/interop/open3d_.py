"""Open3D: ``open3d.geometry.TriangleMesh`` <-> :class:`~scanmesh.geometry.Mesh`,
``open3d.geometry.PointCloud`` <-> :class:`~scanmesh.geometry.PointCloud` (extra ``scanmesh[open3d]``).

Every array is copied both ways. Open3D's ``Vector3dVector`` / ``Vector3iVector``
always copy what they are given and refuse read-only arrays (as the Mesh's are), so
``to_open3d`` first makes a writable copy: two copies of each array. ``from_open3d``
copies too: ``np.asarray(mesh.vertices)`` is a view of an Open3D ``std::vector`` that
dangles once Open3D resizes it (``remove_duplicated_vertices``, ``extend`` ...).
Colours: Open3D holds RGB as float64 in [0, 1]; ``to_open3d`` divides by 255 (alpha is
dropped) and ``from_open3d`` takes ``round(255 * clip(c, 0, 1))``, so uint8 colours come
back exactly. Dropped: attributes, metadata, a cloud's grid and viewpoint; from Open3D,
triangle normals, UVs and textures.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Mesh, PointCloud
from . import foreign_type_error, require


def _open3d():
    return require("open3d", "converting to and from Open3D")


def _vector(o3d, a: np.ndarray, *, integer: bool = False):
    # a writable copy of one of our read-only arrays: Vector3dVector refuses those (and copies it again)
    if integer:
        return o3d.utility.Vector3iVector(np.array(a, dtype=np.int32))
    return o3d.utility.Vector3dVector(np.array(a, dtype=np.float64))


# the attributes holding (normals, colours): TriangleMesh's per vertex, PointCloud's
_MESH = ("vertex_normals", "vertex_colors")
_CLOUD = ("normals", "colors")


def _put(o3d, out, obj, names: tuple[str, str]):
    """``out`` given ``obj``'s normals and colours (float RGB = uint8 / 255, alpha dropped)."""
    if obj.normals is not None:
        setattr(out, names[0], _vector(o3d, obj.normals))
    if obj.colors is not None:
        setattr(out, names[1], o3d.utility.Vector3dVector(obj.colors[:, :3] / 255.0))
    return out


def _take(geometry, n: int, names: tuple[str, str]) -> dict:
    """Copies of ``geometry``'s normals and colours (uint8 = round(255 * clip(c, 0, 1))), None where it has none."""
    normals, colors = (np.asarray(getattr(geometry, name)) for name in names)
    return {
        "normals": normals.copy() if n and len(normals) == n else None,
        "colors": np.rint(np.clip(colors, 0.0, 1.0) * 255.0).astype(np.uint8) if n and len(colors) == n else None,
    }


def mesh_to_open3d(mesh: Mesh):
    """``mesh`` as an ``open3d.geometry.TriangleMesh``; copies every array (see the module doc)."""
    o3d = _open3d()
    return _put(o3d, o3d.geometry.TriangleMesh(_vector(o3d, mesh.vertices), _vector(o3d, mesh.faces, integer=True)), mesh, _MESH)


def mesh_from_open3d(obj) -> Mesh:
    """An ``open3d.geometry.TriangleMesh`` as a :class:`Mesh`; copies every array (see the module doc)."""
    o3d = _open3d()
    if not isinstance(obj, o3d.geometry.TriangleMesh):
        raise foreign_type_error("Mesh.from_open3d", "an open3d.geometry.TriangleMesh", obj)
    vertices = np.array(obj.vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.array(obj.triangles, dtype=np.int32).reshape(-1, 3)
    return Mesh(vertices, faces, **_take(obj, len(vertices), _MESH))


def cloud_to_open3d(cloud: PointCloud):
    """``cloud`` as an ``open3d.geometry.PointCloud``; copies every array (see the module doc)."""
    o3d = _open3d()
    return _put(o3d, o3d.geometry.PointCloud(_vector(o3d, cloud.points)), cloud, _CLOUD)


def cloud_from_open3d(obj) -> PointCloud:
    """An ``open3d.geometry.PointCloud`` as a :class:`PointCloud`; copies every array (see the module doc)."""
    o3d = _open3d()
    if not isinstance(obj, o3d.geometry.PointCloud):
        raise foreign_type_error("PointCloud.from_open3d", "an open3d.geometry.PointCloud", obj)
    points = np.array(obj.points, dtype=np.float64).reshape(-1, 3)
    return PointCloud(points, **_take(obj, len(points), _CLOUD))


def native(obj):
    """:func:`scanmesh.interop.coerce` for Open3D objects."""
    o3d = _open3d()
    if isinstance(obj, o3d.geometry.TriangleMesh):
        return mesh_from_open3d(obj)
    if isinstance(obj, o3d.geometry.PointCloud):
        return cloud_from_open3d(obj)
    if isinstance(obj, (o3d.t.geometry.TriangleMesh, o3d.t.geometry.PointCloud)):  # the tensor API: through the legacy one
        return native(obj.to_legacy())
    return obj
