"""``scanmesh reconstruct IN... -o OUT``: scans in, one triangle mesh out.

One scan is reconstructed as it is (``--method auto`` picks ``range`` for an organized
scan or one with a viewpoint, ``surface`` for points all around an object). Several
inputs are brought into one frame — by the poses of ``--conf`` (a Stanford ``.conf``
naming the scans by file name), or, without it, by aligning them (``scanmesh align``'s
multi-view registration) — merged with the overlaps thinned, and reconstructed as one
closed object. The scans of an E57 file are posed by the file (its scans' poses), unless
``--conf`` names them (``site.e57[0]``, ``site.e57[1]`` ..., as ``scanmesh align`` writes). ``--smooth taubin:10`` smooths the result before it is written.
"""

from __future__ import annotations

from .common import add_read_options

HELP = "reconstruct a triangle mesh from one scan or several (posed by --conf or aligned)"

SMOOTH_METHODS = ("taubin", "laplacian", "cotangent")


def add_arguments(parser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="IN", help="scans or point clouds to read (several are merged; an E57 file gives all its scans)")
    parser.add_argument("-o", "--output", required=True, help="mesh file to write (.ply .obj .off .stl)")
    parser.add_argument("--conf", metavar="FILE", help="Stanford .conf with the pose of each input (by file name)")
    parser.add_argument("--method", choices=("auto", "range", "spherical", "surface"), default="auto",
                        help="default auto: spherical for one scan taken from inside a scene (360 degrees around its sensor), "
                             "range for one organized scan, else surface")
    parser.add_argument("--sensor", metavar="X,Y,Z", help="the sensor's position, for --method spherical (default: the scan's viewpoint)")
    parser.add_argument("--smooth", metavar="METHOD:N", help="smooth the result, e.g. taubin:10 (methods: taubin, laplacian, cotangent)")
    add_read_options(parser)


def parse_smooth(text: str) -> tuple[str, int]:
    """``"taubin:10"`` -> ``("taubin", 10)``; a bare method name means 10 iterations."""
    import re

    from ..errors import ScanmeshError
    from ..smoothing import MAX_ITERATIONS

    match = re.fullmatch(r"([a-z]+)(?::([0-9]{1,7}))?", text, flags=re.ASCII)
    if not match or match[1] not in SMOOTH_METHODS or not 1 <= int(match[2] or 10) <= MAX_ITERATIONS:
        raise ScanmeshError(
            f"--smooth {text!r} is not METHOD:N",
            hint=f"use e.g. taubin:10 (methods: {', '.join(SMOOTH_METHODS)}; N from 1 to {MAX_ITERATIONS:,})",
        )
    return match[1], int(match[2] or 10)


def _posed(cloud, pose):
    """``cloud`` moved by ``pose (4, 4)``: its points, normals and viewpoint (the identity: as it is)."""
    import numpy as np

    from ..transforms import apply_transform

    pose = np.asarray(pose, dtype=np.float64)
    if np.array_equal(pose, np.eye(4)):
        return cloud
    normals = None if cloud.normals is None else cloud.normals @ pose[:3, :3].T
    viewpoint = None if cloud.viewpoint is None else pose @ cloud.viewpoint
    return cloud.with_(points=apply_transform(cloud.points, pose), normals=normals, viewpoint=viewpoint)


def parse_sensor(text: str):
    """``"1,2,1.5"`` -> ``(1.0, 2.0, 1.5)``; one error line for anything else."""
    import math

    from ..errors import ScanmeshError

    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ScanmeshError(f"--sensor {text!r} is not X,Y,Z", hint="give three finite numbers, e.g. --sensor 1.0,2.5,1.6")
    return values


def run(args) -> int:
    import time

    import numpy as np

    from ..errors import DegenerateInputError, ScanmeshError
    from ..geometry import Mesh
    from ..io import write
    from ..io.registry import check_mesh_output
    from ..reconstruction import reconstruct
    from ..reconstruction.spherical import surrounds_sensor
    from .common import check_output, conf_poses, read_scan_inputs, summary

    check_output(args.output, args.inputs)
    check_mesh_output(args.output)  # a wrong format fails now, not after the work
    smoothing = parse_smooth(args.smooth) if args.smooth else None
    sensor = parse_sensor(args.sensor) if args.sensor is not None else None
    if sensor is not None and (args.method not in ("auto", "spherical") or len(args.inputs) > 1):
        raise ScanmeshError("--sensor is for one scan and --method spherical", hint="drop --sensor, or reconstruct one scan")
    # E57 scans come in the file's common frame, unless --conf poses them from their scanners' frames
    scans = read_scan_inputs(args, args.inputs, apply_pose=args.conf is None)
    labels = [label for label, _ in scans]
    poses = conf_poses(args.conf, labels) if args.conf else None
    clouds = [c.to_cloud() if isinstance(c, Mesh) else c for _, c in scans]
    start = time.perf_counter()
    notes = []
    if poses is None and len(clouds) > 1 and all(c.metadata.get("pose_applied") for c in clouds):
        poses = np.repeat(np.eye(4)[None], len(clouds), axis=0)
        notes.append(f"{len(clouds)} scans posed by their files")
    if len(clouds) == 1 and poses is None:
        cloud = clouds[0]
        posed = clouds
    else:
        if poses is None:
            from ..alignment import align_scans

            if not args.quiet:
                print(f"aligning {len(clouds)} scans (no --conf given) ...", flush=True)
            aligned = align_scans(clouds, quiet=args.quiet)
            poses = list(aligned.poses)
            notes.append(f"aligned {len(clouds)} scans (reference {labels[0]})")
        posed = [_posed(c, pose) for c, pose in zip(clouds, poses)]
        if args.method == "spherical" or (args.method == "auto" and all(surrounds_sensor(c) for c in posed)):
            cloud = None  # scans from inside a scene: each meshed on its sphere, then merged
        else:
            from ..reconstruction.merge import merge_scans

            cloud = merge_scans(clouds, poses)
            notes.append(f"merged {sum(len(c.points) for c in clouds):,} points into {len(cloud.points):,}")
    if cloud is None:
        from ..reconstruction.mesh_merge import merge_scan_meshes

        meshes = [reconstruct(c, method="spherical", quiet=args.quiet) for c in posed]
        mesh = merge_scan_meshes(meshes, [m.metadata["sensor"] for m in meshes])
        cloud = mesh.to_cloud()
        notes.append(f"{len(meshes)} scans meshed on their sensors' spheres and merged "
                     f"({sum(mesh.metadata['overlap_dropped']):,} overlapping faces given way to a nearer scan's)")
    else:
        method = args.method
        if method == "auto" and len(clouds) > 1:
            method = "surface"
        options = {}
        if sensor is not None:
            method, options["sensor"] = "spherical", sensor
        mesh = reconstruct(cloud, method=method, quiet=args.quiet, **options)
    if not len(mesh.faces):
        raise DegenerateInputError(
            f"no faces could be made from {len(cloud.points):,} points (they lie on a line or a point?)",
            path=args.inputs[0] if len(args.inputs) == 1 else None,
        )
    if smoothing:
        from ..smoothing import smooth

        mesh = smooth(mesh, method=smoothing[0], iterations=smoothing[1])
        notes.append(f"smoothed ({smoothing[0]}, {smoothing[1]} iterations)")
    left_out = mesh.metadata.get("points_left_out")
    if left_out:
        notes.append("points left out: " + ", ".join(f"{count:,} {reason}" for reason, count in left_out.items()))
    seconds = time.perf_counter() - start
    write(args.output, mesh)
    from ..metrics import quality

    q = quality(mesh)
    opened = "closed" if q.closed else f"{q.boundary_loops} open boundary loops ({q.boundary_edges:,} edges)"
    lines = [
        (
            f"{', '.join(args.inputs) if len(args.inputs) <= 3 else f'{len(args.inputs)} inputs'} -> {args.output}: "
            f"{len(mesh.vertices):,} vertices, {len(mesh.faces):,} faces ({mesh.metadata['method']}), "
            f"{opened}, {q.nonmanifold_edges} non-manifold edges, {seconds:.2f} s"
        )
    ]
    lines += [f"  {note}" for note in notes]
    summary(args, "\n".join(lines))
    return 0
