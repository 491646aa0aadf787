"""scanmesh.tin: the tiled Delaunay TIN on Dask equals the in-core triangulation, byte for byte
deterministic, and fails cleanly (no index, no tiles) on bad input and broken runs."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("dask.distributed")

from dask.distributed import Client, LocalCluster

import scanmesh
from scanmesh.errors import InvalidDataError, ScanmeshError
from scanmesh.tiled_tin import read_index, read_tile, tin
from scanmesh.tiled_tin.cluster import WORKER_MALLOC, open_client
from scanmesh.tiled_tin.tile_files import INDEX_NAME


@pytest.fixture(scope="module")
def client():
    """Two single-threaded workers in this process: the same scheduling, without start-up cost."""
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


def canonical(T) -> np.ndarray:
    """Triangles as rows starting at their lowest index (orientation kept), rows sorted."""
    T = np.asarray(T, np.int64)
    low = np.argmin(T, axis=1)
    T = np.take_along_axis(T, (np.arange(3)[None, :] + low[:, None]) % 3, axis=1)
    return T[np.lexsort((T[:, 2], T[:, 1], T[:, 0]))]


def tiled_triangles(folder) -> np.ndarray:
    index = read_index(folder)
    parts = []
    for entry in index["tiles"]:
        ids, _, faces = read_tile(os.path.join(folder, entry["file"]))
        parts.append(ids[faces])
    return canonical(np.concatenate(parts))


def digest(folder) -> dict[str, str]:
    return {name: hashlib.sha256(open(os.path.join(folder, name), "rb").read()).hexdigest() for name in sorted(os.listdir(folder))}


def _survey(kind: str, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.random((n, 2)) * 1000
    if kind == "clustered":
        return np.concatenate([rng.normal(500, 8, (n // 2, 2)), rng.random((n - n // 2, 2)) * 1000])
    if kind == "integer grid":  # every 2x2 block of the lattice is cocircular, and many points repeat
        return rng.integers(0, 250, (n, 2)).astype(np.float64)
    if kind == "duplicate clusters":  # a few hundred spots, each holding a hundred copies of one point
        spots = rng.random((n // 100, 2)) * 1000
        return np.concatenate([spots[rng.integers(0, len(spots), n - len(spots))], spots])
    if kind == "lake":  # a round lake with no returns, 60% of the width
        P = rng.random((2 * n, 2)) * 1000
        return P[np.hypot(P[:, 0] - 500, P[:, 1] - 500) > 300][:n]
    if kind == "river":  # LAS-quantised to 10 cm, a 60 m wide empty band crossing the survey diagonally
        P = np.round(rng.random((2 * n, 2)) * 1000, 1)
        return P[np.abs(P[:, 0] - P[:, 1]) > 40][:n]
    if kind == "thin strip":  # a 1000 x 5 m strip, LAS-quantised to 1 cm at UTM-sized offsets
        P = np.column_stack([rng.random(n) * 1000 + 512700, rng.random(n) * 5 + 5403500])
        return np.round(P, 2)
    raise ValueError(kind)


KINDS = ["uniform", "clustered", "integer grid", "duplicate clusters", "lake", "river", "thin strip"]


@pytest.mark.parametrize("kind", KINDS)
def test_tiled_triangles_equal_the_in_core_ones(tmp_path, client, kind):
    P = _survey(kind, 20_000, seed=KINDS.index(kind))
    reference = canonical(scanmesh.delaunay(P).triangles)
    for tile in (30_000, 5_000, 1_250, 313):  # 1, 4, 16 and 64 tiles
        result = tin(P, tmp_path, tile=tile, client=client)
        got = tiled_triangles(tmp_path)
        assert got.shape == reference.shape and (got == reference).all(), f"{kind}: {result['tiles']} tiles differ"
        assert result["triangles"] == len(reference)
        assert result["tiles"] == len(read_index(tmp_path)["tiles"])
    assert result["tiles"] >= 48  # the 64-tile layout (some tiles of the sparse layouts own nothing)


def test_tiled_triangles_equal_the_in_core_ones_on_1e5_points(tmp_path, client):
    P = _survey("clustered", 100_000, seed=7)
    result = tin(P, tmp_path, tile=4_000, client=client)
    assert result["tiles"] >= 20
    assert (tiled_triangles(tmp_path) == canonical(scanmesh.delaunay(P).triangles)).all()


def test_a_synthetic_survey_with_lakes_buildings_and_strips(tmp_path, client):
    """Quantised LAZ coordinates, lakes and a river crossing tiles, dense wall columns, overlapping strips."""
    from scanmesh.synthetic.survey import write_survey

    path = tmp_path / "survey.laz"
    write_survey(path, 100_000, seed=4, quiet=True)
    P = scanmesh.read(path).points
    result = tin(str(path), tmp_path / "out", tile=3_000, client=client)
    assert result["tiles"] >= 30
    assert (tiled_triangles(tmp_path / "out") == canonical(scanmesh.delaunay(P[:, :2]).triangles)).all()


def test_the_shared_lidar_sample(tmp_path, client, shared_data):
    path = shared_data / "lidar_terrain" / "samp11-utm.pcd"
    P = scanmesh.read(path).points
    result = tin(str(path), tmp_path, tile=2_000, client=client)
    assert result["points"] == len(P) == 38_010
    assert (tiled_triangles(tmp_path) == canonical(scanmesh.delaunay(P[:, :2]).triangles)).all()


def test_output_bytes_do_not_depend_on_the_workers(tmp_path):
    P = _survey("lake", 30_000, seed=3)
    digests = []
    for workers in (1, 3):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, Client(cluster) as c:
            tin(P, tmp_path / f"w{workers}", tile=2_000, client=c, merge=tmp_path / f"w{workers}.ply")
        digests.append(digest(tmp_path / f"w{workers}"))
    assert digests[0] == digests[1]
    assert (tmp_path / "w1.ply").read_bytes() == (tmp_path / "w3.ply").read_bytes()


def _malloc_environ() -> dict:
    return {k: os.environ.get(k) for k in WORKER_MALLOC}


def test_the_local_cluster_workers_get_their_malloc_settings():
    """Dask's own 64 KiB trim threshold made every tile array a fresh mapping (1.4x slower)."""
    with open_client(workers=1) as c:
        seen = list(c.run(_malloc_environ).values())
    assert seen == [{k: str(v) for k, v in WORKER_MALLOC.items()}]


def test_merge_streams_every_point_and_triangle_into_one_ply(tmp_path, client):
    rng = np.random.default_rng(5)
    P = np.column_stack([rng.random((20_000, 2)) * 100 + [512700.0, 5403500.0], rng.random(20_000) * 50 + 300])
    P[::97] = P[1::97][: len(P[::97])]  # duplicates: the triangles use the first occurrence
    tin(P, tmp_path / "out", tile=3_000, client=client, merge=tmp_path / "all.ply")
    mesh = scanmesh.read(tmp_path / "all.ply")
    assert np.array_equal(mesh.vertices, P)  # the input's own coordinates, every point, in order
    assert (canonical(mesh.faces) == canonical(scanmesh.delaunay(P[:, :2]).triangles)).all()


def test_index_describes_the_tiles(tmp_path, client):
    P = _survey("uniform", 20_000, seed=11)
    result = tin(P, tmp_path, tile=2_500, client=client)
    index = read_index(tmp_path)
    assert index["points"] == 20_000 and index["distinct"] == 20_000
    assert index["triangles"] == result["triangles"] == sum(t["triangles"] for t in index["tiles"])
    assert sum(t["points"] for t in index["tiles"]) == 20_000
    for entry in index["tiles"]:
        ids, xyz, faces = read_tile(tmp_path / entry["file"])
        assert len(ids) == entry["vertices"] and len(faces) == entry["triangles"]
        assert np.all(np.diff(ids) > 0) and np.array_equal(xyz[:, :2], P[ids])
        assert entry["bounds"] == [xyz[:, 0].min(), xyz[:, 1].min(), xyz[:, 0].max(), xyz[:, 1].max()]
        assert 0.5 < entry["spacing"] / (1000 / np.sqrt(20_000)) < 2.0


def test_a_second_run_replaces_the_first(tmp_path, client):
    tin(_survey("uniform", 20_000, seed=1), tmp_path, tile=1_000, client=client)
    tin(_survey("uniform", 5_000, seed=2), tmp_path, tile=5_000, client=client)
    names = sorted(os.listdir(tmp_path))
    assert names == sorted([INDEX_NAME] + [t["file"] for t in read_index(tmp_path)["tiles"]])


def test_non_finite_points_are_refused_and_nothing_is_left(tmp_path, client):
    P = _survey("uniform", 5_000, seed=1)
    P[1234, 1] = np.nan
    with pytest.raises(InvalidDataError, match="point 1234 has a non-finite coordinate"):
        tin(P, tmp_path, tile=1_000, client=client)
    assert os.listdir(tmp_path) == []


def test_a_failed_write_leaves_no_index_and_no_tiles(tmp_path, client, monkeypatch):
    from scanmesh.tiled_tin import tile_task

    calls = []

    def full_disk(path, *args):
        calls.append(path)
        if len(calls) > 3:
            raise OSError(28, "No space left on device")
        return original(path, *args)

    original = tile_task.write_tile
    monkeypatch.setattr(tile_task, "write_tile", full_disk)
    with pytest.raises(OSError, match="No space left"):
        tin(_survey("uniform", 20_000, seed=1), tmp_path, tile=1_000, client=client)
    assert os.listdir(tmp_path) == []


def test_an_unwritable_output_is_one_clear_error(tmp_path, client):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ScanmeshError, match="cannot create the output folder"):
        tin(_survey("uniform", 1_000, seed=1), tmp_path / "file" / "out", client=client)


def test_an_unreachable_scheduler_is_one_clear_error(tmp_path):
    start = time.perf_counter()
    with pytest.raises(ScanmeshError, match=r"cannot reach the Dask scheduler at tcp://127\.0\.0\.1:9"):
        tin(_survey("uniform", 1_000, seed=1), tmp_path / "out", scheduler="tcp://127.0.0.1:9")
    assert time.perf_counter() - start < 30
    assert not (tmp_path / "out" / INDEX_NAME).exists()


def test_fewer_than_three_points(tmp_path, client):
    with pytest.raises(ScanmeshError, match="at least 3 points"):
        tin(np.zeros((2, 2)), tmp_path, client=client)


def test_collinear_survey_is_refused_like_the_in_core_engine(tmp_path, client):
    x = np.arange(5_000, dtype=np.float64)
    with pytest.raises(scanmesh.DegenerateInputError):
        tin(np.column_stack([x, 2 * x]), tmp_path, tile=500, client=client)
    assert not (tmp_path / INDEX_NAME).exists()


def test_a_killed_worker_changes_no_byte(tmp_path):
    """Kill a worker process in the middle of the triangulation: Dask reruns its tasks on a new
    worker, and the output is byte for byte the undisturbed one."""
    P = _survey("clustered", 60_000, seed=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, Client(cluster) as c:
        tin(P, tmp_path / "calm", tile=1_000, client=c)
        out = tmp_path / "killed"
        killed = []

        def assassin():
            while not any(name.startswith("tile_") for name in os.listdir(out)) if out.exists() else True:
                time.sleep(0.01)
            pid = next(iter(c.run(os.getpid).values()))
            os.kill(pid, 9)
            killed.append(pid)

        thread = threading.Thread(target=assassin, daemon=True)
        thread.start()
        tin(P, out, tile=1_000, client=c)
        thread.join(timeout=60)
    assert killed, "no worker was killed"
    assert digest(tmp_path / "calm") == digest(out)


def test_cli_runs_with_merge_and_dem_and_prints_one_summary(tmp_path):
    pytest.importorskip("laspy")
    pytest.importorskip("rasterio")
    survey = tmp_path / "survey.laz"
    run = [sys.executable, "-m", "scanmesh.cli.main"]
    subprocess.run([*run, "synth", "terrain", "--points", "30000", "-o", str(survey), "--quiet"], check=True)
    done = subprocess.run(
        [*run, "tin", str(survey), "-o", str(tmp_path / "out"), "--workers", "2", "--tile", "8000", "--merge", str(tmp_path / "m.ply"), "--dem", "2"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1 and "30,000 points" in lines[0] and "tiles" in lines[0] and "peak memory" in lines[0]
    index = read_index(tmp_path / "out")
    assert index["crs"] and (tmp_path / "out" / "dem.tif").stat().st_size > 0
    assert scanmesh.read(tmp_path / "m.ply").faces.shape == (index["triangles"], 3)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--tile", "0"], "expected a whole number of points"),
        (["--dem", "-1"], "--dem CELL must be a positive size"),
        (["--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
    ],
)
def test_cli_errors_are_one_line(tmp_path, args, message):
    P = tmp_path / "p.xyz"
    scanmesh.write(P, scanmesh.PointCloud(np.random.default_rng(0).random((100, 3))))
    done = subprocess.run([sys.executable, "-m", "scanmesh.cli.main", "tin", str(P), "-o", str(tmp_path / "out"), *args], capture_output=True, text=True)
    assert done.returncode != 0
    assert message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out" / INDEX_NAME).exists()


def test_import_scanmesh_imports_no_dask():
    code = "import sys, scanmesh, scanmesh.tiled_tin; assert not [m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'rasterio')]"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_laz_whose_header_lies_about_its_count_leaves_nothing(tmp_path, client):
    pytest.importorskip("laspy")
    from scanmesh.errors import FormatError
    from scanmesh.synthetic.survey import write_survey

    write_survey(tmp_path / "s.laz", 20_000, seed=3, quiet=True)
    raw = bytearray((tmp_path / "s.laz").read_bytes())
    assert raw[25] == 4  # LAS 1.4: the 64-bit count
    raw[247:255] = (20_010).to_bytes(8, "little")
    (tmp_path / "lies.laz").write_bytes(bytes(raw))
    with pytest.raises(FormatError, match="header claims 20,010 points but the file holds only 20,000"):
        tin(str(tmp_path / "lies.laz"), tmp_path / "out", tile=5_000, client=client)
    assert os.listdir(tmp_path / "out") == []
