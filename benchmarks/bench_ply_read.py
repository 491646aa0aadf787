"""PLY reading speed: scanmesh against plyfile, trimesh and Open3D, in the same run.

Files: a generated wavy grid surface (1000 x 1000 vertices, 1,996,002 triangles, binary
little-endian, written by scanmesh's writer), Stanford's ASCII ``bun_zipper.ply`` and the
Georgia Tech binary big-endian ``horse.ply`` (from ``../shared/data``, skipped when absent).
Every tool produces ``(n, 3)`` vertices and ``(m, 3)`` triangles as numpy arrays (the
conversion is timed). Peers use their fastest documented settings: plyfile with
``known_list_len`` (its fixed-length-list fast path), trimesh with ``process=False`` (no
vertex merging), Open3D's ``read_triangle_mesh``. Warm page cache, runs interleaved,
median of ``--repeats``. Numba's first-call compile time is measured in fresh
subprocesses with an empty cache directory and reported separately.

Run: ``./dev python -m benchmarks.bench_ply_read [--repeats 7] [--size 1000]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import fresh_runs

DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def grid_surface(size: int):
    """A ``size x size`` wavy height field as a Mesh; coordinates are float32 values (written as float)."""
    from scanmesh.geometry import Mesh

    u, v = np.meshgrid(np.linspace(0, 1, size), np.linspace(0, 1, size))
    z = 0.05 * np.sin(12 * u) * np.cos(9 * v)
    points = np.stack([u, v, z], axis=-1).reshape(-1, 3).astype(np.float32).astype(np.float64)
    idx = np.arange(size * size).reshape(size, size)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return Mesh(points, faces)


def read_scanmesh(path):
    from scanmesh.io import ply

    mesh = ply.read(path)
    return mesh.vertices, mesh.faces


def read_plyfile(path):
    import plyfile

    data = plyfile.PlyData.read(path, known_list_len={"face": {"vertex_indices": 3}})
    v = data["vertex"]
    points = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
    faces = data["face"]["vertex_indices"]
    faces = np.vstack(faces) if faces.dtype == object else np.array(faces)  # object rows when the fast path does not apply
    return points, faces


def read_trimesh(path):
    import trimesh

    mesh = trimesh.load(path, process=False)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def read_open3d(path):
    import open3d

    mesh = open3d.io.read_triangle_mesh(str(path))
    return np.asarray(mesh.vertices), np.asarray(mesh.triangles)


PEERS = {"plyfile": ("plyfile", read_plyfile), "trimesh": ("trimesh", read_trimesh), "Open3D": ("open3d", read_open3d)}


def available_peers() -> dict:
    found = {}
    for name, (module, reader) in PEERS.items():
        try:
            __import__(module)
        except Exception as exc:  # noqa: BLE001 - a missing wheel or a missing shared library (Open3D needs libusb): skip that peer
            print(f"skipping {name}: cannot import {module} ({type(exc).__name__}: {exc})")
            continue
        found[name] = reader
    return found


def compile_times(paths: list[Path]) -> list[tuple[str, float, float]]:
    """Per file: (name, first call with an empty numba cache, first call with the cache filled), seconds.

    Each figure is the first read in a fresh interpreter minus a second read in it, so it is
    the one-off cost (numba import, compile or cache load), not the parse itself.
    """
    script = (
        "import sys, time\n"
        "from scanmesh.io import ply\n"
        "t = time.perf_counter(); ply.read(sys.argv[1]); first = time.perf_counter() - t\n"
        "t = time.perf_counter(); ply.read(sys.argv[1]); second = time.perf_counter() - t\n"
        "print(first - second)\n"
    )
    out = []
    for path in paths:
        runs = [float(out) for out in fresh_runs(script, str(path))]
        out.append((path.name, runs[0], runs[1]))
    return out


def time_files(files: dict[str, Path], readers: dict, repeats: int) -> dict:
    """(median, min) seconds per (file, tool), runs interleaved after one warm-up read each."""
    times = {(f, t): [] for f in files for t in readers}
    for label, path in files.items():
        ref = None
        for tool, reader in readers.items():
            points, faces = reader(path)  # warm-up: page cache, numba cache load, imports
            shape = (points.shape, np.shape(faces))
            if ref is None:
                ref = shape
            elif shape != ref:
                print(f"warning: {tool} read {label} as {shape}, scanmesh as {ref}")
    for _ in range(repeats):
        for label, path in files.items():
            for tool, reader in readers.items():
                start = time.perf_counter()
                reader(path)
                times[label, tool].append(time.perf_counter() - start)
    return {key: (statistics.median(v), min(v)) for key, v in times.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed runs per file and tool (median reported)")
    parser.add_argument("--size", type=int, default=1000, help="grid side of the generated mesh (vertices = size**2)")
    args = parser.parse_args(argv)
    if args.repeats < 5:
        parser.error("--repeats must be at least 5")

    from scanmesh.io import ply

    readers = {"scanmesh": read_scanmesh, **available_peers()}
    with tempfile.TemporaryDirectory() as folder:
        big = Path(folder) / "grid_surface.ply"
        mesh = grid_surface(args.size)
        ply.write(big, mesh)
        mib = big.stat().st_size / 2**20
        files = {f"grid {len(mesh.vertices):,} v / {len(mesh.faces):,} f (binary LE, {mib:.0f} MiB)": big}
        shared = {"bun_zipper (ASCII)": "bunny/reconstruction/bun_zipper.ply", "horse (binary BE)": "horse/horse.ply"}
        for what, rel in shared.items():
            if (DATA / rel).is_file():
                files[what] = DATA / rel
            else:
                print(f"skipping {what}: {DATA / rel} not found")
        times = time_files(files, readers, args.repeats)
        compile_paths = [big] + [p for p in files.values() if p != big]
        if (DATA / "igea/igea.ply").is_file():
            compile_paths.append(DATA / "igea/igea.ply")
        compiled = compile_times(compile_paths)

    peers = [t for t in readers if t != "scanmesh"]
    machine = f"{os.cpu_count()} CPUs; python {sys.version.split()[0]}, numpy {np.__version__}"
    print(f"\nPLY read, median of {args.repeats} interleaved runs, warm cache; {machine}\n")
    print("| file | scanmesh (ms) | " + " | ".join(f"{p} (ms) | ratio vs {p}" for p in peers) + " | ratio vs best peer |")
    print("|---|---:|" + "---:|---:|" * len(peers) + "---:|")
    for label in files:
        ours = times[label, "scanmesh"][0]
        cells = []
        for p in peers:
            theirs = times[label, p][0]
            cells += [f"{1e3 * theirs:.1f} ({1e3 * times[label, p][1]:.1f})", f"{ours / theirs:.2f}"]
        best = min((times[label, p][0] for p in peers), default=None)
        versus_best = "-" if best is None else f"{ours / best:.2f}"
        mine = f"{1e3 * ours:.1f} ({1e3 * times[label, 'scanmesh'][1]:.1f})"
        print(f"| {label} | {mine} | " + " | ".join(cells) + f" | {versus_best} |")
    print("\ntimes: median (min) of the runs; ratio = scanmesh median / peer median (below 1: scanmesh is faster)\n")
    print("| first call, file | one-off cost, empty numba cache (s) | one-off cost, numba cache filled (s) |")
    print("|---|---:|---:|")
    for name, cold, warm in compiled:
        print(f"| {name} | {cold:.2f} | {warm:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
