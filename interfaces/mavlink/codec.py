"""Convert between the interfaces contract and eomarl MAVLink messages.

Telemetry
    One satellite's :class:`~interfaces.telemetry.SatelliteTelemetry` (batch shape ``()``)
    travels as four messages sharing one *epoch*: EOMARL_SAT_STATE (whose
    ``opportunities_epoch`` is the epoch), EOMARL_OPPORTUNITIES, EOMARL_STATION_WINDOW and
    EOMARL_ECLIPSE_WINDOW (:func:`telemetry_to_messages`). Times, energies and data volumes
    are doubles and round-trip exactly; priorities, wheel speeds and the wheel limit are
    float32 on the wire, so ``observation.encode()`` of the decoded telemetry equals that of
    the original exactly except the wheel-speed fractions, which agree to 1 float32 ulp
    (exact when the source already holds float32 values). ``+inf`` (no window) and NaN
    travel unchanged, so invalid telemetry is caught by the receiver's ``validate()``.

    :class:`TelemetryAssembler` collects received messages and returns a validated
    :class:`TelemetryFrame` only once all four parts of one epoch have arrived; parts of
    different epochs are never mixed. Epochs are uint32 compared with serial-number
    arithmetic (wrap-around safe). Superseded partial epochs and late parts are recorded as
    :class:`DroppedSnapshot`; malformed, conflicting or invalid snapshots raise
    :class:`~interfaces.mavlink.errors.TelemetryRejected`.

Tasking
    :class:`TaskCommand` / :class:`CommandAck` and their ``*_message`` / ``parse_*`` helpers.
    Actions use the spec's numbering (``interfaces.actions``: ``0..K-1`` capture, then
    downlink, desaturate, charge) in Python and the fixed K = 4 numbering of EOMARL_ACTION on
    the wire (:func:`action_to_wire`, :func:`action_from_wire`).

Housekeeping
    :class:`HealthReport` <-> EOMARL_HEALTH and :class:`EventRecord` <-> EOMARL_EVENT.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from interfaces.actions import DEFAULT_K, Action, action_count
from interfaces.errors import TelemetryError
from interfaces.mavlink.dialect import (
    EVENT_TEXT_BYTES,
    MAX_SLOTS,
    CommandResult,
    Mode,
    RejectReason,
    SafeModeReason,
    Severity,
    WireAction,
)
from interfaces.mavlink.errors import CodecError, CommandRejected, TelemetryRejected
from interfaces.mavlink.generated import eomarl as mavlink
from interfaces.mavlink.signing import LinkCounters
from interfaces.telemetry import SatelliteTelemetry

SAT_STATE = "EOMARL_SAT_STATE"
OPPORTUNITIES = "EOMARL_OPPORTUNITIES"
STATION_WINDOW = "EOMARL_STATION_WINDOW"
ECLIPSE_WINDOW = "EOMARL_ECLIPSE_WINDOW"
TELEMETRY_PARTS: tuple[str, ...] = (SAT_STATE, OPPORTUNITIES, STATION_WINDOW, ECLIPSE_WINDOW)
"""Message types that make up one telemetry snapshot."""

_U32 = 1 << 32
_I32_MIN, _I32_MAX = -(1 << 31), (1 << 31) - 1
_F32_MAX = float(np.finfo(np.float32).max)


# --------------------------------------------------------------------------- value checks


def _int(name: str, value: object, low: int, high: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise CodecError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    value = int(value)
    if not low <= value <= high:
        raise CodecError(f"{name} must be in [{low}, {high}], got {value}")
    return value


def _u8(name: str, value: object) -> int:
    return _int(name, value, 0, 255)


def _u16(name: str, value: object) -> int:
    return _int(name, value, 0, 0xFFFF)


def _u32(name: str, value: object) -> int:
    return _int(name, value, 0, _U32 - 1)


def _f64(name: str, value: object) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CodecError(f"{name} must be a real number, got {value!r}") from None


def _f32(name: str, value: object) -> float:
    v = _f64(name, value)
    if math.isfinite(v) and abs(v) > _F32_MAX:
        raise CodecError(f"{name} = {v!r} does not fit a float32 wire field (|x| <= {_F32_MAX:.3e})")
    return v


def _type_name(msg: object) -> str:
    return msg.get_type() if isinstance(msg, mavlink.MAVLink_message) else type(msg).__name__


def _array(tel: SatelliteTelemetry, name: str, shape: tuple[int, ...]) -> np.ndarray:
    value = np.asarray(getattr(tel, name))
    if value.shape != shape:
        raise CodecError(
            f"telemetry field {name!r} has shape {value.shape}, expected {shape} (one satellite)"
        )
    if value.dtype.kind not in "fiu":
        raise CodecError(f"telemetry field {name!r} must be numeric, got dtype {value.dtype}")
    return value


# --------------------------------------------------------------------------- telemetry encode


@dataclass(frozen=True)
class TelemetryFrame:
    """One complete telemetry snapshot of one satellite, with its link metadata."""

    sat_id: int
    """Satellite index in the constellation (0..255)."""
    epoch: int
    """Snapshot epoch shared by the four parts (uint32)."""
    decision_seq: int
    """The decision this telemetry is for (uint32); the TASK_COMMAND answering it repeats it."""
    mode: Mode
    """Operating mode reported in EOMARL_SAT_STATE."""
    telemetry: SatelliteTelemetry
    """The telemetry, batch shape ``()``."""


def telemetry_to_messages(
    tel: SatelliteTelemetry,
    *,
    sat_id: int,
    epoch: int,
    decision_seq: int,
    mode: Mode | int = Mode.NOMINAL,
) -> list[mavlink.MAVLink_message]:
    """Split one satellite's telemetry into SAT_STATE, OPPORTUNITIES, STATION_WINDOW, ECLIPSE_WINDOW.

    The telemetry is not validated here (fault injection may send impossible values on
    purpose; the receiver validates), only checked to be representable: batch shape ``()``,
    1..4 opportunity slots, integer target ids within int32, float32 fields within range.

    Raises:
        CodecError: a value the wire cannot carry.
    """
    sat_id = _u8("sat_id", sat_id)
    epoch = _u32("epoch", epoch)
    decision_seq = _u32("decision_seq", decision_seq)
    try:
        mode = Mode(mode)
    except ValueError:
        raise CodecError(f"mode must be one of {[m.name for m in Mode]}, got {mode!r}") from None
    ids = np.asarray(tel.target_id)
    if ids.ndim != 1 or not 1 <= ids.shape[0] <= MAX_SLOTS:
        raise CodecError(
            f"telemetry carries target slots of shape {ids.shape}; the wire carries (K,), 1 <= K <= 4"
        )
    k = int(ids.shape[0])
    ids = _array(tel, "target_id", (k,))
    if ids.dtype.kind not in "iu":
        raise CodecError(f"telemetry field 'target_id' must hold integers, got dtype {ids.dtype}")
    wheel = _array(tel, "wheel_speed_rad_s", (3,))
    scalar = {
        name: _array(tel, name, ())
        for name in (
            "battery_charge_j", "battery_capacity_j", "storage_bits", "storage_capacity_bits",
            "wheel_speed_limit_rad_s", "station_open_s", "station_close_s", "eclipse_start_s",
            "eclipse_end_s", "mission_time_s", "mission_duration_s",
        )
    }  # fmt: skip
    prio = _array(tel, "target_priority", (k,))
    t_open = _array(tel, "target_open_s", (k,))
    t_close = _array(tel, "target_close_s", (k,))
    pad = MAX_SLOTS - k
    state = mavlink.MAVLink_eomarl_sat_state_message(
        sat_id,
        _f64("mission_time_s", scalar["mission_time_s"]),
        _f64("mission_duration_s", scalar["mission_duration_s"]),
        _f64("battery_charge_j", scalar["battery_charge_j"]),
        _f64("battery_capacity_j", scalar["battery_capacity_j"]),
        _f64("storage_bits", scalar["storage_bits"]),
        _f64("storage_capacity_bits", scalar["storage_capacity_bits"]),
        [_f32(f"wheel_speed_rad_s[{i}]", w) for i, w in enumerate(wheel)],
        _f32("wheel_speed_limit_rad_s", scalar["wheel_speed_limit_rad_s"]),
        int(mode),
        decision_seq,
        epoch,
    )
    opportunities = mavlink.MAVLink_eomarl_opportunities_message(
        sat_id,
        epoch,
        k,
        [_int(f"target_id[{i}]", v, _I32_MIN, _I32_MAX) for i, v in enumerate(ids)] + [-1] * pad,
        [_f32(f"target_priority[{i}]", v) for i, v in enumerate(prio)] + [0.0] * pad,
        [_f64(f"target_open_s[{i}]", v) for i, v in enumerate(t_open)] + [0.0] * pad,
        [_f64(f"target_close_s[{i}]", v) for i, v in enumerate(t_close)] + [0.0] * pad,
    )
    station = mavlink.MAVLink_eomarl_station_window_message(
        sat_id, epoch, _f64("station_open_s", scalar["station_open_s"]),
        _f64("station_close_s", scalar["station_close_s"]),
    )  # fmt: skip
    eclipse = mavlink.MAVLink_eomarl_eclipse_window_message(
        sat_id, epoch, _f64("eclipse_start_s", scalar["eclipse_start_s"]),
        _f64("eclipse_end_s", scalar["eclipse_end_s"]),
    )  # fmt: skip
    return [state, opportunities, station, eclipse]


def frame_to_messages(frame: TelemetryFrame) -> list[mavlink.MAVLink_message]:
    """:func:`telemetry_to_messages` of a :class:`TelemetryFrame`."""
    return telemetry_to_messages(
        frame.telemetry,
        sat_id=frame.sat_id,
        epoch=frame.epoch,
        decision_seq=frame.decision_seq,
        mode=frame.mode,
    )


# --------------------------------------------------------------------------- telemetry decode


def _part_epoch(msg: mavlink.MAVLink_message) -> int:
    return int(msg.opportunities_epoch if msg.get_type() == SAT_STATE else msg.epoch)


def _f64_array(values: object) -> np.ndarray:
    return np.asarray(values, dtype=np.float64)


def _build_frame(parts: dict[str, mavlink.MAVLink_message]) -> TelemetryFrame:
    """Assemble the four parts (same sat_id and epoch) into a frame; TelemetryRejected if malformed."""
    st, op, sw, ew = (parts[name] for name in TELEMETRY_PARTS)
    sat_id, epoch = int(st.sat_id), int(st.opportunities_epoch)
    count = int(op.count)
    if not 1 <= count <= MAX_SLOTS:
        raise TelemetryRejected(
            f"EOMARL_OPPORTUNITIES.count must be in [1, {MAX_SLOTS}], got {count}",
            reason="malformed", sat_id=sat_id, epoch=epoch,
        )  # fmt: skip
    try:
        mode = Mode(int(st.mode))
    except ValueError:
        raise TelemetryRejected(
            f"EOMARL_SAT_STATE.mode {st.mode} is not an EOMARL_MODE",
            reason="malformed",
            sat_id=sat_id,
            epoch=epoch,
        ) from None
    tel = SatelliteTelemetry(
        battery_charge_j=_f64_array(st.battery_charge_j),
        battery_capacity_j=_f64_array(st.battery_capacity_j),
        storage_bits=_f64_array(st.storage_bits),
        storage_capacity_bits=_f64_array(st.storage_capacity_bits),
        wheel_speed_rad_s=_f64_array(st.wheel_speed_rad_s),
        wheel_speed_limit_rad_s=_f64_array(st.wheel_speed_limit_rad_s),
        target_id=np.asarray(op.target_id[:count], dtype=np.int64),
        target_priority=_f64_array(op.priority[:count]),
        target_open_s=_f64_array(op.open_s[:count]),
        target_close_s=_f64_array(op.close_s[:count]),
        station_open_s=_f64_array(sw.open_s),
        station_close_s=_f64_array(sw.close_s),
        eclipse_start_s=_f64_array(ew.start_s),
        eclipse_end_s=_f64_array(ew.end_s),
        mission_time_s=_f64_array(st.mission_time_s),
        mission_duration_s=_f64_array(st.mission_duration_s),
    )
    return TelemetryFrame(
        sat_id=sat_id, epoch=epoch, decision_seq=int(st.decision_seq), mode=mode, telemetry=tel
    )


def _serial_newer(a: int, b: int) -> bool:
    """True when uint32 epoch ``a`` is after ``b`` (RFC 1982 serial-number arithmetic)."""
    d = (a - b) % _U32
    return 0 < d < (1 << 31)


def _field_key(msg: mavlink.MAVLink_message) -> tuple[str, ...]:
    # repr() is exact for floats and makes NaN equal to NaN, so an identical re-send is a duplicate
    return tuple(repr(getattr(msg, f)) for f in msg.get_fieldnames())


@dataclass(frozen=True)
class DroppedSnapshot:
    """A snapshot the assembler gave up on without raising."""

    sat_id: int
    epoch: int
    reason: str
    """``"incomplete"`` (superseded by a newer epoch or evicted before all parts arrived) or
    ``"stale"`` (a part for an epoch not newer than the last completed one)."""
    missing: tuple[str, ...] = ()
    """Message types that never arrived (for ``"incomplete"``)."""


@dataclass
class AssemblerStats:
    """Counters of a :class:`TelemetryAssembler`."""

    completed: int = 0
    """Snapshots returned."""
    incomplete: int = 0
    """Partial epochs dropped."""
    stale: int = 0
    """Parts dropped because their epoch was not newer than the last completed one."""
    duplicates: int = 0
    """Identical re-sent parts ignored."""
    rejected: int = 0
    """Snapshots refused with TelemetryRejected (malformed, conflicting, invalid)."""
    ignored: int = 0
    """Messages that are not telemetry parts."""


class TelemetryAssembler:
    """Collects telemetry parts and yields a validated :class:`TelemetryFrame` per complete epoch.

    Feed every received message to :meth:`add`. Parts are grouped per ``(sat_id, epoch)``;
    when the fourth distinct part of a group arrives the group is decoded, validated with
    :meth:`SatelliteTelemetry.validate` and returned. Completing an epoch drops every older
    partial epoch of that satellite (reported in :attr:`dropped`, reason ``"incomplete"``);
    parts for an epoch not newer than the satellite's last completed one are dropped as
    ``"stale"``. At most ``max_pending`` partial epochs are kept per satellite (oldest
    evicted). A sender that restarts its epoch counter must be followed by :meth:`reset`.

    Args:
        sat_ids: satellites to accept (None: any); a part from another raises TelemetryRejected.
        max_pending: partial epochs kept per satellite (>= 1).
        history: how many :class:`DroppedSnapshot` records :attr:`dropped` keeps.
    """

    def __init__(
        self, *, sat_ids: Iterable[int] | None = None, max_pending: int = 4, history: int = 64
    ) -> None:
        if max_pending < 1:
            raise CodecError(f"max_pending must be >= 1, got {max_pending}")
        self._sat_ids = None if sat_ids is None else frozenset(int(s) for s in sat_ids)
        self._max_pending = int(max_pending)
        self._pending: dict[tuple[int, int], dict[str, mavlink.MAVLink_message]] = {}
        self._last: dict[int, int] = {}
        self._dropped: deque[DroppedSnapshot] = deque(maxlen=max(1, history))
        self._stats = AssemblerStats()

    @property
    def stats(self) -> AssemblerStats:
        """A snapshot of the counters."""
        return replace(self._stats)

    @property
    def dropped(self) -> tuple[DroppedSnapshot, ...]:
        """Recently dropped snapshots, oldest first."""
        return tuple(self._dropped)

    def last_epoch(self, sat_id: int) -> int | None:
        """Epoch of the last snapshot completed (returned or rejected) for ``sat_id``."""
        return self._last.get(sat_id)

    def pending(self) -> list[tuple[int, int, tuple[str, ...]]]:
        """Partial epochs: ``(sat_id, epoch, missing message types)``."""
        return [
            (s, e, tuple(p for p in TELEMETRY_PARTS if p not in parts))
            for (s, e), parts in self._pending.items()
        ]

    def reset(self, sat_id: int | None = None) -> None:
        """Forget pending parts and the last completed epoch (of one satellite, or all)."""
        if sat_id is None:
            self._pending.clear()
            self._last.clear()
            return
        for key in [k for k in self._pending if k[0] == sat_id]:
            del self._pending[key]
        self._last.pop(sat_id, None)

    def add(self, msg: mavlink.MAVLink_message) -> TelemetryFrame | None:
        """Take one received message; return the snapshot it completes, else None.

        Messages that are not telemetry parts are ignored (None).

        Raises:
            TelemetryRejected: the part is from an unexpected satellite (``wrong_satellite``),
                contradicts an already received part of the same epoch (``conflict``), or
                completes a snapshot that is malformed (``malformed``) or fails
                ``SatelliteTelemetry.validate()`` (``invalid``).
        """
        name = msg.get_type() if isinstance(msg, mavlink.MAVLink_message) else None
        if name not in TELEMETRY_PARTS:
            self._stats.ignored += 1
            return None
        sat, epoch = int(msg.sat_id), _part_epoch(msg)
        if self._sat_ids is not None and sat not in self._sat_ids:
            self._stats.rejected += 1
            raise TelemetryRejected(
                f"{name} from satellite {sat}, expected one of {sorted(self._sat_ids)}",
                reason="wrong_satellite", sat_id=sat, epoch=epoch,
            )  # fmt: skip
        last = self._last.get(sat)
        if last is not None and not _serial_newer(epoch, last):
            self._stats.stale += 1
            self._dropped.append(DroppedSnapshot(sat, epoch, "stale"))
            return None
        key = (sat, epoch)
        parts = self._pending.setdefault(key, {})
        if name in parts:
            if _field_key(parts[name]) == _field_key(msg):
                self._stats.duplicates += 1
                return None
            del self._pending[key]
            self._stats.rejected += 1
            raise TelemetryRejected(
                f"two different {name} messages for satellite {sat} epoch {epoch}",
                reason="conflict", sat_id=sat, epoch=epoch,
            )  # fmt: skip
        parts[name] = msg
        if len(parts) < len(TELEMETRY_PARTS):
            self._evict(sat)
            return None
        del self._pending[key]
        for older in [k for k in self._pending if k[0] == sat and _serial_newer(epoch, k[1])]:
            self._drop_incomplete(older)
        self._last[sat] = epoch
        try:
            frame = _build_frame(parts)
            frame.telemetry.validate()
        except TelemetryRejected:
            self._stats.rejected += 1
            raise
        except TelemetryError as exc:
            self._stats.rejected += 1
            raise TelemetryRejected(
                f"satellite {sat} epoch {epoch}: {exc}", reason="invalid", sat_id=sat, epoch=epoch
            ) from exc
        self._stats.completed += 1
        return frame

    def _evict(self, sat: int) -> None:
        keys = [k for k in self._pending if k[0] == sat]
        while len(keys) > self._max_pending:
            oldest = keys[0]
            for k in keys[1:]:
                if _serial_newer(oldest[1], k[1]):
                    oldest = k
            self._drop_incomplete(oldest)
            keys.remove(oldest)

    def _drop_incomplete(self, key: tuple[int, int]) -> None:
        parts = self._pending.pop(key)
        self._stats.incomplete += 1
        missing = tuple(p for p in TELEMETRY_PARTS if p not in parts)
        self._dropped.append(DroppedSnapshot(key[0], key[1], "incomplete", missing))


def messages_to_frame(
    messages: Sequence[mavlink.MAVLink_message], *, sat_ids: Iterable[int] | None = None
) -> TelemetryFrame:
    """Decode exactly one snapshot from its four parts (any order).

    Raises:
        TelemetryRejected: parts missing or from several epochs (``incomplete``), or as
            :meth:`TelemetryAssembler.add`.
    """
    assembler = TelemetryAssembler(sat_ids=sat_ids, max_pending=len(messages) + 1)
    frame = None
    for msg in messages:
        frame = assembler.add(msg) or frame
    if frame is None:
        pending = assembler.pending()
        raise TelemetryRejected(
            f"no complete telemetry snapshot in {len(messages)} messages; partial epochs: {pending}",
            reason="incomplete",
            sat_id=pending[0][0] if pending else None,
            epoch=pending[0][1] if pending else None,
        )
    return frame


# --------------------------------------------------------------------------- tasking


def action_to_wire(action: int, k: int = DEFAULT_K) -> WireAction:
    """Integer action of a spec with ``k`` slots (``interfaces.actions``) -> EOMARL_ACTION.

    Raises:
        CodecError: ``action`` is outside ``[0, K + 3)`` or ``k`` outside ``[1, 4]``.
    """
    k = _int("k", k, 1, MAX_SLOTS)
    a = _int("action", action, 0, action_count(k) - 1)
    if a < k:
        return WireAction(a)
    return WireAction(WireAction.DOWNLINK + (a - k))


def action_from_wire(wire: int, k: int = DEFAULT_K) -> int:
    """EOMARL_ACTION -> integer action of a spec with ``k`` slots.

    Raises:
        CodecError: ``wire`` is not an EOMARL_ACTION value valid for ``k`` slots.
    """
    k = _int("k", k, 1, MAX_SLOTS)
    w = _int("EOMARL_ACTION", wire, 0, 255)
    if w < k:
        return w
    if WireAction.DOWNLINK <= w <= WireAction.CHARGE:
        return k + (w - WireAction.DOWNLINK)
    raise CodecError(f"EOMARL_ACTION {w} is not a valid action for K = {k} capture slots")


@dataclass(frozen=True)
class TaskCommand:
    """The action chosen for one decision of one satellite (spec numbering)."""

    sat_id: int
    decision_seq: int
    action: int
    """Integer action id: ``0..K-1`` capture slot, then ``Action.index(K)`` for the others."""
    target_id: int = -1
    """For a capture, the target id expected in that slot (-1: not checked); -1 otherwise."""


def task_command_message(
    cmd: TaskCommand, *, k: int = DEFAULT_K, target_system: int = 0, target_component: int = 0
) -> mavlink.MAVLink_eomarl_task_command_message:
    """Build an EOMARL_TASK_COMMAND (``target_system``/``target_component``: MAVLink routing ids).

    Raises:
        CodecError: a field out of range.
    """
    wire = action_to_wire(cmd.action, k)
    target_id = _int("target_id", cmd.target_id, -1, _I32_MAX)
    if wire > WireAction.CAPTURE_3 and target_id != -1:
        raise CodecError(f"target_id must be -1 for the non-capture action {wire.name}, got {target_id}")
    return mavlink.MAVLink_eomarl_task_command_message(
        _u8("target_system", target_system),
        _u8("target_component", target_component),
        _u8("sat_id", cmd.sat_id),
        _u32("decision_seq", cmd.decision_seq),
        int(wire),
        target_id,
    )


def parse_task_command(
    msg: mavlink.MAVLink_message, *, k: int = DEFAULT_K, sat_id: int | None = None
) -> TaskCommand:
    """Decode and range-check a received EOMARL_TASK_COMMAND.

    Args:
        k: capture slots of the receiver's observation spec.
        sat_id: this satellite's index; a command naming another one is rejected.

    Raises:
        CodecError: ``msg`` is not an EOMARL_TASK_COMMAND.
        CommandRejected: its content is invalid; ``.reason`` is what the ACK should say
            (OUT_OF_RANGE, WRONG_SATELLITE).
    """
    if not isinstance(msg, mavlink.MAVLink_eomarl_task_command_message):
        raise CodecError(f"expected EOMARL_TASK_COMMAND, got {_type_name(msg)}")
    cmd_sat, seq = int(msg.sat_id), int(msg.decision_seq)
    if sat_id is not None and cmd_sat != sat_id:
        raise CommandRejected(
            f"command for satellite {cmd_sat} received by satellite {sat_id}",
            reason=RejectReason.WRONG_SATELLITE, sat_id=cmd_sat, decision_seq=seq,
        )  # fmt: skip
    try:
        action = action_from_wire(int(msg.action), k)
    except CodecError as exc:
        raise CommandRejected(
            str(exc), reason=RejectReason.OUT_OF_RANGE, sat_id=cmd_sat, decision_seq=seq
        ) from None
    target_id = int(msg.target_id)
    if target_id < -1 or (action >= k and target_id != -1):
        raise CommandRejected(
            f"target_id {target_id} is invalid for action {action}",
            reason=RejectReason.OUT_OF_RANGE, sat_id=cmd_sat, decision_seq=seq,
        )  # fmt: skip
    return TaskCommand(sat_id=cmd_sat, decision_seq=seq, action=action, target_id=target_id)


@dataclass(frozen=True)
class CommandAck:
    """Answer to a TASK_COMMAND. ``reason`` is NONE exactly when ``result`` is ACCEPTED."""

    sat_id: int
    decision_seq: int
    result: CommandResult
    reason: RejectReason = RejectReason.NONE
    executed_action: int = Action.CHARGE.index(DEFAULT_K)
    """What the satellite actually executes (spec numbering): the commanded action, or the fallback."""

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "result", CommandResult(self.result))
            object.__setattr__(self, "reason", RejectReason(self.reason))
        except ValueError as exc:
            raise CodecError(f"command ack: {exc}") from None
        if (self.result == CommandResult.ACCEPTED) != (self.reason == RejectReason.NONE):
            raise CodecError(f"command ack: result {self.result.name} with reason {self.reason.name}")

    @classmethod
    def accept(cls, cmd: TaskCommand) -> CommandAck:
        """The ACK accepting ``cmd`` (executed action = the commanded one)."""
        return cls(cmd.sat_id, cmd.decision_seq, CommandResult.ACCEPTED, RejectReason.NONE, cmd.action)

    @classmethod
    def reject(cls, sat_id: int, decision_seq: int, reason: RejectReason, executed_action: int) -> CommandAck:
        """An ACK rejecting a command for ``reason``; the satellite runs ``executed_action`` instead."""
        return cls(sat_id, decision_seq, CommandResult.REJECTED, reason, executed_action)


def command_ack_message(ack: CommandAck, *, k: int = DEFAULT_K) -> mavlink.MAVLink_eomarl_command_ack_message:
    """Build an EOMARL_COMMAND_ACK. Raises CodecError for a field out of range."""
    return mavlink.MAVLink_eomarl_command_ack_message(
        _u8("sat_id", ack.sat_id),
        _u32("decision_seq", ack.decision_seq),
        int(ack.result),
        int(ack.reason),
        int(action_to_wire(ack.executed_action, k)),
    )


def parse_command_ack(msg: mavlink.MAVLink_message, *, k: int = DEFAULT_K) -> CommandAck:
    """Decode a received EOMARL_COMMAND_ACK. Raises CodecError for a wrong type or invalid content."""
    if not isinstance(msg, mavlink.MAVLink_eomarl_command_ack_message):
        raise CodecError(f"expected EOMARL_COMMAND_ACK, got {_type_name(msg)}")
    return CommandAck(
        sat_id=int(msg.sat_id),
        decision_seq=int(msg.decision_seq),
        result=int(msg.result),  # type: ignore[arg-type]  # converted and checked in __post_init__
        reason=int(msg.reason),  # type: ignore[arg-type]
        executed_action=action_from_wire(int(msg.executed_action), k),
    )


# --------------------------------------------------------------------------- housekeeping


def _us(name: str, seconds: float) -> int:
    v = _f64(name, seconds)
    if not v >= 0:
        raise CodecError(f"{name} must be >= 0 s, got {v!r}")
    return min(round(v * 1e6), _U32 - 1)  # saturate at ~71.6 min


@dataclass(frozen=True)
class HealthReport:
    """Housekeeping of the runtime (EOMARL_HEALTH); latencies in s, counters wrap at 2^32 on the wire."""

    sat_id: int
    mode: Mode
    safe_mode_reason: SafeModeReason
    uptime_s: float
    policy_latency_last_s: float = 0.0
    policy_latency_p50_s: float = 0.0
    policy_latency_p99_s: float = 0.0
    decisions: int = 0
    overrides: int = 0
    deadline_overruns: int = 0
    commands_rejected: int = 0
    link: LinkCounters = field(default_factory=LinkCounters)
    """Receive counters of the endpoint (``sent`` is not transmitted)."""
    rx_rate_limited: int = 0
    """Datagrams dropped by the per-source rate limit before any parsing."""
    decision_latency_p99_s: float = 0.0
    """Kernel receive time of the snapshot datagram -> command handed to the socket, p99 [s]."""
    decision_latency_max_s: float = 0.0


def health_message(report: HealthReport) -> mavlink.MAVLink_eomarl_health_message:
    """Build an EOMARL_HEALTH (latencies rounded to 1 us, saturating). Raises CodecError when out of range."""
    try:
        mode, reason = Mode(report.mode), SafeModeReason(report.safe_mode_reason)
    except ValueError as exc:
        raise CodecError(f"health report: {exc}") from None
    counts = {n: _int(n, getattr(report, n), 0, 1 << 63) % _U32
              for n in ("decisions", "overrides", "deadline_overruns", "commands_rejected")}  # fmt: skip
    rx = report.link.health_fields()
    return mavlink.MAVLink_eomarl_health_message(
        _u8("sat_id", report.sat_id),
        int(mode),
        int(reason),
        _f64("uptime_s", report.uptime_s),
        _us("policy_latency_last_s", report.policy_latency_last_s),
        _us("policy_latency_p50_s", report.policy_latency_p50_s),
        _us("policy_latency_p99_s", report.policy_latency_p99_s),
        counts["decisions"],
        counts["overrides"],
        counts["deadline_overruns"],
        counts["commands_rejected"],
        rx["rx_accepted"],
        rx["rx_unsigned"],
        rx["rx_bad_signature"],
        rx["rx_replay"],
        rx["rx_malformed"],
        rx["rx_unknown_id"],
        rx_future=rx["rx_future"],
        rx_rate_limited=_int("rx_rate_limited", report.rx_rate_limited, 0, 1 << 63) % _U32,
        decision_latency_p99_us=_us("decision_latency_p99_s", report.decision_latency_p99_s),
        decision_latency_max_us=_us("decision_latency_max_s", report.decision_latency_max_s),
    )


def parse_health(msg: mavlink.MAVLink_message) -> HealthReport:
    """Decode a received EOMARL_HEALTH. Raises CodecError for a wrong type or unknown enum values."""
    if not isinstance(msg, mavlink.MAVLink_eomarl_health_message):
        raise CodecError(f"expected EOMARL_HEALTH, got {_type_name(msg)}")
    try:
        mode, reason = Mode(int(msg.mode)), SafeModeReason(int(msg.safe_mode_reason))
    except ValueError as exc:
        raise CodecError(f"EOMARL_HEALTH: {exc}") from None
    return HealthReport(
        sat_id=int(msg.sat_id),
        mode=mode,
        safe_mode_reason=reason,
        uptime_s=float(msg.uptime_s),
        policy_latency_last_s=msg.policy_latency_last_us * 1e-6,
        policy_latency_p50_s=msg.policy_latency_p50_us * 1e-6,
        policy_latency_p99_s=msg.policy_latency_p99_us * 1e-6,
        decisions=int(msg.decisions),
        overrides=int(msg.overrides),
        deadline_overruns=int(msg.deadline_overruns),
        commands_rejected=int(msg.commands_rejected),
        link=LinkCounters(
            accepted=int(msg.rx_accepted),
            unsigned=int(msg.rx_unsigned),
            bad_signature=int(msg.rx_bad_signature),
            replay=int(msg.rx_replay),
            malformed=int(msg.rx_malformed),
            unknown_id=int(msg.rx_unknown_id),
            future=int(msg.rx_future),
        ),
        rx_rate_limited=int(msg.rx_rate_limited),
        decision_latency_p99_s=msg.decision_latency_p99_us * 1e-6,
        decision_latency_max_s=msg.decision_latency_max_us * 1e-6,
    )


@dataclass(frozen=True)
class EventRecord:
    """An event (EOMARL_EVENT). ``text`` is ASCII, at most 50 characters on the wire."""

    sat_id: int
    event_id: int
    severity: Severity
    mission_time_s: float
    text: str
    arg: int = 0


def event_message(event: EventRecord) -> mavlink.MAVLink_eomarl_event_message:
    """Build an EOMARL_EVENT; non-ASCII characters become ``?`` and the text is cut to 50 bytes."""
    try:
        severity = Severity(event.severity)
    except ValueError as exc:
        raise CodecError(f"event: {exc}") from None
    if not isinstance(event.text, str):
        raise CodecError(f"event text must be a str, got {type(event.text).__name__}")
    text = event.text.encode("ascii", errors="replace")[:EVENT_TEXT_BYTES]
    return mavlink.MAVLink_eomarl_event_message(
        _u8("sat_id", event.sat_id),
        _u16("event_id", event.event_id),
        int(severity),
        _f64("mission_time_s", event.mission_time_s),
        _int("arg", event.arg, _I32_MIN, _I32_MAX),
        text,
    )


def parse_event(msg: mavlink.MAVLink_message) -> EventRecord:
    """Decode a received EOMARL_EVENT. Raises CodecError for a wrong type or an unknown severity."""
    if not isinstance(msg, mavlink.MAVLink_eomarl_event_message):
        raise CodecError(f"expected EOMARL_EVENT, got {_type_name(msg)}")
    try:
        severity = Severity(int(msg.severity))
    except ValueError as exc:
        raise CodecError(f"EOMARL_EVENT: {exc}") from None
    return EventRecord(
        sat_id=int(msg.sat_id),
        event_id=int(msg.event_id),
        severity=severity,
        mission_time_s=float(msg.mission_time_s),
        text=str(msg.text),
        arg=int(msg.arg),
    )
