"""``scanmesh report``: files written, tables holding the measured numbers, failures reported, valid SVG/HTML."""

from __future__ import annotations

import argparse
import base64
import json
import re
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

import scanmesh
from scanmesh.errors import ScanmeshError
from scanmesh.geometry import Mesh, PointCloud
from scanmesh.projection import plane_coordinates
from scanmesh.report import Settings, build_report, select
from scanmesh.report.charts import Series, bar_chart
from scanmesh.report.datasets import Dataset, Loaded, file_dataset, subsample
from scanmesh.report.meshdata import cluster_decimate, write_mesh_script
from scanmesh.report.runner import generic_delaunay, median_times, one_line
from scanmesh.report.tables import count, ratio, seconds
from scanmesh.synthetic import Blob, iter_scans

QUICK = Settings(quick=True, open3d=True, quiet=True)


def _range_dataset() -> Dataset:
    scan = next(iter_scans(Blob(), 1, resolution=(48, 48), seed=0))
    return Dataset("synthetic-scan", "one synthetic range scan of a blob", lambda m: Loaded(scan.cloud, None, "range", projection="xy"))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    mesh_file = folder / "blob.ply"
    scanmesh.write(mesh_file, Blob().truth_mesh(20))
    broken = folder / "broken.ply"
    broken.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    datasets = [file_dataset(mesh_file), file_dataset(broken), _range_dataset()]
    out = folder / "out"
    rep = build_report(datasets, out, QUICK, argv=["report", str(mesh_file), str(broken), "--out", str(out), "--quick"])
    return rep, mesh_file


def _result(rep, name):
    return next(r for r in rep.results if r.name == name)


def test_every_file_is_written(report):
    rep, _ = report
    for name in ("report.md", "index.html", "results.json", "viewer.js", "fig4-triangulation.svg", "fig4-hull.svg",
                 "fig4-pipeline.svg", "fig5-faces.svg", "fig6-vertices.svg"):
        assert (rep.folder / name).is_file(), name
    assert not list(rep.folder.rglob("*.tmp")), "atomic writes leave no temporary files"
    md = (rep.folder / "report.md").read_text()
    for path in re.findall(r"\]\(([^)]+)\)", md):
        assert (rep.folder / path).is_file(), path


def test_a_rerun_removes_what_the_last_run_wrote_and_nothing_else(tmp_path):
    out = tmp_path / "out"
    fast = Settings(quick=True, open3d=False, quiet=True)
    first = build_report([_range_dataset()], out, fast, argv=["report"])
    old = set(json.loads((out / "results.json").read_text())["files"])
    assert {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} == old
    assert any(name.startswith("img/synthetic-scan") for name in old)
    (out / "notes.txt").write_text("mine")
    (out / "img" / "mine.png").write_bytes(b"x")
    renamed = Dataset("other-scan", "the same scan, another name", _range_dataset().load)
    build_report([renamed], out, fast, argv=["report"])
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert files == set(json.loads((out / "results.json").read_text())["files"]) | {"notes.txt", "img/mine.png"}
    assert not any("synthetic-scan" in name for name in files) and first.folder == out
    # a list naming files outside the folder, or a link in it, deletes none of them
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    (out / "link.txt").symlink_to(out / "notes.txt")
    record = json.loads((out / "results.json").read_text())
    record["files"] += ["../outside.txt", str(outside), "link.txt", "img/../../outside.txt"]
    (out / "results.json").write_text(json.dumps(record))
    build_report([renamed], out, fast, argv=["report"])
    assert outside.read_text() == "keep" and (out / "notes.txt").read_text() == "mine" and (out / "link.txt").is_symlink()
    (out / "results.json").write_text(json.dumps({"files": "notes.txt"}))  # not a list: nothing listed
    build_report([renamed], out, fast, argv=["report"])
    assert (out / "notes.txt").is_file()


def test_a_failing_dataset_is_reported_and_the_rest_goes_on(report):
    rep, _ = report
    broken = _result(rep, "broken")
    assert broken.error and "\n" not in broken.error and "broken.ply" in broken.error
    assert [r.name for r in rep.failed] == ["broken"]
    assert _result(rep, "blob").error is None and _result(rep, "synthetic-scan").error is None
    md, html = (rep.folder / "report.md").read_text(), (rep.folder / "index.html").read_text()
    assert f"failed: {broken.error}" in md
    assert "failed: " in html and "broken.ply" in html


def test_tables_hold_the_numbers_the_api_returns(report):
    rep, mesh_file = report
    blob = _result(rep, "blob")
    original = scanmesh.read(mesh_file)
    assert blob.reference == {"vertices": len(np.unique(original.faces)), "faces": len(original.faces)}
    baseline = next(r for r in blob.reconstructions if r.key == "delaunay")
    expected = generic_delaunay(original.vertices, plane_coordinates(original.vertices, "pca"))
    assert baseline.faces == len(expected.faces) and baseline.vertices == len(np.unique(expected.faces))
    md = (rep.folder / "report.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| generic Delaunay (Qhull) | ") and count(baseline.faces) in line)
    assert f"| {count(baseline.vertices)} | {count(baseline.faces)} | {baseline.faces / len(original.faces):.3f} |" in row
    tri = blob.timings["triangulation"]
    assert isinstance(tri["scanmesh"], float) and isinstance(tri["qhull"], float) and tri["scanmesh"] > 0
    assert f"| blob | {count(blob.points)} | {seconds(tri['scanmesh'])} | {seconds(tri['qhull'])} | {ratio(tri['scanmesh'], tri['qhull'])} |" in md
    ours = next(r for r in blob.reconstructions if r.key == "scanmesh")
    assert ours.error is None, ours.error
    mesh = scanmesh.reconstruct(PointCloud(original.vertices), method="surface", quiet=True)
    assert ours.faces == len(mesh.faces) and ours.vertices == len(np.unique(mesh.faces))
    assert ours.quality == scanmesh.quality(mesh).as_dict()
    saved = json.loads((rep.folder / "results.json").read_text())
    by_name = {d["name"]: d for d in saved["datasets"]}
    assert by_name["blob"]["timings"]["triangulation"]["scanmesh"] == tri["scanmesh"]
    assert by_name["broken"]["error"] == _result(rep, "broken").error


def test_measures_come_from_the_metrics_api_when_it_is_there(report):
    rep, mesh_file = report
    blob = _result(rep, "blob")
    baseline = next(r for r in blob.reconstructions if r.key == "delaunay")
    from scanmesh.metrics import compare, quality

    original = scanmesh.read(mesh_file)
    mesh = generic_delaunay(original.vertices, plane_coordinates(original.vertices, "pca"))
    assert baseline.quality == quality(mesh).as_dict()
    assert baseline.distances == compare(mesh, original, samples=QUICK.samples, seed=0).as_dict()


def test_svgs_parse_and_print_the_measured_ratio(report):
    rep, _ = report
    blob = _result(rep, "blob")
    for svg in rep.folder.glob("*.svg"):
        root = ET.parse(svg).getroot()
        assert root.tag == "{http://www.w3.org/2000/svg}svg"
    texts = [t.text for t in ET.parse(rep.folder / "fig4-triangulation.svg").getroot().iter("{http://www.w3.org/2000/svg}text")]
    tri = blob.timings["triangulation"]
    assert ratio(tri["scanmesh"], tri["qhull"]) in texts
    faces = [t.text for t in ET.parse(rep.folder / "fig5-faces.svg").getroot().iter("{http://www.w3.org/2000/svg}text")]
    assert f"{blob.reference['faces']:,}" in faces


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links, self.meshes = [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href", "data-src"):
            if a.get(key):
                self.links.append(a[key])


def test_html_references_existing_files_and_viewer_meshes(report):
    rep, _ = report
    text = (rep.folder / "index.html").read_text()
    parser = _Links()
    parser.feed(text)
    assert "viewer.js" in parser.links and any(link.startswith("img/") for link in parser.links)
    for link in parser.links:
        assert (rep.folder / link).is_file(), link
    listing = json.loads(re.search(r"window\.scanmeshMeshes = (\[.*?\]);</script>", text).group(1))
    assert listing and all((rep.folder / m["src"]).is_file() for m in listing)
    assert "fetch(" not in (rep.folder / "viewer.js").read_text()  # file:// pages cannot fetch


def test_mesh_script_round_trips_the_buffers(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5], [1, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [1, 4, 2]])
    info = write_mesh_script(tmp_path / "m.js", Mesh(V, F), "k", "label", max_faces=10, view=(10.0, 20.0))
    text = (tmp_path / "m.js").read_text()
    key, payload = re.fullmatch(r'scanmeshViewer\.receive\("(.*?)", (.*)\);\n', text).groups()
    data = json.loads(payload)
    pos = np.frombuffer(base64.b64decode(data["positions"]), dtype="<f4").reshape(-1, 3)
    idx = np.frombuffer(base64.b64decode(data["indices"]), dtype="<u4").reshape(-1, 3)
    assert key == "k" and info == {"vertices": 4, "faces": 2, "decimated_from": None} and data["view"] == [10.0, 20.0]
    used = V[[0, 1, 2, 4]]  # the unused vertex 3 is dropped, the rest centred on their box
    np.testing.assert_allclose(pos, used - 0.5 * (used.min(0) + used.max(0)))
    np.testing.assert_array_equal(used[idx], V[F])


@hsettings(max_examples=25, deadline=None)
@given(st.integers(4, 40), st.integers(1, 400))
def test_cluster_decimation_meets_the_budget_with_valid_faces(n, budget):
    mesh = Blob().truth_mesh(n)
    V, F = cluster_decimate(mesh.vertices, mesh.faces, budget)
    assert len(F) <= budget and (len(F) == 0 or (F.min() >= 0 and F.max() < len(V)))
    assert len(F) == 0 or len(np.unique(F)) == len(V)  # no unused vertices
    assert all(len(set(f)) == 3 for f in F.tolist())
    if len(mesh.faces) <= budget:
        assert len(F) == len(mesh.faces)
    lo, hi = mesh.vertices.min(0) - 1e-12, mesh.vertices.max(0) + 1e-12
    assert ((lo <= V) & (hi >= V)).all()  # cluster means stay inside the bounding box


def test_subsample_keeps_an_organized_grid_consistent():
    scan = next(iter_scans(Blob(), 1, resolution=(40, 30), seed=1)).cloud
    small = subsample(scan, 100)
    stride = int(np.ceil(np.sqrt(len(scan) / 100)))
    assert stride >= 2 and len(small) < len(scan) and small.grid.shape == scan.grid[::stride, ::stride].shape
    cells = scan.grid[::stride, ::stride]
    np.testing.assert_array_equal(small.points[small.grid[small.grid >= 0]], scan.points[cells[cells >= 0]])
    assert subsample(scan, None) is scan and subsample(scan, len(scan)) is scan
    plain = subsample(PointCloud(scan.points), 100)
    assert len(plain) == 100 and plain.grid is None


def test_generic_delaunay_is_ccw_in_the_projection_and_fills_the_hull():
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.random((200, 2)), rng.random(200)])
    mesh = generic_delaunay(pts, pts[:, :2])
    a, b, c = (pts[mesh.faces[:, k], :2] for k in range(3))
    assert (scanmesh.orient2d(a, b, c) > 0).all()
    hull = len(scanmesh.convex_hull(pts[:, :2]))
    assert len(mesh.faces) == 2 * len(pts) - 2 - hull  # Observation 1: 2n - 2 - k triangles


def test_bar_chart_marks_missing_values_and_checks_lengths():
    svg = bar_chart("t", ["a", "b"], [Series("x", (1.0, None)), Series("y", (2.0, 3.0))], unit="s", notes=["r1", ""])
    root = ET.fromstring(svg)
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "n/a" in texts and "r1" in texts and "3" in texts
    bars = [r for r in root.iter("{http://www.w3.org/2000/svg}rect") if r.find("{http://www.w3.org/2000/svg}title") is not None]
    heights = sorted(float(r.get("height")) for r in bars)
    assert len(bars) == 3 and heights[2] == pytest.approx(1.5 * heights[1], abs=0.2) == pytest.approx(3 * heights[0], abs=0.2)
    log = ET.fromstring(bar_chart("t", ["a"], [Series("x", (0.01,)), Series("y", (10.0,))], log=True))
    assert log.tag.endswith("svg")
    with pytest.raises(ValueError):
        bar_chart("t", ["a", "b"], [Series("x", (1.0,))])


def test_median_times_reports_failures_and_one_line_reasons():
    def boom():
        raise ScanmeshError("bad thing\nsecond line", path="f.ply")

    out = median_times({"ok": lambda: None, "bad": boom}, 3)
    assert isinstance(out["ok"], float) and "bad thing" in out["bad"] and "\n" not in out["bad"]
    assert one_line(ModuleNotFoundError("x", name="scanmesh.nope")) == "not available: module scanmesh.nope is missing"
    assert one_line(ValueError("v")) == "ValueError: v"
    assert ratio(1.0, 2.0) == "2.00x faster" and ratio(2.0, 1.0) == "2.00x slower" and ratio(None, 1.0) == "n/a"


def test_failing_reconstructions_are_rows_with_their_reason(tmp_path):
    line = np.column_stack([np.arange(6.0), 2 * np.arange(6.0), np.zeros(6)])  # collinear: nothing to triangulate
    bad = Dataset("line", "collinear points", lambda m: Loaded(PointCloud(line), None, "range", projection="xy"))
    rep = build_report([bad, _range_dataset()], tmp_path, Settings(quick=True, open3d=False, quiet=True), argv=["report"])
    line_result, scan_result = rep.results
    assert line_result.error is None and scan_result.error is None
    rows = {r.key: r for r in line_result.reconstructions}
    assert rows["delaunay"].error and "\n" not in rows["delaunay"].error and rows["delaunay"].faces is None
    assert all(isinstance(v, str) for v in line_result.timings["triangulation"].values())  # both peers refuse it
    assert all(r.faces for r in scan_result.reconstructions if r.error is None)
    md = (tmp_path / "report.md").read_text()
    assert rows["delaunay"].error in md.replace("\\|", "|")
    for svg in tmp_path.glob("*.svg"):
        ET.parse(svg)


def test_select_names_and_files(tmp_path):
    f = tmp_path / "a.xyz"
    f.write_text("0 0 0\n1 0 0\n0 1 0\n")
    assert [d.name for d in select([str(f), str(f)], None)] == ["a", "a-2"]
    odd = tmp_path / "my scan (1).xyz"
    odd.write_text("0 0 0\n1 0 0\n0 1 0\n")
    assert select([str(odd)], None)[0].name == "my-scan-1"
    with pytest.raises(ScanmeshError, match="neither a dataset nor a file"):
        select(["no-such-dataset"], None)
    with pytest.raises(ScanmeshError, match="no shared data folder"):
        select([], None)


def _cli(argv):
    from scanmesh.cli import report as verb

    parser = argparse.ArgumentParser()
    parser.add_argument("-q", "--quiet", action="store_true")
    verb.add_arguments(parser)
    args = parser.parse_args(argv)
    return verb, args


def test_cli_command_line_is_the_one_to_rerun(tmp_path):
    verb, args = _cli(["a.ply", "terrain", "--out", str(tmp_path), "--quick", "--no-open3d"])
    assert verb.command_line(args) == ["report", "a.ply", "terrain", "--out", str(tmp_path), "--quick", "--no-open3d"]


def test_cli_runs_on_a_file_and_prints_one_summary(tmp_path, capsys):
    scan = tmp_path / "cloud.xyz"
    pts = Blob().sample_surface(400, seed=2)[0]
    scan.write_text("".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in pts.tolist()))
    verb, args = _cli([str(scan), "--out", str(tmp_path / "r"), "--quick", "--no-open3d"])
    assert verb.run(args) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "report of 1 datasets" in out[0] and "failed" not in out[0]
    assert "`scanmesh report " + str(scan) in (tmp_path / "r" / "report.md").read_text()


def test_a_shared_dataset_in_quick_mode(shared_data, tmp_path):
    (terrain,) = select(["terrain"], shared_data)
    rep = build_report([terrain], tmp_path, Settings(quick=True, open3d=False, quiet=True), argv=["report", "terrain"])
    result = rep.results[0]
    assert result.error is None and result.points == 20_000
    assert any("38,010 points" in n for n in result.notes) and any("20,000" in n for n in result.notes)
    baseline = next(r for r in result.reconstructions if r.key == "delaunay")
    assert baseline.faces > 30_000 and (tmp_path / baseline.image).is_file()
    assert all(isinstance(result.timings[k]["qhull"], float) for k in ("triangulation", "hull"))


def test_cli_fails_when_no_dataset_could_be_measured(tmp_path, capsys):
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 5\nend_header\n1 2\n")
    verb, args = _cli([str(broken), "--out", str(tmp_path / "r"), "--quick", "--no-open3d"])
    assert verb.run(args) == 1
    assert "1 failed" in capsys.readouterr().out
    assert (tmp_path / "r" / "report.md").is_file()  # the report still says what failed
