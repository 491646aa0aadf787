"""``scanmesh view FILE``: a mesh or point cloud in the WebGL viewer, in the browser, offline."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .common import add_read_options

HELP = "show a mesh or point cloud in the web browser (one offline HTML page with a WebGL viewer)"

DEFAULT_FOLDER = "scanmesh-view-{user}"  # in the system's temporary folder


def add_arguments(parser) -> None:
    parser.description = (
        f"{HELP}. Writes one self-contained page (viewer and data inlined: no network, no server; "
        "drag to orbit, wheel to zoom, double-click to reset), opens it in the default browser and "
        "prints its path on stdout (also with --quiet), so on a machine without a display it can be "
        "copied and opened elsewhere. Large inputs are reduced for display only: meshes decimated, "
        "clouds sampled; stderr says how many of how many are shown."
    )
    parser.add_argument("input", metavar="FILE", help="mesh or point cloud (.ply .obj .off .stl .xyz .pcd .las ...)")
    parser.add_argument(
        "-o", "--out", metavar="PAGE|DIR",
        help="the page to write (.html), or a folder (created if needed) to write FILE's name + .html into; default "
             f"{DEFAULT_FOLDER.format(user='UID')}/ in the system's temporary folder: never beside the data (which may "
             "be read-only or shared), and viewing a file again replaces its page (reload the tab)",
    )
    parser.add_argument("--no-open", action="store_true", help="write the page and print its path; do not start a browser")
    # defaults: scanmesh.report.view.MAX_FACES, MAX_POINTS (not imported here: --help stays free of numpy)
    parser.add_argument("--max-faces", type=int, metavar="N", help="decimate a mesh for display to at most N faces (default 500,000)")
    parser.add_argument("--max-points", type=int, metavar="N", help="show at most about N points of a cloud (default 1,000,000)")
    parser.add_argument("--up", choices=("auto", "x", "y", "z"), default="auto",
                        help="the object's up axis; auto (default): z for LAS/LAZ and E57 (survey data: z is height), y otherwise, as in most scan archives")
    parser.add_argument("--view", default="35,25", metavar="AZ,EL", help="opening azimuth,elevation in degrees around the up axis (default 35,25)")
    add_read_options(parser)


def default_folder() -> Path:
    """This user's folder for pages in the system's temporary folder, created (private) if needed.

    Refused when something else stands at that name: a link, a file, or (where there
    are user ids) a folder of another user, who could read or replace the pages.
    """
    import getpass
    import tempfile

    from ..errors import ScanmeshError

    user = os.getuid() if hasattr(os, "getuid") else getpass.getuser()
    folder = Path(tempfile.gettempdir()) / DEFAULT_FOLDER.format(user=user)
    try:
        folder.mkdir(mode=0o700)
    except FileExistsError:
        info = folder.lstat()
        theirs = hasattr(os, "getuid") and info.st_uid != os.getuid()
        if folder.is_symlink() or not folder.is_dir() or theirs:
            raise ScanmeshError("is not a folder of this user's", path=str(folder), hint="give the page a place with -o") from None
    return folder


def page_path(out: str | None, input_path: str) -> Path:
    """Where the page of ``input_path`` goes for ``-o out`` (see ``--out``); folders created."""
    from ..errors import ScanmeshError

    name = Path(input_path).name + ".html"
    if out is None:
        return default_folder() / name
    target = Path(out)
    if target.suffix.lower() in (".html", ".htm"):
        return target
    if target.suffix and not target.is_dir():
        raise ScanmeshError("the page is written as HTML", path=out, hint="give it a .html name, or name a folder")
    if target.exists() and not target.is_dir():
        raise ScanmeshError("exists and is not a folder", path=out, hint="give a .html name, or another folder")
    target.mkdir(parents=True, exist_ok=True)
    return target / name


def up_axis(choice: str, input_path: str) -> str:
    """``--up``: ``auto`` is z for LAS/LAZ and E57 (survey formats, z up), y for everything else."""
    from ..io.registry import extension

    if choice != "auto":
        return choice
    return "z" if extension(input_path) in (".las", ".laz", ".e57") else "y"


def open_page(page: Path) -> str | None:
    """Open ``page`` in the default browser; ``None`` when it did, else why not (one line).

    On Linux without a display (no ``DISPLAY``, ``WAYLAND_DISPLAY`` or ``BROWSER``) it does
    not try: ``webbrowser`` would start a text browser in the terminal, which has no WebGL.
    """
    import webbrowser

    if sys.platform.startswith("linux") and not any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "BROWSER")):
        return "no display to open a browser on"
    if not webbrowser.open(page.resolve().as_uri()):
        return "no web browser found"
    return None


def run(args) -> int:
    import time

    from ..geometry import join_clouds
    from ..progress import Progress
    from ..report.view import MAX_FACES, MAX_POINTS, check_budget, describe, view_page
    from .common import check_output, read_scan_inputs
    from .render import parse_view

    max_faces = check_budget(MAX_FACES if args.max_faces is None else args.max_faces, "--max-faces")
    max_points = check_budget(MAX_POINTS if args.max_points is None else args.max_points, "--max-points")
    view = parse_view(args.view)
    page = page_path(args.out, args.input)
    check_output(str(page), [args.input])
    start = time.perf_counter()
    name = Path(args.input).name
    with Progress(f"reading {name}"):
        obj = join_clouds([scan for _, scan in read_scan_inputs(args, [args.input])])  # every scan of an E57 site
    with Progress("writing the page"):
        shown = view_page(obj, page, title=name, max_faces=max_faces, max_points=max_points,
                          up=up_axis(args.up, args.input), view=view)
    note = ""
    if shown.reduced:
        if shown.kind == "mesh":
            note = f"; shows {shown.shown_faces:,} of its {shown.faces:,} faces (decimated for display; --max-faces)"
        else:
            note = f"; shows {shown.shown_points:,} of its {shown.points:,} points (sampled for display; --max-points)"
    if not args.quiet:
        print(f"scanmesh view: {name}: {describe(obj)}{note}, in {time.perf_counter() - start:.2f} s", file=sys.stderr)
    print(page)
    sys.stdout.flush()
    if not args.no_open:
        why = open_page(page)
        if why is not None:
            print(f"scanmesh view: {why}; open {page.resolve().as_uri()} in a browser", file=sys.stderr)
    return 0
