"""The report's tables as rows of text cells, shared by ``report.md`` and ``index.html``.

A table is ``(header, rows)``: a list of column titles and a list of rows of strings.
A value that was not measured is ``"n/a"``; the row's notes say why.
"""

from __future__ import annotations

from .runner import DatasetResult, Reconstruction

NA = "n/a"

Table = tuple[list[str], list[list[str]]]


def seconds(value) -> str:
    """``0.123 s``-style cell for a time in seconds; a failure text or None becomes ``n/a``."""
    if not isinstance(value, (int, float)):
        return NA
    return f"{value:.3g} s" if value < 10 else f"{value:.1f} s"


def count(value) -> str:
    return NA if value is None else f"{value:,}"


def number(value, digits: int = 3) -> str:
    return NA if value is None else f"{value:.{digits}g}"


def ratio(ours, peer) -> str:
    """How much faster scanmesh is than the peer (``2.1x faster`` / ``1.5x slower``), or ``n/a``."""
    if not isinstance(ours, (int, float)) or not isinstance(peer, (int, float)) or ours <= 0 or peer <= 0:
        return NA
    r = peer / ours
    return f"{r:.2f}x faster" if r >= 1 else f"{1 / r:.2f}x slower"


def quality_cells(q: dict | None) -> list[str]:
    """Min angle (degrees), non-manifold edges, holes (boundary loops) of a ``Quality.as_dict()``."""
    if q is None:
        return [NA, NA, NA]
    return [number(q["min_angle"]), count(q["nonmanifold_edges"]), count(q["boundary_loops"])]


def _distance(value, pct) -> str:
    return NA if value is None else f"{value:.3g} ({pct:.2g}%)"


def distance_cells(rec: Reconstruction) -> list[str]:
    """Mean (Chamfer) and Hausdorff distance to the original, with their share of its diagonal;
    without an original, mean and max distance from the input points to the mesh (marked *)."""
    d = rec.distances
    if d is not None:
        return [_distance(d["chamfer"], d["chamfer_pct"]), _distance(d["hausdorff"], d["hausdorff_pct"])]
    if rec.fit is not None:
        return [number(rec.fit["mean"]) + "*", number(rec.fit["max"]) + "*"]
    return [NA, NA]


def summary_table(results: list[DatasetResult]) -> Table:
    header = ["dataset", "points", "method", "status", "time"]
    rows = []
    for r in results:
        status = f"failed: {r.error}" if r.error else "ok"
        rows.append([r.name, count(r.points), r.method or NA, status, seconds(r.seconds)])
    return header, rows


def timing_table(results: list[DatasetResult]) -> Table:
    """Fig. 4's numbers: 2-D triangulation and hull, scanmesh against Qhull, on the same projected points."""
    header = ["dataset", "points", "Delaunay: scanmesh", "Qhull", "scanmesh is", "hull: scanmesh", "Qhull", "scanmesh is"]
    rows = []
    for r in results:
        if r.error:
            continue
        tri, hull = r.timings.get("triangulation", {}), r.timings.get("hull", {})
        rows.append([
            r.name, count(r.points),
            seconds(tri.get("scanmesh")), seconds(tri.get("qhull")), ratio(tri.get("scanmesh"), tri.get("qhull")),
            seconds(hull.get("scanmesh")), seconds(hull.get("qhull")), ratio(hull.get("scanmesh"), hull.get("qhull")),
        ])
    return header, rows


def reconstruction_table(result: DatasetResult) -> Table:
    """One row per reconstruction of a dataset, the original mesh first when there is one."""
    header = ["reconstruction", "time", "vertices", "faces", "faces / original", "original faces recovered", "mean dist. (Chamfer)",
              "Hausdorff", "min angle (deg)", "non-manifold edges", "holes", "notes"]
    rows = []
    ref = result.reference
    if ref is not None:
        rows.append(["original mesh", NA, count(ref["vertices"]), count(ref["faces"]), "1", "100%", "0", "0", NA, NA, NA, ""])
    for rec in result.reconstructions:
        if rec.error:
            rows.append([rec.label, *[NA] * (len(header) - 2), rec.error])
            continue
        share = f"{rec.faces / ref['faces']:.3f}" if ref and rec.faces is not None and ref["faces"] else NA
        recovered = rec.distances.get("recovered_share") if rec.distances else None
        rows.append([rec.label, seconds(rec.seconds), count(rec.vertices), count(rec.faces), share,
                     NA if recovered is None else f"{100 * recovered:.1f}%", *distance_cells(rec), *quality_cells(rec.quality), "; ".join(rec.notes)])
    return header, rows


def dataset_lines(result: DatasetResult) -> list[str]:
    """The bullet lines under a dataset's heading: loading notes, size, method, where the time went."""
    steps = ", ".join(f"{stage} {seconds(t)}" for stage, t in result.steps.items())
    return [*result.notes, f"{result.points:,} points, reconstructed by scanmesh as {result.method}",
            f"{seconds(result.seconds)} in all: {steps}"]


def environment_rows(env: dict, warm: dict) -> list[tuple[str, str]]:
    """``(name, value)`` lines of the report's header: command, date, machine, versions, warm-up."""
    versions = ", ".join(f"{k} {v}" for k, v in env["versions"].items())
    rows = [
        ("command", env["command"]),
        ("run in", env["cwd"]),
        ("date", env["date"]),
        ("machine", env["machine"]),
        ("load average at start (1, 5, 15 min)", env["load"]),
        ("versions", versions),
    ]
    if env.get("revision"):
        rows.append(("scanmesh source revision", env["revision"]))
    if warm:
        rows.append(("first calls (numba compilation or cache load; not in the times)",
                     ", ".join(f"{k} {seconds(v) if not isinstance(v, str) else v}" for k, v in warm.items())))
    return rows
