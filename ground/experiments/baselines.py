"""Random and greedy reference returns per condition (the horizontal lines of every curve).

Both play whole episodes of the condition's scenario (``episodes`` of them, seed 0, 16
parallel envs) and report the mean and std of the episode statistics.

The greedy baseline carries one guard. In the simulator a capture that cannot store its
image (storage full) completes at once, without an image and without time passing; the
greedy rule, which does not know the image size, would pick that same capture again and the
episode would never end (a zero-duration loop, seen on ``single-limited-storage``). When a
step took no time, the guard makes the satellites whose capture failed charge for that one
decision instead. It changes nothing where storage never fills (the default conditions).
"""

from __future__ import annotations

import numpy as np

from interfaces.actions import Action
from interfaces.baselines import greedy_actions, random_actions

MAX_STEPS_PER_EPISODE = 20_000


def play(scenario, policy: str, episodes: int, seed: int = 0, num_envs: int = 16) -> dict:
    """Episode statistics of ``policy`` (random | greedy) on ``scenario``: per-episode lists and means."""
    from sim import VectorConstellation
    from sim.config import GB_TO_BITS

    b = max(1, min(num_envs, episodes))
    env = VectorConstellation(scenario, num_envs=b, seed=seed)
    rng = np.random.default_rng(seed)
    k = env.k
    charge, n_capture = Action.CHARGE.index(k), k
    quota = np.full(b, episodes // b) + (np.arange(b) < episodes % b)
    finished = np.zeros(b, dtype=int)
    rows: list[dict] = []
    obs, info = env.reset(seed=seed)
    stuck = np.zeros((b, env.n), dtype=bool)
    steps_in_episode = np.zeros(b, dtype=int)
    guard_used = 0
    while (finished < quota).any():
        mask = info["action_mask"]
        if policy == "random":
            actions = random_actions(mask, rng)
        elif policy == "greedy":
            actions = greedy_actions(obs, mask, env.spec)
            guard_used += int(stuck.sum())
            actions = np.where(stuck, charge, actions)
        else:
            raise ValueError(f"unknown baseline {policy!r}")
        obs, _, _, _, info = env.step(actions)
        steps_in_episode += 1
        zero = info["step_duration_s"] <= 0.0
        stuck = zero[:, None] & (actions < n_capture) & ~info["captured"]
        done = info["episode_done"] | (steps_in_episode >= MAX_STEPS_PER_EPISODE)
        for e in np.nonzero(done & (finished < quota))[0]:
            ep = info["episode"]
            rows.append({
                "return": float(ep["return"][e]),
                "unique_captures": float(ep["unique_captures"][e]),
                "captures": float(ep["captures"][e]),
                "downlinked_gb": float(ep["downlinked_bits"][e]) / GB_TO_BITS,
                "failures": float(ep["failures"][e]),
                "steps": float(ep["steps"][e]),
                "cut_short": bool(not info["episode_done"][e]),
            })
            finished[e] += 1
        steps_in_episode[info["episode_done"]] = 0
        if (steps_in_episode >= MAX_STEPS_PER_EPISODE).any():  # should not happen with the guard
            raise RuntimeError(f"{policy} baseline: an episode of {scenario.name} exceeded "
                               f"{MAX_STEPS_PER_EPISODE} decisions (zero-duration loop)")
    keys = ("return", "unique_captures", "captures", "downlinked_gb", "failures", "steps")
    return {
        "policy": policy,
        "scenario": scenario.name,
        "episodes": int(episodes),
        "seed": int(seed),
        "guard_steps": int(guard_used),
        "per_episode": rows,
        "mean": {key: float(np.mean([r[key] for r in rows])) for key in keys},
        "std": {key: float(np.std([r[key] for r in rows])) for key in keys},
    }
