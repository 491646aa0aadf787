"""Synthetic range scans of analytic shapes, with the true surface to compare against.

>>> from scanmesh import synthetic
>>> blob = synthetic.Blob()
>>> scans = synthetic.scan_around(blob, 5, noise=1e-3, seed=0)   # ring of 4 + top view
>>> scans[0].cloud.grid.shape, scans[0].pose.shape
((200, 200), (4, 4))
>>> err = blob.distance(scans[0].world_points())                # point-to-surface error

Shapes: :class:`Sphere`, :class:`Torus`, :class:`Blob` (star-shaped with concave dents),
:class:`Terrain` (height field with a hole). Scanner: :func:`scan` with an
:class:`OrthographicCamera` or :class:`PinholeCamera` at a pose, or :func:`scan_around` / :func:`iter_scans`.
Scenes seen from inside (:mod:`.scenes`): :func:`room`, :func:`street`, :func:`tunnel`,
scanned by a 360-degree :class:`SphericalScanner` or :class:`LineScanner` with
:func:`scan_scene` (:mod:`.sensors`) and measured against their truth with
:class:`ScanTruth` (:mod:`.truth`).
Partial views of any mesh with the exact motion between them (:mod:`.views`): :func:`view_pair`,
:func:`registration_error`, :func:`oracle_floor`.
"""

from .scanner import OrthographicCamera, PinholeCamera, Scan, iter_scans, look_at, scan, scan_around, view_poses
from .scenes import SCENES, Scene, room, sensor_pose, street, tunnel
from .sensors import LineScanner, RayGrid, SphericalScanner, scan_scene
from .shapes import SHAPES, Blob, Shape, Sphere, Terrain, Torus, make_shape
from .truth import ScanTruth, SceneScore
from .views import NOISE_KINDS, ViewPair, model_spacing, oracle_floor, registration_error, view_pair

__all__ = [
    "NOISE_KINDS",
    "SCENES",
    "SHAPES",
    "Blob",
    "LineScanner",
    "OrthographicCamera",
    "PinholeCamera",
    "RayGrid",
    "Scan",
    "ScanTruth",
    "Scene",
    "SceneScore",
    "Shape",
    "Sphere",
    "SphericalScanner",
    "Terrain",
    "Torus",
    "ViewPair",
    "iter_scans",
    "look_at",
    "make_shape",
    "model_spacing",
    "oracle_floor",
    "registration_error",
    "room",
    "scan",
    "scan_around",
    "scan_scene",
    "sensor_pose",
    "street",
    "tunnel",
    "view_pair",
    "view_poses",
]
