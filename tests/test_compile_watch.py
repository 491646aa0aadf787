"""The CLI notices numba compiling: a notice on terminals, a count for benchmarks and tests."""

import numpy as np
from numba import njit

from scanmesh.cli.main import main
from scanmesh.compile_watch import NOTICE, watch


def _fresh_kernels():
    # defined here, not at module level: each call gives kernels no process has compiled
    @njit
    def double(a):
        return 2 * a

    @njit
    def total(a):
        return double(a).sum()

    return double, total


def test_notice_once_and_every_specialisation_counted(capsys):
    _, total = _fresh_kernels()
    with watch(announce=True) as log:
        total(np.ones(3))
        total(np.ones(3, dtype=np.int64))
    assert capsys.readouterr().err.count(NOTICE) == 1
    ours = [name for name in log.names if name.startswith(__name__)]  # numba's own overloads come too
    assert len(ours) == 4 and len(set(ours)) == 2  # two kernels, two dtypes each
    assert log.summary() == f"compiled {len(log.names)} specialisations of {len(set(log.names))} kernels"


def test_warm_calls_compile_nothing_and_say_nothing(capsys):
    _, total = _fresh_kernels()
    total(np.ones(3))
    with watch(announce=True) as log:
        total(np.ones(3))
    assert log.names == [] and log.summary() == "compiled nothing" and capsys.readouterr().err == ""


def test_no_notice_unless_asked_and_nothing_recorded_after_the_block(capsys):
    double, total = _fresh_kernels()
    with watch(announce=False) as log:
        double(np.ones(2))
    total(np.ones(2))  # compiled after the block: not recorded
    assert capsys.readouterr().err == "" and [n for n in log.names if n.startswith(__name__)] == [f"{__name__}.{double.py_func.__qualname__}"]


def test_cli_reports_what_it_compiled_when_asked(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SCANMESH_JIT_LOG", "1")
    path = tmp_path / "points.xyz"
    path.write_text("0 0 0\n1 0 0\n0 1 0\n1 1 1\n")
    assert main(["info", str(path)]) == 0
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("scanmesh info: compiled ")
