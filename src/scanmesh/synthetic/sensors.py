"""360-degree range sensors standing inside a :class:`~.scenes.Scene`: a terrestrial laser
scanner and a rotating line scanner, with range noise, dropouts and a range limit.

Sensor frame: z up; a ray at azimuth ``az`` (from +x towards +y) and elevation ``el``
(above the xy plane) has direction ``(cos el cos az, cos el sin az, sin el)``. The pose
``(4, 4)`` takes sensor to world coordinates (``p_world = R p + t``).

Both sensors sweep a :class:`RayGrid` of ``rows x columns`` rays: rows are elevations,
increasing; columns are azimuths, increasing, at the centres of ``360 / az_step`` equal
cells from -180 degrees, so the azimuth seam (+-180, the sensor's -x axis) falls between
the last column and the first; elevations likewise fill ``[el_min, el_max]`` with cells
(the default -60..+90 leaves a blind cone below the tripod and no ray exactly at the
zenith). A step that does not divide its span is rounded to the nearest that does; the
metadata give the steps used.

- :class:`SphericalScanner`: ``az_step_deg`` between columns, ``el_step_deg`` between rows.
- :class:`LineScanner`: a vertical line of points ``point_step_deg`` apart, turned
  ``line_step_deg`` between lines (lines are columns; 1.5 / 0.1 is anisotropy 1:15).

:func:`scan_scene` casts the rays at a scene and returns the points as a PointCloud.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..geometry import PointCloud
from .scenes import Scene


@dataclass(frozen=True, eq=False)
class RayGrid:
    """Ray directions over ``azimuths_deg (columns,)`` x ``elevations_deg (rows,)``, both increasing."""

    azimuths_deg: np.ndarray
    elevations_deg: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, columns)``: elevations by azimuths."""
        return len(self.elevations_deg), len(self.azimuths_deg)

    def directions(self) -> np.ndarray:
        """Unit directions ``(rows * columns, 3)`` in the sensor frame, row-major (row = elevation)."""
        az, el = np.meshgrid(np.radians(self.azimuths_deg), np.radians(self.elevations_deg))
        ce = np.cos(el)
        return np.column_stack([(ce * np.cos(az)).ravel(), (ce * np.sin(az)).ravel(), np.sin(el).ravel()])

    def densified(self, factor: float = 3.0, *, max_rays: int = 2_000_000) -> RayGrid:
        """A grid ``factor`` times denser both ways over the same rows' span and the full
        circle (the original rays among its own for a whole ``factor``), ``factor`` lowered
        so that it holds at most about ``max_rays`` rays."""
        rows, cols = self.shape
        factor = min(float(factor), math.sqrt(max_rays / max(rows * cols, 1)))
        n_cols = max(1, round(cols * factor))
        step = 360.0 / n_cols
        azimuths = -180.0 + (np.arange(n_cols) + 0.5) * step
        elevations = np.linspace(self.elevations_deg[0], self.elevations_deg[-1], max(1, round((rows - 1) * factor) + 1))
        return RayGrid(azimuths, elevations)

    def metadata(self) -> dict:
        rows, cols = self.shape
        return {"sensor": "ray grid", "rows": rows, "columns": cols}


def _cells(lo: float, hi: float, step: float) -> np.ndarray:
    """Centres of the equal cells, about ``step`` wide, that fill ``[lo, hi]``."""
    if not step > 0 or not hi > lo:
        raise ValueError(f"need a positive step and a non-empty span, got step {step} over [{lo}, {hi}]")
    n = max(1, round((hi - lo) / step))
    return lo + (np.arange(n) + 0.5) * ((hi - lo) / n)


@dataclass(frozen=True, kw_only=True)
class _Sweep:
    """What the two sensors share: the elevation span (keyword-only, degrees) and the grid
    from it and the two steps."""

    el_min_deg: float = -60.0
    el_max_deg: float = 90.0
    kind: ClassVar[str]

    @property
    def steps_deg(self) -> tuple[float, float]:
        """``(azimuth step, elevation step)`` as asked for, in degrees."""
        raise NotImplementedError

    def rays(self) -> RayGrid:
        """The :class:`RayGrid` the sensor sweeps."""
        if not -90.0 <= self.el_min_deg < self.el_max_deg <= 90.0:
            raise ValueError(f"need -90 <= el_min < el_max <= 90, got {self.el_min_deg}, {self.el_max_deg}")
        az_step, el_step = self.steps_deg
        return RayGrid(_cells(-180.0, 180.0, az_step), _cells(self.el_min_deg, self.el_max_deg, el_step))

    def metadata(self) -> dict:
        """``sensor`` (kind), the steps used (``az_step_deg``, ``el_step_deg``), the span,
        ``anisotropy`` (larger step over smaller) and the grid's ``rows`` and ``columns``."""
        grid = self.rays()
        rows, cols = grid.shape
        az_step = 360.0 / cols
        el_step = (self.el_max_deg - self.el_min_deg) / rows
        return {
            "sensor": self.kind,
            "az_step_deg": az_step,
            "el_step_deg": el_step,
            "el_min_deg": float(self.el_min_deg),
            "el_max_deg": float(self.el_max_deg),
            "anisotropy": max(az_step, el_step) / min(az_step, el_step),
            "rows": rows,
            "columns": cols,
        }


@dataclass(frozen=True)
class SphericalScanner(_Sweep):
    """A terrestrial laser scanner: columns ``az_step_deg`` apart over 360 degrees, rows
    ``el_step_deg`` apart over ``[el_min_deg, el_max_deg]``."""

    az_step_deg: float = 0.5
    el_step_deg: float = 0.5
    kind: ClassVar[str] = "spherical"

    @property
    def steps_deg(self) -> tuple[float, float]:
        return self.az_step_deg, self.el_step_deg


@dataclass(frozen=True)
class LineScanner(_Sweep):
    """A rotating line scanner: vertical lines ``line_step_deg`` apart in azimuth, points
    ``point_step_deg`` apart along each over ``[el_min_deg, el_max_deg]``."""

    line_step_deg: float = 1.5
    point_step_deg: float = 0.1
    kind: ClassVar[str] = "line"

    @property
    def steps_deg(self) -> tuple[float, float]:
        return self.line_step_deg, self.point_step_deg


def scan_scene(
    scene: Scene,
    sensor: SphericalScanner | LineScanner | RayGrid,
    pose=None,
    *,
    noise: float = 0.0,
    dropout: float = 0.0,
    max_range: float = math.inf,
    organized: bool = True,
    parts: bool = False,
    seed=None,
) -> PointCloud:
    """Scan ``scene`` with ``sensor`` at ``pose`` (sensor to world, 4 x 4; default the
    scene's ``sensor_pose``).

    ``noise``: standard deviation (metres) of Gaussian noise along each ray. ``dropout``:
    share of the returns missing at random; no return beyond ``max_range`` (metres) nor
    where a ray hits nothing. ``seed`` makes dropouts, noise and the shuffle reproducible.

    Returns a PointCloud of the returns in **world** coordinates, ``viewpoint`` the pose,
    ``metadata`` the scene, the sensor's (:meth:`~_Sweep.metadata`) and these options.
    ``organized`` (default): points row-major over the sensor's grid, ``grid (rows,
    columns)`` their indices (row = elevation, increasing; column = azimuth, increasing;
    -1 for no return). ``organized=False``: no grid, the points shuffled. ``parts``: the
    part of the scene each point lies on, as attribute ``"part"`` (int32, see
    :attr:`Scene.part_names`).
    """
    pose = np.array(scene.sensor_pose if pose is None else pose, dtype=np.float64)
    if pose.shape != (4, 4):
        raise ValueError(f"pose must be 4 x 4, got {pose.shape}")
    if not noise >= 0 or not 0 <= dropout <= 1 or not max_range > 0:
        raise ValueError(f"need noise >= 0, 0 <= dropout <= 1, max_range > 0; got {noise}, {dropout}, {max_range}")
    rng = np.random.default_rng(seed)
    grid = sensor if isinstance(sensor, RayGrid) else sensor.rays()
    directions = grid.directions() @ pose[:3, :3].T
    origin = pose[:3, 3]
    ranges, part = scene.cast(np.broadcast_to(origin, directions.shape), directions)
    keep = np.isfinite(ranges) & (ranges <= max_range)
    if dropout > 0:
        keep &= rng.random(len(keep)) >= dropout
    hit = np.flatnonzero(keep)
    r = ranges[hit] + (rng.normal(0.0, noise, len(hit)) if noise > 0 else 0.0)
    points = origin + r[:, None] * directions[hit]
    attributes = {"part": part[hit]} if parts else {}
    index = None
    if organized:
        index = np.full(len(ranges), -1, dtype=np.int32)
        index[hit] = np.arange(len(hit), dtype=np.int32)
        index = index.reshape(grid.shape)
    else:
        order = rng.permutation(len(hit))
        points = points[order]
        attributes = {name: values[order] for name, values in attributes.items()}
    metadata = {
        "source": "scanmesh.synthetic",
        "scene": scene.name,
        **sensor.metadata(),
        "noise": float(noise),
        "dropout": float(dropout),
        "max_range": float(max_range),
        "organized": bool(organized),
    }
    return PointCloud(points, attributes=attributes, grid=index, viewpoint=pose, metadata=metadata)
