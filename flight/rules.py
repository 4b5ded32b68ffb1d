"""Rule policies with the same ``decide(obs, mask)`` interface as a loaded ONNX bundle.

``eomarl-flight --rule-policy greedy`` runs :class:`GreedyPolicy` instead of a bundle: a
policy-free smoke test of the whole link (SITL harness bring-up, benchmarks, deployment
checks). Every rule but ``random`` (:data:`interfaces.baselines.ALL_RULE_NAMES`; ``claim-greedy`` reads
eomarl-v2 intent claims) is a rule policy of
:mod:`interfaces.baselines` (:class:`~interfaces.baselines.RulePolicy`), so their decisions
equal the baselines' in the simulator. On board the zero-time guard is off: a decision may be
asked for again at the same mission time (a re-sent or re-timed request), which the guard would
take for a capture that took no time. In the simulator no capture of the preset scenarios
takes zero time (the imager waits for room until its window closes), so both agree there.
"""

from __future__ import annotations

import numpy as np

from interfaces.actions import Action
from interfaces.baselines import rule_policy as baseline_rule
from interfaces.observation import DEFAULT_SPEC, ObservationSpec, get_spec


class RuleFlightPolicy:
    """A rule of :mod:`interfaces.baselines` as a flight policy (``logits``: 0 for the choice, -inf elsewhere)."""

    rule = "greedy"

    def __init__(self, spec: ObservationSpec = DEFAULT_SPEC, sat_id: int = 0):
        self.spec = spec
        self.sat_id = int(sat_id)
        self._rule = baseline_rule(self.rule, spec, sat_index=self.sat_id, guard=False)
        self.manifest = {"kind": "rule", "name": self.rule, "spec": spec.name, "spec_hash": spec.hash}

    def decide(self, obs: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]:
        action = int(self._rule(obs, mask))
        logits = np.full(self.spec.n_actions, -np.inf, dtype=np.float32)
        logits[action] = 0.0
        return action, logits


class GreedyPolicy(RuleFlightPolicy):
    """The greedy rule."""

    rule = "greedy"


class EarliestPolicy(RuleFlightPolicy):
    """The earliest-first rule: capture the listed target whose window closes first."""

    rule = "earliest"


class SpreadPolicy(RuleFlightPolicy):
    """The spread rule: satellite ``sat_id`` takes the ``sat_id``-th best target of its list."""

    rule = "spread"


class ResourceGreedyPolicy(RuleFlightPolicy):
    """The resource-aware greedy rule."""

    rule = "resource-greedy"


class ClaimGreedyPolicy(RuleFlightPolicy):
    """Greedy over the targets no neighbour claimed (an ``eomarl-v2`` spec: intent sharing)."""

    rule = "claim-greedy"

    def __init__(self, spec: ObservationSpec | None = None, sat_id: int = 0):
        super().__init__(get_spec("eomarl-v2") if spec is None else spec, sat_id)


class ChargePolicy:
    """Always charge (the most conservative policy; used in tests)."""

    def __init__(self, spec: ObservationSpec = DEFAULT_SPEC, sat_id: int = 0):
        self.spec = spec
        self.sat_id = int(sat_id)
        self.manifest = {"kind": "rule", "name": "charge", "spec": spec.name, "spec_hash": spec.hash}

    def decide(self, obs: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]:
        action = Action.CHARGE.index(self.spec.k)
        logits = np.full(self.spec.n_actions, -np.inf, dtype=np.float32)
        logits[action] = 0.0
        return action, logits


RULE_POLICIES = {
    "greedy": GreedyPolicy,
    "earliest": EarliestPolicy,
    "spread": SpreadPolicy,
    "resource-greedy": ResourceGreedyPolicy,
    "claim-greedy": ClaimGreedyPolicy,
    "charge": ChargePolicy,
}
"""Names accepted by ``--rule-policy``."""


def rule_policy(name: str, *, sat_id: int = 0, spec_name: str = "eomarl-v1", k: int = 4):
    """Build a rule policy by name (KeyError for an unknown one; SpecError for claim-greedy on a spec
    without intent claims)."""
    return RULE_POLICIES[name](get_spec(spec_name, k), sat_id)
