"""SITL throughput: decisions/s of a full 4-satellite cluster mission over the bus vs the same
bundle evaluated in-process (same codec, policy and supervisor), and the mission's wall time."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def _bundle(tmp: Path) -> Path:
    import torch

    from ground.export import StaticPolicy, export_policy, rollout_observations
    from ground.rl.nets import Actor
    from interfaces import DEFAULT_SPEC

    torch.manual_seed(0)
    actors = [Actor(DEFAULT_SPEC.obs_dim, DEFAULT_SPEC.n_actions).eval() for _ in range(4)]
    policy = StaticPolicy.for_scenario("cluster", actors, algo="ippo")
    obs, mask = rollout_observations(policy, 500, seed=1, num_envs=8)
    out = tmp / "bundle"
    export_policy(policy, out, source_run="bench", observations=(obs, mask))
    return out


def _warm_simulator(cfg) -> None:
    """Load the simulator's compiled step kernels (sim.kernels) before anything is timed: both timed runs
    step the simulator in this process, and only the first would otherwise pay the one-time load."""
    import numpy as np

    from sim import VectorConstellation

    env = VectorConstellation(cfg, num_envs=1, seed=0)
    env.reset(seed=0)
    env.step(np.full((1, cfg.num_satellites), env.n_actions - 1))


def run(quick: bool = False) -> dict:
    from ground.sitl.inprocess import run_inprocess
    from ground.sitl.mission import SitlOptions, run_mission
    from sim import get_scenario

    cfg = get_scenario("cluster")
    if quick:
        cfg = cfg.model_copy(update={"episode_duration_s": 1200.0})
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        bundle = _bundle(tmp)
        _warm_simulator(cfg)
        t0 = time.perf_counter()
        ref = run_inprocess(cfg, 0, 1, bundle=bundle)
        inproc_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = run_mission(cfg, 0, 1, tmp / "m", SitlOptions(bundle=bundle))
        sitl_s = time.perf_counter() - t0
    n_dec = len(ref[0].actions)
    return {
        "scenario": cfg.name,
        "episode_s": cfg.episode_duration_s,
        "decision_steps": n_dec,
        "agent_decisions": n_dec * cfg.num_satellites,
        "inprocess_decisions_per_s": n_dec / inproc_s,
        "sitl_decisions_per_s": res.decisions / res.wall_s,
        "sitl_wall_s_including_startup": sitl_s,
        "overhead_ratio_inprocess_over_sitl": (n_dec / inproc_s) / (res.decisions / res.wall_s),
        "identical_decisions": bool(
            all((a == b).all() for a, b in zip(ref[0].actions, res.episodes[0].actions, strict=True))
        ),
    }
