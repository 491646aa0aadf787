"""The command line: fast help, one-line errors with a non-zero exit, no overwriting of inputs."""

import json
import subprocess
import sys

import numpy as np
import pytest

import scanmesh
from scanmesh.cli.main import VERBS, build_parser, main


def test_help_imports_no_numeric_stack():
    code = (
        "import sys; from scanmesh.cli.main import build_parser; build_parser().format_help();"
        "print(sorted(m for m in ('numpy', 'numba', 'scipy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("verb", VERBS)
def test_every_verb_has_help(verb, capsys):
    with pytest.raises(SystemExit) as exc:
        main([verb, "--help"])
    assert exc.value.code == 0
    assert verb in capsys.readouterr().out


def test_no_verb_prints_help(capsys):
    assert main([]) == 2
    assert "VERB" in capsys.readouterr().out


def test_missing_file_is_one_line_and_exit_1(tmp_path, capsys):
    missing = tmp_path / "nope.ply"
    assert main(["info", str(missing)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0] and "no such file" in err[0]


def test_unknown_extension(tmp_path, capsys):
    f = tmp_path / "scan.e57x"
    f.write_text("x")
    assert main(["info", str(f)]) == 1
    err = capsys.readouterr().err
    assert "unknown file extension '.e57x'" in err and ".ply" in err


def test_convert_refuses_to_overwrite_its_input(tmp_path, capsys):
    f = tmp_path / "a.xyz"
    f.write_text("0 0 0\n1 0 0\n0 1 0\n")
    assert main(["convert", str(f), str(tmp_path / "." / "a.xyz")]) == 1
    assert "overwrite an input" in capsys.readouterr().err
    assert f.read_text() == "0 0 0\n1 0 0\n0 1 0\n"


def test_convert_and_info_round_trip(tmp_path, capsys):
    src = tmp_path / "a.xyz"
    pts = np.random.default_rng(0).random((50, 3))
    scanmesh.write(src, pts)
    dst = tmp_path / "a.ply"
    assert main(["convert", str(src), str(dst)]) == 0
    assert "50 points" in capsys.readouterr().out
    assert main(["info", "--json", str(dst)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["points"] == 50 and info["kind"] == "point cloud"
    np.testing.assert_allclose(info["bbox_min"], pts.min(axis=0), rtol=1e-6)
    assert main(["convert", "--quiet", str(src), str(tmp_path / "b.ply")]) == 0
    assert capsys.readouterr().out == ""


def test_bad_file_through_the_real_command_has_no_traceback(tmp_path):
    f = tmp_path / "bad.ply"
    f.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n"
                  b"property float x\nproperty float y\nproperty float z\nend_header\n")
    out = subprocess.run([sys.executable, "-m", "scanmesh.cli.main", "info", str(f)], capture_output=True, text=True)
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr and str(f) in lines[0]


def test_parser_lists_all_verbs():
    text = build_parser().format_help()
    for verb in VERBS:
        assert verb in text


def test_nan_points_fail_unless_dropped(tmp_path, capsys):
    f = tmp_path / "nan.xyz"
    f.write_text("0 0 0\n1 0 0\nnan 1 0\n0 1 1\n")
    assert main(["info", str(f)]) == 1
    assert "1 of 4 points have NaN or Inf" in capsys.readouterr().err
    assert main(["info", "--json", "--drop-invalid", str(f)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["points"] == 3 and info["dropped_invalid"] == 1
    out = tmp_path / "clean.ply"
    assert main(["convert", "--drop-invalid", str(f), str(out)]) == 0
    assert len(scanmesh.read(out).points) == 3


@pytest.mark.parametrize("kind", ["folder", "missing parent", "file parent"])
def test_an_unusable_output_path_is_refused_before_any_work(tmp_path, capsys, kind):
    src = tmp_path / "in.xyz"
    src.write_text("0 0 0\n1 0 0\n0 1 0\n1 1 1\n")
    (tmp_path / "dir.ply").mkdir()
    out = {"folder": tmp_path / "dir.ply", "missing parent": tmp_path / "no" / "x.ply", "file parent": src / "x.ply"}[kind]
    assert main(["triangulate", str(src), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0] and "Traceback" not in err[0]
