"""The smooth and compare verbs: files written atomically, figures printed, one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

import scanmesh
from scanmesh.cli import main as cli
from scanmesh.geometry import Mesh
from scanmesh.smoothing import smooth
from scanmesh.synthetic.tessellate import icosphere


@pytest.fixture
def sphere_files(tmp_path):
    V, F = icosphere(3)
    rng = np.random.default_rng(0)
    noisy = tmp_path / "noisy.ply"
    ref = tmp_path / "ref.ply"
    scanmesh.write(noisy, Mesh(V * (1 + 0.01 * rng.standard_normal(len(V)))[:, None], F))
    scanmesh.write(ref, Mesh(V, F))
    return noisy, ref


def test_smooth_writes_the_mesh_and_reports_the_volume(sphere_files, tmp_path, capsys):
    noisy, _ = sphere_files
    out = tmp_path / "smooth.ply"
    assert cli.main(["smooth", str(noisy), "-o", str(out), "--iterations", "5"]) == 0
    line = capsys.readouterr().out.strip()
    assert "taubin x5" in line and "volume" in line and "%" in line
    result, source = scanmesh.read(out), scanmesh.read(noisy)
    assert np.array_equal(result.faces, source.faces)
    assert np.allclose(result.vertices, smooth(source, iterations=5).vertices, atol=1e-6)
    assert not np.allclose(result.vertices, source.vertices)


def test_smooth_options_and_quiet(sphere_files, tmp_path, capsys):
    noisy, _ = sphere_files
    out = tmp_path / "lap.obj"
    args = ["smooth", str(noisy), "-o", str(out), "--method", "laplacian", "--lam", "0.3", "--iterations", "2", "-q"]
    assert cli.main(args) == 0
    assert capsys.readouterr().out == ""
    V = scanmesh.read(out).vertices
    assert np.linalg.norm(V, axis=1).mean() < np.linalg.norm(scanmesh.read(noisy).vertices, axis=1).mean()


def test_smooth_errors_are_one_line_and_leave_the_output_alone(sphere_files, tmp_path, capsys):
    noisy, _ = sphere_files
    out = tmp_path / "keep.ply"
    out.write_bytes(b"old")
    assert cli.main(["smooth", str(noisy), "-o", str(out), "--mu", "0.1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mu <= -lam" in err[0]
    assert out.read_bytes() == b"old"
    assert cli.main(["smooth", str(noisy), "-o", str(noisy)]) == 1
    assert "overwrite an input" in capsys.readouterr().err
    cloud = tmp_path / "points.xyz"
    cloud.write_text("0 0 0\n1 0 0\n0 1 0\n")
    assert cli.main(["smooth", str(cloud), "-o", str(tmp_path / "x.ply")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no faces" in err[0]
    assert not (tmp_path / "x.ply").exists()


def test_compare_text_and_json(sphere_files, capsys):
    noisy, ref = sphere_files
    assert cli.main(["compare", str(ref), str(ref), "--samples", "2000"]) == 0
    text = capsys.readouterr().out
    assert "Hausdorff" in text and "100.00% of all" in text and "F-score" in text
    assert "non-manifold edges 0" in text and "Euler characteristic 2" in text and "aspect ratio" in text
    assert cli.main(["compare", str(noisy), str(ref), "--samples", "2000", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["reference"] == str(ref) and data["samples"] == 2000
    assert 0 < data["hausdorff_pct"] < 5 and data["recovered_faces"] is None
    assert data["faces"] == data["reference_faces"]
    assert data["quality"]["euler_characteristic"] == 2 and data["quality"]["boundary_edges"] == 0
    assert data["reference_quality"]["closed"] is True


def test_compare_errors(sphere_files, tmp_path, capsys):
    noisy, ref = sphere_files
    assert cli.main(["compare", str(noisy), str(ref), "--samples", "-3"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "samples" in err[0]
    cloud = tmp_path / "points.xyz"
    cloud.write_text("0 0 0\n1 0 0\n0 1 0\n")
    assert cli.main(["compare", str(cloud), str(ref)]) == 1
    assert "no faces" in capsys.readouterr().err
    assert cli.main(["compare", str(tmp_path / "missing.ply"), str(ref)]) == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
