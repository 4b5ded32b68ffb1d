"""Rule policies with the same ``decide(obs, mask)`` interface as a loaded ONNX bundle.

``eomarl-flight --rule-policy greedy`` runs :class:`GreedyPolicy` instead of a bundle: a
policy-free smoke test of the whole link (SITL harness bring-up, benchmarks, deployment
checks). It is :func:`interfaces.baselines.greedy_actions`, so its decisions equal the
``greedy`` baseline's in the simulator.
"""

from __future__ import annotations

import numpy as np

from interfaces.actions import Action
from interfaces.baselines import GreedyRules, greedy_actions
from interfaces.observation import DEFAULT_SPEC, ObservationSpec, get_spec


class GreedyPolicy:
    """The greedy rule baseline as a flight policy (``logits``: 0 for the choice, -inf elsewhere)."""

    def __init__(self, spec: ObservationSpec = DEFAULT_SPEC, sat_id: int = 0, rules: GreedyRules | None = None):
        self.spec = spec
        self.sat_id = int(sat_id)
        self.rules = rules or GreedyRules()
        self.manifest = {"kind": "rule", "name": "greedy", "spec": spec.name, "spec_hash": spec.hash}

    def decide(self, obs: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]:
        action = int(greedy_actions(obs, mask, self.spec, self.rules))
        logits = np.full(self.spec.n_actions, -np.inf, dtype=np.float32)
        logits[action] = 0.0
        return action, logits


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


RULE_POLICIES = {"greedy": GreedyPolicy, "charge": ChargePolicy}
"""Names accepted by ``--rule-policy``."""


def rule_policy(name: str, *, sat_id: int = 0, spec_name: str = "eomarl-v1", k: int = 4):
    """Build a rule policy by name (KeyError for an unknown one)."""
    return RULE_POLICIES[name](get_spec(spec_name, k), sat_id)
