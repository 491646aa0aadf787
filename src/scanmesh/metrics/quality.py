"""``quality(mesh)``: the figures that tell a usable mesh from a broken one."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..distinct import sorted_unique
from ..geometry import Mesh
from ..interop import coerce

ASPECT_QUANTILES = (0.5, 0.9, 0.99)


@dataclass(frozen=True)
class Quality:
    """Topology and element shape of one triangle mesh.

    Counts: ``vertices`` (all), ``used_vertices`` (in some face), ``faces``,
    ``degenerate_faces`` (a repeated vertex or zero area), ``boundary_edges`` (in one face),
    ``boundary_loops``, ``nonmanifold_edges`` (in 3+ faces), ``nonmanifold_vertices``,
    ``components`` (face-connected through edges), ``euler_characteristic`` (V - E + F over
    the used vertices). ``closed``: every edge in exactly two faces;
    ``consistently_oriented``: no directed edge in two faces. ``area`` (units squared);
    ``volume``: signed enclosed volume (units cubed) when closed, else ``None``.
    Angles in degrees over the non-degenerate faces: ``min_angle``, ``max_angle``,
    ``mean_min_angle`` (mean of each face's smallest angle; 60 for equilateral faces).
    Aspect ratio ``R / (2 r)`` (circumradius over twice the inradius, 1 for an equilateral
    face) of the non-degenerate faces: ``aspect_median``, ``aspect_p90``, ``aspect_p99``,
    ``aspect_max``. Shape figures are ``None`` for a mesh without non-degenerate faces.
    """

    vertices: int
    used_vertices: int
    faces: int
    degenerate_faces: int
    boundary_edges: int
    boundary_loops: int
    nonmanifold_edges: int
    nonmanifold_vertices: int
    components: int
    euler_characteristic: int
    closed: bool
    consistently_oriented: bool
    area: float
    volume: float | None
    min_angle: float | None
    max_angle: float | None
    mean_min_angle: float | None
    aspect_median: float | None
    aspect_p90: float | None
    aspect_p99: float | None
    aspect_max: float | None

    def as_dict(self) -> dict:
        """The figures as a JSON-ready dict (Python ints, floats, bools and ``None``)."""
        return asdict(self)

    def summary_lines(self) -> list[str]:
        """Human-readable lines, one figure group each."""

        def f(x, spec=".3g"):
            return "-" if x is None else format(x, spec)

        orientation = "consistently" if self.consistently_oriented else "not consistently"
        return [
            f"vertices {self.vertices:,} ({self.used_vertices:,} used), faces {self.faces:,} ({self.degenerate_faces:,} degenerate)",
            (
                f"boundary edges {self.boundary_edges:,} in {self.boundary_loops:,} loops; "
                f"non-manifold edges {self.nonmanifold_edges:,}, vertices {self.nonmanifold_vertices:,}"
            ),
            (
                f"components {self.components:,}, Euler characteristic {self.euler_characteristic}, "
                f"{'closed' if self.closed else 'open'}, {orientation} oriented"
            ),
            f"area {f(self.area, '.6g')}" + ("" if self.volume is None else f", volume {f(self.volume, '.6g')}"),
            (
                f"angles min {f(self.min_angle, '.2f')} deg, max {f(self.max_angle, '.2f')} deg, "
                f"mean smallest {f(self.mean_min_angle, '.2f')} deg"
            ),
            (
                f"aspect ratio (R/2r) median {f(self.aspect_median)}, 90% {f(self.aspect_p90)}, "
                f"99% {f(self.aspect_p99)}, max {f(self.aspect_max)}"
            ),
        ]


def quality(mesh: Mesh) -> Quality:
    """The :class:`Quality` figures of ``mesh`` (a :class:`~scanmesh.geometry.Mesh`, or a trimesh,
    Open3D or PyVista mesh, :func:`scanmesh.interop.coerce`; not modified)."""
    from .. import mesh_topology as topo
    from .measures import corner_angles, face_areas, signed_volume

    mesh = coerce(mesh)
    if not isinstance(mesh, Mesh):
        raise TypeError(f"quality expects a scanmesh Mesh, got {type(mesh).__name__}")
    V, F = mesh.vertices, mesh.faces
    n = len(V)
    table = topo.edge_faces(F, n)
    closed = bool(len(F)) and bool(np.all(table.counts == 2))
    areas = face_areas(V, F) if len(F) else np.zeros(0)
    good = (table.face_edges[:, 0] >= 0) & (areas > 0.0)
    shape: dict[str, float | None] = dict.fromkeys(
        ("min_angle", "max_angle", "mean_min_angle", "aspect_median", "aspect_p90", "aspect_p99", "aspect_max")
    )
    if good.any():
        angles = np.degrees(corner_angles(V, F[good]))
        aspect = _aspect_ratios(V, F[good], areas[good])
        q = np.quantile(aspect, ASPECT_QUANTILES)
        shape.update(
            min_angle=float(angles.min()),
            max_angle=float(angles.max()),
            mean_min_angle=float(angles.min(axis=1).mean()),
            aspect_median=float(q[0]),
            aspect_p90=float(q[1]),
            aspect_p99=float(q[2]),
            aspect_max=float(aspect.max()),
        )
    return Quality(
        vertices=n,
        used_vertices=len(sorted_unique(F)),
        faces=len(F),
        degenerate_faces=int(len(F) - np.count_nonzero(good)),
        boundary_edges=int(np.count_nonzero(table.counts == 1)),
        boundary_loops=len(topo.boundary_loops(F, edges=table)),
        nonmanifold_edges=int(np.count_nonzero(table.counts > 2)),
        nonmanifold_vertices=len(topo.nonmanifold_vertices(F, n, edges=table)),
        components=int(topo.components(F, n, edges=table)[1]),
        euler_characteristic=int(topo.euler_characteristic(F, n, edges=table)),
        closed=closed,
        consistently_oriented=bool(topo.is_consistently_oriented(F, edges=table)),
        area=float(areas.sum()),
        volume=signed_volume(V, F) if closed else None,
        **shape,
    )


def _aspect_ratios(V: np.ndarray, F: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """``R / (2 r) = a b c (a + b + c) / (16 A^2)`` per face (``A`` > 0 its area)."""
    a = np.linalg.norm(V[F[:, 1]] - V[F[:, 2]], axis=1)
    b = np.linalg.norm(V[F[:, 2]] - V[F[:, 0]], axis=1)
    c = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1)
    return a * b * c * (a + b + c) / (16.0 * areas * areas)
