"""``scanmesh synth SHAPE -o DIR``: simulated range scans of an analytic shape, with their true poses;
``scanmesh synth terrain --points N -o FILE.laz``: a synthetic airborne LiDAR survey of N points in one LAS/LAZ file."""

from __future__ import annotations

HELP = (
    "simulate range scans of an analytic shape (sphere, torus, blob, terrain) and write them with their poses; "
    "with --points, an airborne LiDAR survey of that many points as one LAS/LAZ file"
)

SHAPE_NAMES = ("sphere", "torus", "blob", "terrain")
# the survey's defaults (scanmesh.synthetic.survey's; repeated so --help imports no numpy)
DENSITY, OVERLAP, CHUNK = 10.0, 0.25, 1 << 19


def add_arguments(parser) -> None:
    parser.add_argument("shape", choices=SHAPE_NAMES, help="the shape to scan (each about 2 units across)")
    parser.add_argument(
        "-o", "--out", required=True, metavar="DIR", help="folder for the scans (created if missing); with --points, the .las or .laz file"
    )
    parser.add_argument("--views", type=int, default=6, metavar="N", help="number of scans: a ring of N-1 and one from above (default 6)")
    parser.add_argument("--noise", type=float, default=0.0, metavar="S", help="standard deviation of the range noise, in shape units (default 0)")
    parser.add_argument("--outliers", type=float, default=0.0, metavar="F", help="fraction of returns replaced by random points along their rays (default 0)")
    parser.add_argument("--seed", type=int, default=0, metavar="K", help="random seed for noise and outliers, or of the survey (default 0)")
    parser.add_argument(
        "--camera", choices=("ortho", "pinhole"), default="ortho", help="parallel rays (Cyberware-like) or a pinhole camera (Kinect-like); default ortho"
    )
    parser.add_argument("--resolution", default="200x200", metavar="WxH", help="pixels per scan (default 200x200)")
    parser.add_argument("--truth", action="store_true", help="also write the true surface as SHAPE_truth.ply")
    survey = parser.add_argument_group("airborne survey (terrain with --points)")
    survey.add_argument(
        "--points", metavar="N", help="write a survey of exactly N points (1e8, 100000000 and 1_000_000 all work) as one LAS/LAZ file"
    )
    survey.add_argument(
        "--density", type=float, default=DENSITY, metavar="PTS_PER_M2",
        help=f"mean points per m^2, which sets the area (points / density); default {DENSITY:g}",
    )
    survey.add_argument(
        "--overlap", type=float, default=OVERLAP, metavar="F", help=f"side overlap of neighbouring flight strips, 0 to 0.6 (default {OVERLAP:g})"
    )
    survey.add_argument(
        "--chunk", type=int, default=CHUNK, metavar="POINTS", help=f"points generated and written per step (default {CHUNK:,}; the file does not depend on it)"
    )


def parse_points(text: str) -> int:
    """``"1e8"``, ``"100000000"`` or ``"1_000_000"`` -> an int >= 1; a :class:`ScanmeshError` for anything else."""
    from ..errors import ScanmeshError

    clean = text.strip().replace("_", "")
    try:
        value = int(clean) if clean.lstrip("+").isdigit() else float(clean)
    except ValueError:
        value = None
    if value is None or not (1 <= value < float("inf")) or value != int(value):
        raise ScanmeshError(f"--points must be a whole number of points, at least 1 (1e8, 100000000 and 1_000_000 all work), got {text!r}")
    return int(value)


def parse_resolution(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``; a :class:`ScanmeshError` for anything else."""
    from ..errors import ScanmeshError

    parts = text.lower().split("x")
    if len(parts) == 2 and all(p.strip().isdigit() for p in parts):
        width, height = int(parts[0]), int(parts[1])
        if 1 <= width <= 16384 and 1 <= height <= 16384:
            return width, height
    raise ScanmeshError(f"--resolution must look like 640x480 (1 to 16384 each), got {text!r}")


def write_scans(scans, folder, conf_name: str, *, quiet: bool = False) -> list[str]:
    """Write each scan as ``<name>.ply`` (scanner coordinates, with its grid) into ``folder``
    and their poses as the Stanford ``.conf`` file ``conf_name``; return the PLY names."""
    from pathlib import Path

    from ..io import write
    from ..io.conf import write_conf
    from ..progress import Progress

    folder = Path(folder)
    names = []
    with Progress("writing scans", total=len(scans), quiet=quiet) as progress:
        for s in scans:
            names.append(f"{s.name}.ply")
            write(folder / names[-1], s.cloud)
            progress.advance()
    write_conf(folder / conf_name, {name: s.pose for name, s in zip(names, scans)})
    return names


def run(args) -> int:
    if args.points is not None:
        return run_survey(args)
    import time
    from pathlib import Path

    from ..errors import ScanmeshError
    from ..progress import Progress
    from ..synthetic import iter_scans, make_shape
    from .common import summary

    resolution = parse_resolution(args.resolution)
    if args.views < 1:
        raise ScanmeshError(f"--views must be at least 1, got {args.views}")
    if not 0 <= args.noise < float("inf"):
        raise ScanmeshError(f"--noise must be a finite number, zero or positive, got {args.noise}")
    if args.seed < 0:
        raise ScanmeshError(f"--seed must be zero or positive, got {args.seed}")
    if not 0 <= args.outliers <= 1:
        raise ScanmeshError(f"--outliers must be a fraction between 0 and 1, got {args.outliers}")
    folder = Path(args.out)
    if folder.exists() and not folder.is_dir():
        raise ScanmeshError("exists and is not a folder", path=str(folder), hint="choose another --out")
    folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    shape = make_shape(args.shape)
    options = dict(camera=args.camera, resolution=resolution, noise=args.noise, outliers=args.outliers, seed=args.seed)
    scans = []
    with Progress("scanning", total=args.views) as progress:
        for s in iter_scans(shape, args.views, **options):
            scans.append(s)
            progress.advance()
    names = write_scans(scans, folder, f"{shape.name}.conf")
    written = (names[0] if len(names) == 1 else f"{names[0]} .. {names[-1]}") + f", {shape.name}.conf"
    if args.truth:
        from ..io import write

        write(folder / f"{shape.name}_truth.ply", shape.truth_mesh(128))
        written += f", {shape.name}_truth.ply"
    points = sum(len(s.cloud) for s in scans)
    summary(
        args,
        f"synth {shape.name}: {len(scans)} {args.camera} scan{'s' if len(scans) != 1 else ''} of {resolution[0]}x{resolution[1]}, "
        f"{points:,} points -> {folder} ({written}) in {time.perf_counter() - start:.2f} s",
    )
    return 0


def run_survey(args) -> int:
    """``synth terrain --points N -o FILE``: one LAS/LAZ file of a synthetic airborne survey."""
    from pathlib import Path

    from ..errors import ScanmeshError
    from ..synthetic.survey import write_survey
    from .common import check_output, summary

    if args.shape != "terrain":
        raise ScanmeshError(f"--points makes an airborne survey: it goes with 'synth terrain', not {args.shape!r}")
    points = parse_points(args.points)
    if Path(args.out).suffix.lower() not in (".las", ".laz"):
        raise ScanmeshError("with --points the output is one LAS or LAZ file: name it .las or .laz", path=args.out)
    if args.seed < 0:
        raise ScanmeshError(f"--seed must be zero or positive, got {args.seed}")
    if args.chunk < 1:
        raise ScanmeshError(f"--chunk must be at least 1 point, got {args.chunk}")
    check_output(args.out, [])
    r = write_survey(args.out, points, seed=args.seed, density=args.density, overlap=args.overlap, chunk=args.chunk, quiet=args.quiet)
    summary(
        args,
        f"synth terrain: {r.points:,} points over {r.area / 1e6:.3g} km^2 ({r.strips} strips, {r.buildings:,} buildings, "
        f"{r.lakes} lake{'s' if r.lakes != 1 else ''} and a river) -> {args.out} ({_size(r.size)}) in {r.seconds:.1f} s "
        f"({r.points / max(r.seconds, 1e-9) / 1e6:.2f} M points/s)",
    )
    return 0


def _size(n: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"
