"""Where numba's compile time goes: run one CLI verb on an empty cache and attribute the
compile seconds to each kernel, exclusive of the kernels it compiled inside itself.

    python -m benchmarks.compile_profile reconstruct ../shared/data/horse/horse.ply -o /tmp/h.ply

Prints the kernels by exclusive compile seconds (type inference, lowering and LLVM for
that function alone), the number of specialisations each got, and the totals. The cache
goes to a new temporary folder, so the run always compiles, unless ``NUMBA_CACHE_DIR``
is set (e.g. to a cache that ``scanmesh precompile`` filled: what it missed then shows).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections import defaultdict


def _install_recorder():
    """Per kernel: [exclusive seconds, specialisations]; filled by numba's compile events."""
    from numba.core import event

    totals: dict = defaultdict(lambda: [0.0, 0])
    stack: list = []  # [name, start, seconds spent in nested compiles]

    class Recorder(event.Listener):
        def on_start(self, ev):
            disp = ev.data["dispatcher"]
            stack.append([f"{disp.py_func.__module__}.{disp.py_func.__qualname__}", time.perf_counter(), 0.0])

        def on_end(self, ev):
            name, start, nested = stack.pop()
            inclusive = time.perf_counter() - start
            totals[name][0] += inclusive - nested
            totals[name][1] += 1
            if stack:
                stack[-1][2] += inclusive

    event.register("numba:compile", Recorder())
    return totals


def main(argv: list[str]) -> int:
    os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="scanmesh-compile-profile-"))
    totals = _install_recorder()
    from scanmesh.cli.main import main as cli

    start = time.perf_counter()
    cpu = time.process_time()
    status = cli(argv)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    rows = sorted(totals.items(), key=lambda kv: -kv[1][0])
    compiled = sum(t for t, _ in totals.values())
    print(f"\n{len(rows)} kernels, {sum(n for _, n in totals.values())} specialisations, "
          f"{compiled:.1f} s compiling of {wall:.1f} s wall ({cpu:.1f} s CPU)", file=sys.stderr)
    by_module: dict = defaultdict(float)
    for name, (seconds, _) in rows:
        by_module[name.rsplit(".", 1)[0]] += seconds
    for module, seconds in sorted(by_module.items(), key=lambda kv: -kv[1]):
        print(f"  {seconds:7.2f} s  {module}", file=sys.stderr)
    print("", file=sys.stderr)
    for name, (seconds, count) in rows:
        print(f"  {seconds:7.3f} s  x{count:<2d} {name}", file=sys.stderr)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
