"""What produced a run: source revision, library versions and the machine.

Recorded under ``"provenance"`` in a run's ``config.json`` (next to the
:class:`ground.rl.train.RunConfig` fields, which alone define the run and its hash) and in
``summary.json`` (the session that finished the run, e.g. after a resume)::

    {"git": {"commit": "470fade...", "dirty": false},       # absent outside a git checkout
     "libraries": {"numpy": "2.3.4", "torch": "2.13.0+cpu", ...},  # null: not installed
     "machine": {"cpu": "AMD EPYC ...", "cores": 2, "os": "Linux-6.1...", "python": "3.11.13",
                 "hostname": "..."},
     "created_utc": "2026-12-16T03:55:00Z"}

Nothing here raises: a missing ``git`` binary, a tree that is not a checkout or an
unreadable ``/proc/cpuinfo`` leave the corresponding entry out.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path

PROVENANCE_KEY = "provenance"
TRACKED_LIBRARIES = ("numpy", "torch", "gymnasium", "pettingzoo", "onnx", "onnxruntime")
_REPO_ROOT = Path(__file__).resolve().parents[2]


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_state(repo: str | Path = _REPO_ROOT) -> dict | None:
    """``{"commit": sha, "dirty": bool}`` of the checkout holding ``repo``; None outside a git checkout.

    ``dirty``: tracked files differ from the commit (untracked files do not count).
    """
    repo = Path(repo)
    if not repo.is_dir():
        return None
    commit = _git(["rev-parse", "HEAD"], repo)
    if not commit:
        return None
    status = _git(["status", "--porcelain", "--untracked-files=no"], repo)
    return {"commit": commit, "dirty": bool(status)}


def library_versions(names: tuple[str, ...] = TRACKED_LIBRARIES) -> dict[str, str | None]:
    """Installed version of each distribution (None where it is not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine_info() -> dict:
    """CPU model, logical cores usable by this process, OS, Python version and host name."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 0
    return {
        "cpu": cpu_model(),
        "cores": cores,
        "os": platform.platform(),
        "python": platform.python_version(),
        "hostname": platform.node(),
    }


def collect(repo: str | Path = _REPO_ROOT) -> dict:
    """The full provenance record (see the module docstring)."""
    out: dict = {}
    git = git_state(repo)
    if git is not None:
        out["git"] = git
    out["libraries"] = library_versions()
    out["machine"] = machine_info()
    out["created_utc"] = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return out
