"""Measuring meshes: quality figures of one mesh, and distances / face recovery against a reference.

- :func:`quality` -> :class:`Quality`: counts, topology, angles, aspect ratios, area, volume.
- :func:`compare` -> :class:`Comparison`: point-to-triangle distances both ways (mean,
  Chamfer, Hausdorff, F-score) and the share of reference faces recovered exactly.
- :func:`point_to_mesh_distance`: exact nearest point on a mesh (BVH).
- :func:`delaunay_recoverable_faces`, :func:`recovered_faces`: boolean masks over faces.
"""

from .compare import Comparison, compare
from .distance import point_to_mesh_distance
from .quality import Quality, quality
from .recovery import delaunay_recoverable_faces, recovered_faces

__all__ = [
    "Comparison",
    "Quality",
    "compare",
    "delaunay_recoverable_faces",
    "point_to_mesh_distance",
    "quality",
    "recovered_faces",
]
