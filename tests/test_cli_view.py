"""``scanmesh view``: one self-contained viewer page holding the data, written atomically, opened by file:// URL."""

from __future__ import annotations

import base64
import json
import re
import webbrowser
from html.parser import HTMLParser

import numpy as np
import pytest

import scanmesh
from scanmesh.cli.main import main
from scanmesh.errors import InvalidDataError
from scanmesh.geometry import Mesh, PointCloud
from scanmesh.report.datasets import subsample
from scanmesh.report.meshdata import viewer_source
from scanmesh.report.view import MAX_FACES, MAX_POINTS, view_page
from scanmesh.synthetic import Blob


def _data(page) -> dict:
    """The buffers the page hands to the viewer, decoded: the payload with numpy arrays."""
    text = page.read_text(encoding="utf-8")
    data = json.loads(re.search(r'scanmeshViewer\.receive\("view", (.*)\);\n</script>', text).group(1).replace("<\\/", "</"))
    data["positions"] = np.frombuffer(base64.b64decode(data["positions"]), "<f4").reshape(-1, 3)
    for name, dtype in (("indices", "<u4"), ("colors", "u1"), ("normals", "i1")):
        if name in data:
            data[name] = np.frombuffer(base64.b64decode(data[name]), dtype).reshape(-1, 3)
    return data


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.external = []

    def handle_starttag(self, tag, attrs):
        self.external += [value for key, value in attrs if key in ("src", "href") and value]


def _colored_mesh(n=24) -> Mesh:
    mesh = Blob().truth_mesh(n)
    t = (mesh.vertices[:, 1] - mesh.vertices[:, 1].min()) / np.ptp(mesh.vertices[:, 1])
    return mesh.with_(colors=np.stack([255 * t, 40 + 0 * t, 255 * (1 - t)], axis=1).astype(np.uint8))


def _colored_cloud(n=5000) -> PointCloud:
    rng = np.random.default_rng(0)
    P = rng.normal(size=(n, 3))
    P /= np.linalg.norm(P, axis=1)[:, None]
    return PointCloud(P * 10 + 1e5, normals=P, colors=rng.integers(0, 256, (n, 3), dtype=np.uint8))


@pytest.fixture
def no_browser(monkeypatch):
    """``webbrowser.open`` recorded instead of called, with a display to open on."""
    calls = []
    monkeypatch.setattr(webbrowser, "open", lambda url, *a, **k: calls.append(url) or True)
    monkeypatch.setenv("DISPLAY", ":0")
    return calls


def test_mesh_page_holds_every_face_and_colour(tmp_path, no_browser, capsys):
    mesh = _colored_mesh()
    src = tmp_path / "blob.ply"
    scanmesh.write(src, mesh)
    page = tmp_path / "blob.html"
    assert main(["view", str(src), "-o", str(page), "--no-open"]) == 0
    out, err = capsys.readouterr()
    assert out.strip() == str(page) and not no_browser
    assert f"mesh: {len(mesh.vertices):,} vertices, {len(mesh.faces):,} faces, with colours" in err
    data = _data(page)
    assert data["kind"] == "mesh" and data["faces"] == len(mesh.faces) and data["decimated_from"] is None
    V, F = mesh.vertices, mesh.faces
    centre = 0.5 * (V.min(0) + V.max(0))
    # every face, corner for corner, at its vertices' positions (float32, centred) and colours
    np.testing.assert_allclose(data["positions"][data["indices"]], (V - centre)[F], atol=1e-5)
    np.testing.assert_array_equal(data["colors"][data["indices"]], mesh.colors[F])
    text = page.read_text()
    assert "<title>blob.ply</title>" in text and "fetch(" not in text and viewer_source() in text


def test_page_is_self_contained(tmp_path):
    page = view_page(_colored_mesh(), tmp_path / "p.html", title="a </script> title")
    parser = _Tags()
    parser.feed(page.path.read_text())
    assert parser.external == []  # nothing to load: no script, style or image file, no network
    assert page.path.read_text().count("</script>") == 3  # the title closes no element early
    assert "</script" not in viewer_source()  # viewer.js can be inlined as it is


def test_mesh_is_decimated_to_the_budget_with_averaged_colours(tmp_path, capsys):
    mesh = _colored_mesh(40)
    src = tmp_path / "blob.ply"
    scanmesh.write(src, mesh)
    page = tmp_path / "blob.html"
    assert main(["view", str(src), "-o", str(page), "--no-open", "--max-faces", "300"]) == 0
    data = _data(page)
    assert len(data["indices"]) == data["faces"] <= 300 and data["decimated_from"] == len(mesh.faces)
    assert len(data["positions"]) == len(data["colors"]) == data["vertices"] == len(np.unique(data["indices"]))
    # cluster means of a colour ramp along y: red grows with height, blue falls
    y, red, blue = data["positions"][:, 1], data["colors"][:, 0].astype(float), data["colors"][:, 2].astype(float)
    assert np.corrcoef(y, red)[0, 1] > 0.95 and np.corrcoef(y, blue)[0, 1] < -0.95
    assert f"shows {data['faces']:,} of its {len(mesh.faces):,} faces" in capsys.readouterr().err


def test_cloud_page_holds_its_points_colours_and_normals(tmp_path, capsys):
    cloud = _colored_cloud()
    src = tmp_path / "cloud.ply"
    scanmesh.write(src, cloud)
    page = tmp_path / "cloud.html"
    assert main(["view", str(src), "-o", str(page), "--no-open", "-q"]) == 0
    out, err = capsys.readouterr()
    assert out.strip() == str(page) and err == ""  # --quiet: only the path
    data = _data(page)
    assert data["kind"] == "points" and "indices" not in data and data["points"] == len(cloud) and data["sampled_from"] is None
    P = cloud.points
    np.testing.assert_allclose(data["positions"], P - 0.5 * (P.min(0) + P.max(0)), atol=1e-5)  # centred: 1e5 offset gone
    np.testing.assert_array_equal(data["colors"], cloud.colors)
    np.testing.assert_allclose(data["normals"] / 127, cloud.normals, atol=0.01)


def test_cloud_is_sampled_to_the_budget(tmp_path, capsys):
    cloud = _colored_cloud(20_000)
    src = tmp_path / "cloud.ply"
    scanmesh.write(src, cloud)
    cloud = scanmesh.read(src)  # as the file holds it
    page = tmp_path / "cloud.html"
    assert main(["view", str(src), "-o", str(page), "--no-open", "--max-points", "1000"]) == 0
    data = _data(page)
    assert len(data["positions"]) == data["points"] == 1000 and data["sampled_from"] == 20_000
    assert "shows 1,000 of its 20,000 points (sampled for display" in capsys.readouterr().err
    # the points shown are points of the cloud, with their own colours
    # the seeded subset the report's subsample keeps, in the file's order, with their own colours
    S = subsample(cloud, 1000)
    np.testing.assert_allclose(data["positions"], S.points - 0.5 * (S.points.min(0) + S.points.max(0)), atol=1e-5)
    np.testing.assert_array_equal(data["colors"], S.colors)
    assert len({tuple(p) for p in S.points.tolist()}) == 1000


def test_organized_scan_is_sampled_through_its_grid(shared_data, tmp_path):
    src = shared_data / "kinect_pairwise" / "capture0001.pcd"
    cloud = scanmesh.read(src)
    page = tmp_path / "room.html"
    assert main(["view", str(src), "-o", str(page), "--no-open", "-q", "--max-points", "10000"]) == 0
    data = _data(page)
    stride = int(np.ceil(np.sqrt(len(cloud) / 10_000)))
    cells = cloud.grid[::stride, ::stride]
    assert data["points"] == (cells >= 0).sum() <= 10_000 and data["sampled_from"] == len(cloud)


def test_real_mesh_counts(shared_data, tmp_path, capsys):
    src = shared_data / "bunny" / "reconstruction" / "bun_zipper.ply"
    mesh = scanmesh.read(src)
    assert main(["view", str(src), "-o", str(tmp_path), "--no-open"]) == 0
    page = tmp_path / "bun_zipper.ply.html"  # -o DIR: the file's name + .html inside it
    assert capsys.readouterr().out.strip() == str(page)
    data = _data(page)
    assert data["faces"] == len(mesh.faces) == 69_451 and data["vertices"] == len(np.unique(mesh.faces))


def test_opening_calls_the_browser_with_a_file_url(tmp_path, no_browser, capsys):
    src = tmp_path / "blob.ply"
    scanmesh.write(src, Blob().truth_mesh(8))
    page = tmp_path / "out" / "blob.html"  # a folder that does not exist yet is refused ...
    assert main(["view", str(src), "-o", str(page)]) == 1 and not no_browser
    assert main(["view", str(src), "-o", str(tmp_path / "out")]) == 0  # ... but -o DIR creates it
    page = tmp_path / "out" / "blob.ply.html"
    assert no_browser == [page.resolve().as_uri()] and no_browser[0].startswith("file:///")
    assert capsys.readouterr().out.strip().endswith(str(page))


def test_no_display_or_browser_is_said_and_not_an_error(tmp_path, monkeypatch, capsys):
    src = tmp_path / "blob.ply"
    scanmesh.write(src, Blob().truth_mesh(8))
    monkeypatch.setattr(webbrowser, "open", lambda url, *a, **k: False)
    monkeypatch.setenv("DISPLAY", ":0")
    assert main(["view", str(src), "-o", str(tmp_path / "a.html")]) == 0
    assert "no web browser found; open file://" in capsys.readouterr().err
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "BROWSER"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(webbrowser, "open", lambda *a, **k: pytest.fail("a text browser would take the terminal"))
    monkeypatch.setattr("sys.platform", "linux")
    assert main(["view", str(src), "-o", str(tmp_path / "a.html")]) == 0
    assert "no display to open a browser on" in capsys.readouterr().err


def test_default_page_goes_to_a_private_temporary_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    src = tmp_path / "blob.ply"
    scanmesh.write(src, Blob().truth_mesh(8))
    assert main(["view", str(src), "--no-open", "-q"]) == 0
    page = tmp_path / f"scanmesh-view-{__import__('os').getuid()}" / "blob.ply.html"
    assert capsys.readouterr().out.strip() == str(page) and page.is_file()
    assert page.parent.stat().st_mode & 0o077 == 0  # others can neither read nor plant pages
    page.parent.chmod(0o700)
    page.unlink()
    page.parent.rmdir()
    page.parent.symlink_to(tmp_path)  # a link planted at the name is refused
    assert main(["view", str(src), "--no-open"]) == 1
    assert "not a folder of this user's" in capsys.readouterr().err


@pytest.mark.parametrize(
    "content, argv, message",
    [
        (None, [], "no such file"),
        (b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n", [], "no points"),
        (b"solid? no", [], "not a PLY file"),
        (b"0 0 0\n", ["--max-faces", "0"], "--max-faces must be from 1"),
        (b"0 0 0\n", ["--max-points", "100000000000"], "--max-points must be from 1"),
        (b"0 0 0\n", ["--view", "north"], "--view must be"),
        (b"0 0 0\n", ["-o", "page.png"], "written as HTML"),
    ],
    ids=["missing", "empty", "not-ply", "zero-budget", "huge-budget", "bad-view", "not-html"],
)
def test_bad_input_is_one_line_and_exit_1(tmp_path, monkeypatch, capsys, content, argv, message):
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "in.ply"
    if content is not None:
        src.write_bytes(content)
    assert main(["view", str(src), "--no-open", "-o", "page.html", *argv]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("scanmesh view: error: ") and message in err[0]
    assert not (tmp_path / "page.html").exists()


def test_library_refuses_empty_and_non_finite(tmp_path):
    with pytest.raises(InvalidDataError, match="nothing to show"):
        view_page(PointCloud(np.zeros((0, 3))), tmp_path / "a.html")
    with pytest.raises(InvalidDataError, match="non-finite"):
        view_page(PointCloud(np.array([[0.0, 0.0, np.nan]])), tmp_path / "a.html")
    assert not list(tmp_path.iterdir())


def test_library_page_of_a_mesh_without_faces_shows_points(tmp_path):
    mesh = Mesh(np.eye(3), np.zeros((0, 3), dtype=np.int32))
    page = view_page(mesh, tmp_path / "a.html", up="z")
    assert (page.kind, page.points, page.faces, page.shown_points, page.reduced) == ("points", 3, 0, 3, False)
    assert _data(page.path)["kind"] == "points"


def test_failed_write_leaves_the_old_page_and_no_temporary_file(tmp_path, monkeypatch, capsys):
    import scanmesh.io.atomic as atomic

    src = tmp_path / "blob.ply"
    scanmesh.write(src, Blob().truth_mesh(8))
    page = tmp_path / "blob.html"
    page.write_text("old page")

    def boom(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", boom)
    assert main(["view", str(src), "-o", str(page), "--no-open"]) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert page.read_text() == "old page" and sorted(p.name for p in tmp_path.iterdir()) == ["blob.html", "blob.ply"]


def test_help_states_the_library_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["view", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"(default {MAX_FACES:,})" in text and f"(default {MAX_POINTS:,})" in text


def test_up_axis_auto_is_z_for_survey_formats_only():
    from scanmesh.cli.view import up_axis

    assert [up_axis("auto", name) for name in ("a.las", "a.LAZ", "site.e57", "a.ply", "a.pcd")] == ["z", "z", "z", "y", "y"]
    assert up_axis("x", "a.las") == "x"
