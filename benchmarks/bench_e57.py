"""E57 reading and writing: scanmesh against pye57's own ``read_scan`` / ``write_scan_raw``, in the same run.

scanmesh reads E57 through pye57's bindings of libE57Format, so pye57 is the peer that
matters: the question is what scanmesh's reader adds on top (chunked reading, validation,
the grid, colour scaling, the pose). Both produce the same arrays: ``(n, 3)`` float64
points, ``(n, 3)`` uint8 colours, the intensity, and the row/column indices (scanmesh:
its ``(H, W)`` grid). Open3D and PDAL are checked for an E57 reader (Open3D 0.20 has
none; PDAL's is a separate plugin) and reported as such.

Files: the shared pump scan (155,201 points, scaled-integer coordinates) and a generated
organized scan of ``--points`` points (a 4:1 row/column grid on a sphere around the
sensor, colour and intensity), written once by pye57 (float32 coordinates, its only
choice) and once by scanmesh (float64). Warm page cache, runs interleaved, median of
``--repeats``.

Run: ``./dev python -m benchmarks.bench_e57 [--repeats 7] [--points 2000000]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.harness import fmt_time, importable, interleaved, versions

DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
PUMP = DATA / "e57_pump" / "pumpAVisualReferenceImage.e57"


def organized_scan(n: int) -> dict:
    """pye57-style raw fields of an ``n``-point scan: rows x columns on a sphere of radius 5 m about the sensor."""
    columns = int(np.sqrt(n / 4))
    rows = n // columns
    r, c = np.divmod(np.arange(rows * columns), columns)
    azimuth = 2 * np.pi * c / columns
    elevation = np.pi * (r / rows - 0.5) * 0.9
    rng = np.random.default_rng(0)
    radius = 5.0 + 0.01 * rng.random(len(r))
    return {
        "cartesianX": radius * np.cos(elevation) * np.cos(azimuth),
        "cartesianY": radius * np.cos(elevation) * np.sin(azimuth),
        "cartesianZ": radius * np.sin(elevation),
        "intensity": rng.random(len(r)).astype(np.float32),
        "colorRed": rng.integers(0, 256, len(r), dtype=np.uint8),
        "colorGreen": rng.integers(0, 256, len(r), dtype=np.uint8),
        "colorBlue": rng.integers(0, 256, len(r), dtype=np.uint8),
        "rowIndex": r.astype(np.uint16),
        "columnIndex": c.astype(np.uint16),
    }


def read_scanmesh(path):
    import scanmesh

    cloud = scanmesh.read(path)
    return cloud.points, cloud.colors, cloud.attributes["intensity"], cloud.grid


def read_pye57(path):
    import pye57

    data = pye57.E57(str(path)).read_scan(0, intensity=True, colors=True, row_column=True, ignore_missing_fields=True)
    points = np.stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]], axis=1)
    colors = np.stack([data["colorRed"], data["colorGreen"], data["colorBlue"]], axis=1)
    return points, colors, data["intensity"], (data["rowIndex"], data["columnIndex"])


def write_pye57(path, raw):
    import pye57

    if os.path.exists(path):
        os.unlink(path)  # pye57 refuses nothing, but libE57Format writes over a file
    e57 = pye57.E57(str(path), mode="w")
    e57.write_scan_raw(raw)
    e57.close()


def write_scanmesh(path, cloud):
    import scanmesh

    scanmesh.write(path, cloud)


def _cloud(raw):
    import scanmesh

    points = np.stack([raw["cartesianX"], raw["cartesianY"], raw["cartesianZ"]], axis=1)
    rows, cols = raw["rowIndex"].astype(np.int64), raw["columnIndex"].astype(np.int64)
    grid = np.full((rows.max() + 1, cols.max() + 1), -1, np.int32)
    grid[rows, cols] = np.arange(len(rows))
    colors = np.stack([raw["colorRed"], raw["colorGreen"], raw["colorBlue"]], axis=1)
    return scanmesh.PointCloud(points, colors=colors, attributes={"intensity": raw["intensity"].astype(np.float64)}, grid=grid)


def peers_note() -> str:
    notes = []
    if importable("open3d") and PUMP.exists():
        import open3d as o3d

        got = len(o3d.io.read_point_cloud(str(PUMP)).points)  # warns "unknown file extension" when it has no reader
        notes.append(f"Open3D {o3d.__version__}: read_point_cloud on the pump gives {got:,} points"
                     + (" (no E57 reader)" if got == 0 else ""))
    else:
        notes.append("Open3D: not importable here")
    notes.append("PDAL: " + ("importable (not timed)" if importable("pdal") else "not installed (its E57 reader is a plugin)"))
    return "; ".join(notes)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--points", type=int, default=2_000_000)
    args = parser.parse_args(argv)
    print(versions("pye57", "open3d"))
    print(peers_note())
    with tempfile.TemporaryDirectory() as folder:
        raw = organized_scan(args.points)
        cloud = _cloud(raw)
        by_pye57, by_scanmesh = Path(folder) / "by_pye57.e57", Path(folder) / "by_scanmesh.e57"
        write_pye57(by_pye57, raw)
        write_scanmesh(by_scanmesh, cloud)
        files = {f"pump ({PUMP.stat().st_size:,} B)": PUMP} if PUMP.exists() else {}
        files[f"{len(cloud.points):,} pts by pye57 ({by_pye57.stat().st_size:,} B)"] = by_pye57
        files[f"{len(cloud.points):,} pts by scanmesh ({by_scanmesh.stat().st_size:,} B)"] = by_scanmesh
        print("\n| read | scanmesh | pye57 read_scan | scanmesh / pye57 |")
        print("|---|---:|---:|---:|")
        for label, path in files.items():
            read_scanmesh(path)  # warm: imports, page cache
            read_pye57(path)
            times, last = interleaved({"scanmesh": lambda p=path: read_scanmesh(p), "pye57": lambda p=path: read_pye57(p)}, args.repeats)
            ours, theirs = last["scanmesh"], last["pye57"]
            assert np.array_equal(ours[0], theirs[0]) and np.array_equal(ours[1], theirs[1]), label
            print(f"| {label} | {fmt_time(times['scanmesh'])} | {fmt_time(times['pye57'])} | {times['scanmesh'] / times['pye57']:.2f} |")
        out_ours, out_theirs = Path(folder) / "w_scanmesh.e57", Path(folder) / "w_pye57.e57"
        times, _ = interleaved({"scanmesh": lambda: write_scanmesh(out_ours, cloud), "pye57": lambda: write_pye57(out_theirs, raw)},
                               args.repeats)
        print("\n| write | scanmesh | pye57 write_scan_raw (float32) | scanmesh / pye57 |")
        print("|---|---:|---:|---:|")
        print(f"| {len(cloud.points):,} pts, colour, intensity, grid (scanmesh: float64) | {fmt_time(times['scanmesh'])} "
              f"({out_ours.stat().st_size:,} B) | {fmt_time(times['pye57'])} ({out_theirs.stat().st_size:,} B) "
              f"| {times['scanmesh'] / times['pye57']:.2f} |")
        if PUMP.exists():
            import pye57

            import scanmesh

            pump, pump_raw = scanmesh.read(PUMP), pye57.E57(str(PUMP)).read_scan_raw(0)
            times, _ = interleaved({"scanmesh": lambda: write_scanmesh(out_ours, pump), "pye57": lambda: write_pye57(out_theirs, pump_raw)},
                                   args.repeats)
            print(f"| the pump as read (scanmesh: its 1e-6 m scaled integers) | {fmt_time(times['scanmesh'])} "
                  f"({out_ours.stat().st_size:,} B) | {fmt_time(times['pye57'])} ({out_theirs.stat().st_size:,} B) "
                  f"| {times['scanmesh'] / times['pye57']:.2f} |")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
