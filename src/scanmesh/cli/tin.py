"""``scanmesh tin IN... -o OUT/``: exact Delaunay TIN of a survey too large for one process, on Dask."""

from __future__ import annotations

HELP = "exact Delaunay TIN of airborne LiDAR surveys of any size, tile by tile on a Dask cluster (LAS/LAZ/PLY/XYZ/PCD)"


def add_arguments(parser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="IN", help="input files, one data set (a survey delivered as tiles)")
    parser.add_argument("-o", "--out", required=True, metavar="OUT", help="folder for the tile PLYs and index.json (created if missing)")
    parser.add_argument("--scheduler", metavar="ADDR", help="a running Dask scheduler (tcp://host:8786); default: a local cluster")
    parser.add_argument("--workers", type=int, metavar="N", help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--memory-limit", default="1GB", metavar="SIZE", help="memory limit of each local worker (default 1GB)")
    parser.add_argument("--tile", type=_points, metavar="POINTS", help="target points per tile (default: a 16th of the input, 65,536 to 524,288)")
    parser.add_argument("--dem", type=float, metavar="CELL", help="also write OUT/dem.tif: the TIN rasterised with square cells of CELL (input units)")
    parser.add_argument("--merge", metavar="PLY", help="also stream every point and triangle into one PLY")


def _points(text: str) -> int:
    import argparse

    try:
        value = float(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of points such as 1000000 or 1e6, got {text!r}") from None
    if not value.is_integer() or value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of points >= 1, got {text!r}")
    return int(value)


def run(args) -> int:
    import os

    from ..errors import ScanmeshError
    from ..tiled_tin import tin
    from .common import summary

    if args.merge is not None and os.path.abspath(args.merge) in {os.path.abspath(p) for p in args.inputs}:
        raise ScanmeshError("--merge would overwrite an input", path=args.merge, hint="choose another file name")
    if args.dem is not None and not args.dem > 0:
        raise ScanmeshError(f"--dem CELL must be a positive size, got {args.dem}")
    result = tin(
        args.inputs, args.out, tile=args.tile, scheduler=args.scheduler, workers=args.workers,
        memory_limit=args.memory_limit, merge=args.merge, dem=args.dem, quiet=args.quiet,
    )  # fmt: skip
    peaks = ", ".join(f"{p / 2**20:.0f}" for p in result["peak_workers"])
    summary(
        args,
        f"{args.out}: {result['points']:,} points ({result['distinct']:,} distinct), {result['triangles']:,} triangles "
        f"in {result['tiles']} tiles, {result['seconds']:.1f} s; peak memory MB: client {result['peak_client'] / 2**20:.0f}, workers {peaks}",
    )
    return 0
