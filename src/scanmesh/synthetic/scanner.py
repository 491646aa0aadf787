"""A simulated range scanner: cast a camera's rays at an analytic shape, return a range image.

Scanner frame (both cameras): the scanner looks along its own **-z** axis, **x** points
right and **y** up in the image (the OpenGL camera convention); range (the distance
along the ray) is positive and scanner-frame hit points have ``z < 0``. Grid row 0 is
the *bottom* row of the image (smallest y) and column 0 the left one, as in Stanford
range grids, so :meth:`PointCloud.grid_faces` is counter-clockwise seen from the scanner.

- :class:`OrthographicCamera`: parallel rays along -z from a ``width x height`` grid of
  origins in the plane z = 0, ``spacing`` apart, centred on the z axis (like the Stanford
  Cyberware scans, which are regular in x and y).
- :class:`PinholeCamera`: rays from the origin through the pixel centres of a
  ``width x height`` image with focal length ``focal`` in pixels (like a Kinect:
  640 x 480, focal about 525).

Poses are 4 x 4 matrices taking scanner coordinates to world (shape) coordinates,
column-vector convention: ``p_world = R @ p_scanner + t``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..geometry import PointCloud
from .shapes import Shape


def _pixel_offsets(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """x, y ``(height * width,)`` of the pixel centres from the image centre, in pixels, row-major from the bottom row."""
    gx, gy = np.meshgrid(np.arange(width) - 0.5 * (width - 1), np.arange(height) - 0.5 * (height - 1))
    return gx.ravel(), gy.ravel()


@dataclass(frozen=True)
class OrthographicCamera:
    """Parallel rays along -z from a ``width x height`` grid, ``spacing`` apart (length units)."""

    width: int
    height: int
    spacing: float

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins and unit directions, both ``(height * width, 3)``, row-major from the bottom row."""
        gx, gy = _pixel_offsets(self.width, self.height)
        origins = np.column_stack([gx * self.spacing, gy * self.spacing, np.zeros(gx.size)])
        directions = np.zeros_like(origins)
        directions[:, 2] = -1.0
        return origins, directions

    def metadata(self) -> dict:
        return {"camera": "orthographic", "spacing": self.spacing}


@dataclass(frozen=True)
class PinholeCamera:
    """Rays from the origin through pixel centres; ``focal`` in pixels, principal point at the image centre."""

    width: int
    height: int
    focal: float

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins (all zero) and unit directions, both ``(height * width, 3)``, row-major from the bottom row."""
        gx, gy = _pixel_offsets(self.width, self.height)
        directions = np.column_stack([gx / self.focal, gy / self.focal, -np.ones(gx.size)])
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return np.zeros_like(directions), directions

    def metadata(self) -> dict:
        return {"camera": "pinhole", "focal": self.focal}


@dataclass(frozen=True, eq=False)
class Scan:
    """One simulated range scan.

    ``cloud``: hit points in scanner coordinates (row-major over the image), with
    ``grid (H, W)`` (index of each pixel's point, -1 = no hit) and ``viewpoint`` the
    identity (the sensor is at the scanner frame's origin). ``pose (4, 4)``: scanner to
    world. ``outlier (n,) bool``: which points are simulated outliers.
    """

    cloud: PointCloud
    pose: np.ndarray
    name: str
    outlier: np.ndarray

    def world_points(self) -> np.ndarray:
        """The points ``(n, 3)`` in world coordinates (``R p + t``)."""
        return self.cloud.points @ self.pose[:3, :3].T + self.pose[:3, 3]


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose ``(4, 4)`` of a scanner at ``eye`` whose -z axis points at ``target``, y towards ``up``.

    When ``up`` is (nearly) parallel to the viewing direction, world y (or x) stands in.
    """
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    back = eye - target
    if not np.linalg.norm(back) > 0:
        raise ValueError("eye and target coincide")
    back /= np.linalg.norm(back)
    for candidate in (up, (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)):
        right = np.cross(np.asarray(candidate, dtype=np.float64), back)
        if np.linalg.norm(right) > 1e-6:
            break
    right /= np.linalg.norm(right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, np.cross(back, right), back, eye
    return pose


def scan(
    shape: Shape,
    pose,
    camera: OrthographicCamera | PinholeCamera,
    *,
    noise: float = 0.0,
    outliers: float = 0.0,
    seed=None,
    name: str = "scan",
    normals: bool = False,
) -> Scan:
    """Scan ``shape`` with ``camera`` placed at ``pose`` (scanner to world, 4 x 4).

    ``noise``: standard deviation (length units) of Gaussian noise added to each range,
    i.e. along the ray. ``outliers``: fraction of the hits replaced by a point at a
    uniform random range where the ray crosses the shape's bounding sphere. ``seed``
    makes the noise and outliers reproducible. ``normals``: attach the true unit
    normals (scanner frame, before noise) to the cloud.
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (4, 4):
        raise ValueError(f"pose must be 4 x 4, got {pose.shape}")
    if not noise >= 0 or not 0 <= outliers <= 1:
        raise ValueError(f"need noise >= 0 and 0 <= outliers <= 1, got {noise}, {outliers}")
    rng = np.random.default_rng(seed)
    rot, shift = pose[:3, :3], pose[:3, 3]
    origins, directions = camera.rays()
    t = shape.intersect(origins @ rot.T + shift, directions @ rot.T)
    hit = np.flatnonzero(np.isfinite(t))
    ranges = t[hit] + (rng.normal(0.0, noise, len(hit)) if noise > 0 else 0.0)
    outlier = np.zeros(len(hit), dtype=bool)
    n_out = round(outliers * len(hit))
    if n_out:
        pick = rng.choice(len(hit), n_out, replace=False)
        outlier[pick] = True
        center, radius = shape.bounding_sphere
        o_w = origins[hit[pick]] @ rot.T + shift
        d_w = directions[hit[pick]] @ rot.T
        b = np.einsum("ij,ij->i", d_w, o_w - center)
        w = np.sqrt(np.maximum(b * b - np.einsum("ij,ij->i", o_w - center, o_w - center) + radius**2, 0.0))
        ranges[pick] = rng.uniform(np.maximum(-b - w, 0.0), -b + w)
    points = origins[hit] + ranges[:, None] * directions[hit]
    grid = np.full(camera.height * camera.width, -1, dtype=np.int32)
    grid[hit] = np.arange(len(hit), dtype=np.int32)
    true_normals = None
    if normals:
        exact = origins[hit] + t[hit, None] * directions[hit]
        true_normals = shape.normals_at(exact @ rot.T + shift) @ rot
    cloud = PointCloud(
        points,
        normals=true_normals,
        grid=grid.reshape(camera.height, camera.width),
        viewpoint=np.eye(4),
        metadata={"source": "scanmesh.synthetic", "shape": shape.name, "noise": float(noise), "outliers": float(outliers), **camera.metadata()},
    )
    pose = pose.copy()
    pose.flags.writeable = outlier.flags.writeable = False
    return Scan(cloud=cloud, pose=pose, name=name, outlier=outlier)


def view_poses(shape: Shape, n_views: int, distance: float, *, elevation: float = 25.0) -> list[np.ndarray]:
    """Poses of ``n_views`` scanners looking at the shape's centre from ``distance``.

    One view per ``n_views - 1`` azimuths evenly spaced on a ring at ``elevation``
    degrees, then one from straight above (z up); a single view is the first ring view.
    """
    if n_views < 1:
        raise ValueError(f"need at least one view, got {n_views}")
    center = shape.bounding_sphere[0]
    ring = max(n_views - 1, 1)
    el = math.radians(elevation)
    poses = []
    for k in range(ring):
        az = 2 * math.pi * k / ring
        direction = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        poses.append(look_at(center + distance * direction, center))
    if n_views > 1:
        poses.append(look_at(center + distance * np.array([0.0, 0.0, 1.0]), center, up=(0.0, 1.0, 0.0)))
    return poses


def scan_around(shape: Shape, n_views: int = 6, **options) -> list[Scan]:
    """The scans of :func:`iter_scans` as a list."""
    return list(iter_scans(shape, n_views, **options))


def iter_scans(
    shape: Shape,
    n_views: int = 6,
    *,
    camera: str = "ortho",
    resolution: Sequence[int] = (200, 200),
    focal: float | None = None,
    elevation: float = 25.0,
    margin: float = 1.1,
    noise: float = 0.0,
    outliers: float = 0.0,
    seed=None,
    normals: bool = False,
) -> Iterator[Scan]:
    """Scans of ``shape`` from :func:`view_poses`, one at a time, each with the whole shape in view.

    ``camera``: ``"ortho"`` or ``"pinhole"``; ``resolution``: ``(width, height)`` pixels.
    The image covers the bounding sphere times ``margin``: the orthographic spacing is
    chosen so, and the pinhole camera (``focal`` in pixels, default 525 scaled by
    ``width / 640``, the Kinect's) stands far enough back. Scans are named
    ``"{shape.name}_{k:03d}"``; each has its own random stream drawn from ``seed``.
    ``noise``, ``outliers``, ``normals``: as for :func:`scan`.
    """
    width, height = (int(v) for v in resolution)
    if width < 1 or height < 1:
        raise ValueError(f"resolution must be positive, got {width} x {height}")
    radius = shape.bounding_sphere[1] * margin
    if camera == "ortho":
        cam = OrthographicCamera(width, height, 2 * radius / min(width, height))
        distance = 2 * radius
    elif camera == "pinhole":
        f = 525.0 * width / 640.0 if focal is None else float(focal)
        cam = PinholeCamera(width, height, f)
        distance = radius / math.sin(math.atan(0.5 * min(width, height) / f))
    else:
        raise ValueError(f"camera must be 'ortho' or 'pinhole', got {camera!r}")
    poses = view_poses(shape, n_views, distance, elevation=elevation)
    for k, (pose, stream) in enumerate(zip(poses, np.random.SeedSequence(seed).spawn(n_views))):
        yield scan(shape, pose, cam, noise=noise, outliers=outliers, seed=stream, name=f"{shape.name}_{k:03d}", normals=normals)
