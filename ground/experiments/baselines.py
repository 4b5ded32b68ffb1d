"""Rule-baseline reference returns per condition (the horizontal lines of every curve).

Each rule (:data:`interfaces.baselines.RULE_NAMES`) plays whole
episodes of the condition's scenario (``episodes`` of them, seed 0, 16 parallel envs) through
the one episode runner (:func:`sim.rollout.run_episodes`) and the one policy factory
(:func:`ground.policies.policy_factory`), and the mean and std of the episode statistics are
reported. The rules other than random carry the zero-time guard of
:class:`interfaces.baselines.RulePolicy` (a capture that ends without time passing is not
picked again at once: the satellite charges for one decision); ``guard_steps`` counts it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.rollout import MAX_STEPS_PER_EPISODE

__all__ = ["MAX_STEPS_PER_EPISODE", "play"]


def play(scenario, policy: str, episodes: int, seed: int = 0, num_envs: int = 16, supervisor=None) -> dict:
    """Episode statistics of rule ``policy`` on ``scenario``: per-episode rows and means.

    ``supervisor``: a :class:`flight.config.SupervisorConfig` to pass every action through the
    flight supervisor (None: the bare rule).
    """
    from ground.evaluate import episode_rows
    from ground.policies import policy_factory
    from sim.rollout import duplicate_share, failure_share, run_episodes
    from sim.scenarios import get_scenario

    cfg = get_scenario(scenario)
    guards: list = []

    def build(env):
        fn = base(env)
        guards.append(fn)
        return fn

    label, base = policy_factory(policy, seed=seed)
    factory = build
    if supervisor is not None:
        from ground.supervised import supervised

        factory = supervised(build, supervisor)
        label = f"{label}+supervisor"
    result = run_episodes(cfg, factory, episodes, seed=seed, num_envs=max(1, min(num_envs, episodes)))
    rows = [{**row, "cut_short": bool(cut)} for row, cut in zip(episode_rows(result), result["cut_short"], strict=True)]
    keys = ("return", "unique_captures", "captures", "downlinked_gb", "failures", "steps")
    return {
        "policy": label,
        "scenario": cfg.name,
        "episodes": int(episodes),
        "seed": int(seed),
        "guard_steps": int(sum(getattr(g, "guard_steps", 0) for g in guards)),
        "failure_share": failure_share(result),
        "duplicate_share": duplicate_share(result),
        "per_episode": rows,
        "mean": {key: float(np.mean([r[key] for r in rows])) for key in keys},
        "std": {key: float(np.std([r[key] for r in rows])) for key in keys},
    }


STRESS_SCENARIO = str(
    Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "cluster-random-limited-battery.toml"
)
"""The cluster with the limited battery and every randomisation at once (a scenario file)."""

TABLE_SCENARIOS = ("cluster", "cluster-random", "cluster-limited-battery", "single", STRESS_SCENARIO)
"""The scenarios of the committed baselines table (the last one a stress case: both hard factors)."""

TABLE_COLUMNS = (
    "scenario",
    "policy",
    "supervisor",
    "episodes",
    "return_mean",
    "return_std",
    "failure_pct",
    "duplicate_share",
    "supervisor_cost_pct",
)


def baseline_table(
    scenarios=TABLE_SCENARIOS, policies=None, episodes: int = 32, seed: int = 0, num_envs: int = 16, progress=None
) -> list[dict]:
    """Every rule, without and with the flight supervisor (default ``[supervisor]``), on the same episodes.

    Returns one row per (scenario, policy, supervisor) with :data:`TABLE_COLUMNS`;
    ``supervisor_cost_pct`` is the return lost to the supervisor in % of the bare rule's return
    (negative: it gained). ``progress(text)`` is called after each row.
    """
    from flight.config import SupervisorConfig
    from interfaces.baselines import RULE_NAMES

    rows = []
    for scenario in scenarios:
        for policy in policies or RULE_NAMES:
            bare = play(scenario, policy, episodes, seed=seed, num_envs=num_envs)
            sup = play(scenario, policy, episodes, seed=seed, num_envs=num_envs, supervisor=SupervisorConfig())
            base = bare["mean"]["return"]
            for result, on in ((bare, False), (sup, True)):
                cost = 100.0 * (base - result["mean"]["return"]) / abs(base) if (on and base) else 0.0
                rows.append(
                    {
                        "scenario": result["scenario"],
                        "policy": policy,
                        "supervisor": on,
                        "episodes": result["episodes"],
                        "return_mean": result["mean"]["return"],
                        "return_std": result["std"]["return"],
                        "failure_pct": 100.0 * result["failure_share"],
                        "duplicate_share": result["duplicate_share"],
                        "supervisor_cost_pct": cost,
                    }
                )
                if progress is not None:
                    progress(f"{result['scenario']} {result['policy']}: {result['mean']['return']:.2f}")
    return rows


def table_markdown(rows: list[dict]) -> str:
    """The table as markdown (one line per row)."""
    lines = [
        "| scenario | policy | supervisor | return (mean ± std) | failed episodes | duplicate share "
        "| supervisor cost |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cost = f"{r['supervisor_cost_pct']:+.1f} %" if r["supervisor"] else ""
        lines.append(
            f"| {r['scenario']} | {r['policy']} | {'yes' if r['supervisor'] else 'no'} | "
            f"{r['return_mean']:.2f} ± {r['return_std']:.2f} | {r['failure_pct']:.1f} % | "
            f"{r['duplicate_share']:.2f} | {cost} |"
        )
    return "\n".join(lines) + "\n"
