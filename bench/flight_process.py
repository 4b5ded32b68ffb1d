"""A real ``python -m flight`` process for the flight benchmarks, started the same way by each."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def bench_env() -> dict[str, str]:
    """The environment of a benchmark's child process: this checkout importable, one OpenMP thread."""
    return dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")


def start_flight(key_file: Path, config: Path, *args: str) -> tuple[subprocess.Popen, str, int]:
    """Start satellite 0's ``python -m flight`` on a free loopback UDP port with link key ``key_file``,
    flight config ``config`` and the further ``args`` (the policy, ...), and wait for its
    ``listening on HOST:PORT`` line on stderr.

    Returns (the process, HOST, PORT); a process that prints anything else is killed and its
    stderr raised as a RuntimeError.
    """
    cmd = [sys.executable, "-m", "flight", *args, "--sat-id", "0", "--connect", "udpin:127.0.0.1:0"]
    cmd += ["--key", str(key_file), "--config", str(config)]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=bench_env(), stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()
    if "listening on" not in line:
        proc.kill()
        raise RuntimeError(f"flight process did not start: {line}{proc.stderr.read()}")
    host, port = line.strip().rsplit(":", 2)[-2:]
    return proc, host, int(port)
