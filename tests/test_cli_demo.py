"""The ``synth``, ``render`` and ``demo`` verbs, end to end through ``scanmesh.cli.main.main``."""

from __future__ import annotations

import numpy as np
import pytest
from png_oracle import png_size

import scanmesh
from scanmesh.cli import main as cli
from scanmesh.io.conf import read_conf
from scanmesh.synthetic import Blob, Torus


@pytest.fixture(autouse=True)
def verbs(monkeypatch):
    """Make sure the verbs are registered (they are, once the lead lists them in VERBS)."""
    missing = [v for v in ("synth", "render", "demo") if v not in cli.VERBS]
    monkeypatch.setattr(cli, "VERBS", cli.VERBS + missing)


def _posed_points(folder, conf_name):
    conf = read_conf(folder / conf_name)
    out = {}
    for name, T in conf.scans.items():
        cloud = scanmesh.read(folder / name)
        out[name] = (cloud, cloud.points @ T[:3, :3].T + T[:3, 3])
    return out


def test_demo_runs_the_whole_pipeline(tmp_path, capsys):
    out = tmp_path / "demo"
    assert cli.main(["demo", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for stage in ("5 scans", "alignment", "surface", "vs truth", "smoothed", "range scan", "total"):
        assert stage in text
    names = [f"blob_{k:03d}" for k in range(5)]
    for picture in ("truth", "merged", "reconstruction", "smoothed", "blob_000_range"):
        assert png_size((out / f"{picture}.png").read_bytes()) == (640, 480)
    truth = scanmesh.read(out / "blob_truth.ply")
    assert isinstance(truth, scanmesh.Mesh) and len(truth.faces) > 10000
    posed = _posed_points(out, "blob.conf")
    assert sorted(posed) == [f"{n}.ply" for n in names]
    blob = Blob()
    for cloud, world in posed.values():
        assert cloud.grid is not None and cloud.grid.shape == (160, 160)
        dist = blob.distance(world)
        assert np.sqrt(np.mean(dist**2)) < 0.0025  # the demo's range noise is 0.002
    # the poses found from nothing agree with the truth (relative to scan 0)
    found = read_conf(out / "blob_aligned.conf").scans
    true = read_conf(out / "blob.conf").scans
    base = np.linalg.inv(true["blob_000.ply"])
    for name, pose in found.items():
        delta = np.linalg.inv(base @ true[name]) @ pose
        assert np.degrees(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1) / 2, -1, 1))) < 0.5
        assert np.linalg.norm(delta[:3, 3]) < 0.01
    # the reconstruction is one closed, oriented, manifold surface close to the truth
    mesh = scanmesh.read(out / "reconstruction.ply")
    q = scanmesh.quality(mesh)
    assert q.nonmanifold_edges == 0 and q.nonmanifold_vertices == 0 and q.consistently_oriented
    assert q.components == 1 and q.boundary_loops <= 3  # open only at the unscanned bottom
    assert np.abs(blob.distance(mesh.vertices)).max() < 0.02
    smoothed = scanmesh.read(out / "smoothed.ply")
    assert np.array_equal(smoothed.faces, mesh.faces)
    single = scanmesh.read(out / "blob_000_range.ply")
    assert len(single.faces) > 10000


def test_synth_writes_reproducible_posed_scans(tmp_path, capsys):
    args = ["torus", "--views", "3", "--noise", "0.001", "--outliers", "0.01", "--seed", "3", "--camera", "pinhole", "--resolution", "64x48", "--truth"]
    assert cli.main(["synth", *args, "-o", str(tmp_path / "a")]) == 0
    line = capsys.readouterr().out
    assert line.startswith("synth torus: 3 pinhole scans of 64x48") and line.count("\n") == 1
    assert cli.main(["synth", *args, "-o", str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files == ["torus.conf", "torus_000.ply", "torus_001.ply", "torus_002.ply", "torus_truth.ply"]
    for name in files:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    torus = Torus()
    for cloud, world in _posed_points(tmp_path / "a", "torus.conf").values():
        assert cloud.grid.shape == (48, 64)
        assert np.all(cloud.points[:, 2] < 0)  # scanner coordinates, looking along -z
        dist = torus.distance(world)
        assert np.mean(dist < 0.005) > 0.97  # all but the 1 % outliers are within 5 sigma


def test_render_verb_draws_a_file(tmp_path, capsys):
    mesh = tmp_path / "torus.ply"
    truth = Torus().truth_mesh(32)
    scanmesh.write(mesh, truth)
    png = tmp_path / "torus.png"
    assert cli.main(["render", str(mesh), "-o", str(png), "--width", "120", "--height", "90", "--view", "10,60", "--up", "z", "--edges"]) == 0
    assert png_size(png.read_bytes()) == (120, 90)
    assert f"{len(truth.faces):,} faces, 120x90" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["synth", "blob", "-o", "{tmp}/x", "--resolution", "64"], "--resolution must look like"),
        (["synth", "blob", "-o", "{tmp}/x", "--outliers", "2"], "--outliers must be a fraction"),
        (["synth", "blob", "-o", "{tmp}/x", "--views", "0"], "--views must be at least 1"),
        (["render", "{tmp}/missing.ply", "-o", "{tmp}/m.png"], "no such file"),
        (["render", "{tmp}/missing.ply", "-o", "{tmp}/m.jpg"], "written as PNG"),
        (["render", "{tmp}/missing.ply", "-o", "{tmp}/m.png", "--view", "north"], "--view must be azimuth,elevation"),
        (["render", "{tmp}/t.ply", "-o", "{tmp}/m.png", "--width", "0"], "width must be an integer"),
        (["demo", "--out", "{tmp}/file.txt"], "not a folder"),
    ],
)
def test_bad_requests_give_one_error_line(tmp_path, capsys, argv, message):
    (tmp_path / "file.txt").write_text("x")
    scanmesh.write(tmp_path / "t.ply", Torus().truth_mesh(8))
    assert cli.main([a.format(tmp=tmp_path) for a in argv]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"scanmesh {argv[0]}: error: ") and message in err
