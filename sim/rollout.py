"""The one seeded episode runner: play whole episodes of a scenario, batched over envs.

Episodes are split evenly over ``num_envs`` parallel envs (env i runs its first q_i episodes,
q_i = episodes // B plus one for the first episodes % B envs); nothing is cut short, so short
failing episodes are not over-represented. The envs are seeded from ``seed`` (the simulator's
SeedSequence spawn) and autoreset, and results are reported in (env, episode) order, so they
depend only on (scenario, policy, episodes, seed, num_envs).

A policy is given as a rule name (:data:`interfaces.baselines.RULE_NAMES`) or as a factory
``env -> PolicyFn`` that is called once with the batched env (so it can read the spec, the
team size or the raw telemetry of the env it plays).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from interfaces.baselines import RULE_NAMES, rule_policy
from sim.config import ConfigError, ScenarioConfig
from sim.core import VectorConstellation
from sim.reward import STAT_KEYS

PolicyFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(obs (B, N, obs_dim), mask (B, N, A)) -> actions (B, N)."""

PolicyFactory = Callable[[VectorConstellation], PolicyFn]
"""Builds the policy for the batched env it will play."""

StepHook = Callable[[VectorConstellation, np.ndarray, np.ndarray, dict], None]
"""(env, actions (B, N), team reward (B,), step info) -> None, after every step."""

EPISODE_FIELDS = STAT_KEYS
"""Per-episode statistics the runner returns (the simulator's episode record), plus ``cut_short``."""

MAX_STEPS_PER_EPISODE = 20_000
"""An episode with more decisions than this is stopped and reported ``cut_short``."""


def baseline_policy(name: str, env: VectorConstellation, seed: int = 0) -> PolicyFn:
    """The rule policy ``name`` (random | greedy | spread | resource-greedy) for ``env``."""
    if name not in RULE_NAMES:
        raise ConfigError(f"unknown baseline policy {name!r}; use one of {', '.join(RULE_NAMES)}")
    return rule_policy(name, env.spec, seed=seed)


def episode_quota(episodes: int, num_envs: int) -> np.ndarray:
    """Episodes each of ``num_envs`` envs plays so that they sum to ``episodes`` (first envs get one more)."""
    return np.full(num_envs, episodes // num_envs) + (np.arange(num_envs) < episodes % num_envs)


def run_episodes(
    scenario: ScenarioConfig | str,
    policy: str | PolicyFactory,
    episodes: int,
    seed: int = 0,
    num_envs: int | None = None,
    progress: Callable[[int], None] | None = None,
    max_steps: int = MAX_STEPS_PER_EPISODE,
    on_step: StepHook | None = None,
) -> dict[str, np.ndarray]:
    """Play ``episodes`` full episodes and return each one's statistics.

    Args:
        scenario: a preset name, a ``.toml`` path or a config.
        policy: a rule name or a factory ``env -> PolicyFn`` (see the module docstring).
        episodes: how many episodes in all (>= 1).
        seed: seeds the envs and the ``random`` rule.
        num_envs: parallel envs (default: one per episode).
        progress: called with 1 after every finished episode.
        max_steps: decisions after which an episode is stopped and reported ``cut_short``.
        on_step: called after every step with ``(env, actions, reward, info)`` (per-step records:
            the SITL harness); with autoreset a finished env is already reset when it runs.

    Returns:
        ``{field: array (episodes,)}`` for :data:`EPISODE_FIELDS` and ``cut_short`` (bool),
        in (env, episode) order.
    """
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    if max_steps < 1:
        raise ConfigError(f"max_steps must be >= 1, got {max_steps}")
    b = max(1, min(episodes, num_envs or episodes))
    env = VectorConstellation(scenario, num_envs=b, seed=seed)
    act = baseline_policy(policy, env, seed) if isinstance(policy, str) else policy(env)
    quota = episode_quota(episodes, b)
    rows: list[list[dict]] = [[] for _ in range(b)]
    obs, info = env.reset(seed=seed)
    steps = np.zeros(b, dtype=np.int64)
    while any(len(rows[i]) < quota[i] for i in range(b)):
        actions = act(obs, info["action_mask"])
        obs, reward, _, _, info = env.step(actions)
        if on_step is not None:
            on_step(env, actions, reward, info)
        steps += 1
        over = (steps >= max_steps) & ~info["episode_done"]
        if over.any():  # stop runaway episodes; their statistics so far are in info["episode"]
            cut = np.nonzero(over)[0]
            env._reset_envs(cut)
            obs[cut], info["action_mask"][cut] = env._observe_and_mask(cut)
        for i in np.nonzero(info["episode_done"] | over)[0]:
            steps[i] = 0
            if len(rows[i]) >= quota[i]:
                continue
            row = {key: float(info["episode"][key][i]) for key in EPISODE_FIELDS}
            row["cut_short"] = bool(over[i])
            rows[i].append(row)
            if progress is not None:
                progress(1)
    flat = [r for env_rows in rows for r in env_rows]
    out = {key: np.array([r[key] for r in flat]) for key in EPISODE_FIELDS}
    out["cut_short"] = np.array([r["cut_short"] for r in flat], dtype=bool)
    return out


def duplicate_share(result: dict[str, np.ndarray]) -> float:
    """Share of all images that repeat a target someone had already imaged (0 when there are none)."""
    captures = float(np.sum(result["captures"]))
    return 0.0 if captures <= 0 else 1.0 - float(np.sum(result["unique_captures"])) / captures


def failure_share(result: dict[str, np.ndarray]) -> float:
    """Share of episodes in which at least one satellite failed."""
    return float(np.mean(np.asarray(result["failures"]) > 0))
