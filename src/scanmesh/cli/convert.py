"""``scanmesh convert IN OUT``: read any supported format, write another.

A file holding several scans (E57) is converted whole: to another E57 scan by scan
(each in its scanner's frame with its pose, as it was), to a one-scan format as all its
scans joined in the file's common frame — or only scan ``--scan K``.
"""

from __future__ import annotations

from .common import add_read_options

HELP = "convert a scan or mesh between formats (by extension)"


def add_arguments(parser) -> None:
    parser.add_argument("input", help="file to read (.ply .obj .off .stl .xyz .pts .csv .pcd .las .laz .e57)")
    parser.add_argument("output", help="file to write (.ply .obj .off .stl .xyz .pcd .e57)")
    parser.add_argument("--ascii", action="store_true", help="write text instead of binary where the format has both")
    parser.add_argument("--points-only", action="store_true", help="write only the vertices of a mesh (for .xyz, .pcd and .e57)")
    parser.add_argument("--scan", type=int, metavar="K", help="of a file holding several scans (E57), only scan K (from 0)")
    add_read_options(parser)


def run(args) -> int:
    import time

    from ..errors import ScanmeshError
    from ..geometry import join_clouds
    from ..io import read, write
    from ..io.registry import extension, read_scans, write_scans
    from .common import check_output, read_input, summary

    check_output(args.output, [args.input])
    start = time.perf_counter()
    note = ""
    if args.scan is not None and extension(args.input) != ".e57" and args.scan != 0:
        raise ScanmeshError(f"--scan {args.scan}: {extension(args.input)} files hold one scan", path=args.input)
    if extension(args.input) == ".e57":
        to_e57 = extension(args.output) == ".e57"
        options = {"drop_invalid": args.drop_invalid, "apply_pose": not to_e57}
        scans = read_scans(args.input, **options) if args.scan is None else [read(args.input, scan=args.scan, **options)]
        if to_e57:
            write_scans(args.output, scans)
            obj = None
        else:
            obj = join_clouds(scans)
        if len(scans) > 1:
            note = f" ({len(scans)} scans{'' if to_e57 else ', joined in the common frame'})"
        points = sum(len(s.points) for s in scans)
    else:
        obj = read_input(args, args.input)
        points = len(obj.points)
    faces = getattr(obj, "faces", None)
    if obj is not None:
        if args.points_only and hasattr(obj, "to_cloud"):
            obj = obj.to_cloud()
            faces = None
        write(args.output, obj, **({"ascii": True} if args.ascii else {}))
    counts = f"{points:,} points" + ("" if faces is None else f", {len(faces):,} faces")
    summary(args, f"{args.input} -> {args.output}: {counts}{note} in {time.perf_counter() - start:.2f} s")
    return 0
