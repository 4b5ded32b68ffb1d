"""Start, kill, restart and stop the ``eomarl-flight`` OS processes of a SITL mission."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class FlightProcess:
    """One satellite's flight runtime process (its port, key, state file and log stay fixed)."""

    sat_id: int
    port: int
    key_file: Path
    state_file: Path
    event_log: Path
    stderr_log: Path
    policy_args: list[str]
    proc: subprocess.Popen | None = None
    restarts: int = 0
    pids: list[int] = field(default_factory=list)
    launcher: list[str] | None = None
    """The flight program to run (default ``[sys.executable, "-m", "flight"]``); e.g. an installed
    tarball's ``.../venv/bin/eomarl-flight`` (deployment verification)."""

    def command(self) -> list[str]:
        launcher = self.launcher or [sys.executable, "-m", "flight"]
        return [*launcher, *self.policy_args, "--sat-id", str(self.sat_id),
                "--connect", f"udpin:127.0.0.1:{self.port}", "--key", str(self.key_file),
                "--state-file", str(self.state_file), "--event-log", str(self.event_log)]

    def start(self) -> None:
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        log = self.stderr_log.open("ab")
        self.proc = subprocess.Popen(self.command(), stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env,
                                     start_new_session=True)
        log.close()
        self.pids.append(self.proc.pid)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL (the fault): no clean shutdown, the state file is what survives."""
        if self.alive():
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=10)

    def restart(self) -> None:
        self.kill()
        self.restarts += 1
        self.start()

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM and wait (clean shutdown); SIGKILL if it does not exit in time. Returns the exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        return self.proc.returncode
