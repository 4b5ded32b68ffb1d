"""The runtime state file: what a restarted process needs to resume (atomic JSON).

Content (``format`` and ``version`` are checked on load)::

    {"format": "eomarl-flight-state", "version": 1, "sat_id": 2,
     "last_decision_seq": 41,                      # last decision answered (null: none yet)
     "last_command": {"decision_seq": 41, "action": 6, "target_id": -1, "acked": true},
     "mode": "SAFE", "safe_mode_reason": "LINK_LOSS",
     "boots": 3, "decisions_total": 1234, "updated_unix": 1767225600.5}

A restarted runtime rejects every ``decision_seq`` not newer than ``last_decision_seq``
(counted, event SEQ_REJECTED), can re-send ``last_command`` when the peer asks for that
decision again, and comes back in the mode it left (safe mode survives a restart; its
recovery rules then apply as usual).

Writes go to a temporary file in the same directory which is then renamed over the state
file (``os.replace``: readers see the old or the new content, never a torn file), with an
optional ``fsync`` of the file and the directory for power-loss safety. The runtime writes
after each command is sent, off the telemetry -> command latency path.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from flight.errors import StateError
from interfaces.mavlink.dialect import Mode, SafeModeReason

STATE_FORMAT = "eomarl-flight-state"
STATE_VERSION = 1
_MAX_STATE_BYTES = 64 * 1024
_U32 = 1 << 32


@dataclass(frozen=True)
class LastCommand:
    """The last TASK_COMMAND sent (spec action numbering)."""

    decision_seq: int
    action: int
    target_id: int = -1
    acked: bool = False


@dataclass(frozen=True)
class RuntimeState:
    """What survives a restart."""

    sat_id: int
    last_decision_seq: int | None = None
    last_command: LastCommand | None = None
    mode: Mode = Mode.NOMINAL
    safe_mode_reason: SafeModeReason = SafeModeReason.NONE
    boots: int = 0
    decisions_total: int = 0
    updated_unix: float = field(default=0.0, compare=False)

    def to_json(self) -> dict[str, Any]:
        """The file content."""
        return {
            "format": STATE_FORMAT,
            "version": STATE_VERSION,
            "sat_id": self.sat_id,
            "last_decision_seq": self.last_decision_seq,
            "last_command": None if self.last_command is None else asdict(self.last_command),
            "mode": self.mode.name,
            "safe_mode_reason": self.safe_mode_reason.name,
            "boots": self.boots,
            "decisions_total": self.decisions_total,
            "updated_unix": self.updated_unix,
        }

    @classmethod
    def from_json(cls, data: Any, *, source: str = "state") -> RuntimeState:
        """Parse file content; ValueError naming the field when it is malformed."""
        if not isinstance(data, dict):
            raise ValueError(f"{source}: expected a JSON object")
        if data.get("format") != STATE_FORMAT:
            raise ValueError(f"{source}: format is {data.get('format')!r}, expected {STATE_FORMAT!r}")
        if data.get("version") != STATE_VERSION:
            raise ValueError(f"{source}: version {data.get('version')!r} is not {STATE_VERSION}")

        def integer(name: str, value: Any, low: int, high: int) -> int:
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise ValueError(f"{source}: {name} must be an integer in [{low}, {high}], got {value!r}")
            return value

        seq = data.get("last_decision_seq")
        seq = None if seq is None else integer("last_decision_seq", seq, 0, _U32 - 1)
        last = data.get("last_command")
        command = None
        if last is not None:
            if not isinstance(last, dict):
                raise ValueError(f"{source}: last_command must be an object or null")
            command = LastCommand(
                decision_seq=integer("last_command.decision_seq", last.get("decision_seq"), 0, _U32 - 1),
                action=integer("last_command.action", last.get("action"), 0, 255),
                target_id=integer("last_command.target_id", last.get("target_id", -1), -1, (1 << 31) - 1),
                acked=bool(last.get("acked", False)),
            )
        try:
            mode = Mode[data.get("mode", "NOMINAL")]
            reason = SafeModeReason[data.get("safe_mode_reason", "NONE")]
        except (KeyError, TypeError):
            raise ValueError(
                f"{source}: unknown mode {data.get('mode')!r} / reason {data.get('safe_mode_reason')!r}"
            ) from None
        updated = data.get("updated_unix", 0.0)
        return cls(
            sat_id=integer("sat_id", data.get("sat_id"), 0, 255),
            last_decision_seq=seq,
            last_command=command,
            mode=mode,
            safe_mode_reason=reason,
            boots=integer("boots", data.get("boots", 0), 0, 1 << 62),
            decisions_total=integer("decisions_total", data.get("decisions_total", 0), 0, 1 << 62),
            updated_unix=float(updated) if isinstance(updated, (int, float)) and math.isfinite(updated) else 0.0,
        )


@dataclass
class LoadResult:
    """What :meth:`StateStore.load` found."""

    state: RuntimeState
    restored: bool
    """True when a valid state file was read."""
    moved_aside: Path | None = None
    """Where an unreadable state file was moved (None if it was fine or absent)."""
    problem: str | None = None
    """Why it was moved aside."""


class StateStore:
    """Loads and atomically rewrites the state file of one satellite.

    Args:
        path: the state file (None: keep state in memory only).
        sat_id: the satellite this process runs; a file of another satellite is refused.
        fsync: fsync the file and its directory on every write.
    """

    def __init__(self, path: Path | str | None, sat_id: int, *, fsync: bool = False) -> None:
        self.path = None if path is None else Path(path)
        self.sat_id = int(sat_id)
        self.fsync = bool(fsync)
        self.writes = 0
        self.write_errors = 0

    def load(self) -> LoadResult:
        """Read the state file.

        A missing file gives a fresh state. An unreadable or malformed one is renamed to
        ``<name>.corrupt-<unix time>`` and a fresh state returned (the runtime raises an event;
        a satellite must not be bricked by a torn file).

        Raises:
            StateError: the file belongs to another satellite, or a corrupt file cannot be moved aside.
        """
        fresh = RuntimeState(sat_id=self.sat_id)
        if self.path is None:
            return LoadResult(fresh, restored=False)
        try:
            with open(self.path, "rb") as f:
                blob = f.read(_MAX_STATE_BYTES + 1)
        except FileNotFoundError:
            return LoadResult(fresh, restored=False)
        except OSError as exc:
            raise StateError(f"cannot read state file {self.path}: {exc.strerror}") from None
        try:
            if len(blob) > _MAX_STATE_BYTES:
                raise ValueError(f"{self.path}: larger than {_MAX_STATE_BYTES} bytes")
            state = RuntimeState.from_json(json.loads(blob.decode("utf-8")), source=str(self.path))
        except (ValueError, UnicodeDecodeError) as exc:
            aside = self.path.with_name(f"{self.path.name}.corrupt-{int(time.time())}")
            try:
                os.replace(self.path, aside)
            except OSError as move_exc:
                raise StateError(
                    f"state file {self.path} is unreadable ({exc}) and cannot be moved aside: {move_exc.strerror}"
                ) from None
            return LoadResult(fresh, restored=False, moved_aside=aside, problem=str(exc))
        if state.sat_id != self.sat_id:
            raise StateError(
                f"state file {self.path} belongs to satellite {state.sat_id}, this runtime is satellite "
                f"{self.sat_id}; give each satellite its own --state-file"
            )
        return LoadResult(state, restored=True)

    def save(self, state: RuntimeState) -> bool:
        """Atomically replace the state file; False (and counted) when it cannot be written."""
        if self.path is None:
            return True
        blob = (json.dumps(state.to_json(), separators=(",", ":")) + "\n").encode("utf-8")
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o600)
            try:
                os.write(fd, blob)
                if self.fsync:
                    os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, self.path)
            if self.fsync:
                dfd = os.open(self.path.parent, os.O_RDONLY)
                try:
                    os.fsync(dfd)
                finally:
                    os.close(dfd)
        except OSError:
            self.write_errors += 1
            return False
        self.writes += 1
        return True
