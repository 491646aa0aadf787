"""Offscreen rendering to PNG: scanmesh's z-buffer renderer against matplotlib's 3-D axes.

Run as ``./dev python -m benchmarks.bench_render``. Scenes: a torus of about 100k
triangles, the Stanford bunny (69k triangles, when ../shared/data is there) and a point
cloud of 100k points sampled from the torus. Each tool draws an 800 x 600 picture and
writes it as PNG; runs are interleaved, medians of ``--reps`` runs are reported. The
numba compile time of the first call is measured separately in a fresh interpreter
with an empty numba cache.

matplotlib (``plot_trisurf`` / ``scatter`` on 3-D axes, Agg backend) sorts whole
polygons by depth (painter's algorithm), so overlapping surfaces can come out in the
wrong order; it is the only pip-installable peer here that renders offscreen on a
CPU-only machine without OpenGL: Open3D's OffscreenRenderer needs EGL or Vulkan,
pyrender OSMesa or EGL, trimesh a display.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import fresh_runs

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"

_COLD = """
import time
import numpy as np
from scanmesh.geometry import Mesh, PointCloud
from scanmesh.rendering import render
mesh = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), [[0, 1, 2]])
for obj in (mesh, PointCloud(np.random.default_rng(0).normal(size=(100, 3)))):
    t = time.perf_counter(); render(obj, width=64, height=48); first = time.perf_counter() - t
    t = time.perf_counter(); render(obj, width=64, height=48); second = time.perf_counter() - t
    print(first - second)
"""


def compile_times() -> tuple[float, float]:
    """Seconds numba spends compiling the triangle and the point kernels (fresh process, empty cache)."""
    (out,) = fresh_runs(_COLD, runs=1)
    tri, pts = (float(v) for v in out.split())
    return tri, pts


def _ours(obj, path: Path, *, up: str) -> None:
    from scanmesh.rendering import render

    render(obj, path, width=800, height=600, up=up)


def _matplotlib(obj, path: Path, *, up: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from scanmesh.geometry import Mesh

    pts = obj.points
    x, y, z = (pts[:, i] for i in ((0, 2, 1) if up == "y" else (0, 1, 2)))
    fig = plt.figure(figsize=(8, 6), dpi=100)
    ax = fig.add_subplot(projection="3d")
    if isinstance(obj, Mesh):
        ax.plot_trisurf(x, y, z, triangles=obj.faces, color=(0.69, 0.77, 0.87), shade=True, linewidth=0, antialiased=True)
    else:
        ax.scatter(x, y, z, s=0.5, c=z, depthshade=True)
    ax.set_axis_off()
    ax.set_box_aspect((np.ptp(x), np.ptp(y), np.ptp(z)))
    fig.savefig(path)
    plt.close(fig)


def scenes() -> list[tuple[str, object, str]]:
    """(name, object, up axis) for each scene that is available."""
    from scanmesh.geometry import PointCloud
    from scanmesh.synthetic import Torus

    torus = Torus()
    mesh = torus.truth_mesh(380)
    out = [(f"torus mesh, {len(mesh.faces):,} triangles", mesh, "z")]
    bunny = SHARED / "bunny" / "reconstruction" / "bun_zipper.ply"
    if bunny.is_file():
        import scanmesh

        m = scanmesh.read(bunny)
        out.append((f"bunny mesh, {len(m.faces):,} triangles", m, "y"))
    cloud = PointCloud(torus.sample_surface(100_000, seed=0)[0])
    out.append((f"torus points, {len(cloud):,}", cloud, "z"))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bench_render", description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5, help="timed runs per tool and scene (default 5)")
    args = parser.parse_args(argv)
    try:
        import matplotlib  # noqa: F401

        peers = True
    except ImportError:
        print("matplotlib is not installed (the bench extra): timing scanmesh alone")
        peers = False

    tri_compile, pts_compile = compile_times()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, obj, up in scenes():
            _ours(obj, folder / "warm.png", up=up)  # loads the compiled kernels
            times: dict[str, list[float]] = {"scanmesh": [], "matplotlib": []}
            for _ in range(args.reps):
                for tool, fn in (("scanmesh", _ours), ("matplotlib", _matplotlib)):
                    if tool == "matplotlib" and not peers:
                        continue
                    start = time.perf_counter()
                    fn(obj, folder / f"{tool}.png", up=up)
                    times[tool].append(time.perf_counter() - start)
            ours = statistics.median(times["scanmesh"])
            theirs = statistics.median(times["matplotlib"]) if peers else float("nan")
            rows.append((name, ours, theirs, theirs / ours))

    print(f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}, "
          f"Python {platform.python_version()}; {datetime.date.today().isoformat()}")
    print(f"800 x 600 PNG (scanmesh renders at 2x and averages down); median of {args.reps} interleaved runs.\n")
    print("| scene | scanmesh (s) | matplotlib 3-D (s) | matplotlib / scanmesh |")
    print("|---|---:|---:|---:|")
    for name, ours, theirs, ratio in rows:
        print(f"| {name} | {ours:.3f} | {theirs:.3f} | {ratio:.1f}x |")
    print(f"\nnumba compile time on first call (empty cache): triangles {tri_compile:.2f} s, points {pts_compile:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
