"""``eomarl-flight --check``: verify what the runtime will need without changing anything.

The state file and its backup are read (never moved aside or rewritten), and the state
directory, the event log and the signing-clock file must be writable by this process
(``os.access``: no file is created; a read-only mount counts as not writable).
"""

from __future__ import annotations

import os
from pathlib import Path

from flight.state import StateStore


def writable(path: Path, what: str) -> str | None:
    """None when ``path`` can be written (or created in its directory), else the problem."""
    if path.exists():
        if path.is_dir():
            return f"{what} {path} is a directory"
        return None if os.access(path, os.W_OK) else f"{what} {path} is not writable"
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        return f"{what} {path}: directory {parent} does not exist"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"{what} {path}: directory {parent} is not writable"
    return None


def preflight(
    sat_id: int, *, state_file: Path | None, event_log: Path | None, signing_state: Path | None
) -> tuple[list[str], str]:
    """Problems found (empty: ready to run) and a one-line summary of the state the runtime would resume.

    Raises:
        StateError: a state file of another satellite, or one that cannot be read.
    """
    problems: list[str] = []
    summary = "no state file"
    if state_file is not None:
        store = StateStore(state_file, sat_id, evidence=() if signing_state is None else (signing_state,))
        for path, what in ((state_file, "state file"), (store.backup, "state backup")):
            if path is not None and (problem := writable(path, what)) is not None:
                problems.append(problem)
        loaded = store.load(read_only=True)
        st = loaded.state
        if loaded.lost:
            summary = f"state lost ({loaded.problem}): would start in safe mode GROUND_COMMAND"
        elif loaded.restored:
            source = "backup" if loaded.from_backup else "state file"
            summary = f"resumes from {source} after decision {st.last_decision_seq}, mode {st.mode.name}"
        else:
            summary = "fresh state"
    for path, what in ((event_log, "event log"), (signing_state, "signing state")):
        if path is not None and (problem := writable(path, what)) is not None:
            problems.append(problem)
    return problems, summary
