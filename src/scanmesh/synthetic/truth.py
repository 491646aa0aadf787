"""How well a mesh reconstructed from a 360-degree scan of a :class:`~.scenes.Scene` fits the truth.

:class:`ScanTruth` holds the scene, the sensor and its pose; its ``visible`` surface is a
dense, noise-free, dropout-free sweep from the same place (:meth:`RayGrid.densified`: 3
times the scan's density both ways over the scan's rows and the full circle, at most about
2 M rays; returns beyond the scan's ``max_range`` left out, since the sensor never sees
them). Its :meth:`~ScanTruth.score` measures a mesh (:class:`SceneScore`):

- ``coverage``: the share of the visible samples within ``tolerance`` (1 cm) of the mesh,
  by exact point-to-triangle distance. The samples are the sensor's rays, so the surface
  counts as the sensor sees it (by angle, not by area);
- ``misses_at_silhouettes``: of the samples farther than that, the share within half the
  scan's larger step (by angle about the sensor) of a silhouette — a sample of the sweep
  next to one of another part, one more than 5% nearer or farther, or no return (the sky,
  the range limit). There a surface runs on past its last scan line, where no face through
  the scan's points reaches;
- ``off_truth``: the share of faces whose centroid lies farther than ``off_fraction`` (2%)
  of its range (distance to the sensor) from the scene's surface;
- ``seam_boundary_edges``: boundary edges running along the azimuth seam, both ends in
  its columns (within one scan azimuth step of +-180 degrees about the sensor) on the same
  side of it: an open crack along the seam. The scenes' default poses face the seam at a plain wall,
  so there it should be 0;
- the topology of :func:`scanmesh.quality`: non-manifold edges and vertices, boundary
  edges, and vertices no face uses (``unreferenced``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np

from ..geometry import Mesh, PointCloud
from .scenes import Scene
from .sensors import LineScanner, SphericalScanner, scan_scene


@dataclass(frozen=True)
class SceneScore:
    """The figures of :meth:`ScanTruth.score` (shares in [0, 1])."""

    faces: int
    coverage: float
    misses_at_silhouettes: float
    off_truth: float
    off_truth_faces: int
    nonmanifold_edges: int
    nonmanifold_vertices: int
    boundary_edges: int
    seam_boundary_edges: int
    unreferenced: int

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class ScanTruth:
    """``scene`` scanned by ``sensor`` at ``pose`` (default the scene's ``sensor_pose``),
    returns no farther than ``max_range`` metres."""

    scene: Scene
    sensor: SphericalScanner | LineScanner
    pose: np.ndarray | None = None
    max_range: float = math.inf
    factor: float = 3.0
    max_rays: int = 2_000_000

    @cached_property
    def visible(self) -> PointCloud:
        """The visible surface: the dense sweep as an organized cloud with attribute ``"part"``."""
        dense = self.sensor.rays().densified(self.factor, max_rays=self.max_rays)
        return scan_scene(self.scene, dense, self.pose, max_range=self.max_range, parts=True)

    def score(self, mesh: Mesh, *, tolerance: float = 0.01, off_fraction: float = 0.02) -> SceneScore:
        """The :class:`SceneScore` of ``mesh`` (world coordinates, metres)."""
        from ..metrics import quality

        q = quality(mesh)
        off = off_truth_faces(mesh, self.scene, self.visible.viewpoint[:3, 3], off_fraction)
        samples = self.visible.points
        miss = missed(mesh, samples, tolerance)
        return SceneScore(
            faces=q.faces,
            coverage=float(1.0 - miss.mean()) if len(samples) else 0.0,
            misses_at_silhouettes=self._at_silhouettes(samples[miss]),
            off_truth=float(off.mean()) if len(off) else 0.0,
            off_truth_faces=int(off.sum()),
            nonmanifold_edges=q.nonmanifold_edges,
            nonmanifold_vertices=q.nonmanifold_vertices,
            boundary_edges=q.boundary_edges,
            seam_boundary_edges=seam_boundary_edges(mesh, self.visible.viewpoint, self.sensor.metadata()["az_step_deg"]),
            unreferenced=q.vertices - q.used_vertices,
        )


    @cached_property
    def _silhouettes(self):
        """A k-d tree of the unit directions (about the sensor) of the sweep's samples at a silhouette."""
        from scipy.spatial import cKDTree

        sweep = self.visible
        grid, part = sweep.grid, np.asarray(sweep.attributes["part"])
        r = np.linalg.norm(sweep.points - sweep.viewpoint[:3, 3], axis=1)
        edge = np.zeros(len(r), bool)
        for a, b in ((grid[:, :-1], grid[:, 1:]), (grid[:-1, :], grid[1:, :])):
            both = (a >= 0) & (b >= 0)
            i, j = a[both], b[both]
            jump = (part[i] != part[j]) | (np.abs(r[i] - r[j]) > 0.05 * np.minimum(r[i], r[j]))
            edge[i[jump]] = edge[j[jump]] = True
            edge[a[(a >= 0) & (b < 0)]] = edge[b[(b >= 0) & (a < 0)]] = True
        return cKDTree(self._directions(sweep.points[edge]))

    def _directions(self, points: np.ndarray) -> np.ndarray:
        local = points - self.visible.viewpoint[:3, 3]
        return local / np.linalg.norm(local, axis=1, keepdims=True)

    def _at_silhouettes(self, missed: np.ndarray) -> float:
        """The share of the points ``missed`` within half the scan's larger step of a silhouette."""
        if not len(missed) or not self._silhouettes.n:
            return 0.0
        steps = self.sensor.metadata()
        half = 0.5 * math.radians(max(steps["az_step_deg"], steps["el_step_deg"]))
        chord, _ = self._silhouettes.query(self._directions(missed), distance_upper_bound=2.0 * math.sin(0.5 * half))
        return float(np.isfinite(chord).mean())


def missed(mesh: Mesh, samples: np.ndarray, tolerance: float = 0.01) -> np.ndarray:
    """``(n,) bool``: the ``samples (n, 3)`` farther than ``tolerance`` from ``mesh`` (all of them for a mesh without faces)."""
    from ..metrics import point_to_mesh_distance

    if not len(mesh.faces) or not len(samples):
        return np.ones(len(samples), bool)
    return point_to_mesh_distance(samples, mesh)[0] > tolerance


def coverage(mesh: Mesh, samples: np.ndarray, tolerance: float = 0.01) -> float:
    """Share of ``samples (n, 3)`` within ``tolerance`` of ``mesh`` (0 for a mesh without faces)."""
    return float(1.0 - missed(mesh, samples, tolerance).mean()) if len(samples) else 0.0


def off_truth_faces(mesh: Mesh, scene: Scene, sensor: np.ndarray, fraction: float = 0.02) -> np.ndarray:
    """``(m,) bool``: the faces whose centroid is farther than ``fraction`` of its distance to
    ``sensor (3,)`` from the scene's surface."""
    centroids = mesh.vertices[mesh.faces].mean(axis=1)
    return scene.distance(centroids) > fraction * np.linalg.norm(centroids - sensor, axis=1)


def seam_boundary_edges(mesh: Mesh, pose: np.ndarray, az_step_deg: float) -> int:
    """Boundary edges of ``mesh`` along the azimuth seam (+-180 degrees in the frame of the
    sensor at ``pose (4, 4)``): both ends within ``az_step_deg`` of it on the same side, the
    edge running more in elevation than in azimuth (so the rims of the blind cone and of
    the sky, which cross the seam, do not count)."""
    from ..mesh_topology import edge_faces

    table = edge_faces(mesh.faces, len(mesh.vertices))
    a, b = table.edges[table.counts == 1].T
    local = (mesh.vertices - pose[:3, 3]) @ pose[:3, :3]
    azimuth = np.arctan2(local[:, 1], local[:, 0])
    elevation = np.arctan2(local[:, 2], np.hypot(local[:, 0], local[:, 1]))
    near = np.abs(azimuth) >= math.pi - math.radians(az_step_deg)
    same_side = np.signbit(azimuth[a]) == np.signbit(azimuth[b])
    sideways = np.abs(azimuth[a] - azimuth[b]) * np.cos(0.5 * (elevation[a] + elevation[b]))
    along = np.abs(elevation[a] - elevation[b]) > sideways
    return int(np.count_nonzero(near[a] & near[b] & same_side & along))
