"""Offscreen pictures of meshes and point clouds: ``render(obj, "out.png")``.

A small software renderer on the z-buffer kernels of :mod:`scanmesh.rasterize`: the
object is framed automatically (its projection fills the image less a margin), seen
from a three-quarter view by default, lit by a headlight (raised a little above and to
the left of the camera) with Lambert shading plus some ambient light, lit the same from
both sides. Meshes are Gouraud (``shading="smooth"``, default) or flat shaded, with
optional wireframe edges; point clouds are drawn as round splats sized by the local
point spacing, shaded by their normals (estimated from the nearest neighbours when
absent) or, with ``shading="depth"``, by depth alone (near bright, far dark). Images are
rendered at ``supersample`` times the size and averaged down, for smooth edges.

Views: ``view=(azimuth, elevation)`` in degrees around the ``up`` axis ("x", "y" or
"z"; default "y", as in most scan archives). Azimuth 0, elevation 0 looks from the
front: from +z when y is up, from -y when z is up, from +z when x is up.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .errors import ScanmeshError
from .geometry import Mesh, PointCloud, as_points
from .interop import coerce

DEFAULT_VIEW = (35.0, 25.0)
DEFAULT_COLOR = (176, 196, 222)
_AMBIENT = 0.22
_FRONT = {"x": (0.0, 0.0, 1.0), "y": (0.0, 0.0, 1.0), "z": (0.0, -1.0, 0.0)}
_UP = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True, eq=False)
class Camera:
    """A framed camera: world points to pixel coordinates and depth.

    ``rotation (3, 3)``: rows are the camera's right, up and back axes in world
    coordinates (it looks along -back); ``eye (3,)``; ``focal``: pixels per unit
    (orthographic) or per unit of ``x / distance`` (perspective); ``center (2,)``: the
    pixel position of the optical axis; ``width``, ``height`` in pixels.
    """

    rotation: np.ndarray
    eye: np.ndarray
    perspective: bool
    focal: float
    center: np.ndarray
    width: int
    height: int

    def to_camera(self, points) -> np.ndarray:
        """Points ``(n, 3)`` in camera coordinates (x right, y up, looking along -z)."""
        return (as_points(points) - self.eye) @ self.rotation.T

    def project(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel ``x``, ``y`` (right, down) and ``depth`` (larger = nearer, affine in screen space), each ``(n,)``."""
        pc = self.to_camera(points)
        (cx, cy), f = self.center, self.focal
        if self.perspective:
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.where(pc[:, 2] < 0, -1.0 / pc[:, 2], np.nan)  # points behind the eye: NaN
            return cx + f * pc[:, 0] * inv, cy - f * pc[:, 1] * inv, inv
        return cx + f * pc[:, 0], cy - f * pc[:, 1], pc[:, 2].copy()

    def scaled(self, k: int) -> Camera:
        """The same view on an image ``k`` times larger in each direction."""
        return Camera(self.rotation, self.eye, self.perspective, self.focal * k, self.center * k, self.width * k, self.height * k)

    def light(self) -> np.ndarray:
        """Unit direction ``(3,)`` towards the light, in world coordinates."""
        right, up, back = self.rotation
        direction = back + 0.35 * up - 0.25 * right
        return direction / np.linalg.norm(direction)


def view_direction(view=None, up: str = "y") -> np.ndarray:
    """Unit vector ``(3,)`` from the object towards the eye for ``view=(azimuth, elevation)`` degrees."""
    az, el = (math.radians(float(v)) for v in (DEFAULT_VIEW if view is None else view))
    front, upv = np.array(_FRONT[up]), np.array(_UP[up])
    right = np.cross(upv, front)
    return math.cos(el) * (math.cos(az) * front + math.sin(az) * right) + math.sin(el) * upv


def frame(points, width: int, height: int, *, view=None, up: str = "y", projection: str = "perspective", margin: float = 0.05) -> Camera:
    """A :class:`Camera` showing all (finite) ``points (n, 3)`` centred, filling the image less ``margin`` on each side.

    The perspective camera stands at about four bounding radii (a 30 degree view);
    framing shifts and scales the image so the projected points fit exactly.
    """
    if up not in _UP:
        raise ScanmeshError(f"up must be one of x, y, z, got {up!r}")
    if projection not in ("perspective", "orthographic"):
        raise ScanmeshError(f"projection must be 'perspective' or 'orthographic', got {projection!r}")
    pts = as_points(points)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        raise ScanmeshError("nothing to render: no finite points")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    middle = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo)) or 1.0
    back = view_direction(view, up)
    right = np.cross(np.array(_UP[up]), back)
    if np.linalg.norm(right) < 1e-9:  # looking straight along the up axis
        right = np.cross(np.array(_FRONT[up]), back)
    right /= np.linalg.norm(right)
    rotation = np.stack([right, np.cross(back, right), back])
    perspective = projection == "perspective"
    distance = radius / math.sin(math.radians(15.0)) if perspective else 2.0 * radius
    cam = Camera(rotation, middle + distance * back, perspective, 1.0, np.zeros(2), int(width), int(height))
    x, y, _ = cam.project(pts)
    span_x, span_y = float(x.max() - x.min()), float(y.max() - y.min())
    usable = 1.0 - 2.0 * margin
    focal = min(usable * width / span_x if span_x > 0 else np.inf, usable * height / span_y if span_y > 0 else np.inf)
    if not np.isfinite(focal):
        focal = usable * min(width, height)
    center = np.array([0.5 * width - focal * 0.5 * (x.max() + x.min()), 0.5 * height - focal * 0.5 * (y.max() + y.min())])
    return Camera(rotation, cam.eye, perspective, float(focal), center, int(width), int(height))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(n, 3)`` of a triangle mesh (zero where undefined)."""
    v = as_points(vertices)
    f = np.asarray(faces)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    corners = f.reshape(-1)
    normals = np.stack([np.bincount(corners, np.repeat(cross[:, a], 3), minlength=len(v)) for a in range(3)], axis=1)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def _lambert(normals: np.ndarray, light: np.ndarray) -> np.ndarray:
    return _AMBIENT + (1.0 - _AMBIENT) * np.abs(normals @ light)


def _base_colors(obj, color, n: int) -> np.ndarray:
    if color is None and obj.colors is not None:
        return obj.colors[:, :3].astype(np.float32) / 255.0
    rgb = np.asarray(DEFAULT_COLOR if color is None else color, dtype=np.float32).reshape(3) / 255.0
    return np.broadcast_to(rgb, (n, 3))


def _draw_mesh(mesh: Mesh, cam: Camera, zbuf, image, *, color, shading: str, edges: bool, scale: int) -> None:
    from .rasterize import draw_triangles

    faces = np.require(mesh.faces, requirements=["C", "W"])  # one compiled kernel type: writable arrays
    x, y, depth = cam.project(mesh.vertices)
    base = _base_colors(mesh, color, len(mesh.vertices))
    light = cam.light()
    if shading == "flat":
        v = mesh.vertices
        face_n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
        face_n /= np.maximum(np.linalg.norm(face_n, axis=1, keepdims=True), 1e-300)
        face_rgb = base[faces].mean(axis=1) * _lambert(face_n, light)[:, None]
        corners = np.repeat(face_rgb[:, None, :], 3, axis=1)
    elif shading == "smooth":
        normals = mesh.normals if mesh.normals is not None else vertex_normals(mesh.vertices, faces)
        corners = (base * _lambert(normals, light)[:, None])[faces]
    else:
        raise ScanmeshError(f"shading must be 'smooth' or 'flat', got {shading!r}")
    edge_rgb = np.array([0.25, 0.27, 0.3], dtype=np.float32)
    draw_triangles(x, y, depth, faces, np.ascontiguousarray(corners, dtype=np.float32), zbuf, image, 0.8 * scale if edges else 0.0, edge_rgb)


def _draw_cloud(cloud: PointCloud, cam: Camera, zbuf, image, *, color, shading: str, point_size, scale: int) -> None:
    from .rasterize import draw_points

    x, y, depth = cam.project(cloud.points)
    base = _base_colors(cloud, color, len(cloud))
    spacing = None
    if shading == "depth":
        dist = np.linalg.norm(cam.to_camera(cloud.points), axis=1)
        near, far = np.nanmin(dist), np.nanmax(dist)
        shade = 1.0 - 0.6 * (dist - near) / (far - near) if far > near else np.ones(len(cloud))
    elif shading in ("smooth", "flat"):
        normals = cloud.normals
        if normals is None:
            normals, spacing = local_frames(cloud.points)
        shade = _lambert(normals, cam.light())
    else:
        raise ScanmeshError(f"shading must be 'smooth', 'flat' or 'depth', got {shading!r}")
    if point_size is None:
        if spacing is None:
            spacing = local_frames(cloud.points)[1]
        # discs of 0.75 times the local spacing close the gaps of a regular sampling
        pixels_per_unit = cam.focal * depth if cam.perspective else np.full(len(x), cam.focal)
        radius = 0.75 * spacing * pixels_per_unit
    else:
        radius = np.full(len(x), float(point_size) * scale)
    colors = np.ascontiguousarray(base * shade[:, None], dtype=np.float32)
    draw_points(x, y, depth, np.clip(radius, 0.71, 12.0 * scale), colors, zbuf, image)


def local_frames(points: np.ndarray, *, k: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Unoriented PCA normals ``(n, 3)`` from the ``k`` nearest neighbours and the local
    spacing ``(n,)`` (distance to the 4th nearest other point), for shading and splat sizes.

    Neighbours are distinct points: a point stored several times gets the normal and
    spacing of its first occurrence. Non-finite points get NaN; with fewer than 5
    (distinct) points the spacing is 0 and the normals point along z.
    """
    from scipy.spatial import cKDTree

    pts = as_points(points)
    ok = np.isfinite(pts).all(axis=1)
    normals = np.full(pts.shape, np.nan)
    spacing = np.full(len(pts), np.nan)
    good = pts[ok]
    if len(good) < 5:
        normals[ok], spacing[ok] = (0.0, 0.0, 1.0), 0.0
        return normals, spacing
    from .distinct import first_occurrences
    from .normals import pca_normals

    dist, idx = cKDTree(good).query(good, k=min(k, len(good)))
    if not dist[:, 1].all():  # a point coincides with another: the frames of the distinct points
        first, slot = first_occurrences(good)
        if len(first) < len(good):
            distinct_normals, distinct_spacing = local_frames(good[first], k=k)
            normals[ok], spacing[ok] = distinct_normals[slot], distinct_spacing[slot]
            return normals, spacing
    normals[ok] = pca_normals(good, idx.astype(np.int64))
    spacing[ok] = dist[:, 4]
    return normals, spacing


def render(
    obj,
    path: str | os.PathLike | None = None,
    *,
    width: int = 800,
    height: int = 600,
    view=None,
    color=None,
    background=(255, 255, 255),
    up: str = "y",
    projection: str = "perspective",
    shading: str = "smooth",
    edges: bool = False,
    point_size: float | None = None,
    supersample: int = 2,
) -> np.ndarray:
    """A shaded picture ``(height, width, 3) uint8`` of a :class:`Mesh` or :class:`PointCloud`.

    ``view``: ``(azimuth, elevation)`` degrees (default ``(35, 25)``) or a
    :class:`Camera` from :func:`frame` (to show several objects the same way; its size
    then replaces ``width`` and ``height``).
    ``color``: RGB 0-255 for the whole object (default: the object's own colours, else
    light steel blue). ``point_size``: splat radius in pixels (default: 0.7 times the
    median nearest-neighbour spacing, projected). ``path``: also write the picture there as a PNG (atomically).
    An ``(n, 3)`` array renders as a point cloud; trimesh, Open3D and PyVista objects as
    the Mesh or PointCloud they convert to (:func:`scanmesh.interop.coerce`).
    """
    obj = coerce(obj)
    if not isinstance(obj, (Mesh, PointCloud)):
        obj = PointCloud(as_points(obj))
    for name, value in (("width", width), ("height", height), ("supersample", supersample)):
        if not isinstance(value, (int, np.integer)) or not 1 <= value <= 16384:
            raise ScanmeshError(f"{name} must be an integer between 1 and 16384, got {value!r}")
    if len(obj.points) == 0:
        raise ScanmeshError("nothing to render: the object has no points")
    cam = view if isinstance(view, Camera) else frame(obj.points, width, height, view=view, up=up, projection=projection)
    big = cam.scaled(supersample)
    zbuf = np.full((big.height, big.width), -np.inf)
    bg = np.asarray(background, dtype=np.float32).reshape(3) / 255.0
    image = np.empty((big.height, big.width, 3), dtype=np.float32)
    image[:] = bg
    if isinstance(obj, Mesh) and len(obj.faces):
        _draw_mesh(obj, big, zbuf, image, color=color, shading=shading, edges=edges, scale=supersample)
    else:
        cloud = obj if isinstance(obj, PointCloud) else obj.to_cloud()
        _draw_cloud(cloud, big, zbuf, image, color=color, shading=shading, point_size=point_size, scale=supersample)
    small = image.reshape(cam.height, supersample, cam.width, supersample, 3).mean(axis=(1, 3))
    out = np.clip(np.rint(small * 255.0), 0, 255).astype(np.uint8)
    if path is not None:
        from .io.png import write_png

        write_png(path, out)
    return out
