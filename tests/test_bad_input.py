"""Bad input across formats and verbs: one clear error, no big allocation, nothing left behind.

Regression tests for the issue-2 review: lying LAZ counts, raw backend text, numpy
warnings, faces lost silently, decimal commas, synth arguments, unwritable folders.
"""

import os
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh.cli.main import main
from scanmesh.errors import InvalidDataError, ScanmeshError, UnsupportedFormatError
from scanmesh.geometry import Mesh

MALFORMED = Path(__file__).parent / "malformed"
LYING = [
    "ply_small_claims_1e12.ply",
    "off_100_bytes_claim_1e12.off",
    "ply_lying_count_binary.ply",
    "ply_lying_count_ascii.ply",
    "off_lying_count.off",
    "stl_lying_count.stl",
    "pcd_lying_points_binary.pcd",
    "pcd_compressed_lying_size.pcd",
]


@pytest.mark.parametrize("name", LYING)
def test_lying_counts_fail_before_allocating(name):
    with pytest.raises(ScanmeshError):  # once untraced, so module imports are not counted
        scanmesh.read(MALFORMED / name)
    tracemalloc.start()
    try:
        with pytest.raises(ScanmeshError, match=r"claims|size|truncated|holds"):
            scanmesh.read(MALFORMED / name)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2**20, f"{name}: {peak:,} bytes allocated before the error"


def test_corpus_holds_a_100_byte_file_claiming_1e12_vertices():
    assert (MALFORMED / "off_100_bytes_claim_1e12.off").stat().st_size <= 100


def _laz_claiming(tmp_path, count: int) -> Path:
    laspy = pytest.importorskip("laspy")
    pytest.importorskip("lazrs")
    las = laspy.create(point_format=0, file_version="1.2")
    las.x, las.y, las.z = (np.arange(500, dtype=float) for _ in range(3))
    path = tmp_path / "small.laz"
    las.write(path)
    data = bytearray(path.read_bytes())
    data[107:111] = count.to_bytes(4, "little")
    path.write_bytes(bytes(data))
    return path


def test_laz_lying_count_is_a_clear_error_without_backend_text(tmp_path):
    path = _laz_claiming(tmp_path, 200_000_000)
    with pytest.raises(ScanmeshError) as exc:
        scanmesh.read(path)
    text = str(exc.value)
    assert str(path) in text and "Lazrs" not in text and "Error" not in text.replace("ScanmeshError", "")


def test_write_refuses_nan_and_empty(tmp_path):
    pts = np.zeros((4, 3))
    pts[2, 1] = np.nan
    with pytest.raises(InvalidDataError, match="1 points have NaN"):
        scanmesh.write(tmp_path / "a.ply", pts)
    with pytest.raises(InvalidDataError, match="no points"):
        scanmesh.write(tmp_path / "b.ply", np.empty((0, 3)))
    assert os.listdir(tmp_path) == []


def test_mesh_to_points_only_format_is_refused_then_allowed_explicitly(tmp_path, capsys):
    mesh = Mesh(np.eye(3), np.array([[0, 1, 2]]))
    for ext in (".xyz", ".pcd"):
        with pytest.raises(UnsupportedFormatError, match="faces would be lost"):
            scanmesh.write(tmp_path / f"m{ext}", mesh)
    src = tmp_path / "m.ply"
    scanmesh.write(src, mesh)
    assert main(["convert", str(src), str(tmp_path / "m.xyz")]) == 1
    assert "faces would be lost" in capsys.readouterr().err
    assert main(["convert", "--points-only", str(src), str(tmp_path / "m.xyz")]) == 0
    assert "3 points" in capsys.readouterr().out


def test_decimal_commas_are_an_error_not_a_misread(tmp_path):
    f = tmp_path / "eu.xyz"
    f.write_text("1,5 2,5 3,5\n4,5 5,5 6,5\n")
    with pytest.raises(ScanmeshError, match="decimal commas"):
        scanmesh.read(f)
    g = tmp_path / "ok.csv"
    g.write_text("x, y, z\n1.5, 2.5, 3.5\n4 ,5 ,6\n")
    np.testing.assert_array_equal(scanmesh.read(g).points, [[1.5, 2.5, 3.5], [4, 5, 6]])


def test_signalling_nan_gives_the_error_and_no_numpy_warning(tmp_path):
    snan = np.array([0x7FA00000], dtype=np.uint32).view(np.float32)[0]
    pts = np.array([[snan, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    head = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    f = tmp_path / "snan.ply"
    f.write_bytes(head + pts.tobytes())
    with _no_warnings(), pytest.raises(InvalidDataError, match="1 of 3 points have NaN"):
        scanmesh.read(f)


class _no_warnings:
    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("error")

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)


def test_nan_in_a_mesh_does_not_suggest_dropping_points(tmp_path):
    f = tmp_path / "nan.off"
    f.write_text("OFF\n3 1 0\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    with pytest.raises(InvalidDataError) as exc:
        scanmesh.read(f)
    assert "repaired" in str(exc.value) and "drop" not in str(exc.value)


def test_empty_conf_is_an_error(tmp_path):
    f = tmp_path / "empty.conf"
    f.write_text("camera 0 0 0 0 0 0 1\n")
    with pytest.raises(ScanmeshError, match="no bmesh lines"):
        scanmesh.read_conf(f)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this system")
def test_a_named_pipe_is_refused_not_read_forever(tmp_path):
    fifo = tmp_path / "scan.ply"
    os.mkfifo(fifo)
    with pytest.raises(ScanmeshError, match="not a regular file"):
        scanmesh.read(fifo)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["synth", "sphere", "-o", "{tmp}/s", "--seed", "-1"], "--seed must be zero or positive"),
        (["synth", "sphere", "-o", "{tmp}/s", "--noise", "inf"], "--noise must be a finite number"),
        (["synth", "sphere", "-o", "/proc/scanmesh-cannot-be-here"], "/proc/scanmesh-cannot-be-here"),
        (["demo", "--out", "/proc/scanmesh-cannot-be-here"], "/proc/scanmesh-cannot-be-here"),
    ],
)
def test_bad_verb_arguments_give_one_line(tmp_path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def _fuzz_files():
    return {
        ".obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\nf -3 -2 -1\n",
        ".off": b"OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n4 0 1 3 2\n",
        ".xyz": b"x y z nx ny nz\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n",
        ".csv": b"1.5,2.5,3.5\n4,5,6\n-1e3,2e-3,7\n",
        ".pts": b"3\n0 0 0 10 1 2 3\n1 0 0 10 1 2 3\n0 1 0 10 1 2 3\n",
    }


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    ext=st.sampled_from(sorted(_fuzz_files())),
    edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
    cut=st.none() | st.integers(0, 200),
    insert=st.none() | st.tuples(st.integers(0, 10**6), st.binary(max_size=12)),
)
def test_fuzz_text_readers_only_raise_scanmesh_errors(tmp_path, ext, edits, cut, insert):
    data = bytearray(_fuzz_files()[ext])
    for pos, byte in edits:
        data[pos % len(data)] = byte
    if insert is not None:
        pos = insert[0] % (len(data) + 1)
        data[pos:pos] = insert[1]
    if cut is not None:
        del data[cut:]
    f = tmp_path / f"fuzz{ext}"
    f.write_bytes(bytes(data))
    try:
        scanmesh.read(f)
    except ScanmeshError as exc:
        assert "\n" not in str(exc) and str(f) in str(exc)


@pytest.mark.parametrize("name, data", [
    ("control_chars_pcd_type.pcd", b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE \x1b[31m F F\nCOUNT 1 1 1\nWIDTH 1\nDATA ascii\n0 0 0\n"),
    ("control_chars_xyz_header.xyz", b"x\x01 y\x07 z\x1b\n0 0 0\n"),
    ("control_chars_ply_element.ply", (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                                       b"property float z\nelement \x1b]0;owned\x07 1\nproperty float w\nend_header\n0 0 0\n")),
])
def test_control_characters_from_the_file_are_escaped_in_the_message(tmp_path, capsys, name, data):
    # fuzz finding (issue 17): readers quoted header words raw, so an error line could carry ESC/BEL/NUL to the terminal
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(ScanmeshError) as exc:
        scanmesh.read(path)
    text = str(exc.value)
    assert text.isprintable() and str(path) in text and ("\\x1b" in text or "\\x01" in text)
    assert main(["info", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.rstrip("\n").isprintable()
