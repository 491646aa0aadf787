"""``compare(mesh, reference)``: distances (point-to-triangle) and face recovery against a reference."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..distinct import sorted_unique
from ..errors import InvalidDataError
from ..geometry import Mesh
from ..interop import coerce


@dataclass(frozen=True)
class Comparison:
    """How close ``mesh`` is to ``reference``.

    Counts: ``faces``, ``vertices`` (of the mesh), ``reference_faces``,
    ``reference_vertices`` and the ratios ``face_ratio``, ``vertex_ratio`` (mesh /
    reference). ``diagonal``: the reference's bounding-box diagonal (units).

    Distances, in mesh units and measured point-to-triangle, over each mesh's used
    vertices plus ``samples`` area-weighted random points on its faces:
    ``mean_to_reference`` (mesh points to the reference surface), ``mean_from_reference``
    (reference points to the mesh surface), ``chamfer`` (mean of the two), ``max_to_reference``,
    ``max_from_reference``, ``hausdorff`` (max of the two). :meth:`as_dict` adds each also
    in percent of ``diagonal`` (``*_pct``).

    ``fscore`` at ``fscore_threshold`` (``fscore_fraction`` of the diagonal) from
    ``precision`` (share of mesh points within it of the reference) and ``recall`` (share
    of reference points within it of the mesh).

    Face recovery, when the mesh's used vertices are reference vertices (exact
    coordinates), else ``None``: ``recovered_faces`` (reference faces the mesh has as the
    same vertex triple) and ``recovered_share`` of all reference faces;
    ``delaunay_recoverable`` reference faces (always given) and ``recovered_delaunay_share``:
    the share of those the mesh has.
    """

    faces: int
    vertices: int
    reference_faces: int
    reference_vertices: int
    face_ratio: float
    vertex_ratio: float
    diagonal: float
    samples: int
    seed: int
    mean_to_reference: float
    mean_from_reference: float
    chamfer: float
    max_to_reference: float
    max_from_reference: float
    hausdorff: float
    fscore_fraction: float
    fscore_threshold: float
    precision: float
    recall: float
    fscore: float
    delaunay_recoverable: int
    recovered_faces: int | None
    recovered_share: float | None
    recovered_delaunay_share: float | None

    _DISTANCES = ("mean_to_reference", "mean_from_reference", "chamfer", "max_to_reference", "max_from_reference", "hausdorff")

    def pct(self, value: float) -> float | None:
        """``value`` (a length) in percent of the reference diagonal (``None`` when that is 0)."""
        return 100.0 * value / self.diagonal if self.diagonal > 0 else None

    def as_dict(self) -> dict:
        """The figures as a JSON-ready dict, distances also in % of the diagonal (``*_pct``)."""
        out = asdict(self)
        for name in self._DISTANCES:
            out[f"{name}_pct"] = self.pct(out[name])
        return out

    def summary_lines(self) -> list[str]:
        """Human-readable lines of the figures."""

        def share(x):
            return "-" if x is None else f"{100.0 * x:.2f}%"

        def dist(name):
            value = getattr(self, name)
            pct = self.pct(value)
            return f"{value:.6g} ({'-' if pct is None else format(pct, '.4g')}%)"

        lines = [
            (
                f"faces {self.faces:,} vs {self.reference_faces:,} (ratio {self.face_ratio:.4f}), "
                f"vertices {self.vertices:,} vs {self.reference_vertices:,} (ratio {self.vertex_ratio:.4f})"
            ),
            (
                f"distances point-to-triangle over vertices + {self.samples:,} samples each; in units "
                f"(% of the reference diagonal {self.diagonal:.6g}):"
            ),
            f"  mean to reference {dist('mean_to_reference')}, from reference {dist('mean_from_reference')}",
            f"  Chamfer (mean of both) {dist('chamfer')}",
            f"  Hausdorff {dist('hausdorff')} (to {dist('max_to_reference')}, from {dist('max_from_reference')})",
            (
                f"F-score at {100.0 * self.fscore_fraction:g}% of the diagonal: {self.fscore:.4f} "
                f"(precision {self.precision:.4f}, recall {self.recall:.4f})"
            ),
        ]
        if self.recovered_faces is None:
            lines.append(
                f"face recovery: not applicable (the mesh's vertices are not reference vertices); "
                f"{self.delaunay_recoverable:,} reference faces are Delaunay-recoverable"
            )
        else:
            lines.append(
                f"reference faces recovered exactly: {self.recovered_faces:,} = {share(self.recovered_share)} of all, "
                f"{share(self.recovered_delaunay_share)} of the {self.delaunay_recoverable:,} Delaunay-recoverable"
            )
        return lines


def compare(mesh: Mesh, reference: Mesh, *, samples: int = 200_000, seed: int = 0, fscore_fraction: float = 0.01) -> Comparison:
    """Compare ``mesh`` with ``reference`` (both :class:`~scanmesh.geometry.Mesh`, or trimesh,
    Open3D or PyVista meshes, :func:`scanmesh.interop.coerce`; not modified).

    samples : random points per mesh, area-weighted, added to its used vertices (>= 0).
    seed : seed of the sampling (the reference's points use ``seed + 1``).
    fscore_fraction : F-score threshold as a fraction of the reference's bbox diagonal.

    Raises InvalidDataError when either mesh has no faces or non-finite vertices. The
    reference against itself gives distances 0 (up to rounding: well under 1e-12 of the
    diagonal) and 100% recovery.
    """
    from .distance import TriangleBVH
    from .recovery import delaunay_recoverable_faces, recovered_faces
    from .sampling import sample_surface

    mesh, reference = coerce(mesh), coerce(reference)
    for name, m in (("mesh", mesh), ("reference", reference)):
        if not isinstance(m, Mesh):
            raise TypeError(f"compare expects scanmesh Meshes, got {type(m).__name__} for the {name}")
        if not len(m.faces):
            raise InvalidDataError(f"compare: the {name} has no faces", hint="compare meshes, not point clouds")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 0:
        raise ValueError(f"samples must be a non-negative integer, got {samples!r}")
    if not fscore_fraction > 0.0:
        raise ValueError(f"fscore_fraction must be positive, got {fscore_fraction!r}")

    from ..geometry import check_finite

    points = []
    for index, m in enumerate((mesh, reference)):
        used = sorted_unique(m.faces)
        check_finite(m.vertices, f"compare ({'mesh' if index == 0 else 'reference'} vertices)", used)
        points.append(np.concatenate([m.vertices[used], sample_surface(m.vertices, m.faces, int(samples), seed=seed + index)]))
    d_to, _, _ = TriangleBVH(reference.vertices, reference.faces).query(points[0])
    d_from, _, _ = TriangleBVH(mesh.vertices, mesh.faces).query(points[1])
    lo, hi = reference.bounds
    diagonal = float(np.linalg.norm(hi - lo))
    threshold = fscore_fraction * diagonal
    precision = float(np.mean(d_to <= threshold))
    recall = float(np.mean(d_from <= threshold))
    fscore = 2.0 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0

    recoverable = delaunay_recoverable_faces(reference)
    try:
        recovered = recovered_faces(mesh, reference)
    except InvalidDataError:
        recovered = None
    n_ref_faces, n_ref_vertices = len(reference.faces), len(reference.vertices)
    n_recoverable = int(np.count_nonzero(recoverable))
    return Comparison(
        faces=len(mesh.faces),
        vertices=len(mesh.vertices),
        reference_faces=n_ref_faces,
        reference_vertices=n_ref_vertices,
        face_ratio=len(mesh.faces) / n_ref_faces,
        vertex_ratio=len(mesh.vertices) / n_ref_vertices,
        diagonal=diagonal,
        samples=int(samples),
        seed=int(seed),
        mean_to_reference=float(d_to.mean()),
        mean_from_reference=float(d_from.mean()),
        chamfer=float(0.5 * (d_to.mean() + d_from.mean())),
        max_to_reference=float(d_to.max()),
        max_from_reference=float(d_from.max()),
        hausdorff=float(max(d_to.max(), d_from.max())),
        fscore_fraction=float(fscore_fraction),
        fscore_threshold=float(threshold),
        precision=precision,
        recall=recall,
        fscore=float(fscore),
        delaunay_recoverable=n_recoverable,
        recovered_faces=None if recovered is None else int(np.count_nonzero(recovered)),
        recovered_share=None if recovered is None else float(np.count_nonzero(recovered) / n_ref_faces),
        recovered_delaunay_share=(
            None if recovered is None or not n_recoverable else float(np.count_nonzero(recovered & recoverable) / n_recoverable)
        ),
    )
