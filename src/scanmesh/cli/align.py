"""``scanmesh align SCAN... -o poses.conf``: bring overlapping scans into one frame.

Runs :func:`scanmesh.align_scans` (global registration of every pair when no ``--init``
is given, pairwise ICP, pose graph) and writes a Stanford ``.conf`` naming each scan by
its file name. The poses are in the reference scan's frame, or in the frame of
``--init``'s pose of the reference scan when initial poses are given. Prints one line
per scan: the share of its points within the correspondence distance of another scan
(fitness) and their RMS distance; with ``--truth``, the rotation (degrees) and
translation error of its pose against the known one, both relative to the reference scan.
Lengths are printed in millimetres when ``--units m`` (the default: Stanford scans are
in metres) or ``mm``, else in the scans' own units.

The scans of an E57 file are named ``site.e57[0]``, ``site.e57[1]`` ... (a file holding
one scan by its file name) and start from the file's poses unless ``--init`` is given;
``-o aligned.e57`` writes the scans back, unchanged in their scanners' frames, with the
new poses (for the registration software they came from).
"""

from __future__ import annotations

HELP = "align overlapping scans into one frame (writes a Stanford .conf, or the scans as E57 with their poses)"

_UNITS = {"m": (1000.0, "mm"), "mm": (1.0, "mm"), "other": (1.0, "units")}


def add_arguments(parser) -> None:
    from .common import add_read_options

    parser.add_argument("scans", nargs="+", metavar="SCAN", help="two or more overlapping scans (point clouds or meshes; an E57 file gives all its scans)")
    parser.add_argument("-o", "--output", required=True, help="the .conf file to write, or an .e57 file of the scans with their new poses")
    parser.add_argument("--reference", metavar="SCAN", help="the scan whose frame is the common frame (default: the first)")
    parser.add_argument("--init", metavar="CONF", help="initial poses (.conf naming the scans by file name)")
    parser.add_argument("--truth", metavar="CONF", help="known poses (.conf) to report the error against")
    parser.add_argument("--units", choices=tuple(_UNITS), default="m", help="the scans' length unit, for printing (default m)")
    parser.add_argument("--voxel-size", type=float, help="down-sampling voxel edge (default: twice the point spacing)")
    parser.add_argument("--threshold", type=float, help="final ICP correspondence distance (default: one voxel)")
    parser.add_argument("--seed", type=int, default=0, help="RANSAC seed of global registration (default 0)")
    parser.add_argument("-v", "--verbose", action="store_true", help="also list the pairs used and the pairs rejected, with the reason")
    add_read_options(parser)


def run(args) -> int:
    import os
    import time

    import numpy as np

    from ..alignment.multiview import align_scans
    from ..errors import InvalidDataError, ScanmeshError
    from ..transforms import invert_rigid, rotation_angle_deg
    from .common import check_output, conf_poses, file_poses, read_scan_inputs, summary

    to_e57 = args.output.lower().endswith(".e57")
    if not (to_e57 or args.output.lower().endswith(".conf")):
        raise ScanmeshError("the poses are written as a Stanford .conf (or the scans as .e57)", path=args.output,
                            hint="name the output *.conf or *.e57")
    check_output(args.output, args.scans + [p for p in (args.init, args.truth) if p])
    seen: dict[str, str] = {}
    for path in args.scans:
        name = os.path.basename(path)
        if name in seen:
            raise ScanmeshError(f"two scans share the file name {name!r} ({seen[name]}, {path}); a .conf names scans by file name")
        seen[name] = path
    labelled = [(label, path, scan) for path in args.scans for label, scan in read_scan_inputs(args, [path], apply_pose=False)]
    if len(labelled) < 2:
        raise ScanmeshError("align needs at least two scans", hint="list every scan to align (an E57 file gives all its scans)")
    names, paths, scans = (list(column) for column in zip(*labelled))
    reference = _reference_index(args.reference, paths, names)
    init = conf_poses(args.init, names) if args.init else file_poses(scans)
    truth = conf_poses(args.truth, names) if args.truth else None

    start = time.perf_counter()
    try:
        result = align_scans(
            scans,
            reference=reference,
            init=init,
            voxel_size=args.voxel_size,
            threshold=args.threshold,
            seed=args.seed,
            quiet=args.quiet,
        )
    except ValueError as exc:  # the library's own checks of sizes and tolerances
        raise InvalidDataError(str(exc), hint="check --voxel-size and --threshold") from None
    seconds = time.perf_counter() - start
    frame = None if init is None else init[reference]
    if to_e57:
        from ..io.registry import write_scans

        posed = (np.eye(4) if frame is None else frame) @ result.poses
        write_scans(args.output, [scan.with_(metadata={**scan.metadata, "pose": pose, "pose_applied": False})
                                  for scan, pose in zip(scans, posed)],
                    names=[str(scan.metadata.get("name", label)) for scan, label in zip(scans, names)])
    else:
        result.write_conf(args.output, names, frame=frame)

    scale, unit = _UNITS[args.units]
    width = max(len(n) for n in names)
    for k, name in enumerate(names):
        text = f"{name:<{width}}  fitness {result.fitness[k]:.3f}  rmse {scale * result.inlier_rmse[k]:.4g} {unit}"
        if k == reference:
            text += "  (reference)"
        if truth is not None:
            known = invert_rigid(truth[reference]) @ truth[k]
            error = invert_rigid(known) @ result.poses[k]
            text += f"  error {rotation_angle_deg(error):.4f} deg {scale * float(np.linalg.norm(error[:3, 3])):.4g} {unit}"
        summary(args, text)
    if args.verbose:
        for p in result.pairs:
            summary(
                args,
                f"pair {names[p.source]} -> {names[p.target]}: overlap {p.fitness:.2f}, rmse {scale * p.inlier_rmse:.4g} {unit}, weight {p.weight:.2f}",
            )
        for r in result.rejected:
            summary(args, f"rejected {names[r.source]} -> {names[r.target]}: {r.reason}")
    how = "from no initial poses" if init is None else "from initial poses" if args.init else "from the files' poses"
    summary(
        args,
        f"aligned {len(names)} scans {how} on {len(result.pairs)} pairs ({len(result.rejected)} rejected) "
        f"in {seconds:.2f} s -> {args.output}",
    )
    return 0


def _reference_index(reference, paths: list[str], names: list[str]) -> int:
    import os

    from ..errors import ScanmeshError

    if reference is None:
        return 0
    for k, (path, name) in enumerate(zip(paths, names)):
        if reference in (path, name) or os.path.abspath(reference) == os.path.abspath(path):
            return k
    raise ScanmeshError(f"--reference {reference!r} is not one of the scans", hint="give one of the SCAN arguments or its file name")


