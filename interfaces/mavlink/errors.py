"""Typed errors of the MAVLink link layer. All derive from :class:`interfaces.errors.EomarlError`."""

from __future__ import annotations

from interfaces.errors import EomarlError, TelemetryError


class MavlinkError(EomarlError):
    """Base class of every error :mod:`interfaces.mavlink` raises on purpose."""


class LinkError(MavlinkError):
    """The link cannot do what was asked (no socket or peer, a message that cannot be packed, I/O failure)."""


class SigningError(MavlinkError):
    """A signing key or signing-timestamp state file is missing, malformed or insecure."""


class CodecError(MavlinkError, ValueError):
    """A value cannot be represented on the wire, or a received message is not what the codec expects."""


class RegenError(MavlinkError):
    """mavgen failed to generate the dialect bindings."""


class TelemetryRejected(CodecError, TelemetryError):
    """A received telemetry snapshot was refused (malformed part, conflicting parts, failed validation).

    Attributes:
        reason: short machine-readable reason (``"invalid"``, ``"malformed"``, ``"conflict"``,
            ``"wrong_satellite"``).
        sat_id: satellite index the offending message claimed, when known.
        epoch: snapshot epoch the offending message claimed, when known.
    """

    def __init__(self, message: str, *, reason: str, sat_id: int | None = None, epoch: int | None = None):
        super().__init__(message)
        self.reason = reason
        self.sat_id = sat_id
        self.epoch = epoch


class CommandRejected(CodecError):
    """A received TASK_COMMAND is invalid; ``reason`` is the EOMARL_REJECT_REASON to put in the ACK.

    Attributes:
        reason: an :class:`interfaces.mavlink.dialect.RejectReason` member.
        sat_id: the satellite index the command named.
        decision_seq: the decision sequence number the command named.
    """

    def __init__(self, message: str, *, reason: int, sat_id: int, decision_seq: int):
        super().__init__(message)
        self.reason = reason
        self.sat_id = sat_id
        self.decision_seq = decision_seq
