"""Atomic writes: a failed write leaves the previous file as it was."""

from __future__ import annotations

import os

import pytest
from mrd.io import atomic_open, atomic_save, atomic_write_text


def test_failed_write_keeps_the_old_file(tmp_path) -> None:
    p = tmp_path / "results.json"
    atomic_write_text(p, "old\n")
    with pytest.raises(RuntimeError), atomic_open(p) as f:
        f.write("half")
        raise RuntimeError("crash mid-write")
    assert p.read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["results.json"]

    def failing_save(name: str) -> None:
        with open(name, "w") as g:
            g.write("partial")
        raise OSError("disk full")

    with pytest.raises(OSError):
        atomic_save(tmp_path / "plot.png", failing_save)
    assert sorted(os.listdir(tmp_path)) == ["results.json"]


def test_written_files_get_normal_permissions(tmp_path) -> None:
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        atomic_save(tmp_path / "b.png", lambda name: open(name, "w").close())
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "b.png").stat().st_mode & 0o777 == 0o644
