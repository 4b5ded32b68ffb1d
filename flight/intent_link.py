"""The inter-satellite intent link: EOMARL_INTENT out after each capture decision, neighbours' in.

A runtime with ``[intent] enabled`` owns a second UDP socket (``bind``) and a signed endpoint
with the constellation's inter-satellite key (``key_file``, one key shared by the satellites
that exchange intents; the ground link keeps its own key). After each decision that commands a
capture it sends one EOMARL_INTENT to every ``neighbours`` address: the slot's target, the
expected capture time and the decision's telemetry time, with the decision_seq as the intent's
sequence number; the expected capture is :func:`flight.claims.capture_intent`'s.

Received frames pass the endpoint (unsigned, wrongly signed: *forged*; an old signing timestamp:
*replayed*) and then the :class:`~flight.claims.ClaimTable` (an old sequence number:
*replayed*; an expired claim: *stale*); each refusal is counted (EOMARL_HEALTH ``intents_*``)
and reported (INTENT_REJECTED event, throttled). A policy whose observation spec reads claims
(``eomarl-v2``) gets the live ones at each decision; with no intent heard at all it sees
exactly the no-sharing observation. Other specs ignore the link's claims.
"""

from __future__ import annotations

import socket
from collections.abc import Callable
from pathlib import Path

from flight.claims import ClaimTable, Offer
from flight.config import FlightConfig
from flight.errors import ConfigError
from flight.events import EventId, EventLog
from flight.link import Connection, check_bind_address
from interfaces.errors import EomarlError
from interfaces.intent import NeighbourClaims
from interfaces.mavlink.errors import MavlinkError
from interfaces.mavlink.intents import INTENT, intent_message, parse_intent
from interfaces.mavlink.signing import Address, FrameRejection, MavLink2Endpoint, Rejection, SigningClock, load_key
from interfaces.mavlink.tasking import IntentCounters
from interfaces.telemetry import SatelliteTelemetry


def parse_address(text: str, where: str, *, any_port: bool = False) -> Address:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6) -> (host, port). Raises ConfigError naming ``where``."""
    host, sep, port = str(text).rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    low = 0 if any_port else 1
    if not sep or not host or not port.isdigit() or not low <= int(port) <= 65535:
        raise ConfigError(f"{where}: expected HOST:PORT with a port in {low}..65535, got {text!r}")
    return host, int(port)


def check_intent_addresses(flight: FlightConfig) -> None:
    """Raise ConfigError when ``[intent]`` is enabled with a bad ``bind`` or ``neighbours`` address."""
    if flight.intent.enabled:
        check_bind_address(parse_address_conn(flight.intent.bind), allow_any=flight.link.allow_any_address)
        for text in flight.intent.neighbours:
            parse_address(text, "intent.neighbours")


def load_intent_key(flight: FlightConfig) -> bytes | None:
    """The inter-satellite key of an enabled ``[intent]`` (None when disabled). Raises SigningError."""
    return load_key(Path(flight.intent.key_file)) if flight.intent.enabled else None


def parse_address_conn(text: str) -> Connection:
    """``[intent] bind`` as a udpin connection (port 0: any free port). Raises ConfigError."""
    host, port = parse_address(text, "intent.bind", any_port=True)
    return Connection("udpin", host, port)


class IntentLink:
    """One satellite's end of the inter-satellite link (see the module docstring).

    Args:
        sat_id: this satellite's index (the intents' sender).
        key: the 32-byte inter-satellite signing key.
        sock: a bound UDP socket (owned from now on; closed by :meth:`close`).
        neighbours: where each intent goes.
        system_id, component_id: our MAVLink identity on the link.
        events: where refusals are reported.
        grace_s, max_senders: the claim table's expiry and size.
        on_error: told of an unexpected failure of a send or a receive (which never raises).
    """

    def __init__(
        self,
        sat_id: int,
        key: bytes,
        sock: socket.socket,
        neighbours: list[Address],
        *,
        system_id: int,
        component_id: int,
        events: EventLog,
        grace_s: float,
        max_senders: int = 256,
        on_error: Callable[[Exception], None] | None = None,
    ) -> None:
        self.sat_id = sat_id
        self.sock = sock
        self.sock.setblocking(False)
        self.neighbours = list(neighbours)
        self.events = events
        self.table_counters = IntentCounters()
        self.endpoint = MavLink2Endpoint(
            key,
            src_system=system_id,
            src_component=component_id,
            link_id=sat_id,
            sock=sock,
            clock=SigningClock(),
            on_reject=self._frame_rejected,
        )
        self.table = ClaimTable(sat_id, grace_s=grace_s, max_senders=max_senders, counters=self.table_counters)
        self.address: Address = sock.getsockname()
        self.sent = 0
        self.send_errors = 0
        self._on_error = on_error

    @classmethod
    def from_config(
        cls,
        flight: FlightConfig,
        sat_id: int,
        system_id: int,
        component_id: int,
        events: EventLog,
        on_error: Callable[[Exception], None] | None = None,
    ) -> IntentLink | None:
        """The link ``[intent]`` describes (None when disabled). Raises ConfigError / SigningError."""
        config = flight.intent
        if not config.enabled:
            return None
        check_intent_addresses(flight)
        bind = parse_address_conn(config.bind)
        neighbours = [parse_address(text, "intent.neighbours") for text in config.neighbours]
        key = load_intent_key(flight)
        assert key is not None
        sock = socket.socket(socket.AF_INET6 if ":" in bind.host else socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(bind.address)
        except OSError as exc:
            sock.close()
            raise ConfigError(f"intent.bind {config.bind}: cannot bind: {exc.strerror or exc}") from None
        return cls(
            sat_id,
            key,
            sock,
            neighbours,
            system_id=system_id,
            component_id=component_id,
            events=events,
            grace_s=config.claim_grace_s,
            max_senders=config.max_senders,
            on_error=on_error,
        )

    @property
    def counters(self) -> IntentCounters:
        """Sent, accepted, refused (forged / replayed / stale) and expired, as EOMARL_HEALTH carries them."""
        link, table = self.endpoint.counters, self.table_counters
        return IntentCounters(
            sent=self.sent,
            accepted=table.accepted,
            forged=link.bad_signature + link.unsigned,
            replayed=table.replayed + link.replay,
            stale=table.stale,
            expired=table.expired,
        )

    # ------------------------------------------------------------------ decisions

    def claims(self, tel: SatelliteTelemetry) -> NeighbourClaims:
        """The live claims a decision on ``tel`` sees (our own capture in progress wins its ties)."""
        return self.table.decision_claims(tel)

    def announce(self, seq: int, action: int, tel: SatelliteTelemetry) -> None:
        """After decision ``seq``: send the intent of a capture (``action`` < K) to every neighbour (never raises)."""
        try:
            intent = self.table.record_decision(tel, action)
            if intent is None:
                return
            data = self.endpoint.pack(intent_message(intent, seq))
        except Exception as exc:  # the command is out already: sharing is best effort
            self._error(exc)
            return
        for addr in self.neighbours:
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError:
                self.send_errors += 1

    def _error(self, exc: Exception) -> None:
        if self._on_error is not None:
            self._on_error(exc)

    # ------------------------------------------------------------------ input

    def handle_datagram(self, data: bytes, addr: Address, t_rx: float | None = None) -> None:
        """Process one datagram of the inter-satellite socket (never raises)."""
        try:
            self._receive(data)
        except Exception as exc:
            self._error(exc)

    def _receive(self, data: bytes) -> None:
        for msg in self.endpoint.decode(data):
            if msg.get_type() != INTENT:
                continue  # HEARTBEATs and the like: authenticated, nothing to do
            try:
                frame = parse_intent(msg)
            except (MavlinkError, EomarlError) as exc:
                self.events.emit(EventId.INTENT_REJECTED, f"intent unusable: {exc}"[:200], arg=-1)
                continue
            verdict = self.table.offer(frame)
            if verdict is Offer.ACCEPTED and self.table.yields_to(frame.intent):
                self.events.emit(
                    EventId.INTENT_YIELD,
                    f"sat {frame.intent.sender} claims target {frame.intent.target_id} first: decide again",
                    arg=frame.intent.sender,
                    target_id=frame.intent.target_id,
                    capture_time_s=frame.intent.capture_time_s,
                )
            if verdict in (Offer.REPLAYED, Offer.STALE):
                self.events.emit(
                    EventId.INTENT_REJECTED,
                    f"{verdict.value} intent of sat {frame.intent.sender} (seq {frame.seq})",
                    arg=frame.intent.sender,
                    reason=verdict.value,
                    seq=frame.seq,
                    target_id=frame.intent.target_id,
                    sent_time_s=frame.intent.sent_time_s,
                    capture_time_s=frame.intent.capture_time_s,
                    known_time_s=self.table.now_s,
                )

    def _frame_rejected(self, rej: Rejection) -> None:
        forged = rej.reason in (FrameRejection.BAD_SIGNATURE, FrameRejection.UNSIGNED)
        if forged or rej.reason is FrameRejection.REPLAY:
            why = "forged" if forged else "replayed"
            self.events.emit(EventId.INTENT_REJECTED, f"{why} inter-satellite frame: {rej.detail}"[:200], arg=-1)

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


__all__ = ["IntentLink", "check_intent_addresses", "load_intent_key", "parse_address"]
