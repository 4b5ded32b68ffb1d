"""Rule-baseline reference returns per condition (the horizontal lines of every curve).

Each rule (random, greedy, spread, resource-greedy; :mod:`interfaces.baselines`) plays whole
episodes of the condition's scenario (``episodes`` of them, seed 0, 16 parallel envs) through
the one episode runner (:func:`sim.rollout.run_episodes`) and the one policy factory
(:func:`ground.policies.policy_factory`), and the mean and std of the episode statistics are
reported. The rules other than random carry the zero-time guard of
:class:`interfaces.baselines.RulePolicy` (a capture that ends without time passing is not
picked again at once: the satellite charges for one decision); ``guard_steps`` counts it.
"""

from __future__ import annotations

import numpy as np

from sim.rollout import MAX_STEPS_PER_EPISODE

__all__ = ["MAX_STEPS_PER_EPISODE", "play"]


def play(scenario, policy: str, episodes: int, seed: int = 0, num_envs: int = 16, supervisor=None) -> dict:
    """Episode statistics of rule ``policy`` on ``scenario``: per-episode rows and means.

    ``supervisor``: a :class:`flight.config.SupervisorConfig` to pass every action through the
    flight supervisor (None: the bare rule).
    """
    from ground.policies import policy_factory
    from sim.config import GB_TO_BITS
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
        from ground.policies import supervised

        factory = supervised(build, supervisor)
        label = f"{label}+supervisor"
    result = run_episodes(cfg, factory, episodes, seed=seed, num_envs=max(1, min(num_envs, episodes)))
    rows = [{
        "return": float(result["return"][i]),
        "unique_captures": float(result["unique_captures"][i]),
        "captures": float(result["captures"][i]),
        "downlinked_gb": float(result["downlinked_bits"][i]) / GB_TO_BITS,
        "failures": float(result["failures"][i]),
        "steps": float(result["steps"][i]),
        "cut_short": bool(result["cut_short"][i]),
    } for i in range(episodes)]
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
