"""Pieces the CLI verbs share: output-path checks and the summary line."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..errors import ScanmeshError


def check_output(output: str, inputs: list[str]) -> None:
    """Refuse, before any work, an ``output`` that is a folder, whose folder does not exist,
    or that is one of ``inputs`` (same file, through any path)."""
    out = Path(output)
    if out.is_dir():
        raise ScanmeshError("is a folder, not a file name", path=output, hint="name the file to write")
    parent = out.resolve().parent
    if not parent.is_dir():
        what = f"{parent} is a file, not a folder" if parent.exists() else "the folder to write into does not exist"
        raise ScanmeshError(what, path=output, hint="write into an existing folder")
    for name in inputs:
        src = Path(name)
        same = out.resolve() == src.resolve()
        if not same and out.exists() and src.exists():
            same = os.path.samefile(out, src)
        if same:
            raise ScanmeshError("output would overwrite an input", path=output, hint="choose another output name")


def conf_poses(conf_path: str, inputs: list[str]):
    """The 4x4 pose ``(len(inputs), 4, 4)`` of each input file, looked up in the Stanford
    ``.conf`` at ``conf_path`` by the file's name; one error line naming the scans it lacks."""
    import numpy as np

    from ..errors import InvalidDataError
    from ..io.conf import read_conf

    scans = read_conf(conf_path).scans
    missing = [Path(name).name for name in inputs if Path(name).name not in scans]
    if missing:
        listed = ", ".join(list(scans)[:6]) + (" ..." if len(scans) > 6 else "")
        raise InvalidDataError(
            f"{', '.join(missing)}: no pose in the conf (it lists {listed})",
            path=conf_path,
            hint="a .conf names every scan by file name: give the scans those names, or another .conf",
        )
    return np.array([scans[Path(name).name] for name in inputs])


def summary(args, text: str) -> None:
    """Print the one-line summary of a verb on stdout, unless ``--quiet``."""
    if not getattr(args, "quiet", False):
        print(text)
        sys.stdout.flush()


def add_read_options(parser) -> None:
    """Options every verb that reads scans shares."""
    parser.add_argument("--drop-invalid", action="store_true", help="drop points with NaN/Inf coordinates instead of failing")


def read_input(args, path: str):
    """Read ``path`` with the shared read options of ``args`` (see :func:`add_read_options`)."""
    from ..io import read

    return read(path, drop_invalid=getattr(args, "drop_invalid", False))


def read_scan_inputs(args, paths: list[str], *, apply_pose: bool = True) -> list[tuple[str, object]]:
    """Every scan of ``paths`` with its label, in order: ``(label, PointCloud or Mesh)``.

    A file holding one scan is labelled by its file name; scan ``k`` of a file holding
    several (E57) by ``NAME[k]``, the name a .conf gives it. ``apply_pose=False`` keeps
    E57 scans in their scanner's frame (the pose in ``metadata["pose"]``).
    """
    from ..io.registry import extension, read_scans

    out = []
    for path in paths:
        options = {"drop_invalid": getattr(args, "drop_invalid", False)}
        if extension(path) == ".e57":
            options["apply_pose"] = apply_pose
        scans = read_scans(path, **options)
        name = Path(path).name
        several = len(scans) > 1 or scans[0].metadata.get("scans", 1) > 1
        out += [(f"{name}[{scan.metadata.get('scan', k)}]" if several else name, scan) for k, scan in enumerate(scans)]
    return out


def file_poses(scans):
    """The ``(n, 4, 4)`` poses the files gave ``scans`` (E57 read with ``apply_pose=False``), or None
    when any scan has none."""
    import numpy as np

    poses = [scan.metadata.get("pose") if scan.metadata.get("pose_applied") is False else None for scan in scans]
    return None if any(p is None for p in poses) else np.array(poses)

