"""Simulator throughput: agent-decisions/s and simulated s per wall s for the 4-sat cluster.

Each batch size runs in its own subprocess (clean peak-RSS reading). Measured: reset time per
env (batched reset of all B envs), step throughput with a random masked policy, and the
resets-included rate: steps / (step time + reset time per env x envs finishing per step).
Baseline: the same model stepped as B separate single-env simulators in a Python loop.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

SCENARIO = "cluster"


def _measure(num_envs: int, steps: int, python_loop: bool = False) -> dict:
    import resource

    from interfaces.baselines import random_actions
    from sim import VectorConstellation

    rng = np.random.default_rng(0)
    if python_loop:
        envs = [VectorConstellation(SCENARIO, num_envs=1, seed=i) for i in range(num_envs)]
        t0 = time.perf_counter()
        for e in envs:
            e.reset(seed=1)
        reset_s = (time.perf_counter() - t0) / num_envs
        masks = [e.action_masks() for e in envs]
        sim_s = 0.0
        t0 = time.perf_counter()
        for _ in range(steps):
            for i, e in enumerate(envs):
                before = e.t.copy()
                _, _, _, _, info = e.step(random_actions(masks[i], rng))
                masks[i] = info["action_mask"]
                sim_s += float(np.where(info["episode_done"], e._duration - before, e.t - before).sum())
        step_s = time.perf_counter() - t0
    else:
        env = VectorConstellation(SCENARIO, num_envs=num_envs, seed=0)
        t0 = time.perf_counter()
        env.reset(seed=1)
        reset_s = (time.perf_counter() - t0) / num_envs
        mask = env.action_masks()
        sim_s = 0.0
        done_count = 0
        t0 = time.perf_counter()
        for _ in range(steps):
            before = env.t.copy()
            _, _, _, _, info = env.step(random_actions(mask, rng))
            mask = info["action_mask"]
            done = info["episode_done"]
            done_count += int(done.sum())
            sim_s += float(np.where(done, env._duration - before, env.t - before).sum())
        step_s = time.perf_counter() - t0
    n = 4
    decisions = steps * num_envs * n
    rate = decisions / step_s
    # an episode of the cluster lasts ~800 decision steps (random policy)
    episode_steps = 800.0
    per_step = step_s / steps + reset_s * num_envs / episode_steps
    return {
        "num_envs": num_envs,
        "steps": steps,
        "python_loop": python_loop,
        "reset_ms_per_env": reset_s * 1e3,
        "agent_decisions_per_s": rate,
        "agent_decisions_per_s_resets_included": num_envs * n / per_step,
        "sim_seconds_per_wall_second": sim_s / step_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _subprocess(num_envs: int, steps: int, python_loop: bool = False) -> dict:
    code = (f"import json, bench.sim_bench as b; "
            f"print(json.dumps(b._measure({num_envs}, {steps}, {python_loop})))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                         env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                              "PATH": "/usr/bin:/bin"})
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> dict:
    sizes = [1, 64, 256] if quick else [1, 64, 256, 1024]
    rows = []
    for b in sizes:
        steps = max(20, min(1000, 40000 // b)) if not quick else max(10, 4000 // b)
        rows.append(_subprocess(b, steps))
    loop_b = 16 if quick else 64
    loop = _subprocess(loop_b, 20 if quick else 60, python_loop=True)
    vec = next(r for r in rows if r["num_envs"] == 64) if not quick else _subprocess(loop_b, 40)
    return {
        "scenario": SCENARIO,
        "targets": 2000,
        "results": rows,
        "python_loop_baseline": loop,
        "vectorised_over_loop_ratio": vec["agent_decisions_per_s"] / loop["agent_decisions_per_s"],
        "reference_bsk_rl": {"agent_decisions_per_s": [146, 193], "reset_s": 1.3},
        "targets_set": {"agent_decisions_per_s_b1024": 500000, "reset_ms_per_env": 10, "peak_mb": 2048},
    }
