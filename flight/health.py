"""Housekeeping: latency statistics, counters, HEARTBEAT contents and the systemd watchdog.

HEARTBEAT (minimal.xml), sent at ``heartbeat_period_s`` (1 Hz) together with EOMARL_HEALTH:

==============  =======================================================================
field           value
==============  =======================================================================
type            MAV_TYPE_ONBOARD_CONTROLLER (18)
autopilot       MAV_AUTOPILOT_INVALID (8): not a flight controller
base_mode       MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1)
custom_mode     ``EOMARL_MODE | EOMARL_SAFE_MODE_REASON << 8`` (bits 0-7 mode: 0 nominal, 1 safe;
                bits 8-15 the active safe-mode reason)
system_status   MAV_STATE_STANDBY (3) before the first snapshot, MAV_STATE_ACTIVE (4) nominal,
                MAV_STATE_CRITICAL (5) in safe mode, MAV_STATE_POWEROFF (7) in the last
                heartbeat before a clean exit
==============  =======================================================================

Watchdog: when started by systemd with ``WatchdogSec=`` (``NOTIFY_SOCKET`` and
``WATCHDOG_USEC`` set) the loop sends ``READY=1`` once, ``WATCHDOG=1`` at half the watchdog
period while it keeps turning (a hung policy or loop stops the feed and systemd restarts the
process, which resumes from its state file), and ``STOPPING=1`` on shutdown.
"""

from __future__ import annotations

import os
import socket
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from interfaces.mavlink.dialect import Mode, SafeModeReason
from interfaces.mavlink.generated import eomarl as mavlink


class LatencyWindow:
    """The last ``size`` latency samples [s] with cheap p50/p99 (computed on demand)."""

    def __init__(self, size: int = 1000) -> None:
        self._buf = np.zeros(int(size), dtype=np.float64)
        self._n = 0
        self.last = 0.0
        self.max = 0.0

    def add(self, seconds: float) -> None:
        self._buf[self._n % self._buf.size] = seconds
        self._n += 1
        self.last = seconds
        if seconds > self.max:
            self.max = seconds

    @property
    def count(self) -> int:
        """Samples added since start."""
        return self._n

    def values(self) -> np.ndarray:
        """The samples in the window (unordered)."""
        return self._buf[: min(self._n, self._buf.size)]

    def percentile(self, q: float) -> float:
        """The q-th percentile of the window [s] (0 when empty)."""
        v = self.values()
        return float(np.percentile(v, q)) if v.size else 0.0

    def summary(self) -> dict[str, float]:
        """last / p50 / p99 / max [s] and the sample count."""
        return {
            "count": self._n,
            "last_s": self.last,
            "p50_s": self.percentile(50),
            "p99_s": self.percentile(99),
            "max_s": self.max,
        }


@dataclass
class RuntimeCounters:
    """Everything the runtime counts (reported in EOMARL_HEALTH, the STOPPED event and ``stats()``)."""

    snapshots: int = 0
    """Complete, valid snapshots for this satellite."""
    decisions: int = 0
    """Decisions answered with a TASK_COMMAND (policy or safe answer)."""
    overrides: int = 0
    """Decisions whose command differs from the policy's proposal (or had none)."""
    overrides_by_rule: Counter = field(default_factory=Counter)
    deadline_overruns: int = 0
    """Policy-budget plus decision-budget overruns."""
    policy_overruns: int = 0
    decision_overruns: int = 0
    policy_faults: int = 0
    telemetry_rejected: Counter = field(default_factory=Counter)
    """Snapshots refused, by reason (invalid, malformed, conflict, wrong_satellite, stale, incomplete,
    incomplete_opportunities, assembler_stale)."""
    seq_rejected: Counter = field(default_factory=Counter)
    """Decision requests refused, by reason (duplicate, out_of_order)."""
    epoch_resets: int = 0
    """Times the sender restarted its epoch counter (assembler reset)."""
    decision_gaps: int = 0
    """decision_seq values skipped (the peer moved on without our answer)."""
    commands_sent: int = 0
    commands_resent: int = 0
    acks_accepted: int = 0
    acks_rejected: Counter = field(default_factory=Counter)
    """COMMAND_ACKs with REJECTED, by EOMARL_REJECT_REASON name."""
    acks_unexpected: int = 0
    acks_timed_out: int = 0
    messages_ignored: Counter = field(default_factory=Counter)
    send_errors: int = 0
    link_losses: int = 0
    internal_errors: int = 0
    """Exceptions caught at the top of the loop (should stay 0)."""

    @property
    def commands_rejected(self) -> int:
        return sum(self.acks_rejected.values())

    def to_dict(self) -> dict[str, object]:
        out: dict[str, object] = {}
        for name, value in self.__dict__.items():
            out[name] = dict(value) if isinstance(value, Counter) else value
        out["commands_rejected"] = self.commands_rejected
        return out


def custom_mode(mode: Mode, reason: SafeModeReason) -> int:
    """HEARTBEAT.custom_mode: ``mode | reason << 8``."""
    return int(mode) | (int(reason) << 8)


def decode_custom_mode(value: int) -> tuple[Mode, SafeModeReason]:
    """Inverse of :func:`custom_mode` (for ground tools and tests)."""
    return Mode(value & 0xFF), SafeModeReason((value >> 8) & 0xFF)


def heartbeat_message(
    mode: Mode, reason: SafeModeReason, *, started: bool, stopping: bool = False
) -> mavlink.MAVLink_heartbeat_message:
    """The runtime's HEARTBEAT (see the module docstring)."""
    if stopping:
        status = mavlink.MAV_STATE_POWEROFF
    elif mode == Mode.SAFE:
        status = mavlink.MAV_STATE_CRITICAL
    elif not started:
        status = mavlink.MAV_STATE_STANDBY
    else:
        status = mavlink.MAV_STATE_ACTIVE
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_AUTOPILOT_INVALID,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        custom_mode(mode, reason),
        status,
        3,
    )


class Watchdog:
    """systemd ``sd_notify`` (READY / WATCHDOG / STOPPING) over ``$NOTIFY_SOCKET``; a no-op without it."""

    def __init__(self, environ: dict[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self._addr = env.get("NOTIFY_SOCKET") or None
        if self._addr is not None and self._addr.startswith("@"):
            self._addr = "\0" + self._addr[1:]  # abstract namespace
        try:
            usec = int(env.get("WATCHDOG_USEC", "0"))
        except ValueError:
            usec = 0
        pid = env.get("WATCHDOG_PID")
        if pid is not None and pid != str(os.getpid()):
            usec = 0  # the watchdog is meant for another process
        self.interval_s = usec / 2e6 if usec > 0 else None
        """How often to feed [s] (half the watchdog period), None when no watchdog is armed."""
        self._last_feed = -1e18
        self.notifications = 0

    @property
    def enabled(self) -> bool:
        return self._addr is not None

    def notify(self, state: str) -> bool:
        """Send one sd_notify datagram; False when there is no socket or it failed."""
        if self._addr is None:
            return False
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
                s.sendto(state.encode("ascii"), self._addr)
        except OSError:
            return False
        self.notifications += 1
        return True

    def feed(self, now: float) -> None:
        """Send ``WATCHDOG=1`` when half the watchdog period has passed since the last feed."""
        if self.interval_s is not None and now - self._last_feed >= self.interval_s:
            self._last_feed = now
            self.notify("WATCHDOG=1")
