"""The claim table: the neighbours' intents a satellite holds, with replay and staleness checks.

Per sender the table holds the intents accepted from it that still stand: not expired, and not
superseded by a newer intent a decision can see (:func:`interfaces.intent.standing_claims`: a newer
intent supersedes the sender's claims whose capture was still ahead when it was sent). A decision
sees them through :meth:`interfaces.intent.NeighbourClaims.from_intents`. An offered intent is

- *replayed* when its sequence number is not newer than the last one accepted from that sender
  (the sequence floor is kept after the claim expires, so an old intent can never come back);
- *stale* when its claim has already expired at the latest mission time this satellite knows
  (``capture_time_s + grace`` earlier than it), or when the table is full of other senders;
- otherwise *accepted*: it supersedes the sender's previous claim.

Claims expire ``grace_s`` after their expected capture time (counted once each). A decision
sees only claims sent before its own telemetry time (:meth:`ClaimTable.claims`), so what a
satellite decides never depends on whether a neighbour's intent of the same decision step
arrived a little earlier or later. A mission time that goes backwards (a new episode or mission
epoch) clears the claims (the sequence floors stay).
"""

from __future__ import annotations

import enum

import numpy as np

from interfaces.intent import (
    CLAIMS_PER_SENDER,
    DEFAULT_CLAIM_GRACE_S,
    Intent,
    NeighbourClaims,
    claim_beats,
    standing_claims,
)
from interfaces.mavlink.intents import IntentFrame
from interfaces.mavlink.tasking import IntentCounters
from interfaces.telemetry import SatelliteTelemetry


def capture_intent(tel: SatelliteTelemetry, slot: int, sender: int) -> Intent:
    """The intent of capturing slot ``slot`` of one satellite's telemetry (mission times [s]).

    The expected capture is the earliest the image can be taken: the window's opening, or the
    decision time when it is open already (the slew time is not known on board).
    """
    now = float(tel.mission_time_s)
    capture = max(now, float(np.asarray(tel.target_open_s)[slot]))
    return Intent(sender, int(np.asarray(tel.target_id)[slot]), capture, now)


class Offer(enum.Enum):
    """What the table did with an offered intent."""

    ACCEPTED = "accepted"
    REPLAYED = "replayed"
    STALE = "stale"
    OWN = "own"
    """Our own intent reflected back: ignored (a satellite never defers to itself)."""


class ClaimTable:
    """The claims of one receiving satellite.

    Args:
        own_id: this satellite's index (its own intents are ignored).
        grace_s: claims expire this long after their expected capture [s].
        max_senders: claims kept at most (one per sender).
        counters: where accepted, replayed, stale and expired intents are counted.
    """

    def __init__(
        self,
        own_id: int,
        *,
        grace_s: float = DEFAULT_CLAIM_GRACE_S,
        max_senders: int = 256,
        counters: IntentCounters | None = None,
    ) -> None:
        self.own_id = own_id
        self.grace_s = float(grace_s)
        self.max_senders = max_senders
        self.counters = counters if counters is not None else IntentCounters()
        self.held: dict[int, list[IntentFrame]] = {}
        """Sender -> its accepted intents that have not expired, oldest first."""
        self.floor: dict[int, int] = {}
        """Sender -> the sequence number of the last intent accepted from it."""
        self.now_s: float | None = None
        """The latest mission time this satellite knows [s] (its own telemetry)."""
        self.own: Intent | None = None
        """This satellite's last announced capture."""

    def observe_time(self, now_s: float) -> None:
        """Advance the table to mission time ``now_s`` [s]: expire claims; a time going back clears them."""
        if self.now_s is not None and now_s < self.now_s:
            self.held.clear()
        self.now_s = float(now_s)
        for sender, frames in list(self.held.items()):
            # intents sent before now are seen by every later decision: what they supersede is gone
            seen = standing_claims(f.intent for f in frames if f.intent.sent_time_s < now_s)
            standing = [f for f in frames if f.intent.sent_time_s >= now_s or f.intent in seen]
            live = [f for f in standing if f.intent.expires_s(self.grace_s) >= now_s]
            self.counters.expired += len(standing) - len(live)
            if live:
                self.held[sender] = live
            else:
                del self.held[sender]

    def offer(self, frame: IntentFrame) -> Offer:
        """Check one received intent and keep it when it is new and live (see the module docstring)."""
        intent = frame.intent
        if intent.sender == self.own_id:
            return Offer.OWN
        floor = self.floor.get(intent.sender)
        if floor is not None and frame.seq <= floor:
            self.counters.replayed += 1
            return Offer.REPLAYED
        full = intent.sender not in self.floor and len(self.floor) >= self.max_senders
        if full or (self.now_s is not None and intent.expires_s(self.grace_s) < self.now_s):
            self.counters.stale += 1
            return Offer.STALE
        self.floor[intent.sender] = frame.seq
        self.held[intent.sender] = [*self.held.get(intent.sender, []), frame][-2 * CLAIMS_PER_SENDER :]
        self.counters.accepted += 1
        return Offer.ACCEPTED

    def yields_to(self, intent: Intent) -> bool:
        """Whether ``intent`` wins over this satellite's own capture still ahead of the same target
        (:func:`interfaces.intent.claim_beats`): its next decision should be taken now."""
        own = self.own
        if own is None or intent.target_id != own.target_id or intent.sender == self.own_id:
            return False
        if self.now_s is not None and own.capture_time_s < self.now_s:
            return False  # our capture is due or done: nothing to give up
        beats = claim_beats(
            np.asarray(intent.target_id),
            np.asarray(intent.capture_time_s),
            np.asarray(intent.sender),
            np.asarray(own.target_id),
            np.asarray(own.capture_time_s),
            np.asarray(self.own_id),
        )
        return bool(beats)

    def claims(self, now_s: float, own_intent: Intent | None = None) -> NeighbourClaims:
        """The claim table a decision at mission time ``now_s`` sees (intents sent before ``now_s``).

        ``own_intent``: this satellite's capture in progress, if any: a claim on the same
        target counts only where its sender wins (:func:`interfaces.intent.claim_beats`).
        """
        self.observe_time(now_s)
        earlier = [f.intent for frames in self.held.values() for f in frames if f.intent.sent_time_s < now_s]
        return NeighbourClaims.from_intents(earlier, self.own_id, self.grace_s, own_intent)

    def decision_claims(self, tel: SatelliteTelemetry) -> NeighbourClaims:
        """The claims a decision on ``tel`` sees; our own capture still ahead wins its ties."""
        now = float(tel.mission_time_s)
        own = self.own if self.own is not None and self.own.capture_time_s >= now else None
        return self.claims(now, own)

    def record_decision(self, tel: SatelliteTelemetry, action: int) -> Intent | None:
        """After a decision on ``tel``: the intent to announce (a capture of a listed target), or None."""
        self.observe_time(float(tel.mission_time_s))
        if not 0 <= action < tel.k or int(np.asarray(tel.target_id)[action]) < 0:
            self.own = None  # no capture in progress any more
            return None
        self.own = capture_intent(tel, action, self.own_id)
        return self.own
