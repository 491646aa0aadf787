"""The first call a user waits for: a fresh clone, installed, then each verb's first call.

    python -m benchmarks.bench_first_call [--runs 3] [--no-cold] [--commit REF ...]

Each run clones this repository (its committed HEAD) into a new folder with ``shared/``
beside it, times ``./dev scanmesh demo`` there in its three stages (a new venv and the
install, ``scanmesh precompile``, the demo), then runs every verb on the shared data twice: its first call
(what the install left in the cache) and a second, warm one. With cold runs (default)
each verb runs once more against an empty cache (``NUMBA_CACHE_DIR``): the wait of a pip
install whose user never ran ``scanmesh precompile``. Medians over the runs; whether the
first and warm calls wrote the same bytes; how many kernels the first call compiled.
There is no peer tool here: the comparison is with the same verb warm.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"

# (name, arguments, what to compare: an output file, "-" for stdout, None for nothing (the
# report prints and writes its own timings)); {d} the shared data, {o} an output folder
VERBS = [
    ("reconstruct", "reconstruct {d}/horse/horse.ply -o {o}/horse.ply", "horse.ply"),
    ("align", "align {d}/bunny/scans/bun000.ply {d}/bunny/scans/bun045.ply -o {o}/poses.conf", "poses.conf"),
    ("triangulate", "triangulate {d}/lidar_terrain/samp11-utm-ground.pcd -o {o}/terrain.ply", "terrain.ply"),
    ("hull", "hull {d}/bunny/scans/bun000.ply -o {o}/hull.csv", "hull.csv"),
    ("emst", "emst {d}/bunny/reconstruction/bun_zipper.ply -o {o}/tree.csv", "tree.csv"),
    ("smooth", "smooth {d}/bunny/reconstruction/bun_zipper.ply -o {o}/smooth.ply", "smooth.ply"),
    ("compare", "compare {d}/bunny/reconstruction/bun_zipper_res2.ply {d}/bunny/reconstruction/bun_zipper.ply --json", "-"),
    ("render", "render {d}/bunny/reconstruction/bun_zipper.ply -o {o}/bunny.png", "bunny.png"),
    ("report --quick", "report --quick --no-open3d --out {o}/report", None),
    ("demo", "demo --out {o}/demo", "demo/reconstruction.ply"),
]


def _timed(argv: list[str], cwd: Path, env: dict) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if out.returncode != 0:
        raise SystemExit(f"bench_first_call: {' '.join(argv)} exited {out.returncode}:\n{out.stderr[-2000:]}")
    return seconds, out


def _digest(folder: Path, product: str | None, out: subprocess.CompletedProcess) -> str | None:
    """What a verb produced: its output file's bytes, or its stdout (``--json``)."""
    if product is None:
        return None
    data = out.stdout.encode() if product == "-" else (folder / product).read_bytes()
    return hashlib.sha1(data).hexdigest()


def _one_run(root: Path, commit: str, cold: bool) -> dict:
    clone = root / "main"
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True)
    subprocess.run(["git", "-C", str(clone), "checkout", "--quiet", commit], check=True)
    (root / "shared").symlink_to(SHARED)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_CACHE_DIR", "SCANMESH_"))}
    env["SCANMESH_JIT_LOG"] = "1"
    row: dict = {}
    # ./dev scanmesh demo in its three stages, each timed: venv + install, precompile, demo
    stages = {
        "install": (["./dev", "true"], {**env, "SCANMESH_PRECOMPILE": "0"}),
        "precompile": (["./dev", "true"], env),
        "demo": (["./dev", "scanmesh", "demo", "--out", str(root / "demo0")], env),
    }
    row["stages"] = {name: _timed(argv, clone, stage_env)[0] for name, (argv, stage_env) in stages.items()}
    row["fresh clone"] = sum(row["stages"].values())
    scanmesh = str(clone / ".venv" / "bin" / "scanmesh")
    data = root / "shared" / "data"
    for name, args, product in VERBS:
        seconds = {}
        digests = []
        for label in ("first", "warm"):
            folder = root / f"{label}-{name.split()[0]}"
            folder.mkdir()
            argv = [scanmesh, *args.format(d=data, o=folder).split()]
            seconds[label], out = _timed(argv, clone, env)
            digests.append(_digest(folder, product, out))
            if label == "first":
                said = [line for line in out.stderr.splitlines() if ": compiled " in line]  # SCANMESH_JIT_LOG
                seconds["compiled"] = said[-1].split(": ", 1)[-1] if said else "not reported"
        seconds["same output"] = None if product is None else digests[0] == digests[1]
        seconds["digest"] = digests[0]
        if cold:
            folder = root / f"cold-{name.split()[0]}"
            folder.mkdir()
            cache = tempfile.mkdtemp(prefix="numba-empty-", dir=root)
            seconds["cold"], _ = _timed([scanmesh, *args.format(d=data, o=folder).split()], clone,
                                        {**env, "NUMBA_CACHE_DIR": cache})
        row[name] = seconds
    return row


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="bench_first_call", description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--no-cold", action="store_true", help="skip the runs against an empty cache")
    parser.add_argument("--save", metavar="JSON", help="also write every run's figures to this file")
    parser.add_argument("--commit", action="append", metavar="REF",
                        help="a commit to measure (repeat to compare, runs interleaved); default HEAD")
    args = parser.parse_args(argv)
    if not (SHARED / "data" / "MANIFEST.md").is_file():
        print(f"bench_first_call: skipped, no shared data at {SHARED / 'data'}")
        return 0
    load = os.getloadavg()[0]
    # rounds of one run per commit, so a slow spell of the machine falls on all of them
    rows: dict = {commit: [] for commit in args.commit or ["HEAD"]}
    for r in range(args.runs):
        for commit, done in rows.items():
            with tempfile.TemporaryDirectory(prefix=f"scanmesh-first-call-{r}-") as tmp:
                done.append(_one_run(Path(tmp), commit, not args.no_cold))
            stages = ", ".join(f"{k} {v:.1f} s" for k, v in done[-1]["stages"].items())
            print(f"run {r + 1}/{args.runs} of {commit}: fresh clone ./dev scanmesh demo {done[-1]['fresh clone']:.1f} s "
                  f"({stages}), load {os.getloadavg()[0]:.1f}", flush=True)
            if args.save:
                Path(args.save).write_text(json.dumps(rows, indent=1))
    print(f"\n{args.runs} runs each, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs, load {load:.1f} at the start; medians")
    first = next(iter(rows.values()))
    for commit, done in rows.items():
        _table(commit, done, cold=not args.no_cold, reference=None if done is first else first)
    return 0


def _table(commit: str, rows: list[dict], *, cold: bool, reference: list[dict] | None) -> None:
    """One commit's medians; with ``reference`` (the first commit's runs), whether each verb
    wrote the same bytes as there."""
    med = lambda key, sub=None: float(np.median([r[key] if sub is None else r[key][sub] for r in rows]))  # noqa: E731
    print(f"\n{commit}: fresh clone, `./dev scanmesh demo`: {med('fresh clone'):.1f} s; venv and install "
          f"{med('stages', 'install'):.1f} s, precompile {med('stages', 'precompile'):.1f} s, demo {med('stages', 'demo'):.1f} s\n")
    cold_head = " | cold (empty cache)" if cold else ""
    ref_head = " | as the first commit" if reference is not None else ""
    print(f"| verb | first call after install | warm | first / warm{cold_head} | first call compiled | same output{ref_head} |")
    print("|---|---:|---:|---:|" + ("---:|" if cold else "") + "---|---|" + ("---|" if reference is not None else ""))
    for name, *_ in VERBS:
        first, warm = med(name, "first"), med(name, "warm")
        cold_cell = f" | {med(name, 'cold'):.1f} s" if cold else ""
        same = [r[name]["same output"] for r in rows]
        same = "n/a" if same[0] is None else ("yes" if all(same) else "NO")
        as_ref = ""
        if reference is not None:
            theirs = {r[name]["digest"] for r in reference} | {r[name]["digest"] for r in rows}
            as_ref = " | n/a" if same == "n/a" else (" | yes" if len(theirs) == 1 else " | NO")
        print(f"| {name} | {first:.2f} s | {warm:.2f} s | {first / warm:.2f}{cold_cell} | {rows[-1][name]['compiled']} | {same}{as_ref} |")

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
