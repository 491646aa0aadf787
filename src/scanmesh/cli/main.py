"""Entry point of the ``scanmesh`` command: parse, dispatch to a verb, turn errors into one line.

Verb modules define ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
They import heavy modules (numpy, numba kernels) inside ``run`` only, so ``--help``
answers at once.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys
import warnings

VERBS = [
    "info", "convert", "triangulate", "hull", "emst", "reconstruct", "smooth", "compare", "align", "synth", "render",
    "view", "tin", "report", "demo", "precompile",
]
JIT_LOG = "SCANMESH_JIT_LOG"  # set: say on stderr at exit what numba compiled (for benchmarks and tests)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scanmesh",
        description="Turn 3-D scans (range scans, RGB-D and LiDAR point clouds) into polygon meshes.",
        epilog="Run 'scanmesh VERB --help' for the options of one verb.",
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"scanmesh {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for name in VERBS:
        module = importlib.import_module(f"scanmesh.cli.{name}")
        verb = sub.add_parser(name, help=module.HELP, description=module.HELP)
        verb.add_argument("-q", "--quiet", action="store_true", help="no progress and no summary line")
        module.add_arguments(verb)
        verb.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 2
    from ..compile_watch import watch
    from ..progress import Progress

    if args.quiet:
        Progress.enabled_default = False
    with watch(announce=not args.quiet and sys.stderr.isatty()) as compiles:
        status = _run(args)
    if os.environ.get(JIT_LOG):
        print(f"scanmesh {args.verb}: {compiles.summary()}", file=sys.stderr)
    if argv is None:
        # Run as the program, which ends here: spare the interpreter's last collection over
        # every object numba, scipy and Dask made (0.3-0.5 s, measured on `tin`).
        gc.freeze()
    return status


def _run(args) -> int:
    """The verb's ``run``, its failures turned into one error line and an exit status."""
    from ..errors import ScanmeshError

    # Readers and kernels detect NaN/overflow themselves and say so in one line; numpy's
    # own RuntimeWarnings would only add noise with source lines on stderr.
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    try:
        return int(args._module.run(args) or 0)
    except ScanmeshError as exc:
        print(f"scanmesh {args.verb}: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`)
        return 1
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"scanmesh {args.verb}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"scanmesh {args.verb}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"scanmesh {args.verb}: error: not enough memory for this input", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
