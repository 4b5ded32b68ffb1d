"""Events: a fixed table of ids, a throttled emitter, a ring buffer and a rotating JSON-lines log.

Every rejection, override, mode change and fault raises one event (the F Prime / cFS
pattern: id, severity, time, argument, text). An event goes to three places:

- the in-memory ring buffer (:attr:`EventLog.recent`, the last ``ring_size`` events);
- the JSON-lines log file, one object per line, rotated at ``log_max_bytes``
  (``events.jsonl`` -> ``events.jsonl.1`` -> ... -> ``events.jsonl.N``)::

      {"t_unix": 1767225600.123456, "uptime_s": 12.5, "mission_time_s": 5730.0, "sat_id": 2,
       "id": 20, "name": "OVERRIDE", "severity": "WARNING", "arg": 1,
       "text": "battery_low: capture_0 -> charge", "decision_seq": 41, "rule": "battery_low"}

  (extra keys depend on the event; non-finite floats are written as strings);
- the bus as EOMARL_EVENT (``event_id``, ``severity``, ``arg``, 50-character ``text``), when
  at least as severe as ``bus_min_severity``.

Throttling is per id: ``burst`` events back to back, then at most ``per_id_rate_hz`` per
second; suppressed occurrences are counted (:attr:`EventLog.counts` counts all of them) and the
next event of that id that passes carries ``"suppressed": n``. Logging never raises: a log
file that cannot be written is closed and the failure counted (:attr:`EventLog.write_errors`).
"""

from __future__ import annotations

import enum
import io
import json
import math
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flight.config import EventsConfig
from interfaces.mavlink.codec import EventRecord
from interfaces.mavlink.dialect import Severity


class EventId(enum.IntEnum):
    """The runtime's event table (EOMARL_EVENT.event_id). The severity of each is in :data:`SEVERITY`."""

    STARTED = 1
    """The runtime is up; arg = sat_id; fields: address, policy, config."""
    STOPPED = 2
    """Clean shutdown; fields: the final counters."""
    STATE_RESTORED = 3
    """A state file was loaded; arg = the last decision_seq answered (-1: none)."""
    STATE_RESET = 4
    """The state file was unreadable: moved aside, starting without it."""
    STATE_WRITE_FAILED = 5
    """The state file could not be written (the runtime keeps running)."""
    PEER_NEW = 6
    """A new authenticated peer address; housekeeping now goes there too."""
    SAFE_MODE_ENTERED = 10
    """arg = EOMARL_SAFE_MODE_REASON."""
    SAFE_MODE_EXITED = 11
    """arg = the EOMARL_SAFE_MODE_REASON that was cleared."""
    OVERRIDE = 20
    """A supervisor rule replaced the policy's action; arg = :class:`flight.supervisor.Rule` value."""
    TELEMETRY_REJECTED = 30
    """A snapshot failed validation or was malformed/conflicting; arg = decision_seq (-1: unknown)."""
    SNAPSHOT_INCOMPLETE = 31
    """A decision request (SAT_STATE) whose snapshot never completed, or K below the spec's."""
    TELEMETRY_STALE = 32
    """A snapshot older than telemetry_max_age_s; arg = age [ms]."""
    LINK_LOST = 33
    """No valid snapshot for link_timeout_s; arg = silence [ms]."""
    SEQ_REJECTED = 34
    """A decision_seq already answered (duplicate) or older (out of order); arg = decision_seq."""
    WRONG_SATELLITE = 35
    """Telemetry for another satellite; arg = its sat_id."""
    EPOCH_RESET = 36
    """A new decision arrived under an epoch not newer than the last: the sender restarted its
    epoch counter, the assembler starts over; arg = the new epoch."""
    POLICY_FAULT = 40
    """The policy raised, returned NaN or an invalid action."""
    POLICY_OVERRUN = 41
    """policy.decide() exceeded policy_budget_s; arg = latency [us]."""
    DECISION_OVERRUN = 42
    """Datagram received -> command sent exceeded decision_budget_s; arg = latency [us]."""
    COMMAND_REJECTED = 50
    """The peer answered a TASK_COMMAND with REJECTED; arg = EOMARL_REJECT_REASON."""
    ACK_TIMEOUT = 51
    """A TASK_COMMAND was never acknowledged (after its re-sends); arg = decision_seq."""
    UNEXPECTED_ACK = 52
    """A COMMAND_ACK for no outstanding command, or malformed; arg = decision_seq."""
    COMMAND_RESENT = 53
    """A TASK_COMMAND was sent again (no ACK yet, or the peer asked again); arg = decision_seq."""
    FRAME_REJECTED = 60
    """The link dropped a frame (unsigned, bad signature, replay, malformed, unknown id); arg = msg id."""
    MESSAGE_IGNORED = 61
    """An authenticated message the runtime does not handle; arg = msg id."""
    SEND_FAILED = 62
    """A datagram could not be sent (or the socket failed)."""
    INTERNAL_ERROR = 63
    """An unexpected exception was caught at the top of the loop (a bug: the loop carries on)."""
    GROUND_COMMAND = 70
    """Safe mode commanded on/off by the operator; arg = 1 enter, 0 leave."""
    LINK_RESET = 71
    """A ground EOMARL_LINK_RESET was applied (or refused); arg = its flags (-1: refused)."""
    CLOCK_AHEAD = 64
    """Our signing clock runs ahead of the wall clock by more than peers accept; arg = seconds."""
    RATE_LIMITED = 65
    """Datagrams dropped by admission before parsing; arg = drops so far (throttled)."""
    INTENT_REJECTED = 66
    """A neighbour's intent refused: forged or replayed frame, old sequence number, expired claim;
    arg = its sender (-1: unknown)."""
    INTENT_YIELD = 67
    """A neighbour's accepted intent wins the conflict over this satellite's own capture in
    progress (the same target; :func:`interfaces.intent.claim_beats`): the vehicle should ask for a
    new decision, which will see the target claimed; arg = the neighbour's id."""
    STATE_FROM_BACKUP = 7
    """The state file was unusable; resumed from its backup generation (sequence floor kept)."""
    STATE_LOST = 8
    """The state file and its backup were unusable or missing after a previous run: safe mode
    (GROUND_COMMAND) until the ground releases it (fail safe)."""


SEVERITY: dict[EventId, Severity] = {
    EventId.STARTED: Severity.INFO,
    EventId.STOPPED: Severity.INFO,
    EventId.STATE_RESTORED: Severity.INFO,
    EventId.STATE_RESET: Severity.WARNING,
    EventId.STATE_WRITE_FAILED: Severity.ERROR,
    EventId.PEER_NEW: Severity.INFO,
    EventId.SAFE_MODE_ENTERED: Severity.CRITICAL,
    EventId.SAFE_MODE_EXITED: Severity.NOTICE,
    EventId.OVERRIDE: Severity.WARNING,
    EventId.TELEMETRY_REJECTED: Severity.WARNING,
    EventId.SNAPSHOT_INCOMPLETE: Severity.WARNING,
    EventId.TELEMETRY_STALE: Severity.WARNING,
    EventId.LINK_LOST: Severity.WARNING,
    EventId.SEQ_REJECTED: Severity.NOTICE,
    EventId.WRONG_SATELLITE: Severity.WARNING,
    EventId.EPOCH_RESET: Severity.NOTICE,
    EventId.POLICY_FAULT: Severity.ERROR,
    EventId.POLICY_OVERRUN: Severity.WARNING,
    EventId.DECISION_OVERRUN: Severity.NOTICE,
    EventId.COMMAND_REJECTED: Severity.WARNING,
    EventId.ACK_TIMEOUT: Severity.WARNING,
    EventId.UNEXPECTED_ACK: Severity.NOTICE,
    EventId.COMMAND_RESENT: Severity.INFO,
    EventId.FRAME_REJECTED: Severity.NOTICE,
    EventId.MESSAGE_IGNORED: Severity.DEBUG,
    EventId.SEND_FAILED: Severity.ERROR,
    EventId.INTERNAL_ERROR: Severity.ERROR,
    EventId.GROUND_COMMAND: Severity.NOTICE,
    EventId.LINK_RESET: Severity.NOTICE,
    EventId.CLOCK_AHEAD: Severity.WARNING,
    EventId.RATE_LIMITED: Severity.WARNING,
    EventId.INTENT_REJECTED: Severity.WARNING,
    EventId.INTENT_YIELD: Severity.INFO,
    EventId.STATE_FROM_BACKUP: Severity.WARNING,
    EventId.STATE_LOST: Severity.CRITICAL,
}
"""Severity of every event id."""


@dataclass(frozen=True)
class Event:
    """One emitted event (what the ring buffer holds)."""

    event_id: EventId
    severity: Severity
    t_unix: float
    uptime_s: float
    mission_time_s: float
    text: str
    arg: int
    fields: dict[str, Any]

    def to_json(self, sat_id: int) -> dict[str, Any]:
        """The JSON-lines record."""
        return {
            "t_unix": round(self.t_unix, 6),
            "uptime_s": round(self.uptime_s, 6),
            "mission_time_s": _jsonable(self.mission_time_s),
            "sat_id": sat_id,
            "id": int(self.event_id),
            "name": self.event_id.name,
            "severity": self.severity.name,
            "arg": self.arg,
            "text": self.text,
            **{k: _jsonable(v) for k, v in self.fields.items()},
        }


def _jsonable(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if value is None or isinstance(value, (bool, int, str)):
        return value
    try:  # numpy scalars and arrays
        return _jsonable(value.tolist())
    except AttributeError:
        return str(value)


class RotatingJsonLog:
    """Append-only JSON-lines file rotated by size; never raises on I/O errors (counts them)."""

    def __init__(self, path: Path | str, *, max_bytes: int, backups: int) -> None:
        self.path = Path(path)
        self.max_bytes = int(max_bytes)
        self.backups = int(backups)
        self.write_errors = 0
        self.last_error: str | None = None
        self._file: io.FileIO | None = None
        self._size = 0
        self._open()

    def _open(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | getattr(os, "O_CLOEXEC", 0), 0o640)
            self._file = os.fdopen(fd, "ab", buffering=0)
            self._size = os.fstat(fd).st_size
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        self.write_errors += 1
        self.last_error = f"{self.path}: {exc}"
        self.close()

    def _rotate(self) -> None:
        assert self._file is not None
        self._file.close()
        self._file = None
        try:
            if self.backups == 0:
                self.path.unlink(missing_ok=True)
            else:
                for i in range(self.backups - 1, 0, -1):
                    src = self.path.with_name(f"{self.path.name}.{i}")
                    if src.exists():
                        os.replace(src, self.path.with_name(f"{self.path.name}.{i + 1}"))
                os.replace(self.path, self.path.with_name(f"{self.path.name}.1"))
        except OSError as exc:
            self._fail(exc)
        self._open()

    def write(self, record: dict[str, Any]) -> None:
        """Append one record (one line); rotate first when it would exceed ``max_bytes``."""
        if self._file is None:
            return
        line = (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode("utf-8")
        try:
            if self._size > 0 and self._size + len(line) > self.max_bytes:
                self._rotate()
                if self._file is None:
                    return
            self._file.write(line)
            self._size += len(line)
        except (OSError, ValueError) as exc:
            self._fail(exc if isinstance(exc, OSError) else OSError(str(exc)))

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
            self._file = None


class EventLog:
    """Throttled event emitter feeding the ring buffer, the JSON-lines log and the bus.

    Args:
        sat_id: satellite index written in every record.
        config: the ``[events]`` table.
        path: the JSON-lines log file (None: no file).
        to_bus: called with an :class:`EventRecord` for each event that should go on the bus.
        monotonic, wall: clocks [s] (injectable for tests).
    """

    def __init__(
        self,
        sat_id: int,
        config: EventsConfig | None = None,
        *,
        path: Path | str | None = None,
        to_bus: Callable[[EventRecord], None] | None = None,
        monotonic: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.sat_id = int(sat_id)
        self.config = config or EventsConfig()
        self.to_bus = to_bus
        self.mission_time_s = 0.0
        """Mission time stamped on events (the runtime updates it from each snapshot) [s]."""
        self._monotonic, self._wall = monotonic, wall
        self._t0 = monotonic()
        self._ring: deque[Event] = deque(maxlen=self.config.ring_size)
        self._counts: dict[EventId, int] = {}
        self._suppressed: dict[EventId, int] = {}
        self._tokens: dict[EventId, tuple[float, float]] = {}
        self._bus_level = Severity[self.config.bus_min_severity]
        self._held: list[Event] | None = None
        self._file = (
            None
            if path is None
            else RotatingJsonLog(path, max_bytes=self.config.log_max_bytes, backups=self.config.log_backups)
        )

    @property
    def recent(self) -> tuple[Event, ...]:
        """The ring buffer, oldest first."""
        return tuple(self._ring)

    @property
    def counts(self) -> dict[str, int]:
        """Occurrences per event name, throttled ones included."""
        return {e.name: n for e, n in sorted(self._counts.items())}

    @property
    def write_errors(self) -> int:
        """Failed log-file writes (the file is then closed)."""
        return 0 if self._file is None else self._file.write_errors

    def _admit(self, event_id: EventId, now: float) -> bool:
        burst, rate = float(self.config.burst), self.config.per_id_rate_hz
        tokens, last = self._tokens.get(event_id, (burst, now))
        tokens = min(burst, tokens + (now - last) * rate)
        if tokens >= 1.0:
            self._tokens[event_id] = (tokens - 1.0, now)
            return True
        self._tokens[event_id] = (tokens, now)
        return False

    def emit(self, event_id: EventId, text: str, *, arg: int = 0, force: bool = False, **fields: Any) -> bool:
        """Raise an event; returns False when it was throttled (still counted).

        Args:
            event_id: which event.
            text: human-readable text (the bus carries its first 50 ASCII characters).
            arg: the event's integer argument (clamped to int32 on the bus).
            force: bypass throttling (mode changes, start/stop).
            fields: extra JSON keys for the log record.
        """
        now = self._monotonic()
        self._counts[event_id] = self._counts.get(event_id, 0) + 1
        if not force and not self._admit(event_id, now):
            self._suppressed[event_id] = self._suppressed.get(event_id, 0) + 1
            return False
        suppressed = self._suppressed.pop(event_id, 0)
        if suppressed:
            fields["suppressed"] = suppressed
        severity = SEVERITY[event_id]
        arg = max(-(1 << 31), min((1 << 31) - 1, int(arg)))
        event = Event(event_id, severity, self._wall(), now - self._t0, float(self.mission_time_s), text, arg, fields)
        self._ring.append(event)
        if self._held is not None:
            self._held.append(event)
        else:
            self._publish(event)
        return True

    def _publish(self, event: Event) -> None:
        if self._file is not None:
            self._file.write(event.to_json(self.sat_id))
        if self.to_bus is not None and event.severity <= self._bus_level:
            try:
                self.to_bus(
                    EventRecord(
                        self.sat_id, int(event.event_id), event.severity, event.mission_time_s, event.text, event.arg
                    )
                )
            except Exception:
                pass

    def hold(self) -> None:
        """Queue file writes and bus sends until :meth:`release` (keeps them off a latency path).

        Events are still counted and put in the ring buffer at once.
        """
        if self._held is None:
            self._held = []

    def release(self) -> None:
        """Write and send the events queued since :meth:`hold`."""
        held, self._held = self._held, None
        for event in held or ():
            self._publish(event)

    def close(self) -> None:
        """Close the log file."""
        if self._file is not None:
            self._file.close()
