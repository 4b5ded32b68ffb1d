"""Run whole episodes of a scenario with a baseline policy, batched, and collect statistics."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from interfaces.baselines import greedy_actions, random_actions
from sim.config import ConfigError, ScenarioConfig
from sim.core import VectorConstellation

PolicyFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(obs (B, N, obs_dim), mask (B, N, A)) -> actions (B, N)."""

EPISODE_FIELDS = ("return", "unique_captures", "priority_captured", "captures", "downlinked_bits",
                  "failures", "steps", "sim_time_s")


def baseline_policy(name: str, env: VectorConstellation, seed: int = 0) -> PolicyFn:
    """The ``random`` (masked uniform) or ``greedy`` (rule) policy for ``env``."""
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda obs, mask: random_actions(mask, rng)
    if name == "greedy":
        return lambda obs, mask: greedy_actions(obs, mask, env.spec)
    raise ConfigError(f"unknown baseline policy {name!r}; use 'random' or 'greedy'")


def run_episodes(scenario: ScenarioConfig | str, policy: str | Callable[[VectorConstellation], PolicyFn],
                 episodes: int, seed: int = 0, num_envs: int | None = None,
                 progress: Callable[[int], None] | None = None) -> dict[str, np.ndarray]:
    """Play ``episodes`` full episodes and return each finished episode's statistics.

    Env i of the batch is seeded from ``seed`` (SeedSequence spawn), so results depend only
    on (scenario, policy, episodes, seed, num_envs). Returns arrays of length ``episodes``.
    """
    if episodes < 1:
        raise ConfigError("episodes must be >= 1")
    num_envs = min(episodes, num_envs or episodes)
    env = VectorConstellation(scenario, num_envs=num_envs, seed=seed)
    act = baseline_policy(policy, env, seed) if isinstance(policy, str) else policy(env)
    obs, info = env.reset(seed=seed)
    collected: dict[str, list[float]] = {k: [] for k in EPISODE_FIELDS}
    started = num_envs  # episodes begun so far; an env stops contributing once all are begun
    active = np.ones(num_envs, dtype=bool)
    while active.any():
        actions = act(obs, info["action_mask"])
        obs, _, _, _, info = env.step(actions)
        for e in np.nonzero(info["episode_done"] & active)[0]:
            for key in EPISODE_FIELDS:
                collected[key].append(float(info["episode"][key][e]))
            if progress is not None:
                progress(1)
            if started < episodes:
                started += 1
            else:
                active[e] = False
    return {k: np.array(v[:episodes]) for k, v in collected.items()}
