"""``scanmesh precompile``: compile every verb's kernels into the cache, once, in parallel.

``./dev`` runs it after installing; after a ``pip install`` run it once, or let each
verb's first call compile what it needs (it says so on a terminal).
"""

from __future__ import annotations

HELP = "compile every verb's numba kernels into the on-disk cache now, on all CPUs (once per install)"


def add_arguments(parser) -> None:
    parser.add_argument("--workers", type=int, default=None, metavar="N", help="processes to compile on (default: one per CPU)")


def run(args) -> int:
    import sys

    from ..errors import ScanmeshError
    from ..precompile import JOBS, precompile
    from ..progress import Progress
    from .common import summary

    if args.workers is not None and args.workers < 1:
        raise ScanmeshError(f"--workers must be at least 1, got {args.workers}")
    with Progress("compiling kernels", total=len(JOBS), quiet=args.quiet) as progress:
        result = precompile(workers=args.workers, progress=progress)
    for name, failure in result["failures"].items():
        print(f"scanmesh precompile: job {name} failed (its kernels compile on first use instead): {failure}", file=sys.stderr)
    compiled = sum(n for *_, n in result["jobs"].values())
    state = f"compiled {compiled:,} specialisations" if compiled else "everything was cached already"
    summary(args, f"precompile: {len(JOBS)} jobs on {result['workers']} processes, {state}, {result['seconds']:.1f} s")
    return 1 if result["failures"] else 0
