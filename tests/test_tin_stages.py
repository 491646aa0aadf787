"""scanmesh.tin's range stages and merge: a range is decoded once (its raw points kept from the
sample stage to the spill stage, then removed), a retried spill task without them writes the
same bytes, the range size changes no output byte, and the merged PLY is the same with or
without ``copy_file_range``."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask.distributed")

from dask.distributed import Client, LocalCluster

import scanmesh
from scanmesh.geometry import PointCloud
from scanmesh.tiled_tin import merge, run, spill, tin
from scanmesh.tiled_tin.layout import build_layout
from scanmesh.tiled_tin.sources import open_sources


@pytest.fixture(scope="module")
def client():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


def survey(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([np.round(rng.random((n, 2)) * 1000, 2), rng.random(n) * 50])


@pytest.fixture
def table(tmp_path):
    """A text survey (its reads decode) of 3,000 points, with its source."""
    path = tmp_path / "survey.xyz"
    scanmesh.write(path, PointCloud(survey(3_000, 1)))
    return path, open_sources([path])


def digest(folder) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(Path(folder).iterdir())}


def test_a_spill_task_without_its_raw_file_writes_the_same_range_file(tmp_path, table, monkeypatch):
    """The sample stage keeps a decoding range's points; the spill task uses and removes them,
    and its retry, which finds none, reads the source again and writes the same bytes."""
    _, sources = table
    assert sources[0].decoding
    monkeypatch.setattr(spill, "RANGE_POINTS", 1_000)
    r = spill.plan_ranges([sources[0].count])[1]
    folder = str(tmp_path / "store")
    os.makedirs(folder)
    _, sample, _ = spill.sample_range(sources[0], r, 7, folder)
    raw = spill.raw_file(folder, r.number)
    assert np.array_equal(np.fromfile(raw).reshape(-1, 3), sources[0].read(r.start, r.count))
    layout = build_layout(sample, 7, (0, 0, 1000, 1000), 100)
    first = spill.spill_range(sources[0], r, layout, folder, None)
    kept = Path(spill.range_file(folder, r.number)).read_bytes()
    assert not os.path.exists(raw)
    again = spill.spill_range(sources[0], r, layout, folder, None)
    assert Path(spill.range_file(folder, r.number)).read_bytes() == kept
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    assert sorted(os.listdir(folder)) == [os.path.basename(spill.range_file(folder, r.number))]


def test_arrays_and_memory_mapped_files_keep_no_raw_points(tmp_path, monkeypatch):
    path = tmp_path / "survey.ply"
    P = survey(2_000, 2)
    scanmesh.write(path, PointCloud(P))
    monkeypatch.setattr(spill, "RANGE_POINTS", 500)
    for sources in (open_sources([path]), run._as_sources(P)):
        folder = tmp_path / sources[0].kind
        os.makedirs(folder)
        for r in spill.plan_ranges([sources[0].count]):
            spill.sample_range(sources[0], r, 5, str(folder))
        assert os.listdir(folder) == []


def test_a_run_removes_the_raw_points_after_the_spill_stage(tmp_path, table, client, monkeypatch):
    path, _ = table
    monkeypatch.setattr(spill, "RANGE_POINTS", 1_000)
    seen = {}
    cell_table = run.cell_table

    def looking(layout, spilled):
        seen["store"] = sorted(os.listdir(tmp_path / "out" / ".spill"))
        return cell_table(layout, spilled)

    monkeypatch.setattr(run, "cell_table", looking)
    tin(path, tmp_path / "out", tile=300, client=client)
    assert seen["store"] == ["range_000000.bin", "range_000001.bin", "range_000002.bin"]
    assert not (tmp_path / "out" / ".spill").exists()


def test_output_bytes_do_not_depend_on_the_range_size(tmp_path, table, client, monkeypatch):
    path, _ = table
    digests = []
    for size in (spill.RANGE_POINTS, 1_000, 333):
        monkeypatch.setattr(spill, "RANGE_POINTS", size)
        out = tmp_path / f"r{size}"
        tin(path, out, tile=300, client=client, merge=out / "all.ply")
        digests.append(digest(out))
    assert digests[0] == digests[1] == digests[2]


def test_the_merged_ply_is_the_same_without_copy_file_range(tmp_path, client, monkeypatch):
    """Copy the points and faces through small buffers, as where ``copy_file_range`` is missing or refused."""
    P = survey(20_000, 3)
    tin(P, tmp_path / "a", tile=2_000, client=client, merge=tmp_path / "ref.ply")
    monkeypatch.setattr(merge, "_BLOCK", 1 << 12)

    def refuse(*args):
        raise OSError(18, "Invalid cross-device link")

    monkeypatch.setattr(os, "copy_file_range", refuse, raising=False)
    tin(P, tmp_path / "b", tile=2_000, client=client, merge=tmp_path / "again.ply")
    assert (tmp_path / "again.ply").read_bytes() == (tmp_path / "ref.ply").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "again.ply", "b", "ref.ply"]


def test_cells_of_is_the_tree_descent_for_points_in_any_order_and_on_the_splits():
    from scanmesh.tiled_tin.layout import build_layout

    rng = np.random.default_rng(8)
    sample = rng.random((20_000, 2)) * 1000
    layout = build_layout(sample, 10.0, (0.0, 0.0, 1000.0, 1000.0), 4_000)
    splits = layout.split[layout.axis >= 0]
    on_split = np.column_stack([rng.choice(splits, 2_000), rng.choice(splits, 2_000)])  # on the split lines
    walk = np.cumsum(rng.normal(0, 3, (20_000, 2)), axis=0) % 1000  # survey order: neighbours follow
    for xy in (walk, rng.random((5_000, 2)) * 1000, on_split, np.array([[0.0, 0.0], [1000.0, 1000.0]])):
        expected = []
        for x, y in xy:
            node = 0
            while layout.axis[node] >= 0:
                node = layout.left[node] if (x, y)[layout.axis[node]] < layout.split[node] else layout.right[node]
            expected.append(layout.leaf_cell[node])
        assert np.array_equal(layout.cells_of(xy), expected)
