"""Conversions between scanmesh's :class:`~scanmesh.geometry.Mesh` / :class:`~scanmesh.geometry.PointCloud`
and the objects of trimesh, Open3D and PyVista.

One module per library (:mod:`.trimesh_`, :mod:`.open3d_`, :mod:`.pyvista_`), each an
optional extra (``pip install scanmesh[trimesh]``, ``[open3d]``, ``[pyvista]``); a missing
one raises :class:`~scanmesh.errors.MissingDependencyError` naming the extra. Nothing here
imports a library until an object of it is converted, so ``import scanmesh`` imports none.

Every conversion keeps the vertices and faces identical, in the same order (nothing is
merged, dropped or reordered), and the per-vertex normals and colours. Which arrays are
shared and which are copied (measured with ``np.shares_memory``):

==========================  ===========================================================
``to_trimesh``              shares vertices and normals (read-only in trimesh too, so an
                            in-place edit raises instead of changing the Mesh); copies
                            faces (trimesh holds int64) and colours (trimesh holds RGBA)
``from_trimesh``            shares vertices, normals, attributes and RGBA colours;
                            copies faces (int64 -> int32) and opaque colours (to RGB)
``to_open3d``               copies everything, twice: Open3D's ``Vector3dVector`` always
                            copies and refuses read-only arrays
``from_open3d``             copies everything: a view of an Open3D vector dangles once
                            Open3D resizes it (``remove_duplicated_vertices`` ...)
``to_pyvista``              copies everything: VTK writes through NumPy's read-only flag
                            (``poly.points[0] = p`` would change the frozen Mesh)
``from_pyvista``            shares float64 points, the point data and int32 triangles;
                            copies float32 points (to float64, exact) and int64 or
                            non-triangle faces (to int32 triangles)
==========================  ===========================================================

:func:`coerce` is how every public function accepts these objects in place of its own.
"""

from __future__ import annotations

import importlib

import numpy as np

from ..errors import MissingDependencyError

# top-level package of a foreign object's class -> the module here that converts it
_MODULES = {"trimesh": "trimesh_", "open3d": "open3d_", "pyvista": "pyvista_"}


def coerce(obj):
    """``obj`` as a scanmesh Mesh or PointCloud when it is a trimesh, Open3D or PyVista
    geometry, else ``obj`` itself, untouched.

    Converted: ``trimesh.Trimesh`` -> Mesh, ``trimesh.PointCloud`` -> PointCloud, a
    ``trimesh.Scene`` -> its geometry placed and joined (``Scene.to_geometry``);
    ``open3d.geometry.TriangleMesh`` -> Mesh, ``open3d.geometry.PointCloud`` -> PointCloud,
    and their tensor-API twins (``open3d.t.geometry``, through ``to_legacy``);
    a ``pyvista.PolyData`` with polygons or strips -> Mesh, any other ``pyvista.DataSet``
    -> PointCloud of its points. A foreign object is recognised by the module of its class
    (or a base class), so nothing is imported unless the object comes from that library.
    NumPy arrays, including ``pyvista_ndarray`` and trimesh's ``TrackedArray``, and other
    objects of those libraries (Open3D's ``Vector3dVector`` ...) are returned as they are.
    """
    if isinstance(obj, np.ndarray):
        return obj
    for cls in type(obj).__mro__:
        module = _MODULES.get(cls.__module__.partition(".")[0])
        if module is not None:
            return importlib.import_module(f"{__name__}.{module}").native(obj)
    return obj


def coerce_points(obj):
    """The ``(n, 3) float64`` points (vertices) of a scanmesh PointCloud or Mesh, or of what
    :func:`coerce` converts ``obj`` to; else ``obj`` itself (an array, checked by the caller)."""
    from ..geometry import Mesh, PointCloud

    native = coerce(obj)
    return native.points if isinstance(native, (PointCloud, Mesh)) else obj


def coerce_vertices_faces(vertices, faces, caller: str):
    """``(vertices, faces)`` for the functions taking both: ``faces`` None takes them from
    ``vertices`` when it is a mesh (scanmesh's or a foreign one), so ``make_manifold(mesh)``
    works; otherwise ``vertices`` goes through :func:`coerce_points` and ``faces`` is kept."""
    from ..geometry import Mesh

    if faces is None:
        mesh = coerce(vertices)
        if not isinstance(mesh, Mesh):
            raise TypeError(f"{caller} expects a mesh, or vertices and faces")
        return mesh.vertices, mesh.faces
    return coerce_points(vertices), faces


def require(library: str, purpose: str):
    """Import and return ``library``; :class:`~scanmesh.errors.MissingDependencyError`
    naming ``pip install scanmesh[library]`` when it is not installed."""
    try:
        return importlib.import_module(library)
    except ImportError:
        raise MissingDependencyError(f"{purpose} needs {library}, which is not installed", hint=f"pip install scanmesh[{library}]") from None


def foreign_type_error(caller: str, expected: str, obj) -> TypeError:
    """The TypeError of a conversion given an object of the wrong type."""
    cls = type(obj)
    return TypeError(f"{caller} expects {expected}, got {cls.__module__}.{cls.__qualname__}")
