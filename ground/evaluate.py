"""Evaluate a trained run or a baseline policy on seeded episodes (``eomarl eval``).

Episodes are played by the one episode runner (:func:`sim.rollout.run_episodes`: split
evenly over ``num_envs`` parallel envs, nothing cut short, reported in (env, episode) order)
with a policy from the one factory (:func:`ground.policies.policy_factory`). The same
(policy, scenario, episodes, seed, num_envs) always gives the same numbers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flight.config import SupervisorConfig
from ground.policies import policy_factory
from ground.rl.checkpoint import LoadedPolicy, load_policy
from interfaces.baselines import ALL_RULE_NAMES, RULE_NAMES
from sim import ScenarioConfig, get_scenario, validate_config
from sim.config import GB_TO_BITS, ConfigError
from sim.rollout import duplicate_share, failure_share, run_episodes

BASELINES = RULE_NAMES
METRICS = ("return", "unique_captures", "priority_captured", "downlinked_gb", "failures", "steps")


def evaluate(
    policy_or_name,
    scenario: str | Path | ScenarioConfig | None = None,
    episodes: int = 32,
    seed: int = 0,
    num_envs: int = 16,
    deterministic: bool = True,
    which: str = "last",
    supervisor: SupervisorConfig | None = None,
) -> dict:
    """Run ``episodes`` episodes; per-episode arrays and mean/std of the headline metrics.

    ``policy_or_name``: a rule name (:data:`interfaces.baselines.ALL_RULE_NAMES`),
    ``bundle:PATH``, ``checkpoint:RUN``, a run directory (``which`` checkpoint), a
    :class:`LoadedPolicy` or a function ``(obs, mask) -> actions``. ``scenario`` defaults to the
    run's own scenario. ``supervisor``: pass every action through the flight supervisor with
    this config. Returns a JSON-serialisable dict::

        {"policy", "scenario", "episodes", "seed", "num_envs", "deterministic", "supervisor",
         "per_episode": {metric: [..]}, "mean": {metric: x}, "std": {metric: x},
         "failure_share", "duplicate_share", "captures_total"}

    with metrics return, unique_captures, priority_captured, downlinked_gb, failures, steps.
    """
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    if isinstance(policy_or_name, str) and policy_or_name.startswith("checkpoint:"):
        policy_or_name = policy_or_name.removeprefix("checkpoint:")
    if (
        isinstance(policy_or_name, (str, Path))
        and str(policy_or_name) not in ALL_RULE_NAMES
        and not str(policy_or_name).startswith("bundle:")
    ):
        policy_or_name = load_policy(policy_or_name, which)
    if scenario is None:
        if not isinstance(policy_or_name, LoadedPolicy):
            raise ConfigError("evaluate: give a scenario for a baseline policy")
        cfg = validate_config(policy_or_name.scenario_config)
    else:
        cfg = get_scenario(scenario)
    b = max(1, min(num_envs, episodes))
    name, factory = policy_factory(
        policy_or_name, seed=seed, deterministic=deterministic, which=which, supervisor=supervisor
    )
    result = run_episodes(cfg, factory, episodes, seed=seed, num_envs=b)
    per_episode = {m: result[m].tolist() for m in METRICS if m in result}
    per_episode["downlinked_gb"] = (result["downlinked_bits"] / GB_TO_BITS).tolist()
    per_episode = {m: per_episode[m] for m in METRICS}
    return {
        "policy": name,
        "scenario": cfg.name,
        "episodes": episodes,
        "seed": seed,
        "num_envs": b,
        "deterministic": deterministic,
        "supervisor": supervisor is not None,
        "per_episode": per_episode,
        "mean": {m: float(np.mean(v)) for m, v in per_episode.items()},
        "std": {m: float(np.std(v)) for m, v in per_episode.items()},
        "failure_share": failure_share(result),
        "duplicate_share": duplicate_share(result),
        "captures_total": float(np.sum(result["captures"])),
    }


def episode_rows(result: dict) -> list[dict]:
    """One dict of floats per episode of a :func:`sim.rollout.run_episodes` result: return, unique
    and total captures, downlinked data (GB), failures and decision steps."""
    return [
        {
            "return": float(result["return"][i]),
            "unique_captures": float(result["unique_captures"][i]),
            "captures": float(result["captures"][i]),
            "downlinked_gb": float(result["downlinked_bits"][i]) / GB_TO_BITS,
            "failures": float(result["failures"][i]),
            "steps": float(result["steps"][i]),
        }
        for i in range(len(result["return"]))
    ]


def results_table(results: list[dict], title: str = "evaluation"):
    """A rich Table of mean ± std per metric, failed-episode and duplicate-image shares, one row per result;
    a "% of bound" column where a result has ``percent_of_bound`` (``eomarl eval --bound``)."""
    from rich.table import Table

    table = Table(title=title)
    table.add_column("policy")
    table.add_column("scenario")
    shown = ("return", "unique_captures", "priority_captured", "downlinked_gb", "failures")
    for m in shown:
        table.add_column(m.replace("_", " "), justify="right")
    table.add_column("failed %", justify="right")
    table.add_column("duplicate share", justify="right")
    pct = any("percent_of_bound" in r for r in results)
    if pct:
        table.add_column("% of bound", justify="right")
    for r in results:
        cells = [f"{r['mean'][m]:.2f} ± {r['std'][m]:.2f}" for m in shown]
        extra = [
            f"{100 * r['failure_share']:.0f}" if "failure_share" in r else "",
            f"{r['duplicate_share']:.2f}" if "duplicate_share" in r else "",
            *([f"{r['percent_of_bound']:.1f}" if "percent_of_bound" in r else "-"] if pct else []),
        ]
        table.add_row(r["policy"], r["scenario"], *cells, *extra)
    return table


def write_json(result: dict | list, path: str | Path) -> Path:
    """Write results as JSON atomically; returns the path."""
    from ground.io import write_json_atomic

    path = Path(path)
    write_json_atomic(path, result)
    return path
