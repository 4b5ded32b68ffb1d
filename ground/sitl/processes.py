"""Start, kill, restart and stop the ``eomarl-flight`` OS processes of a SITL mission.

No flight process outlives the harness:

- the harness stops them itself (SIGTERM, then SIGKILL) on completion, error, Ctrl-C and
  SIGTERM (:func:`terminate_raises` turns SIGTERM/SIGHUP/SIGINT into an exception, so ``finally``
  runs; one that lands while numba compiles is raised as soon as the compiler has returned);
- every flight process of a mission is in one process group of its own (out of the terminal's
  foreground group, so Ctrl-C reaches only the harness, which then stops them in order), and
  :meth:`ProcessGroup.kill` sweeps the whole group at the end;
- on Linux each one asks the kernel for a parent-death signal (``prctl(PR_SET_PDEATHSIG,
  SIGKILL)`` between fork and exec): when the harness dies without cleaning up (SIGKILL, a
  crash), the kernel kills its flight processes. The signal follows the *thread* that started
  the process, so start them from the thread that lives as long as the mission (run_mission
  does everything from its calling thread).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType

from ground.sitl.errors import HarnessTerminated

_PR_SET_PDEATHSIG = 1


#: Top-level packages whose Python code runs inside callbacks from native code (numba compiles
#: through LLVM, which calls back into Python via ctypes): an exception raised there cannot
#: unwind through the native frames (CPython ignores it and the compiler then crashes, SIGSEGV).
_NATIVE_CALLBACK_PACKAGES = frozenset({"numba", "llvmlite"})
#: How long a signal that arrived inside such code waits before it is delivered again [s].
REDELIVER_AFTER_S = 0.05


def _inside_native_callback(frame: FrameType | None) -> bool:
    """True if any frame on the stack belongs to a package of :data:`_NATIVE_CALLBACK_PACKAGES`."""
    while frame is not None:
        if str(frame.f_globals.get("__name__", "")).partition(".")[0] in _NATIVE_CALLBACK_PACKAGES:
            return True
        frame = frame.f_back
    return False


def _stop_exception(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else HarnessTerminated(signum)


@contextlib.contextmanager
def terminate_raises() -> Iterator[None]:
    """Within the block (main thread only), SIGTERM/SIGHUP raise :class:`HarnessTerminated` and
    SIGINT raises :class:`KeyboardInterrupt`.

    A signal that arrives while the simulator's JIT compiler is running (Python code called back
    from LLVM, which cannot carry an exception) is not raised there: it is delivered again every
    :data:`REDELIVER_AFTER_S` until the stack has left the compiler, so the exception always
    unwinds through Python frames and the ``finally`` blocks run. A signal still deferred when the
    block ends normally is raised on the way out.
    """
    active = threading.Event()
    active.set()
    deferred: dict[int, threading.Timer] = {}  # signal -> the one timer that will deliver it again

    def redeliver(signum: int) -> None:
        deferred.pop(signum, None)
        if active.is_set():
            os.kill(os.getpid(), signum)

    def handler(signum: int, frame: FrameType | None) -> None:
        if not _inside_native_callback(frame):
            raise _stop_exception(signum)
        if signum not in deferred:
            timer = threading.Timer(REDELIVER_AFTER_S, redeliver, (signum,))
            timer.daemon = True
            deferred[signum] = timer
            timer.start()

    sigs = [signal.SIGTERM, signal.SIGINT] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    previous = {s: signal.signal(s, handler) for s in sigs}
    try:
        yield
    finally:
        active.clear()
        for timer in list(deferred.values()):
            timer.cancel()
        for s, h in previous.items():
            signal.signal(s, h)
    if deferred:
        raise _stop_exception(next(iter(deferred)))


def parent_death_hook(sig: int = signal.SIGKILL) -> Callable[[], None] | None:
    """A ``preexec_fn`` that makes the child get ``sig`` when its parent dies (Linux; else None).

    If the parent already died between fork and the ``prctl`` call, the child signals itself.
    """
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    parent = os.getpid()

    def hook() -> None:
        if prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
        if os.getppid() != parent:
            os.kill(os.getpid(), sig)

    return hook


def process_running(pid: int) -> bool:
    """True while ``pid`` is a live process (a zombie waiting to be reaped counts as gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    except OSError:
        return True
    return stat.rsplit(")", 1)[-1].split()[0] not in ("Z", "X")


@dataclass
class ProcessGroup:
    """The process group(s) of a mission's flight processes (a new one only if the first emptied)."""

    pgid: int | None = None
    pgids: list[int] = field(default_factory=list)

    def popen(self, cmd: list[str], **kwargs) -> subprocess.Popen:
        """Start ``cmd`` in the group, with the parent-death signal."""
        hook = parent_death_hook()
        if self.pgid is not None:
            try:
                return subprocess.Popen(cmd, process_group=self.pgid, preexec_fn=hook, **kwargs)
            except PermissionError:  # every member exited: the group is gone
                self.pgid = None
        proc = subprocess.Popen(cmd, process_group=0, preexec_fn=hook, **kwargs)
        self.pgid = proc.pid
        self.pgids.append(proc.pid)
        return proc

    def kill(self) -> None:
        """SIGKILL whatever is left in the group(s)."""
        for pgid in self.pgids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pgid, signal.SIGKILL)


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
    group: ProcessGroup | None = None
    """The mission's process group (None: a group of its own)."""
    launcher: list[str] | None = None
    """The flight program to run (default ``[sys.executable, "-m", "flight"]``); e.g. an installed
    tarball's ``.../venv/bin/eomarl-flight`` (deployment verification)."""

    def command(self) -> list[str]:
        launcher = self.launcher or [sys.executable, "-m", "flight"]
        return [
            *launcher,
            *self.policy_args,
            "--sat-id",
            str(self.sat_id),
            "--connect",
            f"udpin:127.0.0.1:{self.port}",
            "--key",
            str(self.key_file),
            "--state-file",
            str(self.state_file),
            "--event-log",
            str(self.event_log),
        ]

    def start(self) -> None:
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        log = self.stderr_log.open("ab")
        if self.group is None:
            self.group = ProcessGroup()
        try:
            self.proc = self.group.popen(self.command(), stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env)
        finally:
            log.close()
        self.pids.append(self.proc.pid)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def freeze(self) -> None:
        """SIGSTOP: the process keeps what it has received but runs no further (until killed)."""
        if self.alive():
            self.proc.send_signal(signal.SIGSTOP)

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
