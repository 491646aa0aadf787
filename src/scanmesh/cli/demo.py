"""``scanmesh demo``: the whole pipeline on synthetic scans whose truth is known.

Scan a synthetic blob from five views (range noise, scanner frames), align the scans
from no poses at all, merge them, reconstruct one closed mesh, smooth it, measure it
against the true surface, reconstruct one scan alone as a range scan, and render it all.
Everything lands in ``--out``; the figures are printed.
"""

from __future__ import annotations

HELP = "the whole pipeline on synthetic scans: scan, align, reconstruct, smooth, compare, render"


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="scanmesh-demo", metavar="DIR", help="folder for everything the demo writes (default ./scanmesh-demo)")


def run(args) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from ..alignment import align_scans
    from ..errors import ScanmeshError
    from ..io import write
    from ..metrics import compare, quality
    from ..progress import Progress
    from ..reconstruction import reconstruct
    from ..reconstruction.merge import merge_scans
    from ..rendering import frame, render
    from ..smoothing import smooth
    from ..synthetic import Blob, iter_scans
    from ..transforms import invert_rigid, rotation_angle_deg
    from .common import summary
    from .synth import write_scans

    folder = Path(args.out)
    if folder.exists() and not folder.is_dir():
        raise ScanmeshError("exists and is not a folder", path=str(folder), hint="choose another --out")
    folder.mkdir(parents=True, exist_ok=True)
    times = {}
    clock = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal clock
        times[stage], clock = time.perf_counter() - clock, time.perf_counter()

    shape, n_views, noise, size = Blob(), 5, 0.002, (640, 480)
    with Progress("scanning", total=n_views, quiet=args.quiet) as progress:
        scans = []
        for s in iter_scans(shape, n_views, resolution=(160, 160), noise=noise, seed=0):
            scans.append(s)
            progress.advance()
    names = write_scans(scans, folder, f"{shape.name}.conf", quiet=args.quiet)
    truth = shape.truth_mesh(128)
    write(folder / f"{shape.name}_truth.ply", truth)
    lap("scanning")

    clouds = [s.cloud for s in scans]
    aligned = align_scans(clouds, reference=0, quiet=args.quiet)
    # The alignment's frame is scan 0's; the truth's is the world: compare relative poses.
    to_world = scans[0].pose
    errors = []
    for s, pose in zip(scans, aligned.poses):
        true_rel = invert_rigid(to_world) @ s.pose
        delta = invert_rigid(true_rel) @ pose
        errors.append((rotation_angle_deg(delta[:3, :3]), float(np.linalg.norm(delta[:3, 3]))))
    aligned.write_conf(folder / f"{shape.name}_aligned.conf", names)
    lap("alignment")

    merged = merge_scans(clouds, [to_world @ pose for pose in aligned.poses])
    mesh = reconstruct(merged, method="surface", quiet=args.quiet)
    lap("reconstruction")
    smoothed = smooth(mesh, method="taubin", iterations=10)
    lap("smoothing")
    single = reconstruct(clouds[0], method="range", quiet=args.quiet)
    lap("range scan")
    write(folder / "reconstruction.ply", mesh)
    write(folder / "smoothed.ply", smoothed)
    write(folder / f"{names[0][:-4]}_range.ply", single)
    raw, soft, q = compare(mesh, truth), compare(smoothed, truth), quality(mesh)
    lap("measuring")

    pictures = []
    camera = frame(truth.vertices, *size, up="z")
    with Progress("rendering", total=4, quiet=args.quiet) as progress:
        for name, obj in (("truth.png", truth), ("merged.png", merged), ("reconstruction.png", mesh), ("smoothed.png", smoothed)):
            pictures.append(name)
            render(obj, folder / name, view=camera)
            progress.advance()
    pictures.append(f"{names[0][:-4]}_range.png")
    render(single, folder / pictures[-1], width=size[0], height=size[1], view=(25, 15))
    lap("rendering")

    change = smoothed.metadata["smoothing"].get("volume_change")
    volume_change = "n/a (not closed)" if change is None else f"{100 * change:+.3f}%"
    worst_angle, worst_shift = max(e[0] for e in errors), max(e[1] for e in errors)
    opened = "closed" if q.closed else f"open where no scanner looked ({q.boundary_loops} boundary loop{'s' if q.boundary_loops != 1 else ''})"
    total = sum(times.values())
    summary(
        args,
        "\n".join(
            [
                f"demo: {n_views} scans of a synthetic {shape.name} (160x160 orthographic, range noise {noise}) -> {folder}",
                f"  scans      {names[0]} .. {names[-1]}: {sum(len(c.points) for c in clouds):,} points, true poses {shape.name}.conf",
                f"  alignment  from no poses: worst pose error {worst_angle:.3f} deg, {worst_shift:.5f} (blob radius ~1) -> {shape.name}_aligned.conf",
                f"  merged     {len(merged.points):,} points after thinning the overlaps",
                (
                    f"  surface    reconstruction.ply: {len(mesh.vertices):,} vertices, {len(mesh.faces):,} faces, {opened}, "
                    f"{q.nonmanifold_edges} non-manifold edges, Euler {q.euler_characteristic}, min angle {q.min_angle:.1f} deg"
                ),
                (
                    f"  vs truth   Chamfer {raw.chamfer:.5f}, Hausdorff {raw.hausdorff:.5f} "
                    f"({100 * raw.hausdorff / raw.diagonal:.2f}% of the diagonal), F-score@1% {raw.fscore:.3f}"
                ),
                (
                    f"  smoothed   taubin x10 -> smoothed.ply: Chamfer {soft.chamfer:.5f}, Hausdorff {soft.hausdorff:.5f}, "
                    f"volume {volume_change}"
                ),
                f"  range scan {names[0]} alone: {len(single.faces):,} faces on {len(single.vertices):,} points",
                f"  images     {', '.join(pictures)}",
                "  time       " + ", ".join(f"{k} {v:.2f} s" for k, v in times.items()) + f"; total {total:.2f} s",
            ]
        ),
    )
    return 0
