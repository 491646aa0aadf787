"""``scanmesh triangulate IN -o OUT``: 2-D Delaunay triangulation of a scan's points, written as a mesh.

Faces are counter-clockwise seen from the side the plane is seen from
(:mod:`scanmesh.projection`): from +z for ``xy``, from the camera for ``pinhole``."""

from __future__ import annotations

from .common import add_read_options

HELP = "Delaunay-triangulate the points of a file (projected on a plane) and write the mesh"


def add_arguments(parser) -> None:
    parser.add_argument("input", help="file to read (any supported point or mesh format)")
    parser.add_argument("-o", "--output", required=True, help="mesh file to write (.ply .obj .off .stl)")
    parser.add_argument("--method", choices=["dnc", "incremental", "layers"], default="dnc", help="Delaunay algorithm (default dnc)")
    parser.add_argument(
        "--plane",
        choices=["xy", "pca", "pinhole"],
        default="xy",
        help=(
            "project on the xy plane (default), the best-fit plane of the points (PCA), "
            "or through a depth camera at the origin looking along +z (pinhole: x/z, y/z)"
        ),
    )
    add_read_options(parser)


def run(args) -> int:
    import time

    import numpy as np

    from ..delaunay2d import delaunay
    from ..errors import DegenerateInputError, InvalidDataError
    from ..geometry import Mesh
    from ..io import write
    from ..projection import plane_coordinates
    from .common import check_output, read_input, summary

    check_output(args.output, [args.input])
    obj = read_input(args, args.input)
    points = np.asarray(obj.points if hasattr(obj, "points") else obj.vertices, dtype=np.float64)
    if len(points) == 0:
        raise InvalidDataError("the file holds no points to triangulate", path=args.input)
    try:
        uv = plane_coordinates(points, args.plane)
    except InvalidDataError as exc:
        raise InvalidDataError(exc.message, path=args.input, hint="project with --plane xy or --plane pca") from None
    start = time.perf_counter()
    try:
        tri = delaunay(uv, method=args.method)
    except DegenerateInputError as exc:
        hint = "try --plane pca" if args.plane == "xy" and points.shape[1] == 3 else exc.hint
        raise DegenerateInputError(f"in the {args.plane} plane, {exc.message}", path=args.input, hint=hint) from None
    elapsed = time.perf_counter() - start
    vertices = points if points.shape[1] == 3 else np.column_stack([points, np.zeros(len(points))])
    write(args.output, Mesh(vertices=vertices, faces=tri.triangles))
    merged = int((tri.duplicates != np.arange(len(points))).sum())
    summary(
        args,
        f"{args.input} -> {args.output}: {len(points):,} points, {len(tri.triangles):,} triangles "
        f"({args.method}, {args.plane} plane), {merged:,} duplicates merged, {elapsed:.2f} s",
    )
    return 0
