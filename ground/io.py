"""Crash-safe file output: write to a temporary file in the same directory, fsync, rename."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from interfaces import fileio


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Atomically replace ``path`` with ``data`` (a reader sees the old or the new file, never half);
    parent directories are created."""
    fileio.write_bytes_atomic(path, data, make_parents=True)


def write_json_atomic(path: str | Path, obj) -> None:
    """Atomically write ``obj`` as indented JSON."""
    write_bytes_atomic(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def pid_alive(pid: int) -> bool:
    """True while a process with this pid exists (also when it belongs to another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def replace_dir(tmp: Path, out: Path) -> None:
    """Rename the finished directory ``tmp`` onto ``out`` (same file system); an old ``out`` is moved
    aside, then deleted."""
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        shutil.rmtree(old, ignore_errors=True)
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    fileio.fsync_directory(out.parent)
