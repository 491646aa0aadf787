"""Merging posed range scans into one point cloud, without the overlaps counted twice.

Each scan is moved to the common (world) frame by its pose (4x4 scan -> world, as
:func:`scanmesh.read_conf` gives them for a Stanford ``.conf``), then the scans are
concatenated in order. Where scans overlap, the surface is sampled by both; with
``dedup`` a point of a later scan is dropped when a kept point of an *earlier* scan lies
within ``spacing_factor`` times its local spacing (the mean distance to its
:data:`SPACING_NEIGHBOURS` nearest distinct neighbours in its own scan: a point the scan
stores twice is not its own neighbour). Points of one scan are never compared with each
other, so a single scan passes unchanged (its repeated points too).

The result keeps, per point, which scan it came from (attribute ``scan``, int32) and its
index in that scan (attribute ``scan_index``, int64: the index map back to the inputs),
the normals and colours when every scan has them, and per scan the sensor position in
the world frame (``metadata["viewpoints"]``) so a surface reconstruction can orient
normals towards the scanner that saw each point. A scan without a viewpoint gets the
view frame the range reconstruction would use (:func:`.range_scan.view_frame`): for an
orthographic scan (the Stanford grids) a virtual sensor placed
:data:`VIRTUAL_SENSOR_DISTANCE` bounding-box diagonals back along its view direction.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..distinct import first_occurrences
from ..geometry import PointCloud, as_points, check_finite
from ..interop import coerce
from ..transforms import apply_transform, is_rotation

SPACING_FACTOR = 0.75
"""Default ``spacing_factor``: the ten bunny scans with ``bun.conf`` (362,272 points) keep
133,732 (37%); the closest two points are then 0.45 mm apart (0.006 mm without dedup),
against the scans' 0.5 mm grid step, so overlaps end at about one scan's density."""

SPACING_NEIGHBOURS = 4
"""Neighbours (in the point's own scan) whose mean distance is the point's local spacing."""

VIRTUAL_SENSOR_DISTANCE = 100.0
"""Distance, in bounding-box diagonals, of the virtual sensor of an orthographic scan."""


def merge_scans(
    clouds: Sequence,
    poses: Sequence | None = None,
    *,
    dedup: bool = True,
    spacing_factor: float = SPACING_FACTOR,
) -> PointCloud:
    """One PointCloud in the world frame from several scans.

    Parameters
    ----------
    clouds : sequence of PointCloud (or ``(n, 3)`` arrays, or trimesh / Open3D / PyVista
        point clouds), at least one.
    poses : None (the scans are already in one frame) or one rigid 4x4 transform
        (scan -> world) per cloud, e.g. ``list(read_conf(path).scans.values())``.
    dedup : drop overlap duplicates (see the module doc).
    spacing_factor : a later scan's point is dropped when a kept point of an earlier scan
        is nearer than this times its local spacing. Positive; default :data:`SPACING_FACTOR`.

    Returns
    -------
    PointCloud: ``points (N, 3) float64`` in the world frame, scan by scan in input order;
    ``normals`` rotated into the world frame (only when every scan has normals);
    ``colors`` (only when every scan has them); attributes ``scan (N,) int32`` and
    ``scan_index (N,) int64``; metadata ``viewpoints`` (one ``[x, y, z]`` per scan, world
    frame), ``points_before``, ``points_after``, ``dropped_per_scan``, ``spacing_factor``.
    """
    if isinstance(clouds, PointCloud) or len(clouds) == 0:
        raise ValueError("merge_scans needs a non-empty sequence of point clouds")
    clouds = [c if isinstance(c, PointCloud) else PointCloud(as_points(c)) for c in map(coerce, clouds)]
    if poses is None:
        poses = [np.eye(4)] * len(clouds)
    if len(poses) != len(clouds):
        raise ValueError(f"merge_scans got {len(clouds)} clouds but {len(poses)} poses")
    poses = [_rigid(T, i) for i, T in enumerate(poses)]
    factor = float(spacing_factor)
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"spacing_factor must be a positive finite number, got {spacing_factor!r}")

    kept_points, kept_index, viewpoints, dropped = [], [], [], []
    tree = None
    for i, (cloud, T) in enumerate(zip(clouds, poses)):
        check_finite(cloud.points, f"merge_scans (scan {i})")
        world = apply_transform(cloud.points, T)
        viewpoints.append([float(x) for x in _world_viewpoint(cloud, T)])
        keep = np.arange(len(world))
        if dedup and tree is not None and len(world):
            radius = factor * _spacing(world)
            d, _ = tree.query(world, k=1, distance_upper_bound=float(radius.max()))
            keep = np.flatnonzero(~(d < radius))
        dropped.append(int(len(world) - len(keep)))
        kept_points.append(world[keep])
        kept_index.append(keep)
        if dedup and i + 1 < len(clouds):
            tree = cKDTree(np.concatenate(kept_points))

    points = np.concatenate(kept_points)
    scan = np.concatenate([np.full(len(k), i, np.int32) for i, k in enumerate(kept_index)])
    normals = None
    if all(c.normals is not None for c in clouds):
        normals = np.concatenate([c.normals[k] @ T[:3, :3].T for c, T, k in zip(clouds, poses, kept_index)])
    colors = None
    if all(c.colors is not None for c in clouds) and len({c.colors.shape[1] for c in clouds}) == 1:
        colors = np.concatenate([c.colors[k] for c, k in zip(clouds, kept_index)])
    metadata = {
        "viewpoints": viewpoints,
        "points_before": int(sum(len(c) for c in clouds)),
        "points_after": len(points),
        "dropped_per_scan": dropped,
        "spacing_factor": factor,
    }
    return PointCloud(points, normals=normals, colors=colors,
                      attributes={"scan": scan, "scan_index": np.concatenate(kept_index).astype(np.int64)},
                      metadata=metadata)


def _rigid(T, i: int) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"pose {i} must be a finite 4x4 transform, got shape {T.shape}")
    if not is_rotation(T[:3, :3]) or not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"pose {i} is not a rigid transform (rotation and translation)")
    return T


def _spacing(points: np.ndarray) -> np.ndarray:
    """Per point mean distance to its nearest distinct neighbours in the same scan (``inf``
    for a lone point); a point stored several times gets the spacing of its first occurrence."""
    k = min(SPACING_NEIGHBOURS, len(points) - 1)
    if k < 1:
        return np.full(len(points), np.inf)
    d, _ = cKDTree(points).query(points, k=k + 1)
    if not d[:, 1].all():  # a point coincides with another
        first, slot = first_occurrences(points)
        if len(first) < len(points):
            return _spacing(points[first])[slot]
    return d[:, 1:].mean(axis=1)


def _world_viewpoint(cloud: PointCloud, T: np.ndarray) -> np.ndarray:
    """The scan's sensor position in the world frame (a virtual one for orthographic scans)."""
    from .range_scan import view_frame

    frame = view_frame(cloud)
    if frame.sensor is not None:
        sensor = frame.sensor + frame.origin
    else:
        diagonal = float(np.linalg.norm(np.ptp(cloud.points, axis=0)))
        sensor = frame.origin - VIRTUAL_SENSOR_DISTANCE * (diagonal if diagonal > 0 else 1.0) * frame.axes[2]
    return T[:3, :3] @ sensor + T[:3, 3]
