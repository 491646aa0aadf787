"""``scanmesh smooth IN -o OUT``: Taubin, uniform or cotangent Laplacian smoothing of a mesh.

Prints the counts, the parameters and, for a closed mesh, the volume change.
"""

from __future__ import annotations

from .common import add_read_options

HELP = "smooth a mesh (Taubin lambda/mu by default; uniform or cotangent Laplacian)"


def add_arguments(parser) -> None:
    parser.add_argument("input", help="mesh to read (.ply .obj .off .stl)")
    parser.add_argument("-o", "--output", required=True, help="mesh file to write")
    parser.add_argument("--method", choices=("taubin", "laplacian", "cotangent"), default="taubin", help="default taubin")
    parser.add_argument("--iterations", type=int, default=10, help="default 10 (taubin: one lam and one mu step each)")
    parser.add_argument("--lam", type=float, default=0.5, help="step factor, 0 < lam <= 1 (default 0.5)")
    parser.add_argument("--mu", type=float, default=-0.5, help="taubin's second factor, mu <= -lam (default -0.5)")
    parser.add_argument("--move-boundary", action="store_true", help="let boundary vertices move too (default: fixed)")
    add_read_options(parser)


def run(args) -> int:
    import time

    from ..errors import ScanmeshError
    from ..geometry import Mesh
    from ..io import write
    from ..smoothing import smooth
    from .common import check_output, read_input, summary

    check_output(args.output, [args.input])
    mesh = read_input(args, args.input)
    if not isinstance(mesh, Mesh) or not len(mesh.faces):
        raise ScanmeshError(
            "has no faces: smoothing needs a mesh", path=args.input, hint="reconstruct a mesh from the points first"
        )
    start = time.perf_counter()
    try:
        result = smooth(
            mesh, method=args.method, iterations=args.iterations, lam=args.lam, mu=args.mu, fixed_boundary=not args.move_boundary
        )
    except ValueError as exc:
        raise ScanmeshError(str(exc)) from None
    seconds = time.perf_counter() - start
    write(args.output, result)
    info = result.metadata["smoothing"]
    factors = f"lam {info['lam']:g}" + (f", mu {info['mu']:g}" if "mu" in info else "")
    fixed = f"{info['fixed_vertices']:,} boundary vertices fixed" if not args.move_boundary else "boundary free"
    if "volume_change" in info:
        volume = f"volume {info['volume_before']:.6g} -> {info['volume_after']:.6g} ({100.0 * info['volume_change']:+.4f}%)"
    else:
        volume = "open mesh: no volume"
    summary(
        args,
        f"{args.input} -> {args.output}: {len(result.vertices):,} vertices, {len(result.faces):,} faces; "
        f"{args.method} x{args.iterations} ({factors}), {fixed}; {volume}; {seconds:.3f} s",
    )
    return 0
