"""Housekeeping: HEARTBEAT + EOMARL_HEALTH to every active peer at a fixed rate, events on the bus.

What goes into the frames is defined in :mod:`flight.health`; this component only decides
when and to whom they go, and never lets a send failure escape (it is counted).
"""

from __future__ import annotations

from collections.abc import Callable

from flight.events import EventId, EventLog
from flight.health import RuntimeCounters, heartbeat_message
from flight.link import Peers
from interfaces.mavlink import codec
from interfaces.mavlink.dialect import Mode, SafeModeReason
from interfaces.mavlink.errors import LinkError, MavlinkError
from interfaces.mavlink.signing import Address, MavLink2Endpoint


class Housekeeping:
    """Periodic HEARTBEAT + EOMARL_HEALTH and EOMARL_EVENT forwarding of one runtime.

    Args:
        endpoint: the signed link.
        peers: who is listening.
        counters: send errors and internal errors are counted here.
        period_s: HEARTBEAT rate [s].
        t_start: monotonic time of the first HEARTBEAT [s].
        status: ``() -> (mode, safe-mode reason, started)`` for the HEARTBEAT.
        health: ``() -> HealthReport`` for EOMARL_HEALTH.
    """

    def __init__(
        self, endpoint: MavLink2Endpoint, peers: Peers, counters: RuntimeCounters, *, period_s: float,
        t_start: float, status: Callable[[], tuple[Mode, SafeModeReason, bool]],
        health: Callable[[], codec.HealthReport],
    ) -> None:  # fmt: skip
        self.endpoint, self.peers, self.counters = endpoint, peers, counters
        self.period_s = period_s
        self.next_due = t_start
        self._status, self._health = status, health
        self.events: EventLog | None = None
        """Set once the event log exists (housekeeping failures are reported there)."""

    def due(self, now: float) -> None:
        """Send housekeeping to every active peer when the period has come round."""
        if now < self.next_due:
            return
        self.send(self.peers.active(now))
        self.next_due += self.period_s
        if self.next_due <= now:
            self.next_due = now + self.period_s

    def send(self, peers: list[Address], *, stopping: bool = False) -> None:
        """HEARTBEAT + EOMARL_HEALTH (one datagram) to ``peers``."""
        if not peers:
            return
        mode, reason, started = self._status()
        hb = heartbeat_message(mode, reason, started=started, stopping=stopping)
        try:
            data = self.endpoint.pack(hb) + self.endpoint.pack(codec.health_message(self._health()))
        except MavlinkError as exc:  # a field the wire cannot carry, an exhausted signing clock
            self.counters.internal_errors += 1
            if self.events is not None:
                self.events.emit(EventId.INTERNAL_ERROR, f"housekeeping: {exc}"[:200])
            return
        self._send_all(data, peers)

    def forward_event(self, record: codec.EventRecord, now: float) -> None:
        """One EOMARL_EVENT to every active peer."""
        peers = self.peers.active(now)
        if peers:
            try:
                data = self.endpoint.pack(codec.event_message(record))
            except MavlinkError:
                self.counters.send_errors += 1
                return
            self._send_all(data, peers)

    def _send_all(self, data: bytes, peers: list[Address]) -> None:
        for addr in peers:
            try:
                self.endpoint.send_bytes(data, addr)
            except LinkError:
                self.counters.send_errors += 1
