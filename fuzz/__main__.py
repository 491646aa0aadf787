"""``python -m fuzz`` (``./dev fuzz``): the randomised reader fuzz run; ``--hypothesis`` for random hypothesis draws.

Examples::

    ./dev fuzz                                   # 1,000 cases of every format, a random seed
    ./dev fuzz --cases 100000 --seed 7           # the campaign, repeatable
    ./dev fuzz --formats laz,pcd-compressed --cases 5000
    ./dev fuzz --hypothesis                      # the hypothesis tests with fresh random examples
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from pathlib import Path

from .seeds import FORMATS, all_seeds, default_data_dir

ROOT = Path(__file__).resolve().parents[1]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fuzz", description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog="formats: " + " ".join(FORMATS))
    p.add_argument("--cases", type=int, default=1000, help="cases per format (default 1000)")
    p.add_argument("--seed", type=int, default=None, help="the run's random seed (default: a random one, printed)")
    p.add_argument("--formats", default="all", help="comma-separated formats (default: all)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--findings", type=Path, default=Path(tempfile_dir()), help="where failing cases are saved (default /tmp/scanmesh-fuzz)")
    p.add_argument("--data", type=Path, default=None, help="the shared data folder (default ../shared/data)")
    p.add_argument("--minutes", type=float, default=None, help="stop handing out cases after this long")
    p.add_argument("--cli-share", type=float, default=0.01, help="share of cases also run through `scanmesh info` (default 0.01)")
    p.add_argument("--hypothesis", action="store_true", help="run the hypothesis tests with random draws instead (SCANMESH_HYPOTHESIS=explore)")
    p.add_argument("pytest_args", nargs="*", help="with --hypothesis: extra pytest arguments (after --)")
    return p


def tempfile_dir() -> str:
    return os.path.join("/tmp", "scanmesh-fuzz")


def run_hypothesis(seed: int, extra: list[str]) -> int:
    """The hypothesis tests only (hypothesis marks every @given test ``hypothesis``), with fresh random draws."""
    env = dict(os.environ, SCANMESH_HYPOTHESIS="explore")
    paths = [] if any(not a.startswith("-") for a in extra) else ["tests"]  # the tests folder unless given paths
    command = [sys.executable, "-m", "pytest", "-q", "-m", "hypothesis", f"--hypothesis-seed={seed}", *extra, *paths]
    print(f"fuzz: SCANMESH_HYPOTHESIS=explore {' '.join(command[1:])}", flush=True)
    return subprocess.call(command, env=env, cwd=ROOT)


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(2**31)
    if args.hypothesis:
        print(f"fuzz: hypothesis seed {seed} (repeat with --seed {seed})", flush=True)
        return run_hypothesis(seed, args.pytest_args)
    formats = list(FORMATS) if args.formats == "all" else [f.strip() for f in args.formats.split(",") if f.strip()]
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        print(f"fuzz: unknown format(s) {', '.join(unknown)}; known: {' '.join(FORMATS)}", file=sys.stderr)
        return 2
    data = args.data or default_data_dir()
    if not (data / "MANIFEST.md").is_file():
        print(f"fuzz: the shared data is not at {data} (--data DIR or SCANMESH_SHARED_DATA)", file=sys.stderr)
        return 2
    from .campaign import Campaign

    seeds = all_seeds(data)
    empty = [f for f in formats if not seeds.get(f)]
    if empty:
        print(f"fuzz: no seeds for {', '.join(empty)} (laspy/lazrs missing?); skipped", flush=True)
        formats = [f for f in formats if f not in empty]
    print(f"fuzz: seed {seed} (repeat with --seed {seed}); {args.cases:,} cases per format; formats {','.join(formats)}; "
          f"{args.workers} worker(s); findings in {args.findings}", flush=True)
    print("fuzz: seeds " + "  ".join(f"{f} {len(seeds[f])}" for f in formats), flush=True)
    started = time.time()
    campaign = Campaign(seeds=seeds, seed_value=seed, findings=args.findings, workers=args.workers, cli_share=args.cli_share,
                        log=lambda text: print(text, flush=True))
    tally = campaign.run(formats, args.cases, time_limit=None if args.minutes is None else args.minutes * 60)
    print(f"fuzz: done in {time.time() - started:.0f} s: {sum(tally.cases.values()):,} cases, "
          f"{sum(tally.findings.values()):,} findings in {len(tally.kinds)} kinds", flush=True)
    for key, entry in sorted(tally.kinds.items()):
        print(f"  {entry['count']:6,}  {key}: {entry['problem']}  e.g. {entry['examples'][0] if entry['examples'] else ''}")
    return 1 if tally.kinds else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
