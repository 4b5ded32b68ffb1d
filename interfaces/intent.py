"""Inter-satellite intent sharing: the message, the claim table and its observation features.

A satellite that starts a capture broadcasts an :class:`Intent` (the target it is going to
image and when it expects the image) to its neighbours over the inter-satellite link. A
receiver keeps the intents it has heard as *claims* on those targets; a claim expires ``grace``
seconds after its expected capture time (default :data:`DEFAULT_CLAIM_GRACE_S`). A newer intent
of the same sender supersedes that sender's claims whose capture was still ahead when it was sent
(the sender changed its mind), not the ones already due (the sender has imaged those targets:
they stay claimed until they expire, so a neighbour does not image them again); a receiver keeps
at most :data:`CLAIMS_PER_SENDER` claims per sender, the newest.

Two satellites that announce the same target conflict; a receiver *yields* to a neighbour's
claim only where that neighbour wins the conflict (:func:`claim_beats`: the earlier expected
capture, within :data:`CLAIM_TIE_S` the lower satellite id), so of two satellites that picked
one target at the same decision exactly one sees it claimed (consensus-based auctions break
ties the same way). A receiver with no capture of its own in progress yields to every claim.

The claims reach the policy through the ``eomarl-v2`` observation: per listed target, whether
a neighbour claims it (``target_k_claimed``) and the time until the neighbour's expected
capture (``target_k_claim_capture``, normalised and clipped like the other time features;
``TIME_HIGH`` where unclaimed). :func:`claim_features` is the one implementation of that
encoding: the simulator calls it on batched tables (B, N receivers, N senders), the flight
runtime on the one table :meth:`NeighbourClaims.from_intents` builds from its received intents.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from interfaces.errors import SpecError
from interfaces.time_features import TIME_HIGH, time_feature

DEFAULT_CLAIM_GRACE_S = 150.0
"""A claim stays active this long after its expected capture time [s]: longer than the longest
target access window of the paper's 500 km orbit (132 s), so a target a neighbour has imaged
stays claimed until it has left every neighbour's view; it also covers a capture a few ticks
late or a neighbour's clock a little off."""
CLAIM_TIE_S = 1.0
"""Expected capture times closer than this [s] (the simulator's event tick) are a tie: the lower id wins."""
CLAIMS_PER_SENDER = 8
"""Claims a receiver keeps per sender: its capture in progress and the ones it made within the grace
(a capture every 10-40 s against the grace)."""


def claim_beats(
    tgt: np.ndarray,
    capture_s: np.ndarray,
    sender: np.ndarray,
    own_target: np.ndarray,
    own_capture_s: np.ndarray,
    own_id: np.ndarray,
) -> np.ndarray:
    """Whether each neighbour claim (S+(M,)) wins against the receiver's own intent (shape S).

    A claim on another target than the receiver's own (``own_target`` -1: none) always counts; on
    the same target it counts when its capture is earlier by more than :data:`CLAIM_TIE_S`, or
    within it when its sender's id is lower.
    """
    tgt, cap, snd = np.asarray(tgt), np.asarray(capture_s, dtype=np.float64), np.asarray(sender)
    o_tgt = np.asarray(own_target)[..., None]
    o_cap = np.asarray(own_capture_s, dtype=np.float64)[..., None]
    o_id = np.asarray(own_id)[..., None]
    with np.errstate(invalid="ignore"):  # inf - inf: a capture that is not expected never ties
        diff = cap - o_cap
        wins = (diff < -CLAIM_TIE_S) | ((np.abs(diff) <= CLAIM_TIE_S) & (snd < o_id))
    return (tgt != o_tgt) | (o_tgt < 0) | wins


@dataclass(frozen=True)
class Intent:
    """One satellite's announced next capture (mission elapsed times in s).

    ``sender``: the announcing satellite's id; ``target_id``: the scenario-global target index
    it is going to image; ``capture_time_s``: when it expects the image; ``sent_time_s``: when
    it sent the announcement (orders intents of one sender: the newest wins).
    """

    sender: int
    target_id: int
    capture_time_s: float
    sent_time_s: float

    def __post_init__(self) -> None:
        if self.sender < 0:
            raise SpecError(f"intent sender must be a satellite id >= 0, got {self.sender}")
        if self.target_id < 0:
            raise SpecError(f"intent target_id must be a target index >= 0, got {self.target_id}")
        for name in ("capture_time_s", "sent_time_s"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0:
                raise SpecError(f"intent {name} must be a finite mission time >= 0 s, got {value!r}")

    def expires_s(self, grace_s: float = DEFAULT_CLAIM_GRACE_S) -> float:
        """Mission time [s] after which this claim no longer counts."""
        return float(self.capture_time_s) + float(grace_s)


def standing_claims(intents: Iterable[Intent]) -> list[Intent]:
    """The claims one sender's ``intents`` leave standing after the last of them, oldest first.

    In the order sent, each intent supersedes the earlier ones whose capture was still ahead when
    it was sent (the sender changed its mind) and the earlier ones of its own target (it announced
    that one again); the ones already due stay (it imaged those targets). At most the newest
    :data:`CLAIMS_PER_SENDER` are kept. Expiry is the caller's (it needs a time).
    """
    kept: list[Intent] = []
    for intent in sorted(intents, key=lambda i: i.sent_time_s):
        kept = [i for i in kept if i.capture_time_s <= intent.sent_time_s and i.target_id != intent.target_id]
        kept.append(intent)
    return kept[-CLAIMS_PER_SENDER:]


@dataclass(frozen=True)
class NeighbourClaims:
    """The claim table one or more receivers hold: one row per sender, batch shape ``S``.

    ``target_id`` S+(M,) int64 (-1: an empty row), ``capture_time_s`` S+(M,) the expected capture
    times [s], ``expires_s`` S+(M,) when each claim stops counting [s], ``sender`` S+(M,) or (M,)
    the claiming satellite of each row (None: row m is satellite m's). ``M`` rows: the simulator
    holds :data:`CLAIMS_PER_SENDER` per satellite (a receiver's own rows stay -1).
    """

    target_id: np.ndarray
    capture_time_s: np.ndarray
    expires_s: np.ndarray
    sender: np.ndarray | None = None

    @classmethod
    def empty(cls, batch: tuple[int, ...] = (), senders: int = 1) -> NeighbourClaims:
        """A table with no claim at all (what a receiver that heard nothing holds)."""
        shape = (*batch, senders)
        return cls(np.full(shape, -1, dtype=np.int64), np.full(shape, np.inf), np.full(shape, -np.inf))

    @classmethod
    def from_intents(
        cls,
        intents: Iterable[Intent],
        own_id: int | None = None,
        grace_s: float = DEFAULT_CLAIM_GRACE_S,
        own_intent: Intent | None = None,
    ) -> NeighbourClaims:
        """One receiver's table (batch shape ``()``) from the intents it received, in any order.

        Per sender, the claims its intents leave standing (:func:`standing_claims`). Intents
        ``own_id`` sent are ignored (a satellite does not defer to itself). With ``own_intent``
        (the receiver's capture in progress, sender = its id) a claim on the same target is kept
        only where it wins (:func:`claim_beats`).
        """
        if not np.isfinite(grace_s) or grace_s < 0:
            raise SpecError(f"claim grace must be a finite time >= 0 s, got {grace_s!r}")
        by_sender: dict[int, list[Intent]] = {}
        for intent in intents:
            if own_id is None or intent.sender != own_id:
                by_sender.setdefault(intent.sender, []).append(intent)
        rows = [i for sender in sorted(by_sender) for i in standing_claims(by_sender[sender])]
        if own_intent is not None and rows:
            keep = claim_beats(
                np.array([i.target_id for i in rows]),
                np.array([i.capture_time_s for i in rows]),
                np.array([i.sender for i in rows]),
                np.asarray(own_intent.target_id),
                np.asarray(own_intent.capture_time_s),
                np.asarray(own_intent.sender),
            )
            rows = [r for r, k in zip(rows, keep, strict=True) if k]
        if not rows:
            return cls.empty((), 1)
        return cls(
            np.array([i.target_id for i in rows], dtype=np.int64),
            np.array([i.capture_time_s for i in rows], dtype=np.float64),
            np.array([i.expires_s(grace_s) for i in rows], dtype=np.float64),
            np.array([i.sender for i in rows], dtype=np.int64),
        )

    def active(self, now_s: np.ndarray) -> np.ndarray:
        """S+(M,) bool: the row holds a claim that has not expired at mission time ``now_s`` (shape S)."""
        now = np.asarray(now_s, dtype=np.float64)[..., None]
        return (np.asarray(self.target_id) >= 0) & (now <= np.asarray(self.expires_s))


def claim_features(
    slot_target_id: np.ndarray, now_s: np.ndarray, claims: NeighbourClaims | None, time_scale_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The eomarl-v2 claim features of K listed targets: (claimed S+(K,) float64 0/1, time S+(K,)).

    ``slot_target_id`` S+(K,) (-1: empty slot, never claimed), ``now_s`` S, ``claims`` the
    receivers' tables S+(M,) (``None``: nothing received, no claim). ``time`` is
    (earliest active claimed capture - now) / ``time_scale_s`` clipped to [TIME_LOW, TIME_HIGH],
    TIME_HIGH where the target is unclaimed.
    """
    slots = np.asarray(slot_target_id)
    now = np.asarray(now_s, dtype=np.float64)
    if claims is None:
        return np.zeros(slots.shape), np.full(slots.shape, TIME_HIGH)
    tgt = np.asarray(claims.target_id)
    if tgt.shape[:-1] != now.shape:
        raise SpecError(f"claim table has batch shape {tgt.shape[:-1]}, telemetry {now.shape}")
    active = claims.active(now)
    live_tgt = np.where(active, tgt, -1)
    match = (slots[..., :, None] == live_tgt[..., None, :]) & (slots[..., :, None] >= 0)  # S+(K, M)
    claimed = match.any(axis=-1)
    when = np.where(match, np.asarray(claims.capture_time_s)[..., None, :], np.inf).min(axis=-1)
    time = np.where(claimed, time_feature(when, now[..., None], time_scale_s), TIME_HIGH)
    return claimed.astype(np.float64), time
