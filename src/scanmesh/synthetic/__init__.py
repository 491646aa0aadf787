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
Partial views of any mesh with the exact motion between them (:mod:`.views`): :func:`view_pair`,
:func:`registration_error`, :func:`oracle_floor`.
"""

from .scanner import OrthographicCamera, PinholeCamera, Scan, iter_scans, look_at, scan, scan_around, view_poses
from .shapes import SHAPES, Blob, Shape, Sphere, Terrain, Torus, make_shape
from .views import NOISE_KINDS, ViewPair, model_spacing, oracle_floor, registration_error, view_pair

__all__ = [
    "NOISE_KINDS",
    "SHAPES",
    "Blob",
    "OrthographicCamera",
    "PinholeCamera",
    "Scan",
    "Shape",
    "Sphere",
    "Terrain",
    "Torus",
    "ViewPair",
    "iter_scans",
    "look_at",
    "make_shape",
    "model_spacing",
    "oracle_floor",
    "registration_error",
    "scan",
    "scan_around",
    "view_pair",
    "view_poses",
]
