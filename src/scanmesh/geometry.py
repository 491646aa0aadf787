"""The data model: :class:`PointCloud` and :class:`Mesh`, frozen dataclasses over arrays.

Shapes and dtypes are fixed at construction (the arrays are converted once and made
read-only views, so nothing downstream modifies them; an input that already has the
right dtype and layout is not copied, so the object shares it with the caller — pass a
copy if you will keep writing to the original):

- points / vertices: ``(n, 3) float64``, in the file's units (metres for most scanners).
- faces: ``(m, 3)`` int32 (int64 when ``n >= 2**31``), counter-clockwise seen from outside
  (closed surfaces) or from the scanner (range scans).
- normals: ``(n, 3) float64`` unit vectors, or ``None``.
- colors: ``(n, 3|4) uint8``, or ``None``.
- attributes: extra per-point scalars by name (``confidence``, ``intensity``, LAS
  ``classification`` ...), each ``(n,)``.
- grid: organized structure, ``(H, W)`` int32 index into the points, ``-1`` for no return
  (Stanford ``range_grid``, organized PCD, depth frames).

Both convert to and from trimesh, Open3D and PyVista objects (``Mesh.from_trimesh``,
``mesh.to_open3d()`` ...; :mod:`scanmesh.interop` says what each keeps, shares and copies).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType

import numpy as np

from .interop import coerce


def _frozen(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view


def as_points(a, *, name: str = "points", dims: int = 3) -> np.ndarray:
    """Return ``a`` as a C-contiguous ``(n, dims) float64`` array (copying only if needed)."""
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != dims:
        raise ValueError(f"{name} must have shape (n, {dims}), got {arr.shape}")
    return arr


def real_points(points, *, dims: tuple[int, ...], caller: str) -> np.ndarray:
    """``points`` as a C-contiguous ``(n, d) float64`` array with ``d`` in ``dims``, copying only if needed.

    Integer and float inputs are accepted; other shapes or dtypes raise ``ValueError``
    naming ``caller``. Finiteness is :func:`check_finite`'s job.
    """
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] not in dims:
        shapes = " or ".join(f"(n, {d})" for d in dims)
        raise ValueError(f"{caller} expects points of shape {shapes}, got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{caller} expects real coordinates, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def check_finite(points: np.ndarray, caller: str, subset: np.ndarray | None = None) -> None:
    """Raise :class:`~scanmesh.errors.InvalidDataError` naming the first point (of ``subset``,
    if given) of ``points (n, d) float64`` that has a NaN or infinite coordinate."""
    from .errors import InvalidDataError

    rows = points if subset is None else points[subset]
    # min and max propagate NaN and reach inf: two fast passes instead of a boolean array
    if np.isfinite(rows.min(initial=0.0)) and np.isfinite(rows.max(initial=0.0)):
        return
    bad = np.flatnonzero(~np.isfinite(rows).all(axis=1))
    index = int(bad[0] if subset is None else subset[bad[0]])
    raise InvalidDataError(
        f"{caller}: point {index} has a non-finite coordinate {points[index].tolist()} ({len(bad)} such points)",
        hint="drop invalid points first (reading: drop_invalid=True)",
    )


def index_dtype(n: int) -> np.dtype:
    """The face index dtype for ``n`` vertices: int32, or int64 when int32 cannot hold them."""
    return np.dtype(np.int32) if n < 2**31 else np.dtype(np.int64)


def _optional(a, n: int, name: str, *, dtype=None, cols=(3,)) -> np.ndarray | None:
    if a is None:
        return None
    arr = np.ascontiguousarray(a, dtype=dtype)
    if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] not in cols:
        raise ValueError(f"{name} must have shape (n, {'|'.join(map(str, cols))}) with n={n}, got {arr.shape}")
    return _frozen(arr)


def _attributes(attrs: Mapping[str, np.ndarray], n: int) -> Mapping[str, np.ndarray]:
    out = {}
    for key, value in attrs.items():
        arr = np.ascontiguousarray(value)
        if arr.shape[:1] != (n,):
            raise ValueError(f"attribute {key!r} must have length {n}, got shape {arr.shape}")
        out[key] = _frozen(arr)
    return MappingProxyType(out)


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Points of one scan or a merged set of scans.

    ``points (n, 3) float64``; optional ``normals (n, 3)``, ``colors (n, 3|4) uint8``,
    ``attributes`` (name -> ``(n,)``), ``grid (H, W) int32`` (organized structure,
    -1 = no return), ``viewpoint (4, 4)`` sensor pose in the cloud's frame (PCD
    ``VIEWPOINT``), ``metadata`` (format-specific facts such as ``{"format": "ply"}``).
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    attributes: Mapping[str, np.ndarray] = field(default_factory=dict)
    grid: np.ndarray | None = None
    viewpoint: np.ndarray | None = None
    metadata: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        pts = as_points(self.points)
        n = len(pts)
        object.__setattr__(self, "points", _frozen(pts))
        object.__setattr__(self, "normals", _optional(self.normals, n, "normals", dtype=np.float64))
        object.__setattr__(self, "colors", _optional(self.colors, n, "colors", dtype=np.uint8, cols=(3, 4)))
        object.__setattr__(self, "attributes", _attributes(self.attributes, n))
        if self.grid is not None:
            grid = np.ascontiguousarray(self.grid, dtype=np.int32)
            if grid.ndim != 2:
                raise ValueError(f"grid must have shape (H, W), got {grid.shape}")
            if grid.size and (grid.max() >= n or grid.min() < -1):
                raise ValueError(f"grid indices must lie in [-1, {n - 1}]")
            object.__setattr__(self, "grid", _frozen(grid))
        if self.viewpoint is not None:
            vp = np.asarray(self.viewpoint, dtype=np.float64)
            if vp.shape != (4, 4):
                raise ValueError(f"viewpoint must be a 4x4 transform, got {vp.shape}")
            object.__setattr__(self, "viewpoint", _frozen(vp))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))

    def __len__(self) -> int:
        return len(self.points)

    @property
    def is_organized(self) -> bool:
        """True when the points come with a ``(H, W)`` grid (range image structure)."""
        return self.grid is not None

    @property
    def is_orthographic(self) -> bool:
        """True when the scanner cast parallel rays along its viewpoint's -z
        (``metadata["camera"] == "orthographic"``, as :mod:`scanmesh.synthetic` writes): its
        ``viewpoint`` then gives a direction but no sensor position."""
        return self.metadata.get("camera") == "orthographic"

    @cached_property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` array: minimum and maximum corner of the axis-aligned bounding box."""
        return np.stack([self.points.min(axis=0), self.points.max(axis=0)]) if len(self) else np.full((2, 3), np.nan)

    def grid_faces(self) -> np.ndarray:
        """Triangles ``(m, 3)`` of the grid connectivity: two per 2x2 block of filled cells.

        A block with exactly three filled cells gives one triangle. No edge-length or depth
        cut-off is applied (that is carving, the reconstruction's job). Orientation is
        counter-clockwise in (column, row) image coordinates.
        """
        if self.grid is None:
            raise ValueError("this point cloud has no grid (it is not organized)")
        from .organized import grid_triangles

        return grid_triangles(self.grid)

    def with_(self, **changes) -> PointCloud:
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)

    # Conversions (:mod:`scanmesh.interop`; each library is an optional extra, imported here only)

    @staticmethod
    def from_trimesh(cloud) -> PointCloud:
        """A ``trimesh.PointCloud`` as a PointCloud. Zero-copy: points, RGBA colours.
        Copies: colours whose alpha is all 255 (to RGB)."""
        from .interop.trimesh_ import cloud_from_trimesh

        return cloud_from_trimesh(cloud)

    def to_trimesh(self):
        """This cloud as a ``trimesh.PointCloud``. Zero-copy: points (read-only there too).
        Copies: colours (to RGBA). Dropped: normals, attributes, grid, viewpoint."""
        from .interop.trimesh_ import cloud_to_trimesh

        return cloud_to_trimesh(self)

    @staticmethod
    def from_open3d(cloud) -> PointCloud:
        """An ``open3d.geometry.PointCloud`` (points, normals, colours) as a PointCloud.
        Copies every array (a view of an Open3D vector dangles when Open3D resizes it)."""
        from .interop.open3d_ import cloud_from_open3d

        return cloud_from_open3d(cloud)

    def to_open3d(self):
        """This cloud as an ``open3d.geometry.PointCloud`` (colours as float RGB /255, alpha
        dropped). Copies every array: Open3D's Vector3dVector always copies. Dropped:
        attributes, grid, viewpoint, metadata."""
        from .interop.open3d_ import cloud_to_open3d

        return cloud_to_open3d(self)

    @staticmethod
    def from_pyvista(dataset) -> PointCloud:
        """The points and point data of any ``pyvista.DataSet`` as a PointCloud (active
        normals, uint8 ``RGB``/``RGBA`` colours, other arrays as attributes; cells ignored).
        Zero-copy: float64 points, point data. Copies: float32 points (to float64)."""
        from .interop.pyvista_ import cloud_from_pyvista

        return cloud_from_pyvista(dataset)

    def to_pyvista(self):
        """This cloud as a ``pyvista.PolyData`` of vertex cells, normals (``Normals``),
        colours (``RGB``/``RGBA``) and attributes as point data. Copies every array (VTK
        would write through the read-only flag). Dropped: grid, viewpoint, metadata."""
        from .interop.pyvista_ import cloud_to_pyvista

        return cloud_to_pyvista(self)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: ``vertices (n, 3) float64``, ``faces (m, 3)`` int (CCW from outside).

    Optional ``normals (n, 3)`` per vertex, ``colors (n, 3|4) uint8`` per vertex,
    ``attributes`` (name -> ``(n,)`` per vertex), ``metadata``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    attributes: Mapping[str, np.ndarray] = field(default_factory=dict)
    metadata: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        verts = as_points(self.vertices, name="vertices")
        n = len(verts)
        faces = np.asarray(self.faces)
        if faces.size == 0:
            faces = faces.reshape(0, 3)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
        if faces.dtype.kind not in "iu":
            raise ValueError(f"faces must be integers, got {faces.dtype}")
        faces = np.ascontiguousarray(faces, dtype=index_dtype(n))
        if faces.size and (faces.min() < 0 or faces.max() >= n):
            raise ValueError(f"face indices must lie in [0, {n - 1}]")
        object.__setattr__(self, "vertices", _frozen(verts))
        object.__setattr__(self, "faces", _frozen(faces))
        object.__setattr__(self, "normals", _optional(self.normals, n, "normals", dtype=np.float64))
        object.__setattr__(self, "colors", _optional(self.colors, n, "colors", dtype=np.uint8, cols=(3, 4)))
        object.__setattr__(self, "attributes", _attributes(self.attributes, n))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))

    @property
    def points(self) -> np.ndarray:
        """The vertices, so a mesh can stand wherever a point set is expected."""
        return self.vertices

    @cached_property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` array: minimum and maximum corner of the bounding box of the vertices."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)]) if len(self.vertices) else np.full((2, 3), np.nan)

    def to_cloud(self) -> PointCloud:
        """The vertices (with their normals, colors, attributes) as a :class:`PointCloud`."""
        return PointCloud(self.vertices, self.normals, self.colors, self.attributes, metadata=self.metadata)

    def with_(self, **changes) -> Mesh:
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)

    # Conversions (:mod:`scanmesh.interop`; each library is an optional extra, imported here only).
    # Vertices and faces stay identical and in order; normals and colours are kept.

    @staticmethod
    def from_trimesh(mesh) -> Mesh:
        """A ``trimesh.Trimesh`` as a Mesh (its normals only when it holds them, not ones
        trimesh would compute). Zero-copy: vertices, normals, attributes, RGBA colours.
        Copies: faces (int64 -> int32), colours whose alpha is all 255 (to RGB)."""
        from .interop.trimesh_ import mesh_from_trimesh

        return mesh_from_trimesh(mesh)

    def to_trimesh(self):
        """This mesh as a ``trimesh.Trimesh`` built with ``process=False`` (nothing merged or
        dropped). Zero-copy: vertices, normals (read-only there too: assign a copy to edit
        in place). Copies: faces (to int64), colours (to RGBA)."""
        from .interop.trimesh_ import mesh_to_trimesh

        return mesh_to_trimesh(self)

    @staticmethod
    def from_open3d(mesh) -> Mesh:
        """An ``open3d.geometry.TriangleMesh`` (vertices, triangles, vertex normals and
        colours) as a Mesh. Copies every array (a view of an Open3D vector dangles when
        Open3D resizes it)."""
        from .interop.open3d_ import mesh_from_open3d

        return mesh_from_open3d(mesh)

    def to_open3d(self):
        """This mesh as an ``open3d.geometry.TriangleMesh`` (colours as float RGB /255, alpha
        dropped). Copies every array: Open3D's Vector3dVector always copies. Dropped:
        attributes, metadata."""
        from .interop.open3d_ import mesh_to_open3d

        return mesh_to_open3d(self)

    @staticmethod
    def from_pyvista(polydata) -> Mesh:
        """A ``pyvista.PolyData`` as a Mesh: polygons fan-triangulated as the PLY reader does
        and strips decoded (counted in ``metadata``), line and vertex cells dropped; point
        data as in :meth:`PointCloud.from_pyvista`. Zero-copy: float64 points, point data,
        int32 triangles. Copies: float32 points (to float64), int64 (VTK's default) or
        non-triangle faces (to int32 triangles)."""
        from .interop.pyvista_ import mesh_from_pyvista

        return mesh_from_pyvista(polydata)

    def to_pyvista(self):
        """This mesh as a ``pyvista.PolyData`` of triangles with normals (``Normals``),
        colours (``RGB``/``RGBA``) and attributes as point data. Copies every array (VTK
        would write through the read-only flag). Dropped: metadata."""
        from .interop.pyvista_ import mesh_to_pyvista

        return mesh_to_pyvista(self)


def join_clouds(clouds):
    """Point clouds joined into one, in their common frame: the points, and the normals,
    colours (when all have the same channels) and attributes every cloud has; grids and
    viewpoints, which belong to one scan, are dropped. One cloud (or a Mesh) is returned as it is."""
    if len(clouds) == 1:
        return clouds[0]

    def joined(arrays):
        return None if any(a is None for a in arrays) else np.concatenate(arrays)

    colours = [c.colors for c in clouds]
    if colours[0] is not None and any(c is not None and c.shape[1] != colours[0].shape[1] for c in colours):
        colours = [None]
    shared = set.intersection(*(set(c.attributes) for c in clouds))
    return PointCloud(
        np.concatenate([c.points for c in clouds]),
        normals=joined([c.normals for c in clouds]),
        colors=joined(colours),
        attributes={k: np.concatenate([c.attributes[k] for c in clouds]) for k in sorted(shared)},
        metadata={"format": clouds[0].metadata.get("format"), "scans": len(clouds)},
    )


def points_of(obj) -> np.ndarray:
    """The ``(n, 3) float64`` points of a PointCloud, a Mesh (its vertices), a trimesh,
    Open3D or PyVista object (:func:`scanmesh.interop.coerce`) or an array."""
    obj = coerce(obj)
    if isinstance(obj, PointCloud):
        return obj.points
    if isinstance(obj, Mesh):
        return obj.vertices
    return as_points(obj)
