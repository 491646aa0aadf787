"""Fill numba's on-disk cache for every verb at once, on several processes.

Each kernel compiles on its first call in a process whose cache lacks it; measured on
2 vCPUs, that is 31 s of a horse reconstruction's 32 s and 45 s of the demo's 48 s.
:func:`precompile` pays it once, after an install (``./dev`` runs it; ``scanmesh
precompile`` after a pip install): one process writes a few small synthetic scans and
both then run every CLI verb on them, each compiling its share into the cache the later
runs load. The inputs take the same paths as real files (read from disk, through
the CLI), so the kernels compile for the argument types real runs give them; the
benchmark ``bench_first_call`` checks that runs on the shared data then compile nothing.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path

READY = "ready"  # written into the inputs' folder once they are all there

# Each job: the verbs it runs, in order ({d} is the folder of the inputs), or a function
# of that folder (below, by name).
JOBS: dict[str, list[str]] = {
    "inputs": [],  # _prepare
    "surface_back": [],  # _surface_back: the repair and hole filling, called directly
    "spherical_rejoin": [],  # _spherical_rejoin: the 360-degree path's faces put back, called directly
    "surface": [
        "reconstruct {d}/blob_000.ply {d}/blob_001.ply {d}/blob_002.ply --conf {d}/blob.conf -o {d}/out/merged.ply",
        "reconstruct {d}/points.xyz -o {d}/out/points.ply --smooth taubin:2",
        "reconstruct {d}/points_normals.ply -o {d}/out/points_normals.ply --method surface",
    ],
    "align": [
        "align {d}/blob_000.ply {d}/blob_001.ply {d}/blob_002.ply -o {d}/out/poses.conf --truth {d}/blob.conf",
        "align {d}/blob_000.ply {d}/blob_001.ply -o {d}/out/refined.conf --init {d}/blob.conf",
        "reconstruct {d}/blob_000.ply {d}/blob_001.ply -o {d}/out/aligned.ply",
    ],
    "range": [
        "reconstruct {d}/blob_000.ply -o {d}/out/range.ply",
        "reconstruct {d}/sphere_000.ply -o {d}/out/pinhole.ply",
        "reconstruct {d}/sphere.pcd -o {d}/out/organized.ply",
        "reconstruct {d}/room.pcd -o {d}/out/room.ply",
        "reconstruct {d}/room_grid.pcd -o {d}/out/room_grid.ply",
        "render {d}/out/range.ply -o {d}/out/range.png --width 64 --height 48",
        "render {d}/blob_000.ply -o {d}/out/cloud.png --width 64 --height 48 --ortho --flat",
        "render {d}/blob_truth.ply -o {d}/out/edges.png --width 64 --height 48 --edges --up z",
    ],
    "plane": [
        "triangulate {d}/blob_000.ply -o {d}/out/dnc.ply",
        "triangulate {d}/blob_000.ply -o {d}/out/incremental.ply --method incremental --plane pca",
        "triangulate {d}/blob_000.ply -o {d}/out/layers.ply --method layers",
        "hull {d}/points.xyz -o {d}/out/hull.csv",
        "hull {d}/blob_000.ply -o {d}/out/monotone.csv --method monotone --collinear --plane pca",
        "hull {d}/blob_000.ply -o {d}/out/layers_hull.ply --layers",
        "emst {d}/blob_000.ply -o {d}/out/kruskal.csv",
        "emst {d}/blob_000.ply -o {d}/out/prim.csv --method prim",
        "emst {d}/blob_000.ply -o {d}/out/xy.csv --xy",
    ],
    "mesh": [
        "smooth {d}/blob_truth.ply -o {d}/out/taubin.ply",
        "smooth {d}/blob_truth.ply -o {d}/out/laplacian.ply --method laplacian --iterations 2",
        "smooth {d}/blob_truth.ply -o {d}/out/cotangent.ply --method cotangent --iterations 2",
        "compare {d}/out/taubin.ply {d}/blob_truth.ply --samples 2000",
        "compare {d}/blob_truth.ply {d}/blob_truth.stl --samples 2000 --json",
    ],
    "formats": [
        "info {d}/blob_truth.ply {d}/blob_truth.obj {d}/blob_truth.off {d}/blob_truth.stl {d}/ascii.stl",
        "info {d}/ascii.ply {d}/sphere.pcd {d}/ascii.pcd {d}/compressed.pcd {d}/points.xyz {d}/points.csv --json",
        "info {d}/strips.ply --no-spacing",
        "reconstruct {d}/compressed.pcd -o {d}/out/compressed.ply",
        "convert {d}/ascii.ply {d}/out/binary.ply",
        "view {d}/blob_truth.ply -o {d}/out/mesh.html --no-open --max-faces 200",
        "view {d}/sphere.pcd -o {d}/out/cloud.html --no-open --max-points 100",
    ],
    "survey": [  # the survey generator, and tin's kernels in a worker process of its own
        "synth terrain --points 20000 -o {d}/out/survey.laz",
        "tin {d}/out/survey.laz -o {d}/out/tin --workers 1 --tile 5000 --merge {d}/out/tin.ply --dem 5",
    ],
}


# The jobs of each process when there are two. The surface reconstruction is the longest
# chain (31 s of compiling, one stage after the other), so the second process compiles
# its last stages (repair, hole filling, on a mesh of its own) while the first writes the
# inputs and starts it; kernels both need are compiled by whichever gets there first and
# loaded by the other. CPU seconds measured on 2 vCPUs: inputs 4.9, surface 18.3 (its
# last stages done by the other), align 4.3, mesh 2.2, formats 5.0 (34.7 in all);
# surface_back 14.8, range 9.0, plane 11.9 (35.7).
LANES: tuple[tuple[str, ...], ...] = (
    ("inputs", "surface", "align", "mesh", "formats"),
    ("surface_back", "spherical_rejoin", "range", "plane", "survey"),
)


def _prepare(folder: Path) -> None:
    """The small inputs every job reads: three orthographic scans of the blob and their
    poses, its true surface, a pinhole scan of a sphere, and copies in every format."""
    from .cli.main import main

    for argv in (
        f"synth blob -o {folder} --views 3 --resolution 64x64 --noise 0.002 --truth",
        f"synth sphere -o {folder} --views 1 --resolution 64x48 --camera pinhole",
        f"convert {folder}/sphere_000.ply {folder}/sphere.pcd",
        f"convert {folder}/sphere_000.ply {folder}/ascii.pcd --ascii",
        f"convert {folder}/blob_truth.ply {folder}/ascii.ply --ascii",
        f"convert {folder}/blob_truth.ply {folder}/ascii.stl --ascii",
        f"convert {folder}/blob_truth.ply {folder}/points.xyz --points-only",
        f"convert {folder}/blob_000.ply {folder}/points_normals.ply --points-only",
        *(f"convert {folder}/blob_truth.ply {folder}/blob_truth.{ext}" for ext in ("obj", "off", "stl")),
    ):
        _call(main, argv)
    (folder / "points.csv").write_bytes((folder / "points.xyz").read_bytes().replace(b" ", b","))
    _room(folder)
    _write_extras(folder)
    (folder / "out").mkdir()


def _room(folder: Path) -> None:
    """A box room scanned from inside by a spherical scanner (5-degree steps), as a PCD with
    its VIEWPOINT: unorganized (``room.pcd``) and organized (``room_grid.pcd``)."""
    import numpy as np

    from .geometry import PointCloud
    from .io import write

    az, el = np.meshgrid(np.radians(np.arange(-180.0, 180.0, 5.0)), np.radians(np.arange(-60.0, 81.0, 5.0)))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)
    sensor = np.array([0.5, 0.3, 1.5])
    with np.errstate(divide="ignore"):
        t = np.maximum((np.array([-2.0, -1.5, 0.0]) - sensor) / d, (np.array([3.0, 2.0, 3.0]) - sensor) / d).min(axis=1)
    viewpoint = np.eye(4)
    viewpoint[:3, 3] = sensor
    points = sensor + d * t[:, None]
    write(folder / "room_grid.pcd", PointCloud(points, grid=np.arange(len(points), dtype=np.int32).reshape(az.shape), viewpoint=viewpoint))
    write(folder / "room.pcd", PointCloud(points[::-1], viewpoint=viewpoint))


def _write_extras(folder: Path) -> None:
    """Inputs no verb writes: an LZF-compressed organized PCD, a PLY of triangle strips."""
    import numpy as np

    from .io import read, write

    write(folder / "compressed.pcd", read(folder / "sphere_000.ply"), compressed=True)
    corners = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], "<f4")
    strip = np.array([4, 0, 1, 2, 3], "<i4")
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
              "property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n")
    (folder / "strips.ply").write_bytes(header.encode() + corners.tobytes() + strip.tobytes())


def _surface_back(folder: Path) -> None:
    """The surface reconstruction's last stages on the blob's true surface with a hole cut
    into it, with the argument types the reconstruction gives them (writable float64
    points, int64 faces from the rings, float64 priorities); then a vertex whose kept
    faces fall into two fans only after a first pruning pass (the repair's second pass,
    which real scans reach and the synthetic inputs do not); vertex 0 put back into the
    filled hole. Needs no inputs."""
    import numpy as np
    from scipy.spatial import cKDTree

    from .reconstruction.holes import fill_holes
    from .reconstruction.insertion import insert_points
    from .reconstruction.repair import longest_edges_squared, make_manifold
    from .synthetic import Blob

    mesh = Blob().truth_mesh(16)
    vertices = np.array(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)[np.all(mesh.faces != 0, axis=1)]  # a hole at vertex 0
    kept, _ = make_manifold(vertices, faces, priority=-longest_edges_squared(vertices, faces))
    filled, _ = fill_holes(vertices, kept, checked=True)
    dist, nbr = cKDTree(vertices).query(vertices, k=8)
    insert_points(vertices, filled, nbr, np.array([0]), dist[:, 1:7].mean(axis=1), np.arange(len(kept), len(filled)))
    vertices = np.random.default_rng(2).normal(size=(10, 3))
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 5, 6], [5, 0, 8], [6, 5, 7], [5, 8, 9]])
    make_manifold(vertices, faces)


def _spherical_rejoin(folder: Path) -> None:
    """The 360-degree path's faces put back where carved fans meet at a point (the zenith
    caps of real terrestrial scans; the synthetic room stops short of the zenith): six faces
    about a point, two of them carved. Needs no inputs."""
    import numpy as np

    from .reconstruction.spherical import _rejoined

    faces = np.array([(0, k, k % 6 + 1) for k in range(1, 7)], dtype=np.int64)
    _rejoined(faces, np.isin(np.arange(6), [1, 4]), np.ones(6, bool), 7)


def _call(main, argv: str) -> None:
    """``scanmesh VERB --quiet ARGS`` in this process, its report (``info``, ``compare``)
    discarded; a failure is a bug of this module."""
    verb, *rest = argv.split()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        status = main([verb, "--quiet", *rest])
    if status:
        raise RuntimeError(f"'scanmesh {argv}' exited {status}: {err.getvalue().strip()}")


_FUNCTIONS = {"inputs": _prepare, "surface_back": _surface_back, "spherical_rejoin": _spherical_rejoin}


def _wait_for_inputs(folder: Path, timeout: float = 600.0) -> None:
    """Until the other process has written the inputs (:data:`READY`)."""
    deadline = time.monotonic() + timeout
    while not (folder / READY).exists():
        if time.monotonic() > deadline:
            raise RuntimeError(f"the inputs were not written within {timeout:.0f} s")
        time.sleep(0.05)


def _run_job(name: str, folder: str) -> tuple[float, float, int, str | None]:
    """Run job ``name`` on the inputs in ``folder``: ``(seconds, CPU seconds,
    specialisations compiled, what failed or None)``; a failed verb ends the job, not the
    others."""
    from .cli.main import main
    from .compile_watch import watch

    start, cpu = time.perf_counter(), time.process_time()
    failure = None
    with watch(announce=False) as log:
        try:
            if name in _FUNCTIONS:
                _FUNCTIONS[name](Path(folder))
            else:
                _wait_for_inputs(Path(folder))
                for argv in JOBS[name]:
                    _call(main, argv.format(d=folder))
        except Exception as exc:  # noqa: BLE001 -- any failure: reported with the job's name; the other jobs go on
            failure = str(exc)
        finally:
            if name == "inputs":  # failed or not: the others stop waiting (and fail on what is missing)
                (Path(folder) / READY).touch()
    return time.perf_counter() - start, time.process_time() - cpu, len(log.names), failure


def _run_lane(names: tuple[str, ...], folder: str) -> dict:
    """Jobs ``names`` one after the other in this process: ``{name: _run_job(...)}``."""
    return {name: _run_job(name, folder) for name in names}


def precompile(*, workers: int | None = None, progress=None) -> dict:
    """Compile every verb's kernels into numba's cache; ``{"seconds", "workers", "jobs":
    {name: (seconds, CPU seconds, specialisations compiled)}, "failures": {name: message}}``.
    ``workers`` defaults to the CPUs this process may use; more than two gain nothing
    (:data:`LANES`). Jobs whose kernels are cached
    already only load them; ``progress`` (a :class:`~scanmesh.progress.Progress`)
    advances once per job."""
    workers = max(1, min(workers or len(os.sched_getaffinity(0)), len(LANES)))
    start = time.perf_counter()
    jobs, failures = {}, {}
    # spawn, not fork: a forked child would inherit this process's compiled state and
    # helper threads, and compile nothing new into the cache for the others
    with tempfile.TemporaryDirectory(prefix="scanmesh-precompile-") as tmp, \
            ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        lanes = LANES if workers > 1 else (sum(LANES, ()),)
        try:
            for done in pool.map(_run_lane, lanes, [tmp] * len(lanes)):
                for name, (seconds, cpu, compiled, failure) in done.items():
                    jobs[name] = (seconds, cpu, compiled)
                    if failure is not None:
                        failures[name] = failure
                if progress is not None:
                    progress.advance(len(done))
        except BrokenProcessPool as exc:  # a process died (killed, out of memory): the pool stops the other
            failures["processes"] = f"a compiling process died ({exc})"
    return {"seconds": time.perf_counter() - start, "workers": workers, "jobs": jobs, "failures": failures}
