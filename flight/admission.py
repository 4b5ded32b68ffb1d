"""Admission: per-source and total token buckets in front of the parser and the cryptography.

A datagram costs the runtime a MAVLink parse and an HMAC-SHA256 before it can be told from
junk; a flood of junk would queue the genuine snapshots behind it in the socket. Admission
costs a dictionary lookup: each source address ``(host, port)`` has a token bucket
(``source_rate_hz``, depth ``source_burst``); sources that have not yet sent an authenticated
frame (not peers) also share a second one (``total_rate_hz``, depth ``source_burst``: floods
from many or spoofed addresses), so a flood can never crowd out a peer that already proved
it holds the key. A datagram that finds a bucket empty is dropped unread and counted for its
source. (A new peer's first HEARTBEAT competes with the flood for the shared bucket; it is
re-sent until answered.)
"""

from __future__ import annotations

from collections import Counter

from flight.config import LinkConfig
from interfaces.mavlink.signing import Address


class TokenBucket:
    """``rate`` tokens per second up to ``depth``; :meth:`take` spends one when there is one."""

    __slots__ = ("depth", "rate", "t", "tokens")

    def __init__(self, rate: float, depth: float, now: float) -> None:
        self.rate, self.depth = float(rate), float(depth)
        self.tokens, self.t = float(depth), now

    def take(self, now: float) -> bool:
        """Refill for the time since the last call, then spend one token if there is one."""
        self.tokens = min(self.depth, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class Admission:
    """Decides, before any parsing, whether a datagram from ``addr`` is read at all.

    Args:
        config: the ``[link]`` table (rates, burst, table size).
        now: monotonic time of creation [s].
    """

    def __init__(self, config: LinkConfig, now: float) -> None:
        self.config = config
        self._total = TokenBucket(config.total_rate_hz, config.source_burst, now)
        self._buckets: dict[Address, TokenBucket] = {}
        self.admitted = 0
        self.dropped = 0
        self._reported_t = -1e18
        self.dropped_by_source: Counter[str] = Counter()
        """Dropped datagrams by ``host:port`` (at most ``max_sources`` kept, the largest)."""

    def admit(self, addr: Address, now: float, *, peer: bool = False) -> bool:
        """True when the datagram may be parsed; False: drop it (counted).

        ``peer``: ``addr`` has sent authenticated frames (only its own bucket applies).
        """
        bucket = self._buckets.pop(addr, None)
        if bucket is None:
            bucket = TokenBucket(self.config.source_rate_hz, self.config.source_burst, now)
        self._buckets[addr] = bucket  # dict order = recency
        if len(self._buckets) > self.config.max_sources:
            del self._buckets[next(iter(self._buckets))]
        if bucket.take(now) and (peer or self._total.take(now)):
            self.admitted += 1
            return True
        self.dropped += 1
        key = f"{addr[0]}:{addr[1]}"
        self.dropped_by_source[key] += 1
        if len(self.dropped_by_source) > 2 * self.config.max_sources:
            self.dropped_by_source = Counter(dict(self.dropped_by_source.most_common(self.config.max_sources)))
        return False

    def should_report(self, now: float, period_s: float = 1.0) -> bool:
        """True at most once per ``period_s`` [s]: when a RATE_LIMITED event is due."""
        if now - self._reported_t < period_s:
            return False
        self._reported_t = now
        return True
