"""Time ``scanmesh.read`` of a 1e6-point LAZ with two versions of the LAS reader, interleaved.

``python -m fuzz.laz_timing [OLD_LAS_PY]``: OLD_LAS_PY is another ``scanmesh/io/las.py``
(e.g. ``git show HEAD~1:src/scanmesh/io/las.py > /tmp/las_before.py``), loaded as a
sibling module so both run in the same process on the same file; prints the median of
``--runs`` interleaved reads of each. Without it, times the current reader alone.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_sample(path: Path, n: int) -> None:
    """``n`` LiDAR-like points (point format 3: GPS time and colour), as LAZ."""
    import laspy

    rng = np.random.default_rng(5)
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = [0.001, 0.001, 0.001]
    header.offsets = [512000.0, 5403000.0, 0.0]
    las = laspy.LasData(header)
    las.x = 512700 + np.cumsum(rng.uniform(0, 0.01, n))
    las.y = rng.uniform(5403550, 5403850, n)
    las.z = rng.uniform(295, 404, n)
    las.intensity = rng.integers(0, 4000, n)
    las.gps_time = np.cumsum(rng.uniform(0, 1e-4, n))
    las.red, las.green, las.blue = (rng.integers(0, 65536, n) for _ in range(3))
    las.write(path)


def load(path: str, name: str):
    spec = importlib.util.spec_from_file_location(f"scanmesh.io.{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m fuzz.laz_timing")
    p.add_argument("old", nargs="?", help="another las.py to compare with")
    p.add_argument("--points", type=int, default=1_000_000)
    p.add_argument("--runs", type=int, default=9)
    args = p.parse_args(argv)
    from scanmesh.io import las as current

    readers = {"current": current.read}
    if args.old:
        readers = {"before": load(args.old, "_las_before").read, **readers}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "sample.laz"
        write_sample(path, args.points)
        print(f"{args.points:,} points, {path.stat().st_size:,} bytes")
        times = {name: [] for name in readers}
        reference = None
        for _ in range(args.runs):
            for name, read in readers.items():
                start = time.perf_counter()
                cloud = read(path)
                times[name].append(time.perf_counter() - start)
                if reference is None:
                    reference = cloud.points
                assert np.array_equal(cloud.points, reference)
        for name, values in times.items():
            print(f"{name:8s} median {statistics.median(values) * 1e3:7.1f} ms  (min {min(values) * 1e3:.1f}, "
                  f"max {max(values) * 1e3:.1f}, {len(values)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
