"""The runtime's end of the bus: connection strings, the UDP socket, and who to send housekeeping to.

Connection strings (the ``mavutil`` spelling)
    ``udpin:HOST:PORT``  bind HOST:PORT and answer whoever sends authenticated traffic
    (the simulator). PORT 0 picks a free port; the bound address is printed at start.
    ``udpout:HOST:PORT`` bind an ephemeral port and send to HOST:PORT (housekeeping starts
    at once, so the peer learns our address from the first HEARTBEAT).

Peers
    Every source address of an authenticated datagram becomes a peer. HEARTBEAT,
    EOMARL_HEALTH and EOMARL_EVENT go to every peer heard within ``peer_timeout_s`` (at most
    ``max_peers``, the most recent), so a ground client holding the key can listen in by
    sending a signed HEARTBEAT now and then. A TASK_COMMAND goes only to the address its
    telemetry snapshot came from, never to the other peers.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

from flight.errors import ConfigError
from interfaces.mavlink.signing import Address


@dataclass(frozen=True)
class Connection:
    """A parsed connection string."""

    mode: str
    """``"udpin"`` or ``"udpout"``."""
    host: str
    port: int

    @property
    def address(self) -> Address:
        return (self.host, self.port)

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


def parse_connection(text: str) -> Connection:
    """Parse ``udpin:HOST:PORT`` / ``udpout:HOST:PORT``.

    Raises:
        ConfigError: another scheme, a missing host, or a port outside 0..65535 (0 only for udpin).
    """
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout"):
        raise ConfigError(f"--connect expects udpin:HOST:PORT or udpout:HOST:PORT, got {text!r}")
    mode, host, port_text = parts
    if not host:
        raise ConfigError(f"--connect {text!r}: the host is empty")
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"--connect {text!r}: port {port_text!r} is not a number") from None
    low = 0 if mode == "udpin" else 1
    if not low <= port <= 65535:
        raise ConfigError(f"--connect {text!r}: port must be in [{low}, 65535], got {port}")
    return Connection(mode, host, port)


def open_socket(conn: Connection) -> socket.socket:
    """A non-blocking UDP socket for ``conn`` (bound for udpin, ephemeral for udpout).

    Raises:
        ConfigError: the address cannot be resolved or bound.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(conn.address if conn.mode == "udpin" else ("0.0.0.0", 0))
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    except OSError as exc:
        sock.close()
        raise ConfigError(f"cannot bind {conn}: {exc}") from None
    sock.setblocking(False)
    return sock


class Peers:
    """Addresses heard from recently (housekeeping destinations), plus an optional fixed one."""

    def __init__(self, *, timeout_s: float, max_peers: int, fixed: Address | None = None) -> None:
        self.timeout_s = float(timeout_s)
        self.max_peers = int(max_peers)
        self.fixed = fixed
        self._seen: dict[Address, float] = {}

    def heard(self, addr: Address, now: float) -> bool:
        """Record traffic from ``addr``; True when it is a new peer."""
        new = addr not in self._seen
        self._seen.pop(addr, None)
        self._seen[addr] = now  # dict order = recency
        while len(self._seen) > self.max_peers:
            del self._seen[next(iter(self._seen))]
        return new

    def active(self, now: float) -> list[Address]:
        """Peers heard within the timeout, most recent first (the fixed peer always)."""
        for addr in [a for a, t in self._seen.items() if now - t > self.timeout_s]:
            del self._seen[addr]
        out = list(reversed(self._seen))
        if self.fixed is not None and self.fixed not in out:
            out.append(self.fixed)
        return out
