"""Measurements of one dataset: reconstructions, times, counts, distances, quality, renders.

For each dataset the same cloud goes to every reconstruction:

- ``scanmesh`` — :func:`scanmesh.reconstruct` with the dataset's method;
- ``delaunay`` — the paper's "generic Delaunay" baseline: scipy's Qhull
  (``scipy.spatial.Delaunay``) on the points projected to 2-D, lifted back to 3-D
  (it fills the whole convex hull of the projection);
- ``bpa``, ``poisson`` — Open3D's ball pivoting and screened Poisson, when Open3D imports.

Times: the 2-D triangulation (``scanmesh.delaunay`` against Qhull on the same projected
points) and the 2-D hull (``scanmesh.convex_hull`` against ``scipy.spatial.ConvexHull``),
medians of interleaved repeats, and each whole reconstruction once. A piece that is
missing or fails is recorded with its one-line reason; numbers are never made up.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..distinct import sorted_unique
from ..errors import ScanmeshError
from ..geometry import Mesh, PointCloud
from ..progress import Progress
from ..projection import plane_coordinates
from .datasets import Dataset, Loaded

LABELS = {
    "scanmesh": "scanmesh",
    "delaunay": "generic Delaunay (Qhull)",
    "bpa": "Open3D ball pivoting",
    "poisson": "Open3D Poisson",
}


@dataclass(frozen=True)
class Settings:
    """How thoroughly to measure.

    Full (default): every point; 2-D timings the median of 3 interleaved runs (after an
    untimed one); distances over 50,000 surface samples per mesh; 480x360 renders;
    viewer meshes of at most 120,000 faces. ``quick``: at most 20,000 points per
    dataset, one timed run, 20,000 samples, 320x240, 30,000 faces. ``open3d``: add
    Open3D's ball pivoting and Poisson; ``quiet``: no progress on stderr.
    """

    quick: bool = False
    open3d: bool = True
    quiet: bool = False

    @property
    def repeats(self) -> int:
        return 1 if self.quick else 3

    @property
    def max_points(self) -> int | None:
        return 20_000 if self.quick else None

    @property
    def samples(self) -> int:
        """Surface samples per mesh for the distances (:func:`scanmesh.compare`)."""
        return 20_000 if self.quick else 50_000

    @property
    def image_size(self) -> tuple[int, int]:
        return (320, 240) if self.quick else (480, 360)

    @property
    def viewer_faces(self) -> int:
        return 30_000 if self.quick else 120_000


@dataclass
class Reconstruction:
    """One reconstruction of a dataset and what was measured on it (None = not measured).

    ``seconds``: wall time of the whole pipeline. ``vertices``: vertices used by faces.
    ``distances``: :meth:`Comparison.as_dict` against the original mesh. ``fit``:
    distances from the input points to the mesh (``mean``, ``max``), when there is no
    original. ``image``, ``viewer``: paths relative to the report folder.
    ``error``: why there is no mesh (``"not available: ..."`` or the failure).
    """

    key: str
    label: str
    seconds: float | None = None
    vertices: int | None = None
    faces: int | None = None
    quality: dict | None = None
    distances: dict | None = None
    fit: dict | None = None
    image: str | None = None
    viewer: str | None = None
    error: str | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class DatasetResult:
    """Everything the report says about one dataset; ``error`` set when it failed as a whole.

    ``seconds``: wall time of all of it; ``steps``: that time by stage (reading, first
    runs, timing, each reconstruction, distances and quality, rendering, viewer export).
    """

    name: str
    title: str
    method: str | None = None
    points: int | None = None
    notes: tuple[str, ...] = ()
    reference: dict | None = None
    timings: dict[str, dict[str, float | str]] = field(default_factory=dict)
    reconstructions: list[Reconstruction] = field(default_factory=list)
    input_image: str | None = None
    seconds: float = 0.0
    steps: dict[str, float] = field(default_factory=dict)
    error: str | None = None


class NotAvailable(Exception):
    """A piece of the report that cannot run here (a module not written yet, Open3D absent)."""


def one_line(exc: BaseException) -> str:
    """A single-line reason for ``exc``, as the report prints it."""
    if isinstance(exc, NotAvailable):
        return f"not available: {exc}"
    if isinstance(exc, ModuleNotFoundError):
        return f"not available: module {exc.name} is missing"
    if isinstance(exc, ImportError):  # a module that is there but lacks the name (yet)
        return "not available: " + str(exc).split(" (", 1)[0]
    if isinstance(exc, ScanmeshError):
        text = str(exc)
    elif isinstance(exc, MemoryError):
        text = "not enough memory"
    else:
        text = f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def median_times(functions: dict[str, callable], repeats: int) -> dict[str, float | str]:
    """Median wall time in seconds of each function over ``repeats`` interleaved runs; a failing one gets its reason.

    One untimed run of each comes first, so first-call costs (compiling a path these
    data take, caches) stay out of the times.
    """
    times: dict[str, list[float]] = {k: [] for k in functions}
    failed: dict[str, str] = {}
    for run in range(repeats + 1):
        for key, fn in functions.items():
            if key in failed:
                continue
            start = time.perf_counter()
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - reported, the other peers still run
                failed[key] = one_line(exc)
                continue
            if run > 0:
                times[key].append(time.perf_counter() - start)
    return {k: failed.get(k) or float(np.median(v)) for k, v in times.items()}


# ----------------------------------------------------------------- reconstructions


def generic_delaunay(points: np.ndarray, projected: np.ndarray) -> Mesh:
    """The baseline: Qhull's Delaunay of ``projected (n, 2)``, faces CCW in 2-D, on ``points (n, 3)``."""
    from scipy.spatial import Delaunay

    from ..predicates import orient2d

    faces = Delaunay(projected).simplices.astype(np.int64)
    clockwise = orient2d(projected[faces[:, 0]], projected[faces[:, 1]], projected[faces[:, 2]]) < 0
    faces[clockwise] = faces[clockwise][:, ::-1]
    return Mesh(points, faces, metadata={"method": "generic Delaunay (Qhull)"})


def _open3d():
    try:
        import open3d
    except Exception as exc:  # noqa: BLE001 - any import failure (missing libusb, ...) means "not here"
        raise NotAvailable(f"Open3D does not import ({type(exc).__name__})") from None
    open3d.utility.set_verbosity_level(open3d.utility.VerbosityLevel.Error)  # its Poisson warns on stdout
    return open3d


def _open3d_cloud(o3d, loaded: Loaded):
    """An Open3D cloud with normals: the cloud's own, else estimated from 16 neighbours and oriented."""
    # Open3D wants writable arrays; ours are read-only
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(loaded.cloud.points)))
    if loaded.cloud.normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.array(loaded.cloud.normals))
        return pcd
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=16))
    if loaded.method == "surface":
        pcd.orient_normals_consistent_tangent_plane(16)
    elif loaded.projection == "pinhole":
        eye = loaded.cloud.viewpoint[:3, 3] if loaded.cloud.viewpoint is not None else np.zeros(3)
        pcd.orient_normals_towards_camera_location(eye)
    else:
        pcd.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    return pcd


def open3d_ball_pivoting(loaded: Loaded) -> Mesh:
    """Open3D ball pivoting with radii 1.5, 3 and 6 times the mean nearest-neighbour distance
    (of the distinct points: Open3D's is 0 at a point stored twice)."""
    o3d = _open3d()
    pcd = _open3d_cloud(o3d, loaded)
    nearest = np.asarray(pcd.compute_nearest_neighbor_distance())
    if not nearest.all():
        from scipy.spatial import cKDTree

        from ..distinct import distinct_points

        distinct, _ = distinct_points(loaded.cloud.points)
        nearest = cKDTree(distinct).query(distinct, k=2)[0][:, 1]
    spacing = float(np.mean(nearest))
    radii = o3d.utility.DoubleVector([1.5 * spacing, 3.0 * spacing, 6.0 * spacing])
    mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pcd, radii)
    return Mesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles, dtype=np.int64))


def open3d_poisson(loaded: Loaded, *, depth: int) -> Mesh:
    """Open3D screened Poisson at octree ``depth``, vertices of the lowest 2 % density removed (Open3D's usual trim)."""
    o3d = _open3d()
    pcd = _open3d_cloud(o3d, loaded)
    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=depth)
    density = np.asarray(density)
    mesh.remove_vertices_by_mask(density < np.quantile(density, 0.02))
    return Mesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles, dtype=np.int64))


def scanmesh_reconstruction(loaded: Loaded, *, quiet: bool) -> Mesh:
    """:func:`scanmesh.reconstruct` of the dataset's cloud with its method."""
    from ..reconstruction import reconstruct

    return reconstruct(loaded.cloud, method=loaded.method, quiet=quiet)


def used_vertices(mesh: Mesh) -> int:
    """How many vertices the faces of ``mesh`` use."""
    return len(sorted_unique(mesh.faces)) if len(mesh.faces) else 0


# ----------------------------------------------------------------- measuring


class WarmUp:
    """Runs each kernel once on a small synthetic input before its first timing, so
    compilation (or loading numba's cache) stays out of the times.

    ``seconds``: what each first run took (or why it failed), by piece:
    ``"delaunay+hull"``, ``"reconstruct/range"``, ``"reconstruct/surface"``.
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float | str] = {}

    def _run(self, key: str, fn) -> None:
        if key in self.seconds:
            return
        start = time.perf_counter()
        try:
            fn()
            self.seconds[key] = time.perf_counter() - start
        except Exception as exc:  # noqa: BLE001 - reported in the report's header
            self.seconds[key] = one_line(exc)

    def kernels(self) -> None:
        from ..delaunay2d import delaunay
        from ..hull import convex_hull

        P = np.random.default_rng(0).random((2000, 2))
        self._run("delaunay+hull", lambda: (delaunay(P), convex_hull(P)))

    def reconstruction(self, method: str) -> None:
        from ..synthetic import Sphere, iter_scans

        if method == "surface":
            cloud = PointCloud(Sphere().sample_surface(3000, seed=0)[0])
        else:
            cloud = next(iter_scans(Sphere(), 1, resolution=(60, 60), seed=0)).cloud
        self._run(f"reconstruct/{method}", lambda: scanmesh_reconstruction(Loaded(cloud, None, method), quiet=True))


@contextlib.contextmanager
def _step(result: DatasetResult, settings: Settings, tag: str, stage: str):
    """Show ``stage`` as progress and add its wall time to ``result.steps[stage]``."""
    start = time.perf_counter()
    try:
        with Progress(f"{tag}: {stage}", quiet=settings.quiet):
            yield
    finally:
        result.steps[stage] = result.steps.get(stage, 0.0) + time.perf_counter() - start


def _display(mesh_or_points, rotation: np.ndarray):
    """What is rendered: rotated for display, in the default colour, normals recomputed (same lighting for all)."""
    if isinstance(mesh_or_points, Mesh):
        return Mesh(mesh_or_points.vertices @ rotation.T, mesh_or_points.faces)
    return PointCloud(np.asarray(mesh_or_points) @ rotation.T)


def _fit(points: np.ndarray, mesh: Mesh, n: int) -> dict:
    from ..metrics import point_to_mesh_distance

    pick = np.random.default_rng(0).choice(len(points), min(n, len(points)), replace=False)
    d = point_to_mesh_distance(points[pick], mesh)[0]
    return {"mean": float(np.mean(d)), "max": float(np.max(d)), "points": len(pick)}


def _measure_mesh(rec: Reconstruction, mesh: Mesh, loaded: Loaded, settings: Settings) -> None:
    rec.vertices, rec.faces = used_vertices(mesh), len(mesh.faces)
    if len(mesh.faces) == 0:
        rec.notes.append("no faces")
        return
    try:
        from ..metrics import quality

        rec.quality = quality(mesh).as_dict()
    except Exception as exc:  # noqa: BLE001 - one missing measure must not hide the others
        rec.notes.append(f"quality {one_line(exc)}")
    try:
        if loaded.reference is not None:
            from ..metrics import compare

            rec.distances = compare(mesh, loaded.reference, samples=settings.samples, seed=0).as_dict()
        else:
            rec.fit = _fit(loaded.cloud.points, mesh, settings.samples // 5)
    except Exception as exc:  # noqa: BLE001
        rec.notes.append(f"distances {one_line(exc)}")


def measure(dataset: Dataset, out_dir: Path, settings: Settings, warm: WarmUp, *, index: str = "") -> DatasetResult:
    """Everything about ``dataset``; images under ``out_dir/img``, viewer meshes under ``out_dir/mesh``.

    ``warm``: first runs of the kernels, shared by the datasets of one report.

    Never raises for a problem of the dataset: a failure to load is the result's
    ``error``; a failing reconstruction or measure is recorded on its row.
    """
    from .meshdata import write_mesh_script

    result = DatasetResult(dataset.name, dataset.title)
    start = time.perf_counter()
    tag = f"{index}{dataset.name}"
    try:
        with _step(result, settings, tag, "reading"):
            loaded = dataset.load(settings.max_points)
    except Exception as exc:  # noqa: BLE001 - the dataset is reported as failed, the report goes on
        result.error = one_line(exc)
        result.seconds = time.perf_counter() - start
        return result
    result.method, result.points, result.notes = loaded.method, len(loaded.cloud), loaded.notes
    if loaded.reference is not None:
        ref = loaded.reference
        result.reference = {"vertices": used_vertices(ref), "faces": len(ref.faces)}

    projected = plane_coordinates(loaded.cloud.points, loaded.projection)
    with _step(result, settings, tag, "first runs (compilation)"):
        warm.kernels()
        warm.reconstruction(loaded.method)
    with _step(result, settings, tag, "timing triangulation and hull"):
        result.timings = _time_kernels(projected, settings.repeats)

    width, height = settings.image_size
    from ..rendering import frame, render

    shown = loaded.reference.vertices if loaded.reference is not None else loaded.cloud.points
    camera = frame(np.asarray(shown) @ loaded.display.T, width, height, view=loaded.view, up=loaded.up)
    (out_dir / "img").mkdir(exist_ok=True)
    (out_dir / "mesh").mkdir(exist_ok=True)
    what = "original" if loaded.reference is not None else "input"
    try:
        result.input_image = f"img/{dataset.name}-{what}.png"
        with _step(result, settings, tag, "rendering"):
            render(
                _display(loaded.reference if loaded.reference is not None else loaded.cloud.points, loaded.display),
                out_dir / result.input_image,
                view=camera,
            )
    except Exception as exc:  # noqa: BLE001
        result.input_image = None
        result.notes += (f"render of the {what} failed: {one_line(exc)}",)

    builders = {
        "scanmesh": lambda: scanmesh_reconstruction(loaded, quiet=settings.quiet),
        "delaunay": lambda: generic_delaunay(loaded.cloud.points, plane_coordinates(loaded.cloud.points, loaded.projection)),
    }
    if settings.open3d:
        builders["bpa"] = lambda: open3d_ball_pivoting(loaded)
        builders["poisson"] = lambda: open3d_poisson(loaded, depth=7 if settings.quick else 8)
    for key, build in builders.items():
        rec = Reconstruction(key, LABELS[key])
        result.reconstructions.append(rec)
        try:
            with _step(result, settings, tag, LABELS[key]):
                t0 = time.perf_counter()
                mesh = build()
                rec.seconds = time.perf_counter() - t0
        except Exception as exc:  # noqa: BLE001 - this row fails, the others go on
            rec.error = one_line(exc)
            continue
        with _step(result, settings, tag, "distances and quality"):
            _measure_mesh(rec, mesh, loaded, settings)
        if len(mesh.faces) == 0:
            continue
        try:
            with _step(result, settings, tag, "rendering"):
                rec.image = f"img/{dataset.name}-{key}.png"
                render(_display(mesh, loaded.display), out_dir / rec.image, view=camera)
        except Exception as exc:  # noqa: BLE001
            rec.image = None
            rec.notes.append(f"render failed: {one_line(exc)}")
        try:
            with _step(result, settings, tag, "viewer export"):
                rec.viewer = f"mesh/{dataset.name}-{key}.js"
                info = write_mesh_script(out_dir / rec.viewer, mesh, f"{dataset.name}-{key}", f"{dataset.name}: {rec.label}",
                                         max_faces=settings.viewer_faces, display=loaded.display, up=loaded.up, view=loaded.view)
            if info["decimated_from"]:
                rec.notes.append(f"viewer shows it decimated to {info['faces']:,} faces")
        except Exception as exc:  # noqa: BLE001
            rec.viewer = None
            rec.notes.append(f"viewer export failed: {one_line(exc)}")
        del mesh
    result.seconds = time.perf_counter() - start
    return result


def _time_kernels(projected: np.ndarray, repeats: int) -> dict[str, dict[str, float | str]]:
    from scipy.spatial import ConvexHull, Delaunay

    from ..delaunay2d import delaunay
    from ..hull import convex_hull

    return {
        "triangulation": median_times({"scanmesh": lambda: delaunay(projected), "qhull": lambda: Delaunay(projected)}, repeats),
        "hull": median_times({"scanmesh": lambda: convex_hull(projected), "qhull": lambda: ConvexHull(projected)}, repeats),
    }
