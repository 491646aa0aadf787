"""PyVista: ``pyvista.PolyData`` <-> :class:`~scanmesh.geometry.Mesh` and
:class:`~scanmesh.geometry.PointCloud`, any ``pyvista.DataSet`` -> PointCloud (extra ``scanmesh[pyvista]``).

Faces: a PolyData's polygons become triangles as the PLY reader makes them: an n-gon
``(v0, ..., v_{n-1})`` is the fan ``(v0, vk, vk+1)``, k = 1..n-2 (then
``metadata["polygons"]`` and ``metadata["triangulated_polygons"]`` count the polygons and
those with n > 3), and triangle strips follow the polygons (``metadata["strip_triangles"]``,
``metadata["degenerate_dropped"]``); a polygon of fewer than three points is an
:class:`~scanmesh.errors.InvalidDataError`. Line and vertex cells are not faces and are
dropped. The vertices are never touched.
Point data: normals are VTK's active normals (``Normals`` on the way out), colours a
uint8 ``RGB`` or ``RGBA`` array (the names VTK's PLY reader gives them), every other
point array an attribute; metadata, a cloud's grid and viewpoint have no place in the
PolyData and are dropped. ``to_pyvista`` gives a point cloud one vertex cell per point.
Copies: ``to_pyvista`` copies every array, since VTK writes through NumPy's read-only
flag (``poly.points[0] = p`` would change the frozen Mesh). ``from_pyvista`` shares
float64 points, the point data and int32 triangles with the PolyData, like any array a
Mesh is given (copy the PolyData first if you will keep editing it in place); float32
points (most of PyVista's own sources) are copied to float64 (exactly), and faces held as
int64 (VTK's default) or as other polygons are copied to int32 triangles.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidDataError
from ..geometry import Mesh, PointCloud
from . import foreign_type_error, require

_COLOR_NAMES = {3: "RGB", 4: "RGBA"}


def _pyvista():
    return require("pyvista", "converting to and from PyVista")


def _put_point_data(poly, obj) -> None:
    data = poly.point_data
    for name, values in obj.attributes.items():
        data[name] = np.array(values)
    if obj.normals is not None:
        data["Normals"] = np.array(obj.normals)
        data.active_normals_name = "Normals"
    if obj.colors is not None:
        data[_COLOR_NAMES[obj.colors.shape[1]]] = np.array(obj.colors)


def _point_data(ds) -> tuple[np.ndarray | None, np.ndarray | None, dict]:
    """``(normals, colors, attributes)`` of a DataSet's point data (see the module doc)."""
    data, n = ds.point_data, ds.n_points
    normals_name = data.active_normals_name
    color_name = next((name for k, name in _COLOR_NAMES.items() if name in data and data[name].dtype == np.uint8 and data[name].shape == (n, k)), None)
    attributes = {name: np.asarray(data[name]) for name in data if name not in (normals_name, color_name)}
    normals = None if normals_name is None else np.asarray(data[normals_name])
    colors = None if color_name is None else np.asarray(data[color_name])
    return normals, colors, attributes


def _cells(pv, cells) -> tuple[np.ndarray, np.ndarray]:
    """``(lengths, connectivity)`` of a vtkCellArray, views of its int32 or int64 arrays."""
    return np.diff(pv.convert_array(cells.GetOffsetsArray())), pv.convert_array(cells.GetConnectivityArray())


def _triangles(pv, poly) -> tuple[np.ndarray, dict]:
    """The triangles ``(m, 3)`` of a PolyData's polygons then strips, and the metadata saying how they were made."""
    from ..io.ply_kernels import fan_triangles, strip_triangles

    lengths, connectivity = _cells(pv, poly.GetPolys())
    meta: dict = {}
    if (lengths == 3).all():
        faces = connectivity.reshape(-1, 3)
    else:
        bad, faces = fan_triangles(lengths, connectivity.astype(np.int64))
        if bad >= 0:
            raise InvalidDataError(f"PyVista polygon {bad:,} has {int(lengths[bad])} points; a face needs at least 3")
        meta.update(polygons=len(lengths), triangulated_polygons=int(np.count_nonzero(lengths > 3)))
    if poly.GetNumberOfStrips():
        lengths, connectivity = _cells(pv, poly.GetStrips())
        _, total, strips = strip_triangles(lengths, connectivity.astype(np.int64))
        faces = np.concatenate([faces, strips])
        meta.update(strip_triangles=int(total), degenerate_dropped=int(total - len(strips)))
    return faces, meta


def mesh_to_pyvista(mesh: Mesh):
    """``mesh`` as a ``pyvista.PolyData`` of triangles with its normals, colours and
    attributes as point data. Copies every array (see the module doc)."""
    pv = _pyvista()
    poly = pv.PolyData.from_regular_faces(np.array(mesh.vertices), np.array(mesh.faces))
    _put_point_data(poly, mesh)
    return poly


def mesh_from_pyvista(obj) -> Mesh:
    """A ``pyvista.PolyData`` as a :class:`Mesh` (polygons and strips triangulated, see the
    module doc). Zero-copy: float64 points, point data, int32 triangles. Copies: float32
    points, int64 or non-triangle faces."""
    pv = _pyvista()
    if not isinstance(obj, pv.PolyData):
        raise foreign_type_error("Mesh.from_pyvista", "a pyvista.PolyData (extract_surface() gives one)", obj)
    faces, meta = _triangles(pv, obj)
    normals, colors, attributes = _point_data(obj)
    return Mesh(np.asarray(obj.points), faces, normals, colors, attributes, metadata=meta)


def cloud_to_pyvista(cloud: PointCloud):
    """``cloud`` as a ``pyvista.PolyData`` of its points (one vertex cell each) with its
    normals, colours and attributes as point data. Copies every array (see the module doc)."""
    pv = _pyvista()
    poly = pv.PolyData(np.array(cloud.points))
    _put_point_data(poly, cloud)
    return poly


def cloud_from_pyvista(obj) -> PointCloud:
    """The points and point data of any ``pyvista.DataSet`` as a :class:`PointCloud` (its
    cells are ignored). Zero-copy: float64 points, point data. Copies: float32 points."""
    pv = _pyvista()
    if not isinstance(obj, pv.DataSet):
        raise foreign_type_error("PointCloud.from_pyvista", "a pyvista.DataSet", obj)
    normals, colors, attributes = _point_data(obj)
    return PointCloud(np.asarray(obj.points), normals, colors, attributes)


def native(obj):
    """:func:`scanmesh.interop.coerce` for PyVista objects: a PolyData with polygons or
    strips is a Mesh, any other DataSet a PointCloud."""
    pv = _pyvista()
    if isinstance(obj, pv.PolyData) and obj.GetNumberOfPolys() + obj.GetNumberOfStrips():
        return mesh_from_pyvista(obj)
    if isinstance(obj, pv.DataSet):
        return cloud_from_pyvista(obj)
    return obj
