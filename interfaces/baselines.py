"""Baseline policies usable everywhere (simulator, ground evaluation, flight fallback).

Both take observations (..., obs_dim) and action masks (..., K+3) and return actions (...).

- ``random``: uniform over the valid actions.
- ``greedy``: charge when the battery is low, desaturate when a wheel is fast, downlink when
  storage is high and a station is in view, else capture the highest-priority listed target
  (charge when none is listed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from interfaces.actions import Action
from interfaces.observation import ObservationSpec


def random_actions(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Uniformly random valid actions for masks of shape (..., A)."""
    scores = rng.random(mask.shape)
    return np.argmax(np.where(mask, scores, -1.0), axis=-1)


@dataclass(frozen=True)
class GreedyRules:
    """Thresholds of the greedy rule policy (fractions of capacity / of the wheel limit)."""

    battery_low: float = 0.25
    wheel_high: float = 0.7
    storage_high: float = 0.5


def greedy_actions(obs: np.ndarray, mask: np.ndarray, spec: ObservationSpec,
                   rules: GreedyRules = GreedyRules()) -> np.ndarray:
    """Rule-based actions for observations (..., obs_dim) and masks (..., K+3)."""
    k = spec.k
    battery = obs[..., spec.index("battery_fraction")]
    storage = obs[..., spec.index("storage_fraction")]
    wheels = np.abs(obs[..., [spec.index(f"wheel_speed_fraction_{a}") for a in "xyz"]]).max(-1)
    prio = np.stack([obs[..., spec.index(f"target_{i}_priority")] for i in range(k)], axis=-1)
    prio = np.where(mask[..., :k], prio, -1.0)
    best = np.argmax(prio, axis=-1)
    has_target = mask[..., :k].any(-1)
    action = np.where(has_target, best, Action.CHARGE.index(k))
    downlink = (storage >= rules.storage_high) & mask[..., Action.DOWNLINK.index(k)]
    action = np.where(downlink, Action.DOWNLINK.index(k), action)
    action = np.where(wheels >= rules.wheel_high, Action.DESATURATE.index(k), action)
    action = np.where(battery <= rules.battery_low, Action.CHARGE.index(k), action)
    return action.astype(np.int64)
