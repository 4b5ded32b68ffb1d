"""Rule baseline policies usable everywhere (simulator, ground evaluation, flight fallback).

Every rule takes observations (..., obs_dim) and action masks (..., K+3) and returns actions
(...); the satellite axis, where there is one, is the last batch axis (..., N, obs_dim).

==================  =========================================================================
rule                what it does
==================  =========================================================================
``random``          uniform over the valid actions.
``greedy``          charge when the battery is low, desaturate when a wheel is fast, downlink
                    when storage is high and a station is in view, else capture the
                    highest-priority listed target (charge when none is listed).
``earliest``        greedy's resource rules, but capture the first listed target (the window
                    that closes first), whatever its priority: every target in turn.
``spread``          greedy's resource rules, but satellite k of a team captures the k-th best
                    target of its own list (priority descending, ties by list order, i.e.
                    earliest window close first; with m < k + 1 listed targets it takes rank
                    k mod m), so identical satellites seeing identical lists split them.
``claim-greedy``    greedy that skips every listed target a neighbour claimed over the
                    inter-satellite link (eomarl-v2 observations: ``target_k_claimed``), the
                    highest-priority unclaimed one instead; charge when all are claimed. What
                    intent sharing alone buys a rule.
``resource-greedy`` greedy's target choice with resource rules that act ahead of need: keep
                    enough battery to reach the end of the current or next eclipse, desaturate
                    before a slew could saturate a wheel, downlink whenever a station is in
                    view and data is waiting, never capture into full storage.
==================  =========================================================================

Rules other than ``random`` carry one guard (:class:`RulePolicy`): a capture that ends without
time passing (no image: its storage is full in a simulator that gives up at once, or its
window closes on the decision tick) leaves the observation as it was, and a deterministic rule
would pick that same capture again forever. When the observation's time did not advance since
a capture was chosen, the satellite charges for that one decision. The guard reads only the
observation, so it behaves the same in the simulator and on board.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from interfaces.actions import Action
from interfaces.errors import SpecError
from interfaces.observation import ObservationSpec, uses_claims

RULE_NAMES = ("random", "greedy", "earliest", "spread", "resource-greedy")
"""The rules every observation spec supports (the baseline tables play them all)."""
INTENT_RULE_NAMES = ("claim-greedy",)
"""Rules that read intent claims (eomarl-v2 observations only)."""
ALL_RULE_NAMES = RULE_NAMES + INTENT_RULE_NAMES
"""Names accepted by :func:`rule_policy`."""
RULE_CHOICES = " | ".join(RULE_NAMES)
"""The rule names as command-line help lists them (``random | greedy | ...``)."""
ALL_RULE_CHOICES = " | ".join(ALL_RULE_NAMES)
"""Every rule name, intent rules included, as command-line help lists them."""


def random_actions(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Uniformly random valid actions for masks of shape (..., A)."""
    scores = rng.random(mask.shape)
    return np.argmax(np.where(mask, scores, -1.0), axis=-1)


@dataclass(frozen=True)
class GreedyRules:
    """Thresholds of the greedy and spread rules (fractions of capacity / of the wheel limit)."""

    battery_low: float = 0.25
    wheel_high: float = 0.7
    storage_high: float = 0.5


@dataclass(frozen=True)
class ResourceRules:
    """Thresholds of the resource-aware greedy rule (observation units).

    Times are in units of the spec's ``time_scale_s``; battery drain is the fraction of capacity
    used per ``time_scale_s`` at the eclipse load. The default drain (0.45 per 5700 s) is the
    bus and wheel base load (11.2 W) plus imaging on the paper's smallest battery (50 Wh), so
    the rule is safe there and never fires on the 400 Wh default, which stays far above it.
    """

    battery_floor: float = 0.15
    """Always keep this fraction in reserve [-]."""
    drain_per_scale: float = 0.45
    """Battery fraction used per time_scale_s at the eclipse load [-]."""
    eclipse_lead: float = 0.25
    """Start topping up this long (time_scale units) before an eclipse begins [-]."""
    wheel_high: float = 0.6
    """Desaturate when any wheel is faster than this fraction of the limit [-]."""
    wheel_idle: float = 0.35
    """Desaturate in sunlight when no target is listed and a wheel is above this fraction [-]."""
    storage_downlink: float = 0.5
    """Downlink in a station window once this fraction of storage holds data [-]."""
    storage_full: float = 0.98
    """Never capture above this storage fraction (downlink or charge instead) [-]."""


def _features(obs: np.ndarray, spec: ObservationSpec) -> dict[str, np.ndarray]:
    k = spec.k
    return {
        "battery": obs[..., spec.index("battery_fraction")],
        "storage": obs[..., spec.index("storage_fraction")],
        "wheel": np.abs(obs[..., [spec.index(f"wheel_speed_fraction_{a}") for a in "xyz"]]).max(-1),
        "priority": np.stack([obs[..., spec.index(f"target_{i}_priority")] for i in range(k)], axis=-1),
        "eclipse_start": obs[..., spec.index("eclipse_start")],
        "eclipse_end": obs[..., spec.index("eclipse_end")],
    }


def _best_target(priority: np.ndarray, mask: np.ndarray, k: int) -> np.ndarray:
    """Slot of the highest-priority listed target (the earliest slot on ties); -1 when none."""
    prio = np.where(mask[..., :k], priority, -1.0)
    best = np.argmax(prio, axis=-1)
    return np.where(mask[..., :k].any(-1), best, -1)


def _earliest_target(mask: np.ndarray, k: int) -> np.ndarray:
    """The first listed slot (the window that closes first: the lists are sorted by close time); -1 when none."""
    listed = mask[..., :k]
    return np.where(listed.any(-1), np.argmax(listed, axis=-1), -1)


def _spread_target(priority: np.ndarray, mask: np.ndarray, k: int, sat_index: np.ndarray) -> np.ndarray:
    """Slot of rank ``sat_index mod m`` among the m listed targets (priority descending, stable); -1 when none."""
    listed = mask[..., :k]
    prio = np.where(listed, priority, -np.inf)
    order = np.argsort(-prio, axis=-1, kind="stable")  # listed slots first, best first, ties by slot
    count = listed.sum(-1)
    rank = np.mod(sat_index, np.maximum(count, 1))
    slot = np.take_along_axis(order, rank[..., None], axis=-1)[..., 0]
    return np.where(count > 0, slot, -1)


def _greedy_from_target(target: np.ndarray, f: dict, mask: np.ndarray, k: int, rules: GreedyRules) -> np.ndarray:
    action = np.where(target >= 0, target, Action.CHARGE.index(k))
    downlink = (f["storage"] >= rules.storage_high) & mask[..., Action.DOWNLINK.index(k)]
    action = np.where(downlink, Action.DOWNLINK.index(k), action)
    action = np.where(f["wheel"] >= rules.wheel_high, Action.DESATURATE.index(k), action)
    action = np.where(f["battery"] <= rules.battery_low, Action.CHARGE.index(k), action)
    return action.astype(np.int64)


def greedy_actions(
    obs: np.ndarray, mask: np.ndarray, spec: ObservationSpec, rules: GreedyRules = GreedyRules()
) -> np.ndarray:
    """Greedy rule actions for observations (..., obs_dim) and masks (..., K+3)."""
    f = _features(obs, spec)
    return _greedy_from_target(_best_target(f["priority"], mask, spec.k), f, mask, spec.k, rules)


def earliest_actions(
    obs: np.ndarray, mask: np.ndarray, spec: ObservationSpec, rules: GreedyRules = GreedyRules()
) -> np.ndarray:
    """Earliest-first rule actions: capture the listed target whose window closes first, whatever its
    priority (greedy's resource rules on top). Taking every target in turn leaves none behind: where
    resources do not bind and priorities are alike, this images the most (near the offline optimum on
    the single satellite and the Walker constellation, docs/bound.md)."""
    f = _features(obs, spec)
    return _greedy_from_target(_earliest_target(mask, spec.k), f, mask, spec.k, rules)


def claim_greedy_actions(
    obs: np.ndarray, mask: np.ndarray, spec: ObservationSpec, rules: GreedyRules = GreedyRules()
) -> np.ndarray:
    """Greedy over the listed targets no neighbour claimed (SpecError for a spec without claims)."""
    if not uses_claims(spec):
        raise SpecError(f"the claim-greedy rule needs an observation spec with intent claims, not {spec.name!r}")
    k = spec.k
    claimed = np.stack([obs[..., spec.index(f"target_{i}_claimed")] for i in range(k)], axis=-1) > 0.5
    free = np.concatenate([mask[..., :k] & ~claimed, mask[..., k:]], axis=-1)
    f = _features(obs, spec)
    return _greedy_from_target(_best_target(f["priority"], free, k), f, mask, k, rules)


def spread_actions(
    obs: np.ndarray,
    mask: np.ndarray,
    spec: ObservationSpec,
    sat_index: np.ndarray | int | None = None,
    rules: GreedyRules = GreedyRules(),
) -> np.ndarray:
    """Spread rule actions: satellite k captures the k-th best target of its own list.

    ``sat_index`` is each satellite's index in its team, broadcast against the batch shape;
    None means the position on the satellite axis (obs of shape (..., N, obs_dim)).
    """
    if sat_index is None:
        if obs.ndim < 2:
            raise SpecError("spread_actions: give sat_index for an observation without a satellite axis")
        sat_index = np.arange(obs.shape[-2])
    index = np.broadcast_to(np.asarray(sat_index, dtype=np.int64), obs.shape[:-1])
    f = _features(obs, spec)
    return _greedy_from_target(_spread_target(f["priority"], mask, spec.k, index), f, mask, spec.k, rules)


def resource_greedy_actions(
    obs: np.ndarray, mask: np.ndarray, spec: ObservationSpec, rules: ResourceRules = ResourceRules()
) -> np.ndarray:
    """Resource-aware greedy actions (see the module docstring), in priority order.

    1. battery below ``floor + drain x (time to the end of the current eclipse)``, or, when an
       eclipse starts within ``eclipse_lead``, below ``floor + drain x (its duration)``: charge;
    2. a wheel above ``wheel_high`` (or above ``wheel_idle`` in sunlight with nothing listed):
       desaturate;
    3. a station in view and storage above ``storage_downlink`` (or no target listed and any
       data): downlink;
    4. the best listed target, unless storage is above ``storage_full``; else charge.
    """
    k = spec.k
    f = _features(obs, spec)
    start, end = f["eclipse_start"], f["eclipse_end"]
    in_eclipse = (start <= 0.0) & (end > 0.0)
    soon = ~in_eclipse & (start <= rules.eclipse_lead)
    horizon = np.where(in_eclipse, end, np.where(soon, end - np.maximum(start, 0.0), 0.0))
    need = rules.battery_floor + rules.drain_per_scale * np.maximum(horizon, 0.0)
    target = _best_target(f["priority"], mask, k)
    can_downlink = mask[..., Action.DOWNLINK.index(k)]
    action = np.where((target >= 0) & (f["storage"] < rules.storage_full), target, Action.CHARGE.index(k))
    downlink = can_downlink & ((f["storage"] >= rules.storage_downlink) | ((target < 0) & (f["storage"] > 0.0)))
    action = np.where(downlink, Action.DOWNLINK.index(k), action)
    idle_wheel = (target < 0) & ~in_eclipse & (f["wheel"] >= rules.wheel_idle)
    action = np.where((f["wheel"] >= rules.wheel_high) | idle_wheel, Action.DESATURATE.index(k), action)
    action = np.where(f["battery"] < need, Action.CHARGE.index(k), action)
    return action.astype(np.int64)


class RulePolicy:
    """A named rule as a stateful policy ``(obs, mask) -> actions`` with the zero-time guard.

    Args:
        name: one of :data:`ALL_RULE_NAMES`.
        spec: the observation spec of the observations it will see.
        seed: seed of ``random``'s generator.
        sat_index: team index of each satellite for ``spread`` (None: the satellite axis).
        guard: apply the zero-time guard; it assumes one call per simulator step (off on board,
            where one decision may be asked for again at the same mission time).
    """

    def __init__(
        self,
        name: str,
        spec: ObservationSpec,
        seed: int = 0,
        sat_index: np.ndarray | int | None = None,
        guard: bool = True,
    ) -> None:
        if name not in ALL_RULE_NAMES:
            raise SpecError(f"unknown rule policy {name!r}; known: {', '.join(ALL_RULE_NAMES)}")
        if name in INTENT_RULE_NAMES and not uses_claims(spec):
            raise SpecError(
                f"the {name} rule needs an observation spec with intent claims (eomarl-v2), not {spec.name!r}"
            )
        self.name = name
        self.guard = guard
        self.spec = spec
        self.sat_index = sat_index
        self._rng = np.random.default_rng(seed)
        self._time = spec.index("time_fraction")
        self._last_time: np.ndarray | None = None
        self._last_capture: np.ndarray | None = None
        self.guard_steps = 0
        """Satellite decisions the zero-time guard turned into charge so far."""

    def _rule(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        if self.name == "random":
            return random_actions(mask, self._rng)
        if self.name == "greedy":
            return greedy_actions(obs, mask, self.spec)
        if self.name == "earliest":
            return earliest_actions(obs, mask, self.spec)
        if self.name == "spread":
            return spread_actions(obs, mask, self.spec, self.sat_index)
        if self.name == "claim-greedy":
            return claim_greedy_actions(obs, mask, self.spec)
        return resource_greedy_actions(obs, mask, self.spec)

    def __call__(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Actions (...) for observations (..., obs_dim) and masks (..., K+3)."""
        obs, mask = np.asarray(obs), np.asarray(mask, dtype=bool)
        actions = np.asarray(self._rule(obs, mask), dtype=np.int64)
        if self.name == "random" or not self.guard:
            return actions
        now = obs[..., self._time]
        if self._last_time is not None and self._last_time.shape == now.shape:
            stuck = self._last_capture & (now == self._last_time)
            self.guard_steps += int(np.count_nonzero(stuck))
            actions = np.where(stuck, Action.CHARGE.index(self.spec.k), actions)
        self._last_time = now.copy()
        self._last_capture = actions < self.spec.k
        return actions


def rule_policy(
    name: str, spec: ObservationSpec, seed: int = 0, sat_index: np.ndarray | int | None = None, guard: bool = True
) -> RulePolicy:
    """The rule ``name`` (:data:`ALL_RULE_NAMES`) as a policy; SpecError for an unknown name."""
    return RulePolicy(name, spec, seed=seed, sat_index=sat_index, guard=guard)
