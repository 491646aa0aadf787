"""``scanmesh compare MESH REF``: distances to a reference mesh, F-score and face recovery,
with the mesh's own quality (holes, non-manifold edges and vertices, components, Euler
characteristic, angles, aspect ratios) and the reference's beside it.

Distances are point-to-triangle, both ways, over each mesh's vertices plus ``--samples``
area-weighted random points; printed in units and in % of the reference's bbox diagonal,
or as one JSON object with ``--json`` (the result is printed even with ``--quiet``).
"""

from __future__ import annotations

from .common import add_read_options

HELP = "compare a mesh with a reference mesh (Chamfer, Hausdorff, F-score, faces recovered)"


def add_arguments(parser) -> None:
    parser.add_argument("mesh", help="mesh to measure")
    parser.add_argument("reference", help="reference mesh")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    parser.add_argument("--samples", type=int, default=200_000, help="random surface points per mesh (default 200000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampling (default 0)")
    parser.add_argument(
        "--fscore-fraction", type=float, default=0.01, help="F-score threshold, fraction of the diagonal (default 0.01)"
    )
    add_read_options(parser)


def run(args) -> int:
    import json
    import sys

    from ..errors import ScanmeshError
    from ..geometry import Mesh
    from ..metrics import compare, quality
    from .common import read_input

    meshes = []
    for path in (args.mesh, args.reference):
        obj = read_input(args, path)
        if not isinstance(obj, Mesh) or not len(obj.faces):
            raise ScanmeshError("has no faces: compare needs meshes", path=path, hint="reconstruct a mesh from the points first")
        meshes.append(obj)
    try:
        result = compare(*meshes, samples=args.samples, seed=args.seed, fscore_fraction=args.fscore_fraction)
    except ValueError as exc:
        raise ScanmeshError(str(exc)) from None
    ours, theirs = quality(meshes[0]), quality(meshes[1])
    if args.json:
        record = {"mesh": args.mesh, "reference": args.reference, **result.as_dict()}
        print(json.dumps({**record, "quality": ours.as_dict(), "reference_quality": theirs.as_dict()}))
    else:
        print(f"{args.mesh} against {args.reference}:")
        print("\n".join(result.summary_lines()))
        for name, q in ((args.mesh, ours), (args.reference, theirs)):
            print(f"{name}:")
            print("\n".join(f"  {line}" for line in q.summary_lines()))
    sys.stdout.flush()
    return 0
