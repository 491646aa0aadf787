"""The fuzz worker: reads the cases the campaign hands it, one at a time, under a memory bound.

Protocol: one JSON request per line on stdin (``{"path", "conf", "budget", "cli"}``), one
JSON reply per line on the file descriptor given as ``argv[1]`` (stdout itself goes to
/dev/null, so nothing a reader prints can break the protocol). Before each case the
address-space limit (RLIMIT_AS) is set to what the process maps now plus ``budget``
bytes, so an allocation far beyond what the file justifies fails (a MemoryError, which
the readers turn into a ScanmeshError whose context still shows it) instead of
succeeding; a backend that aborts on a failed allocation kills the worker, which the
campaign sees as a crash.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import sys
import time
import traceback
import warnings

PAGE = os.sysconf("SC_PAGE_SIZE")


def _mapped() -> int:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[0]) * PAGE


def _memory_error_in(exc: BaseException) -> bool:
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, MemoryError):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _where(tb) -> str:
    """The innermost frame in scanmesh (else the innermost frame): ``module.py:line``."""
    frames = traceback.extract_tb(tb)
    ours = [f for f in frames if "scanmesh" in f.filename] or frames
    if not ours:
        return "?"
    f = ours[-1]
    return f"{os.path.basename(f.filename)}:{f.lineno}"


def run_case(path: str, *, conf: bool, cli: bool) -> dict:
    import numpy as np

    import scanmesh
    from scanmesh.errors import ScanmeshError

    start = time.perf_counter()
    reply: dict = {"outcome": "ok"}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = scanmesh.read_conf(path) if conf else scanmesh.read(path)
        reply["size"] = len(obj.scans) if conf else len(obj.points)
        viewpoint = None if conf else getattr(obj, "viewpoint", None)
        if viewpoint is not None and not np.isfinite(viewpoint).all():
            reply.update(outcome="finding", category="accepted", type="non-finite viewpoint", where="viewpoint",
                         problem="a NaN/Inf viewpoint was accepted", message="")
        if conf and not all(np.isfinite(T).all() for T in [*obj.scans.values(), *([] if obj.camera is None else [obj.camera])]):
            reply.update(outcome="finding", category="accepted", type="non-finite pose", where="conf",
                         problem="a pose with NaN/Inf was accepted", message="")
    except ScanmeshError as exc:
        text = str(exc)
        reply.update(outcome="error", type=type(exc).__name__, message=text[:2000])
        problem = None
        if _memory_error_in(exc):
            problem = "memory: a MemoryError under the bound (allocation beyond what the file justifies)"
        elif "\n" in text or "\r" in text:
            problem = "message is not one line"
        elif path not in text:
            problem = "message does not name the file"
        elif not text.isprintable():
            problem = "message holds control characters (a terminal would interpret them)"
        if problem:
            reply.update(outcome="finding", category=problem.split(":")[0].split(" ")[0], problem=problem,
                         where=_where(exc.__traceback__), traceback="".join(traceback.format_exception(exc)))
    except MemoryError as exc:
        reply.update(outcome="finding", category="memory", problem="MemoryError escaped the reader",
                     type="MemoryError", message=str(exc)[:2000], where=_where(exc.__traceback__),
                     traceback="".join(traceback.format_exception(exc)))
    except BaseException as exc:  # noqa: BLE001 - the point is to catch everything a reader lets out
        reply.update(outcome="finding", category="exception", problem=f"{type(exc).__name__} is not a ScanmeshError",
                     type=type(exc).__name__, message=str(exc)[:2000], where=_where(exc.__traceback__),
                     traceback="".join(traceback.format_exception(exc)))
    if cli and not conf and reply["outcome"] != "finding":
        reply.update(_cli_check(path))
    reply["seconds"] = time.perf_counter() - start
    return reply


def _cli_check(path: str) -> dict:
    """``scanmesh info PATH``: exit 0, or exit 1 with one line on stderr and no traceback."""
    from scanmesh.cli.main import main

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            code = main(["info", path])
    except SystemExit as exc:
        code = exc.code
    except BaseException as exc:  # noqa: BLE001
        return {"outcome": "finding", "category": "cli", "problem": f"scanmesh info raised {type(exc).__name__}",
                "type": type(exc).__name__, "message": str(exc)[:2000], "where": _where(exc.__traceback__),
                "traceback": "".join(traceback.format_exception(exc))}
    lines = err.getvalue().strip().splitlines()
    if code == 0 or (code == 1 and len(lines) == 1 and lines[0].startswith("scanmesh info: error: ")):
        return {"cli": code}
    return {"outcome": "finding", "category": "cli", "problem": f"scanmesh info exited {code} with {len(lines)} stderr lines",
            "type": "cli", "message": err.getvalue()[:2000], "where": f"cli-exit-{code}", "traceback": err.getvalue()}


def main(argv: list[str]) -> int:
    out = os.fdopen(int(argv[0]), "w", buffering=1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    import scanmesh  # noqa: F401 - imported before the first bound, so imports are not counted

    for line in sys.stdin:
        request = json.loads(line)
        budget = request.get("budget")
        if budget:
            resource.setrlimit(resource.RLIMIT_AS, (_mapped() + int(budget), hard))
        try:
            reply = run_case(request["path"], conf=request.get("conf", False), cli=request.get("cli", False))
        finally:
            resource.setrlimit(resource.RLIMIT_AS, (hard, hard))
        out.write(json.dumps(reply) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
