"""``scanmesh reconstruct``: one scan, posed scans (--conf), unposed scans (aligned), smoothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import scanmesh
from scanmesh.cli import main as cli
from scanmesh.cli.synth import write_scans
from scanmesh.synthetic import Blob, iter_scans


@pytest.fixture(scope="module")
def blob_scans(tmp_path_factory):
    """Five noisy scans of the synthetic blob, written as PLY files with their true poses."""
    folder = tmp_path_factory.mktemp("blob")
    scans = list(iter_scans(Blob(), 5, resolution=(120, 120), noise=0.002, seed=1))
    names = write_scans(scans, folder, "blob.conf", quiet=True)
    return folder, [str(folder / n) for n in names]


def test_one_range_scan(blob_scans, tmp_path, capsys):
    _, files = blob_scans
    out = tmp_path / "one.ply"
    assert cli.main(["reconstruct", files[0], "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "(range)" in text and "0 non-manifold edges" in text
    mesh = scanmesh.read(out)
    cloud = scanmesh.read(files[0])
    assert len(mesh.vertices) == len(cloud.points) and len(mesh.faces) > len(cloud.points)
    assert scanmesh.quality(mesh).nonmanifold_edges == 0


def test_posed_scans_make_one_surface_near_the_truth(blob_scans, tmp_path, capsys):
    folder, files = blob_scans
    out = tmp_path / "all.ply"
    assert cli.main(["reconstruct", *files, "--conf", str(folder / "blob.conf"), "-o", str(out), "--smooth", "taubin:5"]) == 0
    text = capsys.readouterr().out
    assert "(surface)" in text and "merged" in text and "smoothed (taubin, 5 iterations)" in text
    mesh = scanmesh.read(out)
    q = scanmesh.quality(mesh)
    assert q.nonmanifold_edges == 0 and q.nonmanifold_vertices == 0 and q.consistently_oriented
    assert q.components == 1 and q.boundary_loops <= 1  # open only at the unscanned bottom
    # range noise 0.002; uniform Taubin weights pull the few sparse vertices of the grazing
    # rim (edges up to 10x the median) by up to ~0.045
    assert np.abs(Blob().distance(mesh.vertices)).max() < 0.05


def test_unposed_scans_are_aligned_first(blob_scans, tmp_path, capsys):
    _, files = blob_scans
    out = tmp_path / "aligned.ply"
    assert cli.main(["reconstruct", *files[:3], "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "aligning 3 scans (no --conf given)" in text and "aligned 3 scans" in text
    assert scanmesh.quality(scanmesh.read(out)).nonmanifold_edges == 0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--smooth", "wobble:3"], "is not METHOD:N"),
        (["--smooth", "taubin:x"], "is not METHOD:N"),
        (["--smooth", "taubin:\u00b2"], "is not METHOD:N"),
        (["--smooth", "taubin:100000000000000000000"], "is not METHOD:N"),
        (["--smooth", "taubin:0"], "is not METHOD:N"),
        (["--conf", "MISSING"], "No such file"),
    ],
)
def test_bad_requests_give_one_error_line(blob_scans, tmp_path, capsys, extra, message):
    _, files = blob_scans
    extra = [str(tmp_path / "nope.conf") if a == "MISSING" else a for a in extra]
    assert cli.main(["reconstruct", files[0], "-o", str(tmp_path / "x.ply"), *extra]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and not (tmp_path / "x.ply").exists()


def test_a_points_only_output_is_refused_before_any_work(blob_scans, tmp_path, capsys):
    _, files = blob_scans
    assert cli.main(["reconstruct", files[0], "-o", str(tmp_path / "x.xyz")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hold points only" in err[0] and not (tmp_path / "x.xyz").exists()


def test_points_on_a_line_give_an_error_not_an_empty_mesh(tmp_path, capsys):
    line = tmp_path / "line.xyz"
    line.write_text("".join(f"{t} {2 * t} {3 * t}\n" for t in range(6)))
    assert cli.main(["reconstruct", str(line), "-o", str(tmp_path / "x.ply")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("line" in err[0] or "no faces" in err[0]) and not (tmp_path / "x.ply").exists()


def test_a_scan_missing_from_the_conf_is_named(blob_scans, tmp_path, capsys):
    folder, files = blob_scans
    other = tmp_path / "other.ply"
    other.write_bytes(Path(files[0]).read_bytes())
    assert cli.main(["reconstruct", files[1], str(other), "--conf", str(folder / "blob.conf"), "-o", str(tmp_path / "x.ply")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "other.ply: no pose in the conf" in err[0]


def test_output_may_not_overwrite_an_input(blob_scans, capsys):
    _, files = blob_scans
    assert cli.main(["reconstruct", files[0], "-o", files[0]]) == 1
    assert "overwrite an input" in capsys.readouterr().err


def test_bunny_scans_with_their_conf(shared_data, tmp_path, capsys):
    """The issue's goal: the ten bunny range scans + bun.conf -> one mesh within 0.5 mm of
    bun_zipper on average, no holes but the open bottom, no non-manifold edges."""
    scans = shared_data / "bunny" / "scans"
    conf = scanmesh.read_conf(scans / "bun.conf")
    out = tmp_path / "bunny.ply"
    files = [str(scans / name) for name in conf.scans]
    assert cli.main(["reconstruct", *files, "--conf", str(scans / "bun.conf"), "-o", str(out), "-q"]) == 0
    mesh = scanmesh.read(out)
    reference = scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    result = scanmesh.compare(mesh, reference, samples=50_000)
    q = scanmesh.quality(mesh)
    assert result.mean_to_reference < 0.5e-3 and result.mean_from_reference < 0.5e-3
    assert q.nonmanifold_edges == 0
    assert q.boundary_loops <= 8  # the bunny's open bottom is a few loops


def test_points_left_out_are_said(tmp_path, capsys):
    # a sphere's points and three strays: the summary says the strays were left out
    rng = np.random.default_rng(7)
    p = rng.normal(size=(3000, 3))
    p /= np.linalg.norm(p, axis=1)[:, None]
    p = np.concatenate([p, [[2.5, 0, 0], [0, -2.8, 1], [0.0, 0.0, 0.0]]])
    np.savetxt(tmp_path / "sphere.xyz", p)
    assert cli.main(["reconstruct", str(tmp_path / "sphere.xyz"), "-o", str(tmp_path / "sphere.ply"), "--method", "surface"]) == 0
    out = capsys.readouterr().out
    assert "closed" in out and "points left out: 3 outlier" in out
