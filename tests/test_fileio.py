"""The one atomic-write helper: replace, exclusive create, permissions, nothing left on failure."""

import os
import stat

import pytest

from interfaces.fileio import write_bytes_atomic


def _leftovers(directory):
    return [p.name for p in directory.iterdir() if p.name.endswith(".tmp")]


def test_replaces_content_and_leaves_no_temporary(tmp_path):
    f = tmp_path / "state.json"
    f.write_bytes(b"old")
    write_bytes_atomic(f, b"new")
    assert f.read_bytes() == b"new" and _leftovers(tmp_path) == []


def test_mode_is_exact_whatever_the_umask(tmp_path):
    old = os.umask(0)
    try:
        write_bytes_atomic(tmp_path / "key", b"k", mode=0o600)
        write_bytes_atomic(tmp_path / "pub", b"p", mode=0o644)
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "key").stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "pub").stat().st_mode) == 0o644


def test_exclusive_refuses_an_existing_file_and_keeps_it(tmp_path):
    f = tmp_path / "key"
    write_bytes_atomic(f, b"first", exclusive=True)
    with pytest.raises(FileExistsError):
        write_bytes_atomic(f, b"second", exclusive=True)
    assert f.read_bytes() == b"first" and _leftovers(tmp_path) == []


def test_missing_directory_is_an_error_unless_asked_to_create_it(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_bytes_atomic(tmp_path / "no" / "f", b"x")
    write_bytes_atomic(tmp_path / "a" / "b" / "f", b"x", make_parents=True)
    assert (tmp_path / "a" / "b" / "f").read_bytes() == b"x"


def test_failure_while_writing_keeps_the_old_file(tmp_path, monkeypatch):
    f = tmp_path / "state.json"
    f.write_bytes(b"old")

    def boom(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError):
        write_bytes_atomic(f, b"new")
    assert f.read_bytes() == b"old" and _leftovers(tmp_path) == []
