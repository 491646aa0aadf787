"""``scanmesh report [DATASET...] [FILE...] --out DIR``: the paper's figures and tables, regenerated from data.

Without arguments every dataset of the shared data folder is measured (``--data``, default
``$SCANMESH_SHARED_DATA`` or ``shared/data`` here or one folder up). Names pick some of
them; any mesh or point-cloud file may be given too. DIR gets ``report.md``,
``index.html`` (with an offline WebGL viewer), SVG figures, PNG renders and
``results.json``. A dataset that fails is reported with its error; the rest goes on.
"""

from __future__ import annotations

HELP = "regenerate the paper's evaluation (times, faces, vertices, distances, renders) as report.md and index.html"


def add_arguments(parser) -> None:
    parser.add_argument("items", nargs="*", metavar="DATASET|FILE",
                        help="shared dataset names (bunny-scans bunny-scan bunny-zipper dragon horse igea terrain kinect-1 kinect-2) "
                             "or mesh / point-cloud files; default: all shared datasets")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder to write the report into (created if needed)")
    parser.add_argument("--data", metavar="DIR", help="the shared data folder (holding MANIFEST.md)")
    parser.add_argument("--quick", action="store_true", help="at most 20,000 points per dataset, one timing run, small pictures")
    parser.add_argument("--no-open3d", action="store_true", help="leave out Open3D's ball pivoting and Poisson")


def command_line(args) -> list[str]:
    """The arguments after ``scanmesh`` that give this report again (for the report's header)."""
    argv = ["report", *args.items, "--out", args.out]
    argv += ["--data", args.data] if args.data is not None else []
    argv += [flag for flag, on in (("--quick", args.quick), ("--no-open3d", args.no_open3d), ("--quiet", args.quiet)) if on]
    return argv


def run(args) -> int:
    import time
    from pathlib import Path

    from ..errors import ScanmeshError
    from ..report import Settings, build_report, default_data_root, select
    from .common import summary

    if args.data is not None:
        root = Path(args.data)
        if not (root / "MANIFEST.md").is_file():
            raise ScanmeshError("not the shared data folder (no MANIFEST.md)", path=args.data, hint="point --data at shared/data")
    else:
        root = default_data_root()
    datasets = select(list(args.items), root)
    settings = Settings(quick=args.quick, open3d=not args.no_open3d, quiet=args.quiet)
    start = time.perf_counter()
    report = build_report(datasets, args.out, settings, argv=command_line(args))
    failed = report.failed
    text = f"report of {len(report.results)} datasets -> {Path(args.out) / 'report.md'} and index.html in {time.perf_counter() - start:.1f} s"
    if failed:
        text += f"; {len(failed)} failed: " + "; ".join(f"{r.name}: {r.error}" for r in failed)
    summary(args, text)
    return 1 if report.results and len(failed) == len(report.results) else 0  # nothing could be measured
