"""Evaluate a trained run or a baseline policy on seeded episodes (``eomarl eval``).

Episodes are split evenly over ``num_envs`` parallel envs (env i runs its first q_i
episodes; nothing is cut short, so short failing episodes are not over-represented) and
reported in (env, episode) order. The same (policy, scenario, episodes, seed, num_envs)
always gives the same numbers.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from ground.rl.checkpoint import LoadedPolicy, load_policy
from interfaces.baselines import greedy_actions, random_actions
from sim import ScenarioConfig, VectorConstellation, get_scenario, validate_config
from sim.config import GB_TO_BITS, ConfigError

BASELINES = ("random", "greedy")
METRICS = ("return", "unique_captures", "priority_captured", "downlinked_gb", "failures", "steps")

Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _resolve_policy(
    policy, env: VectorConstellation, seed: int, deterministic: bool, which: str
) -> tuple[str, Policy]:
    if isinstance(policy, str) and policy in BASELINES:
        if policy == "random":
            rng = np.random.default_rng(seed)
            return "random", lambda obs, mask: random_actions(mask, rng)
        return "greedy", lambda obs, mask: greedy_actions(obs, mask, env.spec)
    if isinstance(policy, (str, Path)):
        policy = load_policy(policy, which)
    if isinstance(policy, LoadedPolicy):
        policy.check_compatible(env.spec.hash, env.n)
        gen = torch.Generator().manual_seed(seed)
        loaded = policy
        return f"{loaded.algo}:{loaded.path}", lambda obs, mask: loaded.act(obs, mask, deterministic, gen)
    if callable(policy):
        return getattr(policy, "__name__", "callable"), policy
    raise ConfigError(f"policy must be 'random', 'greedy', a run directory or a LoadedPolicy, got {policy!r}")


def evaluate(
    policy_or_name,
    scenario: str | Path | ScenarioConfig | None = None,
    episodes: int = 32,
    seed: int = 0,
    num_envs: int = 16,
    deterministic: bool = True,
    which: str = "last",
) -> dict:
    """Run ``episodes`` episodes; per-episode arrays and mean/std of the headline metrics.

    ``policy_or_name``: ``"random"``, ``"greedy"``, a run directory (``which`` checkpoint),
    a :class:`LoadedPolicy` or a function ``(obs, mask) -> actions``. ``scenario`` defaults
    to the run's own scenario. Returns a JSON-serialisable dict::

        {"policy", "scenario", "episodes", "seed", "num_envs", "deterministic",
         "per_episode": {metric: [..]}, "mean": {metric: x}, "std": {metric: x}}

    with metrics return, unique_captures, priority_captured, downlinked_gb, failures, steps.
    """
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    if isinstance(policy_or_name, (str, Path)) and str(policy_or_name) not in BASELINES:
        policy_or_name = load_policy(policy_or_name, which)
    if scenario is None:
        if not isinstance(policy_or_name, LoadedPolicy):
            raise ConfigError("evaluate: give a scenario for a baseline policy")
        cfg = validate_config(policy_or_name.scenario_config)
    else:
        cfg = get_scenario(scenario)
    b = max(1, min(num_envs, episodes))
    env = VectorConstellation(cfg, num_envs=b, seed=seed)
    name, act = _resolve_policy(policy_or_name, env, seed, deterministic, which)
    quota = np.full(b, episodes // b) + (np.arange(b) < episodes % b)
    per_env: list[list[dict]] = [[] for _ in range(b)]
    obs, info = env.reset(seed=seed)
    while any(len(per_env[i]) < quota[i] for i in range(b)):
        obs, _, _, _, info = env.step(act(obs, info["action_mask"]))
        for i in np.nonzero(info["episode_done"])[0]:
            if len(per_env[i]) < quota[i]:
                ep = info["episode"]
                per_env[i].append(
                    {
                        "return": float(ep["return"][i]),
                        "unique_captures": float(ep["unique_captures"][i]),
                        "priority_captured": float(ep["priority_captured"][i]),
                        "downlinked_gb": float(ep["downlinked_bits"][i]) / GB_TO_BITS,
                        "failures": float(ep["failures"][i]),
                        "steps": float(ep["steps"][i]),
                    }
                )
    rows = [r for env_rows in per_env for r in env_rows]
    per_episode = {m: [r[m] for r in rows] for m in METRICS}
    return {
        "policy": name,
        "scenario": cfg.name,
        "episodes": episodes,
        "seed": seed,
        "num_envs": b,
        "deterministic": deterministic,
        "per_episode": per_episode,
        "mean": {m: float(np.mean(v)) for m, v in per_episode.items()},
        "std": {m: float(np.std(v)) for m, v in per_episode.items()},
    }


def results_table(results: list[dict], title: str = "evaluation"):
    """A rich Table of mean ± std per metric, one row per result."""
    from rich.table import Table

    table = Table(title=title)
    table.add_column("policy")
    table.add_column("scenario")
    for m in ("return", "unique_captures", "priority_captured", "downlinked_gb", "failures"):
        table.add_column(m.replace("_", " "), justify="right")
    for r in results:
        cells = [
            f"{r['mean'][m]:.2f} ± {r['std'][m]:.2f}"
            for m in ("return", "unique_captures", "priority_captured", "downlinked_gb", "failures")
        ]
        table.add_row(r["policy"], r["scenario"], *cells)
    return table


def write_json(result: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2))
    return path
