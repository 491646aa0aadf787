"""The campaign: generate cases, hand them to worker processes, judge and record what comes back.

A case passes when the read succeeds, or raises a :class:`scanmesh.errors.ScanmeshError`
whose message is one line naming the file, within the time bound and the memory bound,
and leaves the file as it was. Anything else is a finding: the mutated bytes are saved
(``case-<format>-<n><ext>``) with a ``.txt`` beside them (the seed it came from, the
mutations, the traceback or the worker's last stderr), at most ``keep`` examples per
distinct finding (format, category, exception type, raising line).
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import select
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from .mutate import mutate
from .seeds import BIG_SHARE, FORMATS, Seed

BASE_BUDGET = 64 * 2**20  # bytes of address space a case may add, plus PER_BYTE per byte of its file
PER_BYTE = 64
SLOW = 3.0  # seconds: a small seed's case that takes longer is a finding (quadratic work), short of a hang


@dataclass
class Case:
    fmt: str
    number: int
    seed: Seed
    data: bytes
    mutations: list[str]

    @property
    def timeout(self) -> float:
        return 10.0 + len(self.data) / 100_000  # seconds: 10 for a small seed, 40 for a 3 MB one


@dataclass
class Worker:
    process: subprocess.Popen
    reply_fd: int
    stderr_path: Path
    path: str
    buffer: bytes = b""
    case: Case | None = None
    started: float = 0.0


@dataclass
class Tally:
    cases: Counter = field(default_factory=Counter)
    errors: Counter = field(default_factory=Counter)
    findings: Counter = field(default_factory=Counter)  # per format
    kinds: dict = field(default_factory=dict)  # key -> {"count", "example", "problem"}
    restarts: int = 0


def case_for(seed_value: int, fmt: str, number: int, seeds: list[Seed]) -> Case:
    """Case ``number`` of ``fmt``: a pure function of the run's seed, so a run repeats exactly."""
    rng = random.Random(f"{seed_value}/{fmt}/{number}")
    small = [s for s in seeds if s.small]
    big = [s for s in seeds if not s.small]
    pool = big if big and (not small or rng.random() < BIG_SHARE) else small
    seed = rng.choice(pool)
    data, mutations = mutate(rng, fmt, seed.data)
    return Case(fmt, number, seed, data, mutations)


class Campaign:
    def __init__(self, *, seeds: dict[str, list[Seed]], seed_value: int, findings: Path, workers: int, cli_share: float,
                 keep: int = 5, log=print):
        self.seeds = seeds
        self.seed_value = seed_value
        self.findings = findings
        self.n_workers = workers
        self.cli_share = cli_share
        self.keep = keep
        self.log = log
        self.tally = Tally()
        self.scratch = Path(tempfile.mkdtemp(prefix="scanmesh-fuzz-", dir="/dev/shm" if os.path.isdir("/dev/shm") else None))
        self.workers: list[Worker] = []

    # -- workers ---------------------------------------------------------------------------
    def _start_worker(self, index: int) -> Worker:
        read_fd, write_fd = os.pipe()
        stderr_path = self.scratch / f"worker{index}.stderr"
        env = dict(os.environ, RUST_BACKTRACE="1", PYTHONFAULTHANDLER="1")
        with open(stderr_path, "wb") as stderr:  # the child keeps its own descriptor
            process = subprocess.Popen(
                [sys.executable, "-m", "fuzz.worker", str(write_fd)], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                stderr=stderr, pass_fds=(write_fd,), env=env, cwd=Path(__file__).resolve().parents[1],
            )
        os.close(write_fd)
        folder = self.scratch / f"w{index}"
        folder.mkdir(exist_ok=True)
        worker = Worker(process, read_fd, stderr_path, str(folder))
        self._warm(worker)
        return worker

    def _warm(self, worker: Worker) -> None:
        """Read every small seed once (numba loads or compiles its kernels) before any bound applies."""
        for fmt, seeds in self.seeds.items():
            for seed in seeds:
                if not seed.small:
                    continue
                path = self._write(worker, fmt, seed.data)
                reply = self._ask(worker, path, fmt, budget=None, cli=self.cli_share > 0, timeout=600.0)
                if reply.get("category") == "cli":  # the CLI itself is broken (e.g. mid-edit): judge reads only
                    if self.cli_share > 0:
                        self.log(f"fuzz: `scanmesh info` fails on the seed {seed.name}, so CLI checks are off: "
                                 f"{reply.get('message', '')[:200]}")
                    self.cli_share = 0.0
                    reply = self._ask(worker, path, fmt, budget=None, cli=False, timeout=600.0)
                if reply.get("outcome") != "ok":
                    raise RuntimeError(f"seed {seed.name} does not read cleanly in a fresh worker: {reply}")

    def _write(self, worker: Worker, fmt: str, data: bytes) -> str:
        path = os.path.join(worker.path, f"case{FORMATS[fmt]}")
        with open(path, "wb") as handle:
            handle.write(data)
        return path

    def _send(self, worker: Worker, path: str, fmt: str, *, budget, cli: bool) -> None:
        request = {"path": path, "conf": fmt == "conf", "budget": budget, "cli": cli}
        worker.process.stdin.write((json.dumps(request) + "\n").encode())
        worker.process.stdin.flush()
        worker.started = time.monotonic()

    def _ask(self, worker: Worker, path: str, fmt: str, *, budget, cli: bool, timeout: float):
        self._send(worker, path, fmt, budget=budget, cli=cli)
        while True:
            line = self._line(worker, timeout - (time.monotonic() - worker.started))
            if line is not None:
                return line

    def _line(self, worker: Worker, timeout: float):
        """The worker's next reply (a dict), or None for 'not yet'; raises _Dead when it died or timed out."""
        while b"\n" not in worker.buffer:
            if timeout <= 0:
                raise _Dead("hang")
            ready, _, _ = select.select([worker.reply_fd], [], [], timeout)
            if not ready:
                raise _Dead("hang")
            chunk = os.read(worker.reply_fd, 65536)
            if not chunk:
                raise _Dead("crash")
            worker.buffer += chunk
        line, worker.buffer = worker.buffer.split(b"\n", 1)
        return json.loads(line)

    def _stop(self, worker: Worker) -> str:
        """End ``worker`` (the process this campaign started) and return the tail of its stderr."""
        if worker.process.poll() is None:
            worker.process.kill()
        worker.process.wait()
        os.close(worker.reply_fd)
        with contextlib.suppress(OSError):
            worker.process.stdin.close()
        text = worker.stderr_path.read_bytes()[-6000:].decode("utf-8", "replace")
        return text

    # -- judging ---------------------------------------------------------------------------
    def _record(self, case: Case, reply: dict) -> None:
        t = self.tally
        t.cases[case.fmt] += 1
        outcome = reply.get("outcome")
        if outcome in ("ok", "error") and reply.get("seconds", 0) > SLOW and case.seed.small:
            reply = dict(reply, outcome="finding", category="slow", type="slow", where=case.seed.name,
                         problem=f"{reply['seconds']:.1f} s for a {len(case.data):,}-byte file")
            outcome = "finding"
        if outcome == "error":
            t.errors[case.fmt] += 1
            return
        if outcome == "ok":
            return
        t.findings[case.fmt] += 1
        key = f"{case.fmt} | {reply.get('category')} | {reply.get('type')} | {reply.get('where')}"
        entry = t.kinds.setdefault(key, {"count": 0, "problem": reply.get("problem"), "message": reply.get("message", "")[:300],
                                         "examples": []})
        entry["count"] += 1
        if len(entry["examples"]) < self.keep:
            name = f"case-{case.fmt}-{self.seed_value}-{case.number}{FORMATS[case.fmt]}"
            self.findings.mkdir(parents=True, exist_ok=True)
            (self.findings / name).write_bytes(case.data)
            (self.findings / f"{name}.txt").write_text(
                f"finding: {key}\nproblem: {reply.get('problem')}\nseed file: {case.seed.name}\nmutations: {' '.join(case.mutations)}\n"
                f"repeat: python -m fuzz --seed {self.seed_value} --formats {case.fmt} (case {case.number})\n"
                f"message: {reply.get('message')}\n\n{reply.get('traceback', '')}\n")
            entry["examples"].append(str(self.findings / name))
            if entry["count"] == 1:
                self.log(f"FINDING {key}: {reply.get('problem')} -> {self.findings / name}")

    # -- the run -----------------------------------------------------------------------------
    def run(self, formats: list[str], cases: int, *, time_limit: float | None = None, progress_every: float = 60.0) -> Tally:
        start = time.monotonic()
        next_number = dict.fromkeys(formats, 0)
        rng = random.Random(f"{self.seed_value}/cli")
        pending = [fmt for fmt in formats for _ in range(1)]
        self.workers = [self._start_worker(i) for i in range(self.n_workers)]
        last_progress = start
        turn = 0
        try:
            while True:
                # hand out work
                for worker in self.workers:
                    if worker.case is not None:
                        continue
                    open_formats = [f for f in pending if next_number[f] < cases]
                    if not open_formats or (time_limit and time.monotonic() - start > time_limit):
                        continue
                    fmt = open_formats[turn % len(open_formats)]
                    turn += 1
                    case = case_for(self.seed_value, fmt, next_number[fmt], self.seeds[fmt])
                    next_number[fmt] += 1
                    path = self._write(worker, fmt, case.data)
                    worker.case = case
                    self._send(worker, path, fmt, budget=BASE_BUDGET + PER_BYTE * len(case.data),
                               cli=rng.random() < self.cli_share)
                busy = [w for w in self.workers if w.case is not None]
                if not busy:
                    break
                now = time.monotonic()
                wait = min(w.case.timeout - (now - w.started) for w in busy)
                ready, _, _ = select.select([w.reply_fd for w in busy], [], [], max(0.0, wait))
                for index, worker in enumerate(self.workers):
                    if worker.case is None:
                        continue
                    overdue = time.monotonic() - worker.started > worker.case.timeout
                    if worker.reply_fd not in ready and not overdue:
                        continue
                    case = worker.case
                    try:
                        reply = self._line(worker, 0.0 if overdue else 0.001)
                        path = os.path.join(worker.path, f"case{FORMATS[case.fmt]}")
                        with open(path, "rb") as handle:
                            if reply.get("outcome") != "finding" and handle.read() != case.data:
                                reply = {"outcome": "finding", "category": "modified", "problem": "the reader changed its input file",
                                         "type": "modified", "where": "-"}
                        self._record(case, reply)
                        worker.case = None
                    except _Dead as dead:
                        stderr = self._stop(worker)
                        code = worker.process.returncode
                        if dead.kind == "hang":
                            reply = {"outcome": "finding", "category": "hang", "type": "hang", "where": case.seed.name,
                                     "problem": f"no answer within {case.timeout:.0f} s", "traceback": stderr}
                        else:
                            frame = next((ln.strip() for ln in stderr.splitlines() if "::" in ln and "alloc" not in ln
                                          and "rust" not in ln.lower()), "")
                            reply = {"outcome": "finding", "category": "crash", "type": f"exit {code}",
                                     "where": frame[:120], "problem": f"the worker died (exit status {code})",
                                     "message": stderr.strip().splitlines()[0] if stderr.strip() else "", "traceback": stderr}
                        self._record(case, reply)
                        self.tally.restarts += 1
                        self.workers[index] = self._start_worker(index)
                if time.monotonic() - last_progress >= progress_every:
                    last_progress = time.monotonic()
                    self.progress(time.monotonic() - start)
        finally:
            for worker in self.workers:
                if worker.process.poll() is None:
                    worker.process.stdin.close()
                    try:
                        worker.process.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        worker.process.kill()
                        worker.process.wait()
            shutil.rmtree(self.scratch, ignore_errors=True)
        self.progress(time.monotonic() - start)
        return self.tally

    def progress(self, elapsed: float) -> None:
        t = self.tally
        total = sum(t.cases.values())
        self.log(f"[{elapsed:7.0f} s] {total:,} cases ({total / max(elapsed, 1e-9):.0f}/s), "
                 f"{sum(t.findings.values()):,} findings, {t.restarts} worker restarts")
        self.log("    " + "  ".join(f"{fmt} {t.cases[fmt]:,}/{t.findings[fmt]}" for fmt in sorted(t.cases)))
        self.findings.mkdir(parents=True, exist_ok=True)
        summary = {"seed": self.seed_value, "elapsed_s": elapsed, "cases": dict(t.cases), "scanmesh_errors": dict(t.errors),
                   "findings": dict(t.findings), "restarts": t.restarts, "kinds": t.kinds}
        (self.findings / f"summary-{self.seed_value}.json").write_text(json.dumps(summary, indent=1))


class _Dead(Exception):
    def __init__(self, kind: str):
        super().__init__(kind)
        self.kind = kind
