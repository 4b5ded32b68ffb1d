"""MAVLink 2 signing: key files, a monotonic signing clock and a strict, signed UDP endpoint.

Key files
    A key file holds the 32-byte shared secret either as exactly 32 raw bytes, or as 64
    hexadecimal characters (surrounding ASCII whitespace, e.g. a trailing newline, is
    ignored). :func:`load_key` refuses a file that is missing, not a regular file, not owned
    by the current user, readable/writable by group or others or executable (anything wider
    than ``0600``), of the wrong length, or all zero (an all-zero key means "signing off" in
    MAVLink's SETUP_SIGNING). :func:`write_key_file` creates one with mode ``0600``.
    :func:`key_from_passphrase` derives the key the way MAVProxy's ``signing key PASSPHRASE``
    command and Mission Planner do (SHA-256 of the passphrase).

Signing timestamps
    MAVLink 2 signatures carry a 48-bit timestamp in 10 us units since 2015-01-01T00:00:00Z
    that must strictly increase per stream. :class:`SigningClock` hands out timestamps that
    follow the wall clock (never simulation time), never go backwards, and optionally
    survive restarts via a small JSON state file holding a *reservation*: a value above every
    timestamp handed out so far, rewritten (atomically) only when it is about to be reached.

Endpoint
    :class:`MavLink2Endpoint` wraps the generated ``MAVLink`` object. Every outgoing frame
    is signed; every incoming frame must carry a valid signature with a fresh timestamp.
    There is deliberately **no** ``allow_unsigned_callback`` (pymavlink also consults it for
    frames whose signature is *bad*, so any whitelisted message type could be forged).
    Rejected frames come back from pymavlink as ``BAD_DATA``/``UNKNOWN_*`` pseudo-messages;
    the endpoint filters them out, classifies each one (:class:`FrameRejection`) and counts
    it in :class:`LinkCounters`. Input bytes never make it raise.

    Two weaknesses of pymavlink 2.4.50's own ``check_signature`` are fixed by the endpoint's
    subclass: it recorded a stream's timestamp *before* checking the signature (one forged
    frame with a far-future timestamp then blocked the genuine stream, and forged frames
    could grow the stream table without bound), and its "new stream at most a minute old"
    test compared against the local signing timestamp, which is 0 until the first frame is
    sent (so a recorded command replayed right after a restart was accepted). It also drops
    frames that claim the endpoint's own system and component id: with one key shared by
    both ends, a frame of ours reflected back would otherwise verify.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import json
import os
import secrets
import select
import socket
import stat
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Literal

from interfaces.mavlink.errors import LinkError, SigningError
from interfaces.mavlink.generated import eomarl as mavlink

KEY_BYTES = 32
"""Length of a MAVLink 2 signing key [bytes]."""
SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01T00:00:00Z as a Unix time [s]: the origin of MAVLink signing timestamps."""
TIMESTAMP_UNITS_PER_S = 100_000
"""Signing timestamps count 10 us units."""
MAX_TIMESTAMP = (1 << 48) - 1
"""Largest signing timestamp the 48-bit field can carry [10 us]."""
NEW_STREAM_WINDOW = 60 * TIMESTAMP_UNITS_PER_S
"""A stream never seen before is refused when its timestamp is more than this behind ours [10 us] (1 min)."""
SIGNATURE_BLOCK_BYTES = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
"""link_id (1) + timestamp (6) + signature (6) [bytes]."""
_MAX_KEY_FILE_BYTES = 1024
_MAX_UDP_PAYLOAD = 65507
_STATE_FORMAT = "eomarl-signing-clock"

Address = tuple[str, int]
"""A UDP address ``(host, port)``."""


# --------------------------------------------------------------------------- key files


def validate_key(key: bytes) -> bytes:
    """Return ``key`` as ``bytes`` if it is a usable 32-byte signing key; SigningError otherwise."""
    if not isinstance(key, (bytes, bytearray, memoryview)):
        raise SigningError(f"a signing key must be {KEY_BYTES} bytes, got {type(key).__name__}")
    key = bytes(key)
    if len(key) != KEY_BYTES:
        raise SigningError(f"a signing key must be {KEY_BYTES} bytes, got {len(key)}")
    if key == bytes(KEY_BYTES):
        raise SigningError("the all-zero signing key is refused (it means 'signing disabled' in MAVLink)")
    return key


def parse_key(data: bytes, *, source: str = "signing key") -> bytes:
    """Decode key-file content: exactly 32 raw bytes, or 64 hex characters (whitespace around ignored)."""
    if len(data) == KEY_BYTES:
        return validate_key(data)
    text = data.strip(b" \t\r\n")
    if len(text) == 2 * KEY_BYTES:
        try:
            return validate_key(bytes.fromhex(text.decode("ascii")))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningError(
        f"{source}: expected {KEY_BYTES} raw bytes or {2 * KEY_BYTES} hex characters, "
        f"found {len(data)} bytes that are neither"
    )


def load_key(path: Path | str) -> bytes:
    """Load a 32-byte signing key from ``path`` (raw or hex, see the module docstring).

    Raises:
        SigningError: the file is missing or unreadable, not a regular file, not owned by the
            current user, has permissions wider than ``0600``, or its content is not a key.
    """
    path = Path(path)
    try:
        # O_NONBLOCK: a FIFO planted at the key path must not hang us (no effect on regular files)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise SigningError(f"signing key file {path} does not exist") from None
    except OSError as exc:
        raise SigningError(f"cannot open signing key file {path}: {exc.strerror}") from None
    try:
        st = os.fstat(fd)  # fstat the opened file: no race between check and read
        if not stat.S_ISREG(st.st_mode):
            raise SigningError(f"signing key file {path} is not a regular file")
        mode = stat.S_IMODE(st.st_mode)
        if mode & ~0o600:
            raise SigningError(
                f"signing key file {path} has permissions {mode:04o}, wider than 0600; run: chmod 600 {path}"
            )
        if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
            raise SigningError(
                f"signing key file {path} is owned by uid {st.st_uid}, not by uid {os.geteuid()}"
            )
        data = os.read(fd, _MAX_KEY_FILE_BYTES + 1)
    except OSError as exc:
        raise SigningError(f"cannot read signing key file {path}: {exc.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > _MAX_KEY_FILE_BYTES:
        raise SigningError(f"signing key file {path} is far too large to be a key")
    return parse_key(data, source=f"signing key file {path}")


def write_key_file(
    path: Path | str,
    key: bytes | None = None,
    *,
    fmt: Literal["hex", "raw"] = "hex",
    overwrite: bool = False,
) -> bytes:
    """Write ``key`` (default: 32 fresh random bytes) to ``path`` with mode ``0600``; return the key.

    ``fmt="hex"`` writes 64 hex characters and a newline, ``fmt="raw"`` the 32 bytes. Without
    ``overwrite`` an existing file is an error; with it the file is replaced atomically, so a
    reader never sees a partial or world-readable key.
    """
    key = secrets.token_bytes(KEY_BYTES) if key is None else validate_key(key)
    if fmt == "hex":
        data = (key.hex() + "\n").encode("ascii")
    elif fmt == "raw":
        data = key
    else:
        raise SigningError(f"key file format must be 'hex' or 'raw', got {fmt!r}")
    path = Path(path)
    target = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp") if overwrite else path
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o600)
    except FileExistsError:
        raise SigningError(
            f"signing key file {path} already exists (pass overwrite=True to replace it)"
        ) from None
    except OSError as exc:
        raise SigningError(f"cannot create signing key file {path}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o600)  # exactly 0600 whatever the umask
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if overwrite:
            os.replace(target, path)
    except OSError as exc:
        if overwrite:
            target.unlink(missing_ok=True)
        raise SigningError(f"cannot write signing key file {path}: {exc.strerror}") from None
    return key


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy derives from ``signing key PASSPHRASE``: SHA-256 of the UTF-8 passphrase."""
    if not isinstance(passphrase, str) or not passphrase:
        raise SigningError("a signing passphrase must be a non-empty string")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def signature_valid(frame: bytes | bytearray, key: bytes) -> bool:
    """True when ``frame`` (a whole signed MAVLink 2 frame) carries a correct signature for ``key``.

    Only the cryptographic check: timestamps (replay) are the receiver's business.
    """
    if len(frame) < mavlink.HEADER_LEN_V2 + 2 + SIGNATURE_BLOCK_BYTES:
        return False
    expected = hashlib.sha256(key + bytes(frame[:-6])).digest()[:6]
    return hmac.compare_digest(expected, bytes(frame[-6:]))


# --------------------------------------------------------------------------- signing clock


def wall_timestamp(unix_time_s: float) -> int:
    """Convert a Unix time [s] to a MAVLink signing timestamp [10 us since 2015-01-01] (0 before 2015)."""
    return max(0, int((unix_time_s - SIGNING_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S))


class SigningClock:
    """Source of strictly increasing MAVLink 2 signing timestamps [10 us since 2015-01-01].

    Each :meth:`next` value is ``max(previous + 1, wall clock, floor)``. With ``state_path``
    the clock keeps a reservation on disk: every value handed out is below the stored one,
    which is pushed ``reserve_s`` ahead (one atomic write) whenever it is reached. A restarted
    clock resumes at the stored reservation, so it never reuses a timestamp even when the
    wall clock went backwards across the restart. At most one file write per ``reserve_s``
    seconds of wall time.

    Args:
        state_path: JSON state file (created on first use). None: no persistence.
        reserve_s: how far ahead of use the reservation is pushed [s] (> 0).
        time_source: Unix wall clock [s]; injectable for tests.

    Raises:
        SigningError: the state file exists but is unreadable or malformed.
    """

    def __init__(
        self,
        state_path: Path | str | None = None,
        *,
        reserve_s: float = 30.0,
        time_source: Callable[[], float] = time.time,
    ) -> None:
        if not reserve_s > 0:
            raise SigningError(f"reserve_s must be > 0, got {reserve_s!r}")
        self._state_path = None if state_path is None else Path(state_path)
        self._reserve = max(1, int(reserve_s * TIMESTAMP_UNITS_PER_S))
        self._time = time_source
        self._lock = threading.Lock()
        self._next = 0
        self._reserved = 0
        if self._state_path is not None:
            self._next = self._reserved = self._read_state(self._state_path)

    @property
    def state_path(self) -> Path | None:
        """The state file, or None when the clock is not persisted."""
        return self._state_path

    @property
    def reserved(self) -> int:
        """Current on-disk reservation [10 us] (0 without a state file)."""
        return self._reserved

    def wall(self) -> int:
        """The wall clock as a signing timestamp [10 us]."""
        return wall_timestamp(self._time())

    def peek(self) -> int:
        """The value :meth:`next` would return now (without a floor), without consuming it [10 us]."""
        return max(self._next, self.wall())

    def next(self, floor: int = 0) -> int:
        """Hand out a timestamp greater than every previous one, >= the wall clock and >= ``floor`` [10 us].

        Raises:
            SigningError: the 48-bit timestamp space is exhausted, or the reservation cannot be persisted.
        """
        with self._lock:
            ts = max(self._next, self.wall(), int(floor))
            if ts >= MAX_TIMESTAMP:
                raise SigningError(f"signing timestamp {ts} exceeds the 48-bit MAVLink field")
            if self._state_path is not None and ts >= self._reserved:
                reserved = min(ts + 1 + self._reserve, MAX_TIMESTAMP)
                self._write_state(self._state_path, reserved)
                self._reserved = reserved
            self._next = ts + 1
            return ts

    @staticmethod
    def _read_state(path: Path) -> int:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return 0
        except (OSError, UnicodeDecodeError) as exc:
            raise SigningError(f"cannot read signing clock state {path}: {exc}") from None
        try:
            data = json.loads(text)
            value = data["reserved_timestamp_10us"]
            ok = (
                data.get("format") == _STATE_FORMAT and isinstance(value, int) and 0 <= value <= MAX_TIMESTAMP
            )
        except (ValueError, TypeError, KeyError, AttributeError):
            ok = False
        if not ok:
            raise SigningError(
                f"signing clock state {path} is malformed; expected "
                f'{{"format": "{_STATE_FORMAT}", "reserved_timestamp_10us": <int>}}'
            )
        return value

    @staticmethod
    def _write_state(path: Path, reserved: int) -> None:
        blob = json.dumps({"format": _STATE_FORMAT, "version": 1, "reserved_timestamp_10us": reserved})
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o600)
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(blob + "\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except OSError as exc:
            raise SigningError(f"cannot persist signing clock state {path}: {exc.strerror}") from None


# --------------------------------------------------------------------------- endpoint


class FrameRejection(enum.Enum):
    """Why an incoming frame was dropped."""

    UNSIGNED = "unsigned"
    """No signature (MAVLink 1 frames are always unsigned)."""
    BAD_SIGNATURE = "bad_signature"
    """Signed, but the signature does not verify with our key (wrong key, tampered frame)."""
    REPLAY = "replay"
    """Valid signature, but the timestamp is not newer than the stream's last, a new stream is
    stale, or the frame claims our own system and component id (reflected back at us)."""
    MALFORMED = "malformed"
    """Not a frame: garbage prefix, bad CRC, bad flags or length, truncated frame."""
    UNKNOWN_ID = "unknown_id"
    """A well-framed message whose id is not in the eomarl dialect (not checked further)."""


@dataclass(frozen=True)
class Rejection:
    """One dropped frame: what was wrong and what little could be read from its header."""

    reason: FrameRejection
    detail: str
    size: int
    """Bytes dropped."""
    msg_id: int | None = None
    src_system: int | None = None
    src_component: int | None = None


@dataclass
class LinkCounters:
    """Frame counters of an endpoint since it was created (plain ints; HEALTH fields wrap at 2^32)."""

    sent: int = 0
    accepted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replay: int = 0
    malformed: int = 0
    unknown_id: int = 0

    @property
    def rejected(self) -> int:
        """All dropped frames."""
        return self.unsigned + self.bad_signature + self.replay + self.malformed + self.unknown_id

    def health_fields(self) -> dict[str, int]:
        """The ``rx_*`` fields of EOMARL_HEALTH (each modulo 2^32)."""
        return {f"rx_{f.name}": getattr(self, f.name) % (1 << 32) for f in fields(self) if f.name != "sent"}


def _header_ids(frame: bytes) -> tuple[int | None, int | None, int | None]:
    """(msg_id, src_system, src_component) from a frame's header, when it has one."""
    if len(frame) >= mavlink.HEADER_LEN_V2 and frame[0] == mavlink.PROTOCOL_MARKER_V2:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16), frame[5], frame[6]
    if len(frame) >= mavlink.HEADER_LEN_V1 and frame[0] == mavlink.PROTOCOL_MARKER_V1:
        return frame[5], frame[3], frame[4]
    return None, None, None


def _is_signed_v2(frame: bytes) -> bool:
    return (
        len(frame) >= 3
        and frame[0] == mavlink.PROTOCOL_MARKER_V2
        and bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)
    )


class _NoDirectWrites:
    """The ``file`` of the wrapped MAVLink object: its ``*_send`` helpers must not bypass the endpoint."""

    def write(self, buf: bytes) -> None:
        raise LinkError(
            "MavLink2Endpoint.mav.*_send() is not supported: build the message with mav.*_encode() "
            "(or interfaces.mavlink.codec) and pass it to MavLink2Endpoint.send()"
        )


class _StrictMAVLink(mavlink.MAVLink):
    """The generated MAVLink parser with a signature check that verifies before it records anything."""

    def __init__(self, *args: object, reference_timestamp: Callable[[], int], **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._reference_timestamp = reference_timestamp

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:  # noqa: N803
        key = self.signing.secret_key
        if key is None or not signature_valid(msgbuf, key):
            return False
        if (srcSystem, srcComponent) == (self.srcSystem, self.srcComponent):
            return False  # our own frame reflected back at us (both ends share the key)
        link_id = msgbuf[-13]
        timestamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (link_id, srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream)
        if last is not None:
            if timestamp <= last:
                return False
        elif timestamp + NEW_STREAM_WINDOW < max(self.signing.timestamp, self._reference_timestamp()):
            return False
        self.signing.stream_timestamps[stream] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True


def _check_u8(name: str, value: int, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 255:
        raise LinkError(f"{name} must be an integer in [{low}, 255], got {value!r}")
    return value


class MavLink2Endpoint:
    """A signed MAVLink 2 endpoint of the eomarl dialect over a UDP socket you own (or none).

    Outgoing frames are signed with ``key``/``link_id`` and timestamps from ``clock``. Incoming
    bytes are parsed with the generated ``parse_buffer`` (robust mode); only messages with a
    valid, fresh signature are returned, everything else is classified, counted and dropped.

    Args:
        key: 32-byte shared secret (see :func:`load_key`).
        src_system: our MAVLink system id (1..255).
        src_component: our MAVLink component id (0..255).
        link_id: signing link id of our outgoing stream (0..255).
        sock: a UDP socket for :meth:`send`/:meth:`poll`; None for bytes-only use
            (:meth:`pack`/:meth:`decode`). The caller keeps ownership (and closes it).
        peer: default destination of :meth:`send`. None: reply to the source of the last
            authenticated datagram (unauthenticated traffic never redirects us).
        clock: signing timestamp source (default: an unpersisted :class:`SigningClock`).
        on_reject: called with every :class:`Rejection` (e.g. to raise an EOMARL_EVENT).
        history: how many recent rejections :attr:`rejections` keeps.

    Raises:
        SigningError: bad key.
        LinkError: bad ids, or the process runs with ``MAV_IGNORE_CRC`` set.
    """

    def __init__(
        self,
        key: bytes,
        *,
        src_system: int,
        src_component: int,
        link_id: int = 0,
        sock: socket.socket | None = None,
        peer: Address | None = None,
        clock: SigningClock | None = None,
        on_reject: Callable[[Rejection], None] | None = None,
        history: int = 64,
    ) -> None:
        key = validate_key(key)
        _check_u8("src_system", src_system, low=1)
        _check_u8("src_component", src_component)
        _check_u8("link_id", link_id)
        if mavlink.MAVLINK_IGNORE_CRC:
            raise LinkError(
                "MAV_IGNORE_CRC is set in the environment: refusing to run a link without CRC checks"
            )
        self._clock = clock if clock is not None else SigningClock()
        self._mav = _StrictMAVLink(
            _NoDirectWrites(), src_system, src_component, reference_timestamp=self._clock.peek
        )
        self._mav.robust_parsing = True
        sig = self._mav.signing
        sig.secret_key = key
        sig.link_id = link_id
        sig.sign_outgoing = True
        sig.allow_unsigned_callback = None  # never: it is consulted for bad signatures too
        self._sock = sock
        self._peer = peer
        self._last_peer: Address | None = None
        self._on_reject = on_reject
        self._counters = LinkCounters()
        self._rejections: deque[Rejection] = deque(maxlen=max(1, history))
        self._lock = threading.RLock()

    # -- properties ---------------------------------------------------------

    @property
    def mav(self) -> mavlink.MAVLink:
        """The generated ``MAVLink`` object: use its ``*_encode`` methods to build messages."""
        return self._mav

    @property
    def sock(self) -> socket.socket | None:
        """The socket passed in (owned by the caller)."""
        return self._sock

    @property
    def clock(self) -> SigningClock:
        """The signing timestamp source."""
        return self._clock

    @property
    def peer(self) -> Address | None:
        """Where :meth:`send` goes without ``addr``: the fixed peer, else the last authenticated source."""
        return self._peer if self._peer is not None else self._last_peer

    @property
    def counters(self) -> LinkCounters:
        """A snapshot of the frame counters."""
        with self._lock:
            return replace(self._counters)

    @property
    def rejections(self) -> tuple[Rejection, ...]:
        """The most recent rejections, oldest first."""
        with self._lock:
            return tuple(self._rejections)

    def fileno(self) -> int:
        """The socket's file descriptor (for ``select``/``selectors``)."""
        return self._require_sock().fileno()

    # -- sending ------------------------------------------------------------

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        """Sign and serialise ``msg`` into one MAVLink 2 frame (no I/O).

        Raises:
            LinkError: not a packable dialect message, or a field value the wire cannot carry.
            SigningError: the signing clock cannot advance or persist.
        """
        if not isinstance(msg, mavlink.MAVLink_message) or isinstance(
            msg, (mavlink.MAVLink_bad_data, mavlink.MAVLink_unknown)
        ):
            raise LinkError(f"can only pack eomarl dialect messages, got {type(msg).__name__}")
        with self._lock:
            sig = self._mav.signing
            sig.timestamp = self._clock.next(sig.timestamp)
            try:
                frame = msg.pack(self._mav)
            except (struct.error, OverflowError, TypeError, ValueError, IndexError, AttributeError) as exc:
                raise LinkError(f"cannot pack {msg.get_type()}: {exc}") from exc
            self._mav.seq = (self._mav.seq + 1) % 256
            self._counters.sent += 1
            return frame

    def send(self, msg: mavlink.MAVLink_message, addr: Address | None = None) -> int:
        """Sign ``msg`` and send it as one datagram to ``addr`` (default :attr:`peer`); return bytes sent."""
        return self.send_bytes(self.pack(msg), addr)

    def send_many(self, msgs: Iterable[mavlink.MAVLink_message], addr: Address | None = None) -> int:
        """Sign ``msgs`` and send them back to back in **one** datagram; return bytes sent.

        Use it for the four parts of a telemetry snapshot: UDP then delivers all or none.

        Raises:
            LinkError: as :meth:`pack`, or the datagram would exceed 65507 bytes.
        """
        data = b"".join(self.pack(m) for m in msgs)
        if len(data) > _MAX_UDP_PAYLOAD:
            raise LinkError(f"{len(data)} bytes do not fit one UDP datagram ({_MAX_UDP_PAYLOAD} max)")
        return self.send_bytes(data, addr)

    def send_bytes(self, frame: bytes, addr: Address | None = None) -> int:
        """Send already packed bytes to ``addr`` (default :attr:`peer`, else the connected address)."""
        sock = self._require_sock()
        target = addr if addr is not None else self.peer
        try:
            return sock.sendto(frame, target) if target is not None else sock.send(frame)
        except OSError as exc:
            where = target if target is not None else "the connected peer (no peer address known yet)"
            raise LinkError(f"sending {len(frame)} bytes to {where} failed: {exc}") from exc

    # -- receiving ----------------------------------------------------------

    def decode(
        self, data: bytes | bytearray | memoryview, *, datagram: bool = True
    ) -> list[mavlink.MAVLink_message]:
        """Parse received bytes; return the authenticated messages, count and drop everything else.

        Never raises for any byte content. With ``datagram`` (UDP) a frame cut off at the end of
        ``data`` is dropped as malformed; without it (a byte stream) it waits for more bytes.

        Raises:
            LinkError: ``data`` is not bytes-like.
        """
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise LinkError(f"decode() takes bytes, got {type(data).__name__}")
        accepted: list[mavlink.MAVLink_message] = []
        rejected: list[Rejection] = []
        with self._lock:
            try:
                parsed = self._mav.parse_buffer(bytes(data)) or []
            except Exception as exc:  # robust parsing should make this unreachable; never propagate
                parsed = []
                rejected.append(Rejection(FrameRejection.MALFORMED, f"parser error: {exc!r}", len(data)))
                self._reset_parser()
            for msg in parsed:
                rejection = self._classify(msg)
                if rejection is None:
                    accepted.append(msg)
                else:
                    rejected.append(rejection)
            if datagram and self._mav.buf_len() > 0:
                left = bytes(self._mav.buf[self._mav.buf_index :])
                rejected.append(
                    Rejection(
                        FrameRejection.MALFORMED,
                        "truncated frame at end of datagram",
                        len(left),
                        *_header_ids(left),
                    )
                )
                self._reset_parser()
            self._counters.accepted += len(accepted)
            for r in rejected:
                setattr(self._counters, r.reason.value, getattr(self._counters, r.reason.value) + 1)
                self._rejections.append(r)
        if self._on_reject is not None:
            for r in rejected:
                self._on_reject(r)
        return accepted

    def poll_with_source(
        self, timeout_s: float = 0.0, max_datagrams: int = 256, bufsize: int = 65535
    ) -> list[tuple[mavlink.MAVLink_message, Address]]:
        """Read the datagrams waiting on the socket (waiting up to ``timeout_s`` [s] for the first).

        Returns the authenticated messages with the address each came from. A datagram with at
        least one authenticated message makes its source the reply address (:attr:`peer`).

        Raises:
            LinkError: no socket, or a socket error other than "connection refused".
        """
        sock = self._require_sock()
        out: list[tuple[mavlink.MAVLink_message, Address]] = []
        try:
            if timeout_s > 0 and not select.select([sock], [], [], timeout_s)[0]:
                return out
            flags = getattr(socket, "MSG_DONTWAIT", 0)
            for _ in range(max_datagrams):
                if not flags and not select.select([sock], [], [], 0)[0]:
                    break
                try:
                    data, addr = sock.recvfrom(bufsize, flags)
                except BlockingIOError:
                    break
                msgs = self.decode(data, datagram=True)
                if msgs:
                    self._last_peer = addr
                    out.extend((m, addr) for m in msgs)
        except ConnectionRefusedError:
            pass  # ICMP port unreachable from an earlier send: the peer is not up yet
        except OSError as exc:
            raise LinkError(f"receiving on {sock!r} failed: {exc}") from exc
        return out

    def poll(self, timeout_s: float = 0.0, max_datagrams: int = 256) -> list[mavlink.MAVLink_message]:
        """Like :meth:`poll_with_source`, messages only."""
        return [m for m, _ in self.poll_with_source(timeout_s, max_datagrams)]

    # -- internals ----------------------------------------------------------

    def _require_sock(self) -> socket.socket:
        if self._sock is None:
            raise LinkError("this endpoint has no socket (it was created for pack()/decode() only)")
        return self._sock

    def _reset_parser(self) -> None:
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def _classify(self, msg: mavlink.MAVLink_message) -> Rejection | None:
        if isinstance(msg, mavlink.MAVLink_bad_data):
            frame = bytes(msg.data)
            ids = _header_ids(frame)
            if msg.reason == "Invalid signature":
                if not _is_signed_v2(frame):
                    return Rejection(FrameRejection.UNSIGNED, "frame is not signed", len(frame), *ids)
                key = self._mav.signing.secret_key
                if key is not None and signature_valid(frame, key):
                    if ids[1:] == (self._mav.srcSystem, self._mav.srcComponent):
                        detail = "reflected frame: it claims our own system and component id"
                        return Rejection(FrameRejection.REPLAY, detail, len(frame), *ids)
                    return Rejection(
                        FrameRejection.REPLAY, "signing timestamp is not fresh", len(frame), *ids
                    )
                return Rejection(FrameRejection.BAD_SIGNATURE, "signature does not verify", len(frame), *ids)
            return Rejection(FrameRejection.MALFORMED, str(msg.reason), len(frame), *ids)
        if isinstance(msg, mavlink.MAVLink_unknown):
            frame = bytes(msg.data)
            ids = _header_ids(frame)
            return Rejection(
                FrameRejection.UNKNOWN_ID,
                f"message id {ids[0]} is not in the eomarl dialect",
                len(frame),
                *ids,
            )
        if not msg.get_signed():  # unreachable with a key set and no unsigned callback; belt and braces
            frame = bytes(msg.get_msgbuf())
            return Rejection(FrameRejection.UNSIGNED, "frame is not signed", len(frame), *_header_ids(frame))
        return None


def udp_socket(bind: Address | None = None) -> socket.socket:
    """A new IPv4 UDP socket, bound to ``bind`` when given (the caller owns and closes it)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if bind is not None:
        try:
            sock.bind(bind)
        except OSError as exc:
            sock.close()
            raise LinkError(f"cannot bind UDP socket to {bind}: {exc}") from exc
    return sock


def make_link(
    key_file: Path | str,
    *,
    src_system: int,
    src_component: int,
    link_id: int = 0,
    sock: socket.socket | None = None,
    peer: Address | None = None,
    state_file: Path | str | None = None,
    reserve_s: float = 30.0,
    on_reject: Callable[[Rejection], None] | None = None,
) -> MavLink2Endpoint:
    """Build a :class:`MavLink2Endpoint` from a key file and an optional signing-clock state file.

    Raises:
        SigningError: the key file or state file is refused (see :func:`load_key`, :class:`SigningClock`).
        LinkError: bad ids.
    """
    clock = SigningClock(state_file, reserve_s=reserve_s)
    return MavLink2Endpoint(
        load_key(key_file),
        src_system=src_system,
        src_component=src_component,
        link_id=link_id,
        sock=sock,
        peer=peer,
        clock=clock,
        on_reject=on_reject,
    )
