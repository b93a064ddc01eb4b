"""morph.atomic: a write replaces the file whole or not at all, and leaves no temporary behind."""

from __future__ import annotations

import fnmatch
import os
import stat
from pathlib import Path

import pytest

from morph.atomic import atomic_open, atomic_write_bytes, atomic_write_json, temporary_glob
from morph.run_dir import temporary_files


def test_a_write_replaces_the_file_and_creates_its_folder(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b" / "data.bin"
    atomic_write_bytes(path, b"old")
    atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"new"
    assert os.listdir(path.parent) == ["data.bin"]
    atomic_write_json(tmp_path / "x.json", {"b": 1, "a": [2]})
    assert (tmp_path / "x.json").read_text() == '{\n  "a": [\n    2\n  ],\n  "b": 1\n}\n'


def test_an_error_while_writing_keeps_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "checkpoint.pt"
    atomic_write_bytes(path, b"old")
    with pytest.raises(RuntimeError, match="disk on fire"), atomic_open(path) as f:
        f.write(b"half of the new")
        raise RuntimeError("disk on fire")
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["checkpoint.pt"]


def test_the_temporary_is_named_for_the_run_dir_cleanup(tmp_path: Path) -> None:
    """A kill during the write leaves ``.<name>.<random>.tmp``: what run_dir knows to remove."""
    path = tmp_path / "metrics.csv"
    with atomic_open(path) as f:
        f.write(b"step\n")
        (temporary,) = [p for p in tmp_path.iterdir() if p.name != path.name]
        assert fnmatch.fnmatch(temporary.name, temporary_glob(path.name))
        assert temporary_files(tmp_path) == [temporary]
    assert temporary_files(tmp_path) == []


def test_permissions_and_a_synced_folder(tmp_path: Path) -> None:
    path = tmp_path / "shared.urdf"
    atomic_write_bytes(path, b"<robot/>", permissions=0o644)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    with atomic_open(tmp_path / "c.pt", sync_dir=True) as f:
        f.write(b"x")
    assert (tmp_path / "c.pt").read_bytes() == b"x"
