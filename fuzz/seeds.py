"""Seed files for every fuzzed format: the shared data, and small files derived from it at run time.

Nothing here is committed data: the shared files are read where they lie
(``../shared/data``), and the small seeds are written by scanmesh's and laspy's own
writers from them when a run starts (``bun4.pcd``'s 361 points, the 453-vertex
``bun_zipper_res4`` mesh, a 30 x 20 window of the ``bun000`` range grid, a 32 x 24
window of a Kinect frame). Small seeds give throughput; the big shared files are drawn
only now and then (:data:`BIG_SHARE`).
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# format name -> the extension its cases are written with
FORMATS: dict[str, str] = {
    "ply-ascii": ".ply",
    "ply-le": ".ply",
    "ply-be": ".ply",
    "obj": ".obj",
    "off": ".off",
    "stl-ascii": ".stl",
    "stl-binary": ".stl",
    "xyz": ".xyz",
    "pts": ".pts",
    "csv": ".csv",
    "pcd-ascii": ".pcd",
    "pcd-binary": ".pcd",
    "pcd-compressed": ".pcd",
    "las": ".las",
    "laz": ".laz",
    "conf": ".conf",
    "e57": ".e57",
}

SMALL = 64 * 1024  # seeds up to this size are "small"
BIG_SHARE = 0.02  # the fraction of cases drawn from the big seeds, when a format has both


@dataclass(frozen=True)
class Seed:
    name: str  # where it came from, e.g. "shared:pcl_bunny/bun4.pcd" or "derived:bun4-binary.pcd"
    data: bytes

    @property
    def small(self) -> bool:
        return len(self.data) <= SMALL


def default_data_dir() -> Path:
    env = os.environ.get("SCANMESH_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


# shared files per format (relative to the data folder)
_SHARED = {
    "ply-ascii": ["bunny/reconstruction/bun_zipper_res4.ply", "bunny/reconstruction/bun_zipper_res3.ply",
                  "bunny/reconstruction/bun_zipper_res2.ply", "bunny/reconstruction/bun_zipper.ply",
                  *(f"bunny/scans/{n}.ply" for n in ("bun000", "bun045", "bun090", "bun180", "bun270", "bun315",
                                                     "chin", "ear_back", "top2", "top3"))],
    "ply-le": ["igea/igea.ply", "horse/meshlab_reexport/horse.ply"],
    "ply-be": ["horse/horse.ply"],
    "obj": ["dragon/dragon_vrip_res4.obj", "dragon/dragon_small.obj"],
    "pcd-ascii": ["pcl_bunny/bun4.pcd", "pcl_bunny/bun0.pcd"],
    "pcd-compressed": ["lidar_terrain/samp11-utm-ground.pcd", "lidar_terrain/samp11-utm.pcd",
                       "kinect_pairwise/capture0001.pcd", "kinect_pairwise/capture0002.pcd"],
    "conf": ["bunny/scans/bun.conf"],
    "e57": ["e57_pump/pumpAVisualReferenceImage.e57"],
}


def _written(write, ext: str, obj, **options) -> bytes:
    """The bytes scanmesh's writer produces for ``obj`` (through a temporary file)."""
    with tempfile.TemporaryDirectory(prefix="scanmesh-fuzz-seed-") as folder:
        path = Path(folder) / f"seed{ext}"
        write(path, obj, **options)
        return path.read_bytes()


def _tristrip_ply(vertices: np.ndarray, faces: np.ndarray, big: bool) -> bytes:
    """A Stanford-style ``tristrips`` PLY (as igea.ply has): every face a strip of 3, -1 between."""
    order = ">" if big else "<"
    strip = np.concatenate([np.concatenate([f, [-1]]) for f in faces[:60]])[:-1].astype(order + "i4")
    head = (f"ply\nformat binary_{'big' if big else 'little'}_endian 1.0\nelement vertex {len(vertices)}\n"
            "property float x\nproperty float y\nproperty float z\nelement tristrips 1\n"
            "property list int int vertex_indices\nend_header\n").encode()
    return head + vertices.astype(order + "f4").tobytes() + struct.pack(order + "i", len(strip)) + strip.tobytes()


def _las_seeds() -> dict[str, bytes]:
    """bun4's points as LAS and LAZ in point formats 0, 3 (1.2) and 6, 7 (1.4), and a LAZ of 7 chunks."""
    import laspy
    import lazrs

    import scanmesh

    P = scanmesh.read(default_data_dir() / "pcl_bunny" / "bun4.pcd").points
    rng = np.random.default_rng(17)
    out = {}
    for fmt, version in ((0, "1.2"), (3, "1.2"), (6, "1.4"), (7, "1.4")):
        header = laspy.LasHeader(point_format=fmt, version=version)
        header.scales = [1e-5, 1e-5, 1e-5]
        header.offsets = [0.0, 0.0, 0.0]
        las = laspy.LasData(header)
        las.x, las.y, las.z = P[:, 0], P[:, 1], P[:, 2]
        las.intensity = rng.integers(0, 65535, len(P))
        las.classification = rng.integers(0, 12, len(P))
        if "gps_time" in las.point_format.dimension_names:
            las.gps_time = np.arange(len(P)) * 0.001
        if "red" in las.point_format.dimension_names:
            las.red, las.green, las.blue = (rng.integers(0, 65536, len(P)) for _ in range(3))
        for ext in ("las", "laz"):
            buffer = io.BytesIO()
            las.write(buffer, do_compress=ext == "laz")
            out[f"bun4-pf{fmt}.{ext}"] = buffer.getvalue()
        if fmt == 0:
            out["bun4-pf0-chunks.laz"] = _chunked_laz(las, lazrs, chunk_size=50)
    return out


def _chunked_laz(las, lazrs, *, chunk_size: int) -> bytes:
    """``las`` as LAZ with ``chunk_size`` points per chunk (several chunks, a longer chunk table).

    laspy's own LAZ for the header and VLRs, with the laszip VLR's chunk size field
    (byte 12 of its record) changed and the point data compressed again with that size.
    """
    plain = io.BytesIO()
    las.write(plain, do_compress=True)
    reference = plain.getvalue()
    record = bytearray(lazrs.LazVlr.new_for_compression(las.point_format.id, 0).record_data())
    struct.pack_into("<I", record, 12, chunk_size)
    points = lazrs.compress_points(lazrs.LazVlr(bytes(record)), np.asarray(las.points.array).tobytes(), False)
    offset = struct.unpack_from("<I", reference, 96)[0]
    head = bytearray(reference[:offset])
    at = head.find(bytes(record[:12]))
    head[at:at + len(record)] = record
    points = bytearray(points)  # its chunk table offset counts from the point data; the file's from byte 0
    struct.pack_into("<q", points, 0, struct.unpack_from("<q", points, 0)[0] + offset)
    return bytes(head) + bytes(points)


def _e57_seeds(points, grid_cloud) -> dict[str, bytes]:
    """bun4 as a one-scan E57; the bun000 window (its grid) and bun4 as two scans with poses, normals and colours."""
    import pye57  # noqa: F401  (the writer's dependency: fail here, not in a worker)

    from scanmesh.io import e57
    from scanmesh.transforms import quaternion_to_matrix, rigid

    pose = rigid(quaternion_to_matrix([0.1, -0.2, 0.3, 0.9]), [0.5, -1.0, 2.0])
    colours = (np.abs(points.points * 1e4).astype(np.int64) % 256).astype(np.uint8)
    normals = points.points / np.linalg.norm(points.points, axis=1, keepdims=True)
    posed = points.with_(colors=colours, normals=normals, attributes={"intensity": colours[:, 0] / 255.0},
                         metadata={"pose": pose, "pose_applied": False, "name": "bun4"})
    with tempfile.TemporaryDirectory(prefix="scanmesh-fuzz-seed-") as folder:
        one, two = Path(folder) / "one.e57", Path(folder) / "two.e57"
        e57.write(one, points)
        e57.write_scans(two, [grid_cloud, posed])
        return {"bun4.e57": one.read_bytes(), "window-and-bun4.e57": two.read_bytes()}


def derived_seeds() -> dict[str, list[Seed]]:
    """Small seeds written from the shared data with scanmesh's (and laspy's) writers."""
    import scanmesh
    from scanmesh.geometry import Mesh, PointCloud
    from scanmesh.io import obj as obj_io
    from scanmesh.io import off as off_io
    from scanmesh.io import pcd as pcd_io
    from scanmesh.io import ply as ply_io
    from scanmesh.io import stl as stl_io
    from scanmesh.io import xyz as xyz_io

    data = default_data_dir()
    bun4 = scanmesh.read(data / "pcl_bunny" / "bun4.pcd")
    bun0 = scanmesh.read(data / "pcl_bunny" / "bun0.pcd")
    res4 = scanmesh.read(data / "bunny" / "reconstruction" / "bun_zipper_res4.ply")
    mesh = Mesh(res4.vertices, res4.faces)
    small_mesh = Mesh(res4.vertices[:40], res4.faces[(res4.faces < 40).all(axis=1)])
    scan = scanmesh.read(data / "bunny" / "scans" / "bun000.ply")
    window = scan.grid[100:120, 190:220]
    used = window[window >= 0]
    index = np.full(len(scan.points), -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    grid_cloud = PointCloud(scan.points[used], grid=np.where(window >= 0, index[np.maximum(window, 0)], -1).astype(np.int32))
    frame = scanmesh.read(data / "kinect_pairwise" / "capture0001.pcd", drop_invalid=True)
    organized = None
    if frame.grid is not None:
        w = frame.grid[200:224, 300:332]
        u = w[w >= 0]
        idx = np.full(len(frame.points), -1, dtype=np.int64)
        idx[u] = np.arange(len(u))
        organized = PointCloud(frame.points[u], grid=np.where(w >= 0, idx[np.maximum(w, 0)], -1).astype(np.int32))
    P = bun4.points.tolist()  # Python floats: repr() is the shortest exact text
    rgb = (np.abs(bun4.points * 1e4).astype(np.int64) % 256).tolist()
    seeds: dict[str, dict[str, bytes]] = {name: {} for name in FORMATS}

    for name, obj in (("res4", mesh), ("bun4", bun4), ("grid", grid_cloud), ("tiny", small_mesh)):
        seeds["ply-ascii"][f"{name}-ascii.ply"] = _written(ply_io.write, ".ply", obj, ascii=True)
        seeds["ply-le"][f"{name}-le.ply"] = _written(ply_io.write, ".ply", obj)
        seeds["ply-be"][f"{name}-be.ply"] = _written(ply_io.write, ".ply", obj, big_endian=True)
    seeds["ply-le"]["bun0-normals-le.ply"] = _written(ply_io.write, ".ply", bun0)
    seeds["ply-le"]["tristrips-le.ply"] = _tristrip_ply(res4.vertices, res4.faces, big=False)
    seeds["ply-be"]["tristrips-be.ply"] = _tristrip_ply(res4.vertices, res4.faces, big=True)
    for name, obj in (("res4", mesh), ("tiny", small_mesh)):
        seeds["obj"][f"{name}.obj"] = _written(obj_io.write, ".obj", obj)
        seeds["off"][f"{name}.off"] = _written(off_io.write, ".off", obj)
        seeds["stl-ascii"][f"{name}-ascii.stl"] = _written(stl_io.write, ".stl", obj, ascii=True)
        seeds["stl-binary"][f"{name}-binary.stl"] = _written(stl_io.write, ".stl", obj)
    seeds["obj"]["bun0-normals.obj"] = _written(obj_io.write, ".obj", bun0)
    seeds["obj"]["quads-normals.obj"] = (b"# quads, negative indices, normals\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                         b"vn 0 0 1\nvt 0 0\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -3//1 -2//1\n")
    seeds["off"]["bun4-points.off"] = _written(off_io.write, ".off", bun4)
    seeds["off"]["colored.off"] = b"COFF\n4 2 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n1 1 0 9 9 9 255\n3 0 1 2\n4 0 1 3 2\n"
    seeds["xyz"]["bun4.xyz"] = _written(xyz_io.write, ".xyz", bun4)
    seeds["xyz"]["bun0-normals.xyz"] = _written(xyz_io.write, ".xyz", bun0)
    seeds["xyz"]["header-rgb.xyz"] = ("x y z r g b\n" + "".join(
        f"{x!r} {y!r} {z!r} {r} {g} {b}\n" for (x, y, z), (r, g, b) in zip(P[:80], rgb[:80]))).encode()
    seeds["pts"]["bun4.pts"] = (f"{len(P)}\n" + "".join(
        f"{x!r} {y!r} {z!r} 10 {r} {g} {b}\n" for (x, y, z), (r, g, b) in zip(P, rgb))).encode()
    seeds["pts"]["bun4-plain.pts"] = "".join(f"{x} {y} {z}\n" for x, y, z in P[:120]).encode()
    seeds["csv"]["bun4.csv"] = ("x,y,z\n" + "".join(f"{x!r},{y!r},{z!r}\n" for x, y, z in P)).encode()
    seeds["csv"]["bun4-semicolon.csv"] = ("//X;Y;Z;R;G;B\n" + "".join(
        f"{x};{y};{z};{r};{g};{b}\n" for (x, y, z), (r, g, b) in zip(P[:100], rgb[:100]))).encode()
    seeds["pcd-ascii"]["bun4-v07.pcd"] = _written(pcd_io.write, ".pcd", bun4, ascii=True)
    for name, obj in (("bun4", bun4), ("bun0-normals", bun0), ("grid", grid_cloud)):
        seeds["pcd-binary"][f"{name}-binary.pcd"] = _written(pcd_io.write, ".pcd", obj)
        seeds["pcd-compressed"][f"{name}-compressed.pcd"] = _written(pcd_io.write, ".pcd", obj, compressed=True)
    if organized is not None:
        seeds["pcd-binary"]["kinect-window-binary.pcd"] = _written(pcd_io.write, ".pcd", organized)
        seeds["pcd-compressed"]["kinect-window-compressed.pcd"] = _written(pcd_io.write, ".pcd", organized, compressed=True)
        seeds["pcd-ascii"]["kinect-window-ascii.pcd"] = _written(pcd_io.write, ".pcd", organized, ascii=True)
    try:
        for name, raw in _las_seeds().items():
            seeds["laz" if name.endswith(".laz") else "las"][name] = raw
    except ImportError:  # no laspy/lazrs: the las and laz formats get no seeds (and are skipped)
        pass
    with contextlib.suppress(ImportError):  # no pye57: the e57 format gets only the shared seed
        seeds["e57"].update(_e57_seeds(bun4, grid_cloud))
    conf = (data / "bunny" / "scans" / "bun.conf").read_bytes()
    seeds["conf"]["two-scans.conf"] = b"\n".join(conf.splitlines()[:3]) + b"\n"
    seeds["conf"]["comments.conf"] = b"# poses\nbmesh a.ply 0 0 0 0 0 0 1  # identity\n\nmesh b.ply 1 2 3 0 0 0.7071067811865476 0.7071067811865476\n"
    return {fmt: [Seed(f"derived:{n}", raw) for n, raw in named.items()] for fmt, named in seeds.items()}


def all_seeds(data: Path | None = None) -> dict[str, list[Seed]]:
    """Every format's seeds: the shared files that exist, then the derived ones."""
    data = data or default_data_dir()
    derived = derived_seeds()
    out = {}
    for fmt in FORMATS:
        shared = [Seed(f"shared:{rel}", (data / rel).read_bytes()) for rel in _SHARED.get(fmt, []) if (data / rel).is_file()]
        out[fmt] = shared + derived.get(fmt, [])
    return out
