"""Outputs are written atomically: a failed write leaves the old file (or none), never a partial one."""

import os

import numpy as np
import pytest

from scanmesh.errors import ScanmeshError
from scanmesh.io.atomic import atomic_output


def test_success_replaces_file(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with atomic_output(target) as fh:
        fh.write(b"new")
    assert target.read_bytes() == b"new"
    assert os.listdir(tmp_path) == ["out.bin"]


def test_failure_keeps_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_output(target) as fh:
        fh.write(b"partial")
        raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["out.bin"]


def test_interrupt_leaves_nothing(tmp_path):
    target = tmp_path / "out.bin"
    with pytest.raises(KeyboardInterrupt), atomic_output(target) as fh:
        fh.write(b"partial")
        raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_missing_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ScanmeshError, match="output folder does not exist"), atomic_output(tmp_path / "nope" / "out.bin"):
        pass


def test_write_failure_in_a_writer_leaves_no_file(tmp_path, monkeypatch):
    import scanmesh

    target = tmp_path / "cloud.xyz"
    bad = np.zeros((5, 3))
    import scanmesh.io.atomic as atomic

    real = atomic.os.replace

    def boom(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(ScanmeshError, match="No space left"):
        scanmesh.write(target, bad)
    monkeypatch.setattr(atomic.os, "replace", real)
    assert os.listdir(tmp_path) == []
