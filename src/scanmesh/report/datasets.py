"""The report's datasets: what to read from ``../shared/data`` (or a file), how to reconstruct it.

A :class:`Dataset` is a name, a one-line description and a ``load(max_points)`` that
returns a :class:`Loaded`: the cloud to reconstruct, the original mesh to compare
against (when there is one), the scanmesh method that suits the data (``"range"`` for a
single scan, terrain or depth frame, ``"surface"`` for points all around an object),
how the paper's "generic Delaunay" baseline projects the points to 2-D, and how to
show the result (up axis, view, a display rotation).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..distinct import sorted_unique
from ..errors import ScanmeshError
from ..geometry import Mesh, PointCloud


@dataclass(frozen=True, eq=False)
class Loaded:
    """A dataset read into memory.

    ``cloud``: the points to reconstruct. ``reference``: the original mesh (distances and
    Figs. 5-6 compare against it), or None. ``method``: ``"range"`` or ``"surface"``.
    ``projection``: how the baseline maps points to 2-D (a plane of :func:`scanmesh.projection.plane_coordinates`).
    ``display (3, 3)``: rotation applied to everything rendered or shown in the viewer
    (not to the data). ``up``, ``view``: as in :func:`scanmesh.render`.
    ``notes``: facts about the loading (subsampling, merged scans).
    """

    cloud: PointCloud
    reference: Mesh | None
    method: str
    projection: str = "pca"
    display: np.ndarray = field(default_factory=lambda: np.eye(3))
    up: str = "y"
    view: tuple[float, float] = (35.0, 25.0)
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Dataset:
    """``name`` (short, used in file names), ``title`` (one line) and ``load(max_points) -> Loaded``."""

    name: str
    title: str
    load: Callable[[int | None], Loaded]


def default_data_root() -> Path | None:
    """``$SCANMESH_SHARED_DATA``, else ``shared/data`` in or beside the current folder, if it exists."""
    candidates = [os.environ.get("SCANMESH_SHARED_DATA"), "shared/data", "../shared/data"]
    for c in candidates:
        if c and (Path(c) / "MANIFEST.md").is_file():
            return Path(c)
    return None


def subsample(cloud: PointCloud, max_points: int | None, *, seed: int = 0) -> PointCloud:
    """At most about ``max_points`` points of ``cloud``; the cloud itself when it is small enough.

    An organized cloud keeps every s-th row and column of its grid (so it stays a range
    image); any other cloud keeps a seeded random subset in the original order. Normals,
    colours, attributes and the viewpoint come along.
    """
    n = len(cloud)
    if max_points is None or n <= max_points:
        return cloud
    if cloud.grid is not None:
        stride = int(np.ceil(np.sqrt(n / max_points)))
        cells = cloud.grid[::stride, ::stride]
        keep = cells[cells >= 0]
        remap = np.full(n, -1, dtype=np.int64)
        remap[keep] = np.arange(len(keep))
        grid = np.where(cells >= 0, remap[np.maximum(cells, 0)], -1)
    else:
        keep = np.sort(np.random.default_rng(seed).choice(n, max_points, replace=False))
        grid = None
    return PointCloud(
        cloud.points[keep],
        None if cloud.normals is None else cloud.normals[keep],
        None if cloud.colors is None else cloud.colors[keep],
        {k: v[keep] for k, v in cloud.attributes.items()},
        grid,
        cloud.viewpoint,
        cloud.metadata,
    )


def _read(path: Path):
    from ..io import read

    return read(path)


def _mesh_vertices(path: Path, max_points: int | None, mesh: Mesh | None = None, **options) -> Loaded:
    """An original mesh (read from ``path`` unless given): reconstruct a closed surface from its vertices, compare with the mesh."""
    mesh = _read(path) if mesh is None else mesh
    if not isinstance(mesh, Mesh) or len(mesh.faces) == 0:
        raise ScanmeshError("expected a mesh with faces", path=str(path))
    used = sorted_unique(mesh.faces)  # vertices in no face are not part of the surface
    cloud = PointCloud(mesh.vertices[used])
    small = subsample(cloud, max_points)
    notes = (f"the {len(used):,} vertices of {path.name} used by its faces (of {len(mesh.vertices):,}), without their faces or normals",)
    if len(small) < len(cloud):
        notes += (f"quick mode: {len(small):,} of the {len(cloud):,} vertices",)
    return Loaded(small, mesh, "surface", notes=notes, **options)


def _bunny_scans(root: Path, max_points: int | None) -> Loaded:
    from ..io.conf import read_conf
    from ..reconstruction.merge import merge_scans

    folder = root / "bunny" / "scans"
    conf = read_conf(folder / "bun.conf")
    clouds = [_read(folder / name) for name in conf.scans]
    merged = merge_scans(clouds, list(conf.scans.values()))
    total = sum(len(c) for c in clouds)
    notes = [f"{len(clouds)} range scans ({total:,} points) posed by bun.conf and merged: {len(merged):,} points"]
    small = subsample(merged, max_points)
    if len(small) < len(merged):
        notes.append(f"quick mode: {len(small):,} of the merged points")
    reference = _read(root / "bunny" / "reconstruction" / "bun_zipper.ply")
    return Loaded(small, reference, "surface", notes=tuple(notes))


def _range_file(path: Path, max_points: int | None, *, projection: str, **options) -> Loaded:
    cloud = _read(path)
    if isinstance(cloud, Mesh):
        cloud = cloud.to_cloud()
    notes = [f"{path.name}: {len(cloud):,} points" + (f", organized {cloud.grid.shape[1]}x{cloud.grid.shape[0]}" if cloud.grid is not None else "")]
    small = subsample(cloud, max_points)
    if len(small) < len(cloud):
        notes.append(f"quick mode: {len(small):,} of the points")
    return Loaded(small, None, "range", projection=projection, notes=tuple(notes), **options)


# Kinect frames are in camera coordinates (x right, y down, z forward): shown turned
# half a turn about x, so that up is up and the camera looks at the scene from the front.
_CAMERA_TO_DISPLAY = np.diag([1.0, -1.0, -1.0])


def shared_datasets(root: Path) -> list[Dataset]:
    """Every dataset of the shared data folder ``root`` (``../shared/data``), in report order."""
    r = Path(root)
    return [
        Dataset("bunny-scans", "Stanford bunny: the ten range scans merged by bun.conf (closed surface)", lambda m: _bunny_scans(r, m)),
        Dataset("bunny-scan", "Stanford bunny: one range scan, bun000 (range)",
                lambda m: _range_file(r / "bunny/scans/bun000.ply", m, projection="xy", view=(0.0, 10.0))),
        Dataset("bunny-zipper", "Stanford bunny: vertices of the zippered reconstruction bun_zipper (closed surface)",
                lambda m: _mesh_vertices(r / "bunny/reconstruction/bun_zipper.ply", m)),
        Dataset("dragon", "Stanford dragon (vrip, 23k vertices): vertices of the mesh (closed surface)",
                lambda m: _mesh_vertices(r / "dragon/dragon_small.obj", m)),
        Dataset("horse", "Georgia Tech horse: vertices of the mesh (closed surface)",
                lambda m: _mesh_vertices(r / "horse/horse.ply", m, up="z", view=(90.0, 15.0))),
        Dataset("igea", "Igea head (Cyberware): vertices of the mesh (closed surface)",
                lambda m: _mesh_vertices(r / "igea/igea.ply", m, view=(20.0, 10.0))),
        Dataset("terrain", "ISPRS airborne LiDAR sample 11, all returns, UTM metres (2.5-D, range)",
                lambda m: _range_file(r / "lidar_terrain/samp11-utm.pcd", m, projection="xy", up="z", view=(30.0, 40.0))),
    ] + [
        Dataset(f"kinect-{k}", f"Kinect depth frame capture000{k}, organized 640x480 (range)",
                lambda m, k=k: _range_file(r / f"kinect_pairwise/capture000{k}.pcd", m, projection="pinhole", display=_CAMERA_TO_DISPLAY,
                                           view=(15.0, 10.0)))
        for k in (1, 2)
    ]


def file_dataset(path: str | os.PathLike) -> Dataset:
    """A dataset for a file given on the command line.

    A mesh: its vertices are reconstructed as a closed surface and compared with it. A
    point cloud: ``"range"`` when it is organized or has a viewpoint, else ``"surface"``;
    no reference.
    """
    p = Path(path)

    def load(max_points: int | None) -> Loaded:
        obj = _read(p)
        if isinstance(obj, Mesh) and len(obj.faces):
            return _mesh_vertices(p, max_points, obj)
        cloud = obj.to_cloud() if isinstance(obj, Mesh) else obj
        ranged = cloud.grid is not None or cloud.viewpoint is not None
        small = subsample(cloud, max_points)
        notes = (f"{p.name}: {len(cloud):,} points",) + ((f"quick mode: {len(small):,} of them",) if len(small) < len(cloud) else ())
        return Loaded(small, None, "range" if ranged else "surface", projection="xy" if ranged else "pca", notes=notes)

    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", p.stem).strip("-.") or "file"  # it names output files and links
    return Dataset(name, f"file {p}", load)


def select(names: list[str], root: Path | None) -> list[Dataset]:
    """The datasets named (shared dataset names or file paths); all shared datasets when ``names`` is empty.

    Raises ScanmeshError for a name that is neither a shared dataset nor an existing file.
    """
    shared = {d.name: d for d in shared_datasets(root)} if root is not None else {}
    if not names:
        if not shared:
            raise ScanmeshError("no shared data folder found and no files given", hint="pass --data DIR (the shared/data folder) or some scan files")
        return list(shared.values())
    chosen = []
    for name in names:
        if name in shared:
            chosen.append(shared[name])
        elif Path(name).exists():
            chosen.append(file_dataset(name))
        else:
            known = ", ".join(shared) if shared else "none: no shared data folder found (use --data)"
            raise ScanmeshError(f"{name!r} is neither a dataset nor a file", hint=f"datasets: {known}")
    seen: dict[str, int] = {}
    unique = []
    for d in chosen:  # two files with the same stem get distinct names (they name output files)
        k = seen.get(d.name, 0)
        seen[d.name] = k + 1
        unique.append(d if k == 0 else Dataset(f"{d.name}-{k + 1}", d.title, d.load))
    return unique
