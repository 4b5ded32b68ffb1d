"""Step phase: intent broadcasts over the inter-satellite link (ISL) and the claim tables they fill.

When a satellite starts a capture with an image expected (the slew and the window allow it),
it broadcasts an intent: the target and the expected capture time. Each other satellite of the
env receives it ``latency_s`` later if the link exists when it is sent: the straight path
between the two stays above ``min_grazing_altitude_m`` (not through the Earth or the lower
atmosphere) and is at most ``range_m`` long; and each message to each receiver is lost with
``loss_probability``. A receiver holds the newest delivered intent of each sender as a claim
(:class:`interfaces.intent.NeighbourClaims`: (B, N receivers, N senders x CLAIMS_PER_SENDER) rows;
a newer intent supersedes its sender's claims whose capture was still ahead when it was sent);
a claim expires ``claim_grace_s`` after its expected capture; a claim on the receiver's own current
capture target counts only where its sender wins the conflict (:func:`interfaces.intent.claim_beats`).
A message still in flight when its sender's next one goes out is replaced by it (latency is far
below a decision step).

With ``yield_on_conflict`` (the default) a delivered claim that beats the receiver's own capture
of the same target is a decision event: the step ends on the event tick after its arrival
(:meth:`IntentLink.yield_times`), so the loser decides again seeing the claim, while the winner,
re-selecting its target, carries on. Satellites that chose one target at one decision settle it in
rounds of one tick, one winner per round, as the rounds of a consensus-based auction do.

Losses are seeded and counter-based (a SplitMix64 hash of a per-episode key, a per-env message
counter and the (receiver, sender) pair), so env i's link draws do not depend on the batch size
and drawing them never touches the episode generators: with ``loss_probability = 0`` an
eomarl-v2 scenario runs the very episodes of its eomarl-v1 twin.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from interfaces.intent import CLAIMS_PER_SENDER, NeighbourClaims, claim_beats
from interfaces.observation import get_spec, uses_claims
from sim.config import ScenarioConfig
from sim.constants import R_EARTH_M
from sim.tasking import CAPTURE

if TYPE_CHECKING:
    from sim.core import VectorConstellation

_MASK64 = (1 << 64) - 1


def splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser of uint64 values (elementwise; wraps modulo 2^64)."""
    z = np.asarray(x, dtype=np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def uniform_from_hash(x: np.ndarray) -> np.ndarray:
    """Uniform floats in [0, 1) from uint64 hashes (their top 53 bits)."""
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def link_visible(pos: np.ndarray, range_m: float, min_radius_m: float) -> np.ndarray:
    """(B, N receivers, N senders) bool: a link exists between satellites at ``pos`` (3, B, N) [m].

    The segment between the two must keep a distance >= ``min_radius_m`` from the Earth's
    centre and be at most ``range_m`` long; a satellite has no link to itself.
    """
    p_r = pos[:, :, :, None]  # receiver
    p_s = pos[:, :, None, :]  # sender
    d = p_s - p_r  # (3, B, N, N)
    d2 = (d * d).sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.clip(-(p_r * d).sum(0) / d2, 0.0, 1.0)
    tau = np.where(d2 > 0, tau, 0.0)
    closest = p_r + tau * d
    clear = (closest * closest).sum(0) >= min_radius_m * min_radius_m
    n = pos.shape[2]
    return clear & (d2 <= range_m * range_m) & ~np.eye(n, dtype=bool)


class IntentLink:
    """The ISL state of B envs of N satellites: claims held, messages in flight, loss keys.

    Disabled (every method a no-op, :meth:`claims` None) unless the scenario's observation
    spec has claim features.
    """

    def __init__(self, config: ScenarioConfig, num_envs: int) -> None:
        self.enabled = uses_claims(get_spec(config.observation, config.k))
        self.isl = config.isl
        b, n = num_envs, config.num_satellites
        self.n = n
        shape = (b, n, n) if self.enabled else (0, n, n)
        held = (*shape, CLAIMS_PER_SENDER)  # (B, receiver, sender, newest first)
        self.claim_tgt = np.full(held, -1, dtype=np.int64)
        self.claim_capture = np.full(held, np.inf)
        self.pend_tgt = np.full(shape, -1, dtype=np.int64)
        self.pend_capture = np.full(shape, np.inf)
        self.pend_arrive = np.full(shape, np.inf)
        self.pend_sent = np.full(shape, np.inf)
        self.sent_tgt = np.full(shape[:2], -1, dtype=np.int64)  # what each sender last announced
        self.sent_capture = np.full(shape[:2], np.nan)
        self.yield_t = np.full(shape[:2], np.inf)  # when a winning conflicting claim reaches each receiver [s]
        self.key = np.zeros(shape[0], dtype=np.uint64)
        self.counter = np.zeros(shape[0], dtype=np.uint64)
        self._ids = np.arange(n)  # receiver ids along (B, N)'s last axis
        self._row_sender = np.repeat(np.arange(n), CLAIMS_PER_SENDER)  # sender of each claim row
        self._pair = (np.arange(n)[:, None] * n + np.arange(n)[None, :]).astype(np.uint64)
        self.stats = {name: np.zeros(shape[0]) for name in ("sent", "delivered", "lost", "out_of_range")}

    def clear(self, envs: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start fresh episodes in ``envs``: no claim, nothing in flight, a new loss key per env.

        The key is read from the env's episode generator state without drawing from it.
        """
        if not self.enabled:
            return
        for arr, value in (
            (self.claim_tgt, -1),
            (self.claim_capture, np.inf),
            (self.pend_tgt, -1),
            (self.pend_capture, np.inf),
            (self.pend_arrive, np.inf),
            (self.pend_sent, np.inf),
            (self.sent_tgt, -1),
            (self.sent_capture, np.nan),
            (self.yield_t, np.inf),
        ):
            arr[envs] = value
        for e in np.atleast_1d(envs):
            state = int(rngs[e].bit_generator.state["state"]["state"])
            self.key[e] = np.uint64((state ^ (state >> 64)) & _MASK64)
        self.counter[envs] = 0
        for val in self.stats.values():
            val[envs] = 0.0

    def broadcast(self, env: VectorConstellation, t0: np.ndarray) -> None:
        """Send the intents of the captures started at env times ``t0`` (B,), after the tasks phase."""
        if not self.enabled:
            return
        own_tgt, capture_t = self.current_intent(env, slice(None))
        announce = own_tgt >= 0
        announce &= (env.task_tgt != self.sent_tgt) | (capture_t != self.sent_capture)
        self.sent_tgt = np.where(announce, env.task_tgt, self.sent_tgt)
        self.sent_capture = np.where(announce, capture_t, self.sent_capture)
        if not announce.any():
            return
        cfg = self.isl
        pos = env._geo.r_hat * env._radius  # (3, B, N) at t0: the geometry cached when time last moved
        link = link_visible(pos, cfg.range_m, R_EARTH_M + cfg.min_grazing_altitude_m)
        n2 = np.uint64(self.n * self.n)
        draws = uniform_from_hash(splitmix64(self.key[:, None, None] ^ (self.counter[:, None, None] * n2 + self._pair)))
        self.counter += announce.any(1).astype(np.uint64)
        sent = announce[:, None, :] & env.alive[:, :, None] & ~np.eye(self.n, dtype=bool)  # (B, recv, send)
        reach = sent & link
        delivered = reach & (draws >= cfg.loss_probability)
        self.pend_tgt = np.where(delivered, env.task_tgt[:, None, :], self.pend_tgt)
        self.pend_capture = np.where(delivered, capture_t[:, None, :], self.pend_capture)
        self.pend_arrive = np.where(delivered, (t0 + cfg.latency_s)[:, None, None], self.pend_arrive)
        self.pend_sent = np.where(delivered, t0[:, None, None], self.pend_sent)
        if cfg.yield_on_conflict:
            own_tgt, own_cap = self.current_intent(env, slice(None))
            tgt, cap = env.task_tgt[:, None, :], capture_t[:, None, :]
            beats = claim_beats(np.broadcast_to(tgt, delivered.shape), cap, self._ids, own_tgt, own_cap, self._ids)
            lost_conflict = delivered & beats & (tgt == own_tgt[:, :, None]) & (own_tgt >= 0)[:, :, None]
            arrive = np.where(lost_conflict.any(2), (t0 + cfg.latency_s)[:, None], np.inf)
            self.yield_t = np.minimum(self.yield_t, arrive)
        self.stats["sent"] += announce.sum(1)
        self.stats["delivered"] += delivered.sum((1, 2))
        self.stats["lost"] += (reach & ~delivered).sum((1, 2))
        self.stats["out_of_range"] += (sent & ~link).sum((1, 2))

    def yield_times(self) -> np.ndarray | None:
        """(B, N) when a claim that beats each satellite's own capture of the same target arrives [s]
        (inf: none pending); None when sharing or ``yield_on_conflict`` is off."""
        return self.yield_t if self.enabled and self.isl.yield_on_conflict else None

    def end_step(self, t1: np.ndarray) -> None:
        """The step ended at env times ``t1`` (B,): the yield events up to them have happened."""
        if self.enabled:
            self.yield_t = np.where(self.yield_t <= t1[:, None], np.inf, self.yield_t)

    def claims(self, env: VectorConstellation, envs: np.ndarray | None = None) -> NeighbourClaims | None:
        """Deliver the messages due by the env times and return the claim tables (B, N, N) (or of ``envs``)."""
        if not self.enabled:
            return None
        sel = slice(None) if envs is None else envs
        due = self.pend_arrive[sel] <= env.t[sel][:, None, None]
        if due.any():
            self._deliver(sel, due)
        b, n = self.claim_tgt[sel].shape[:2]
        tgt = self.claim_tgt[sel].reshape(b, n, -1)
        cap = self.claim_capture[sel].reshape(b, n, -1)
        own_tgt, own_cap = self.current_intent(env, sel)
        beats = claim_beats(tgt, cap, self._row_sender, own_tgt, own_cap, self._ids)
        return NeighbourClaims(np.where(beats, tgt, -1), cap, cap + self.isl.claim_grace_s, self._row_sender)

    def _deliver(self, sel: slice | np.ndarray, due: np.ndarray) -> None:
        """Turn the messages ``due`` (B', N, N) into claims: each drops its sender's claims whose
        capture was still ahead when it was sent or of its own target, and becomes the sender's
        newest claim (:func:`interfaces.intent.standing_claims`)."""
        tgt, cap = self.claim_tgt[sel], self.claim_capture[sel]
        pend_tgt = self.pend_tgt[sel][..., None]
        abandoned = due[..., None] & ((cap > self.pend_sent[sel][..., None]) | (tgt == pend_tgt))
        tgt, cap = np.where(abandoned, -1, tgt), np.where(abandoned, np.inf, cap)
        new_tgt = np.concatenate([pend_tgt, tgt[..., :-1]], axis=-1)
        new_cap = np.concatenate([self.pend_capture[sel][..., None], cap[..., :-1]], axis=-1)
        self.claim_tgt[sel] = np.where(due[..., None], new_tgt, tgt)
        self.claim_capture[sel] = np.where(due[..., None], new_cap, cap)
        self.pend_arrive[sel] = np.where(due, np.inf, self.pend_arrive[sel])

    @staticmethod
    def current_intent(env: VectorConstellation, sel: slice | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each satellite's capture in progress: (target id or -1, expected capture time [s]), (B, N) each."""
        capture_t = env.task_image_t[sel]  # inf where the image will not fire (sim.tasking)
        on = env.alive[sel] & env.task_active[sel] & (env.task_kind[sel] == CAPTURE) & np.isfinite(capture_t)
        return np.where(on, env.task_tgt[sel], -1), capture_t
