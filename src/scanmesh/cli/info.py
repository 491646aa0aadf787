"""``scanmesh info FILE``: what is in a scan or mesh file."""

from __future__ import annotations

from .common import add_read_options

HELP = "show what a file holds: format, counts, bounding box, properties, grid structure"


def add_arguments(parser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="files to describe")
    parser.add_argument("--json", action="store_true", help="print one JSON object per file instead of text")
    add_read_options(parser)
    parser.add_argument(
        "--no-spacing", action="store_true", help="skip the point-spacing statistics (a k-d tree over all points)"
    )


def spacing_stats(points) -> dict:
    """Nearest-neighbour spacing of the distinct ``(n, 3)`` points (file units) and the count of exact duplicates."""
    import numpy as np
    from scipy.spatial import cKDTree

    from ..distinct import distinct_points

    unique, _ = distinct_points(points)
    stats = {"duplicates": int(len(points) - len(unique))}
    if len(unique) >= 2:
        dist, _ = cKDTree(unique).query(unique, k=2)
        nn = dist[:, 1]
        stats["spacing_median"] = float(np.median(nn))
        stats["spacing_p95"] = float(np.percentile(nn, 95))
    return stats


def describe(path: str, *, spacing: bool = True, drop_invalid: bool = False) -> dict:
    """A JSON-ready summary of the file at ``path`` (reads it whole)."""
    import os

    import numpy as np

    from ..geometry import Mesh
    from ..io.registry import extension, read_scans

    scans = read_scans(path, drop_invalid=drop_invalid)  # one read: [the file] but for a site (E57)
    obj = scans[0]
    pts = obj.points
    info: dict = {
        "file": path,
        "bytes": os.path.getsize(path),
        "format": obj.metadata.get("format", extension(path).lstrip(".")),
        "kind": "mesh" if isinstance(obj, Mesh) else "point cloud",
        "points": len(pts),
    }
    if isinstance(obj, Mesh):
        info["faces"] = len(obj.faces)
    lo, hi = obj.bounds
    info["bbox_min"] = lo.tolist()
    info["bbox_max"] = hi.tolist()
    info["bbox_diagonal"] = float(np.linalg.norm(hi - lo))
    info["properties"] = (
        ["x", "y", "z"]
        + (["nx", "ny", "nz"] if obj.normals is not None else [])
        + ([f"color({obj.colors.shape[1]})"] if obj.colors is not None else [])
        + sorted(obj.attributes)
    )
    grid = getattr(obj, "grid", None)
    if grid is not None:
        info["grid"] = {"height": grid.shape[0], "width": grid.shape[1], "filled": int((grid >= 0).sum())}
    if "scans" in obj.metadata:
        info["scans"], empty = _scans(scans)
        if empty:
            info["empty_scans"] = empty
    if spacing:
        info.update(spacing_stats(pts))
    for key in ("encoding", "comments", "elements", "dropped_invalid", "origin"):
        if key in obj.metadata:
            value = obj.metadata[key]
            info[key] = value.tolist() if isinstance(value, np.ndarray) else value
    return info


def _scans(scans) -> tuple[list[dict], list[int]]:
    """Name, point count, grid and scanner position (in the common frame) of each scan of a
    file holding several (E57); and the indices of the scans with no valid point."""
    out = []
    for k, scan in enumerate(scans):
        entry = {"scan": scan.metadata.get("scan", k), "name": scan.metadata.get("name", ""), "points": len(scan.points)}
        if scan.grid is not None:
            entry["grid"] = [scan.grid.shape[1], scan.grid.shape[0]]
        if scan.metadata.get("invalid"):
            entry["invalid"] = scan.metadata["invalid"]
        entry["position"] = scan.metadata["pose"][:3, 3].tolist()
        out.append(entry)
    return out, list(scans[0].metadata.get("empty_scans", []))


def _text(info: dict) -> str:
    lines = [f"{info['file']}: {info['format']} {info['kind']}, {info['bytes']:,} bytes"]
    counts = f"  points {info['points']:,}"
    if "faces" in info:
        counts += f", faces {info['faces']:,}"
    lines.append(counts)
    fmt = lambda v: "(" + ", ".join(f"{x:.6g}" for x in v) + ")"  # noqa: E731
    lines.append(f"  bbox {fmt(info['bbox_min'])} .. {fmt(info['bbox_max'])}, diagonal {info['bbox_diagonal']:.6g}")
    lines.append(f"  properties {' '.join(info['properties'])}")
    if "grid" in info:
        g = info["grid"]
        lines.append(f"  organized grid {g['width']} x {g['height']}, {g['filled']:,} cells filled")
    if "spacing_median" in info:
        lines.append(
            f"  spacing (nearest neighbour) median {info['spacing_median']:.4g}, 95% {info['spacing_p95']:.4g};"
            f" {info['duplicates']:,} exact duplicate points"
        )
    if "scans" in info:
        lines.append(f"  {len(info['scans'])} scan{'s' if len(info['scans']) > 1 else ''} (the counts above are scan "
                     f"{info['scans'][0]['scan']}'s):")
        for scan in info["scans"]:
            grid = f", grid {scan['grid'][0]} x {scan['grid'][1]}" if "grid" in scan else ""
            invalid = f", {scan['invalid']:,} invalid left out" if "invalid" in scan else ""
            where = "(" + ", ".join(f"{x:.6g}" for x in scan["position"]) + ")"
            lines.append(f"    {scan['scan']}: {scan['name']!r} {scan['points']:,} points{grid}{invalid}, scanner at {where}")
        if info.get("empty_scans"):
            lines.append(f"    scans {', '.join(map(str, info['empty_scans']))} hold no valid point (left out)")
    if "elements" in info:
        lines.append("  elements " + ", ".join(f"{k} {v:,}" for k, v in info["elements"].items()))
    if "encoding" in info:
        lines.append(f"  encoding {info['encoding']}")
    if info.get("dropped_invalid"):
        lines.append(f"  dropped {info['dropped_invalid']:,} points with NaN/Inf coordinates (--drop-invalid)")
    return "\n".join(lines)


def run(args) -> int:
    import json

    for path in args.files:
        info = describe(path, spacing=not args.no_spacing, drop_invalid=args.drop_invalid)
        print(json.dumps(info) if args.json else _text(info))
    return 0
