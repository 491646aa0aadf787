"""The synthetic airborne survey (``scanmesh.synthetic.survey``, ``scanmesh synth terrain --points N``)."""

import sys

import numpy as np
import pytest

import scanmesh
from scanmesh.cli import synth as synth_cli
from scanmesh.cli.main import main
from scanmesh.errors import MissingDependencyError, ScanmeshError
from scanmesh.synthetic import survey
from scanmesh.synthetic.survey import plan_survey, survey_chunks, write_survey

laspy = pytest.importorskip("laspy")


def _inside(poly, x, y):
    """Even-odd point in polygon, numpy over many points (an oracle written apart from the kernel's)."""
    inside = np.zeros(len(x), dtype=bool)
    xj, yj = poly[-1]
    for xi, yi in poly:
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = (xj - xi) * (y - yi) / (yj - yi) + xi
        inside ^= ((yi > y) != (yj > y)) & (x < xc)
        xj, yj = xi, yi
    return inside


@pytest.fixture(scope="module")
def big():
    """200,000 points over 0.4 km^2 (0.5 points per m^2), as one record array, with its plan."""
    plan = plan_survey(200_000, seed=3, density=0.5)
    chunks = list(survey_chunks(plan, chunk=65_536))
    return plan, chunks, np.concatenate([c.records for c in chunks])


def _xyz(plan, records):
    return (records["X"] * 0.01 + plan.offsets[0], records["Y"] * 0.01 + plan.offsets[1], records["Z"] * 0.01 + plan.offsets[2])


def test_exactly_n_points_in_strip_line_time_order(big):
    plan, chunks, rec = big
    assert [len(c) for c in chunks] == [65_536] * 3 + [200_000 - 3 * 65_536]
    assert len(rec) == 200_000
    assert np.all(np.diff(rec["gps_time"]) >= 0)
    assert np.all(np.diff(rec["point_source_id"].astype(int)) >= 0)  # strip by strip, numbered from 1
    assert set(np.unique(rec["point_source_id"])) == set(range(1, len(plan.strips) + 1))
    returns, count = rec["bit_fields"] & 15, rec["bit_fields"] >> 4
    assert np.all((returns >= 1) & (returns <= count) & (count <= 15))
    assert {2, 6} <= set(np.unique(rec["classification"]))
    x, y, z = _xyz(plan, rec)
    x0, y0, x1, y1 = plan.bounds
    assert abs(plan.area - 400_000) < 1e-6 * 400_000
    assert x0 - 1 < x.min() and x.max() < x1 + 1 and y0 - 0.02 * (y1 - y0) < y.min() and y.max() < y1 + 0.02 * (y1 - y0)
    assert 4.5e5 < x.mean() < 5.5e5 and 5.3e6 < y.mean() < 5.5e6 and 200 < z.min() < z.max() < 700
    first = chunks[0]
    assert np.array_equal(first.x, x[:65_536]) and np.array_equal(first.classification, rec["classification"][:65_536])


def test_no_returns_in_water(big):
    plan, _, rec = big
    x, y, _ = _xyz(plan, rec)
    assert len(plan.lakes) >= 1
    for poly in plan.water:
        box = (x >= poly[:, 0].min()) & (x <= poly[:, 0].max()) & (y >= poly[:, 1].min()) & (y <= poly[:, 1].max())
        assert box.sum() > 100  # there is data around the water, so the test means something
        assert not _inside(poly, x[box], y[box]).any()


def test_walls_are_columns_of_returns_at_one_xy(big):
    plan, _, rec = big
    assert len(plan.buildings) > 5
    key = rec["X"].astype(np.int64) << 32 | (rec["Y"].astype(np.int64) & 0xFFFFFFFF)
    keys, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    column = counts[inverse] >= 5
    assert (counts >= 5).sum() > 50
    assert set(np.unique(rec["classification"][column])) <= {2, 6}
    z = rec["Z"][column] * 0.01
    spread = np.zeros(len(keys))
    np.maximum.at(spread, inverse[column], z)
    low = np.full(len(keys), np.inf)
    np.minimum.at(low, inverse[column], z)
    tall = spread[counts >= 5] - low[counts >= 5]
    assert np.median(tall) > 2.0  # a wall's height, not a pile of duplicates


def test_density_varies_between_and_along_strips(big):
    plan, _, rec = big
    x, y, _ = _xyz(plan, rec)
    x0, y0, x1, _ = plan.bounds
    n = int((x1 - x0) // 100)
    i, j = ((x - x0) // 100).astype(int), ((y - y0) // 100).astype(int)
    keep = (i >= 0) & (i < n) & (j >= 0) & (j < n)
    counts = np.bincount(j[keep] * n + i[keep], minlength=n * n).astype(float)
    # only cells that no water comes near: none of their 5 m sample points in any water polygon
    u = (np.arange(20) + 0.5) * 5
    cx, cy = np.meshgrid(u, u)
    for c in range(n * n):
        sx, sy = x0 + (c % n) * 100 + cx.ravel(), y0 + (c // n) * 100 + cy.ravel()
        if any(_inside(poly, sx, sy).any() for poly in plan.water):
            counts[c] = np.nan
    dry = counts[np.isfinite(counts)]
    assert len(dry) >= 10 and dry.min() > 0
    assert dry.max() / dry.min() > 2


def test_content_does_not_depend_on_chunk_size_and_seed_changes_it(big):
    plan, _, rec = big
    other = np.concatenate([c.records for c in survey_chunks(plan, chunk=9_999)])
    assert other.tobytes() == rec.tobytes()
    head = np.concatenate([c.records for c in survey_chunks(plan_survey(20_000, seed=4, density=1.0), chunk=20_000)])
    again = np.concatenate([c.records for c in survey_chunks(plan_survey(20_000, seed=4, density=1.0), chunk=1_234)])
    reseeded = np.concatenate([c.records for c in survey_chunks(plan_survey(20_000, seed=5, density=1.0))])
    assert head.tobytes() == again.tobytes()
    assert not np.array_equal(head["Z"], reseeded["Z"])


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_file_is_exact_quantised_and_the_same_for_any_chunk(tmp_path, suffix):
    a, b = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
    result = write_survey(a, 30_000, seed=2, density=2.0, chunk=4_096, quiet=True)
    write_survey(b, 30_000, seed=2, density=2.0, chunk=30_000, quiet=True)
    assert a.read_bytes() == b.read_bytes()
    assert result.points == 30_000 and result.size == a.stat().st_size and abs(result.area - 15_000) < 1
    las = laspy.read(a)
    header = las.header
    assert header.point_count == len(las.points) == 30_000
    assert (header.version.major, header.version.minor, header.point_format.id) == (1, 4, 6)
    assert np.array_equal(header.scales, [0.01, 0.01, 0.01])
    assert np.array_equal(header.offsets, [500_000.0, 5_400_000.0, 0.0])
    data = np.column_stack([las.x, las.y, las.z])
    assert np.array_equal(header.mins, data.min(axis=0)) and np.array_equal(header.maxs, data.max(axis=0))
    assert np.array_equal(result.mins, header.mins) and np.array_equal(result.maxs, header.maxs)
    steps = (data - header.offsets) / 0.01
    assert np.abs(steps - np.round(steps)).max() < 1e-6
    by_return = np.bincount(np.asarray(las.return_number), minlength=16)[1:]
    assert np.array_equal(header.number_of_points_by_return, by_return) and by_return.sum() == 30_000
    assert np.all(np.diff(np.asarray(las.gps_time)) >= 0)
    assert len(scanmesh.read(a).points) == 30_000  # scanmesh's own reader takes it too


def test_crs_is_stored_as_wkt(tmp_path):
    path = tmp_path / "crs.las"
    write_survey(path, 1_000, quiet=True)
    header = laspy.read(path).header
    wkt = header.vlrs.get("WktCoordinateSystemVlr")
    assert len(wkt) == 1 and wkt[0].string == survey.WKT_32632 and header.global_encoding.wkt
    assert 'AUTHORITY["EPSG","32632"]]' in wkt[0].string


def test_crs_parses_with_pyproj(tmp_path):
    pytest.importorskip("pyproj")
    path = tmp_path / "crs.laz"
    write_survey(path, 1_000, quiet=True)
    assert laspy.read(path).header.parse_crs().to_epsg() == 32632


def test_a_failed_write_leaves_no_file(tmp_path, monkeypatch):
    def failing(plan, *, chunk):
        yield from list(survey_chunks(plan, chunk=chunk))[:1]
        raise RuntimeError("disk gone")

    monkeypatch.setattr(survey, "survey_chunks", failing)
    with pytest.raises(RuntimeError):
        write_survey(tmp_path / "x.las", 5_000, chunk=1_000, quiet=True)
    assert list(tmp_path.iterdir()) == []


def test_bad_requests(tmp_path, monkeypatch):
    with pytest.raises(ScanmeshError, match=r"written as \.las or \.laz"):
        write_survey(tmp_path / "x.ply", 100)
    for bad in (0, -3, 1.5, float("nan"), "100"):
        with pytest.raises(ScanmeshError, match="points must"):
            plan_survey(bad)
    with pytest.raises(ScanmeshError, match="density must"):
        plan_survey(100, density=0.0)
    with pytest.raises(ScanmeshError, match="raise the density"):
        plan_survey(10**12, density=0.5)
    monkeypatch.setitem(sys.modules, "laspy", None)
    with pytest.raises(MissingDependencyError, match="needs laspy"):
        write_survey(tmp_path / "x.las", 100)


def test_points_argument_forms():
    assert synth_cli.parse_points("1e8") == synth_cli.parse_points("100000000") == 10**8
    assert synth_cli.parse_points("1_000_000") == 10**6
    assert (synth_cli.DENSITY, synth_cli.OVERLAP, synth_cli.CHUNK) == (survey.DENSITY, survey.OVERLAP, survey.CHUNK)


def test_cli_writes_one_file_and_a_summary(tmp_path, capsys):
    args = ["synth", "terrain", "--points", "2e4", "--density", "2", "--seed", "7"]
    assert main([*args, "-o", str(tmp_path / "a.laz")]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and out.startswith("synth terrain: 20,000 points over 0.01 km^2 (3 strips")
    assert "a.laz (" in out and " s (" in out
    assert main([*args, "--chunk", "3000", "-o", str(tmp_path / "b.laz"), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert (tmp_path / "a.laz").read_bytes() == (tmp_path / "b.laz").read_bytes()
    assert laspy.read(tmp_path / "a.laz").header.point_count == 20_000


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["terrain", "--points", "1000", "-o", "{tmp}/s.xyz"], "name it .las or .laz"),
        (["terrain", "--points", "abc", "-o", "{tmp}/s.las"], "--points must be a whole number"),
        (["terrain", "--points", "0", "-o", "{tmp}/s.las"], "--points must be a whole number"),
        (["terrain", "--points", "2.5", "-o", "{tmp}/s.las"], "--points must be a whole number"),
        (["torus", "--points", "1000", "-o", "{tmp}/s.las"], "goes with 'synth terrain'"),
        (["terrain", "--points", "1000", "-o", "{tmp}/missing/s.las"], "does not exist"),
    ],
)
def test_cli_bad_requests_give_one_error_line(tmp_path, capsys, argv, message):
    assert main(["synth", *[a.format(tmp=tmp_path) for a in argv]]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("scanmesh synth: error: ") and message in err
    assert not any(tmp_path.iterdir())
