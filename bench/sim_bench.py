"""Simulator throughput: agent-decisions/s and simulated s per wall s for the 4-sat cluster, and for
16 and 64 satellites (``scale_rows``: Walker 16/4/1 and 64/8/1 at the same number of agents per step).

Each configuration runs in its own subprocess (clean peak-RSS reading). Wall-clock rates and, next to
them, the same rates per CPU second of the process (``*_cpu``: what this shared machine's other jobs
disturb least). Measured: reset time per
env (batched reset of all B envs), step throughput with a random masked policy from a fresh
reset (no episode ends in that window), and the resets-included rate: a run of about two
episodes (1500 decision steps) in which every env auto-resets when its episode ends, timed
as a whole. Baseline: the same model stepped as B separate single-env simulators in a Python loop.

``BENCH_SIM_BASELINE=DIR`` (a checkout of an earlier commit) adds a before/after comparison at
B = 1024: both trees measured alternately, twice each, in the same run, by this file's harness
(``before_after``), their seeded trajectories compared bit for bit (:func:`trajectory_digest`) and, for
a change that moves floating-point results, the returns, captures and lengths of seeded rule episodes
(:func:`rule_episodes`) compared too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SCENARIO = "cluster"
EPISODES_HORIZON = 1500  # decision steps of the resets-included run
SCALE_ROWS = (("walker16", 1024), ("walker64", 256))  # (preset, B): 16384 agents per step each


def _measure(num_envs: int, steps: int, python_loop: bool = False, horizon: int = 0, scenario: str = SCENARIO) -> dict:
    """One configuration. ``steps``: decision steps timed from a fresh reset (no episode ends
    inside them: a cluster episode lasts >= 650 steps); ``horizon``: a second, longer run of that
    many steps in which the envs auto-reset as they finish (the resets-included rate)."""
    import resource

    from interfaces.baselines import random_actions
    from sim import VectorConstellation

    rng = np.random.default_rng(0)
    cpu_reset_s = cpu_step_s = cpu_wall = None
    if python_loop:
        envs = [VectorConstellation(scenario, num_envs=1, seed=i) for i in range(num_envs)]
        n = envs[0].n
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
        with_resets = None
    else:
        env = VectorConstellation(scenario, num_envs=num_envs, seed=0)
        n = env.n
        # one untimed step first: a compiled simulator loads its step kernels (sim.kernels) on first use
        _run(env, 1, np.random.default_rng(1))
        t0, c0 = time.perf_counter(), time.process_time()
        env.reset(seed=1)
        reset_s = (time.perf_counter() - t0) / num_envs
        cpu_reset_s = (time.process_time() - c0) / num_envs
        c0 = time.process_time()
        step_s, sim_s, _, _ = _run(env, steps, rng)
        cpu_step_s = time.process_time() - c0
        with_resets = None
        if horizon:
            env.reset(seed=2)
            c0 = time.process_time()
            wall, _, episodes, episode_steps = _run(env, horizon, rng)
            cpu_wall = time.process_time() - c0
            with_resets = {
                "steps": horizon,
                "wall_s": wall,
                "cpu_s": cpu_wall,
                "episodes_finished": episodes,
                "mean_episode_steps": episode_steps,
                "agent_decisions_per_s": horizon * num_envs * n / wall,
                "agent_decisions_per_cpu_s": horizon * num_envs * n / cpu_wall,
            }
    return {
        "scenario": scenario,
        "num_satellites": n,
        "num_envs": num_envs,
        "steps": steps,
        "python_loop": python_loop,
        "reset_ms_per_env": reset_s * 1e3,
        "reset_cpu_ms_per_env": cpu_reset_s * 1e3 if cpu_reset_s is not None else None,
        "agent_decisions_per_s": steps * num_envs * n / step_s,
        "agent_decisions_per_cpu_s": steps * num_envs * n / cpu_step_s if cpu_step_s else None,
        "agent_decisions_per_s_resets_included": with_resets["agent_decisions_per_s"] if with_resets else None,
        "agent_decisions_per_cpu_s_resets_included": with_resets["agent_decisions_per_cpu_s"] if with_resets else None,
        "with_resets": with_resets,
        "sim_seconds_per_wall_second": sim_s / step_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def trajectory_digest(scenario: str = SCENARIO, num_envs: int = 8, steps: int = 800, seed: int = 7) -> str:
    """SHA-256 of a seeded trajectory (random masked policy, auto-resets included): observations, masks,
    rewards, terminations, truncations, final observations and every per-step info array, bit for bit.
    Two source trees give the same digest exactly when they simulate the same trajectory."""
    import hashlib

    from interfaces.baselines import random_actions
    from sim import VectorConstellation

    digest = hashlib.sha256()
    rng = np.random.default_rng(seed)
    env = VectorConstellation(scenario, num_envs=num_envs, seed=seed)
    obs, info = env.reset(seed=seed)
    digest.update(obs.tobytes())
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(random_actions(info["action_mask"], rng))
        for name in sorted(info):
            value = info[name]
            for part in value.values() if isinstance(value, dict) else (value,):
                digest.update(name.encode() + np.ascontiguousarray(part).tobytes())
        for arr in (obs, reward, term, trunc):
            digest.update(np.ascontiguousarray(arr).tobytes())
    return digest.hexdigest()


RULE_CHECK = (
    ("cluster", "cluster-random", "single-random-wheels", "walker-random", "cluster-limited-battery"),
    ("random", "greedy", "earliest"),
    8,
)
"""(scenarios, rules, episodes) of :func:`rule_episodes`: binding resources (random wheels, small battery) included."""


def rule_episodes() -> dict[str, dict[str, list]]:
    """Return, captures and length of seeded rule episodes (:data:`RULE_CHECK`), per "scenario/rule": what a
    change that moves floating-point results (and so the digests) must leave unchanged in play."""
    from sim.rollout import run_episodes

    scenarios, rules, episodes = RULE_CHECK
    out = {}
    for scenario in scenarios:
        for rule in rules:
            stats = run_episodes(scenario, rule, episodes=episodes, seed=0)
            out[f"{scenario}/{rule}"] = {k: np.asarray(stats[k]).tolist() for k in ("return", "captures", "steps")}
    return out


def _run(env, steps: int, rng) -> tuple[float, float, int, float]:
    """Step ``env`` with a random masked policy: (wall s, simulated s, episodes finished, their mean length)."""
    from interfaces.baselines import random_actions

    mask = env.action_masks()
    sim_s, lengths = 0.0, []
    t0 = time.perf_counter()
    for _ in range(steps):
        before = env.t.copy()
        _, _, _, _, info = env.step(random_actions(mask, rng))
        mask = info["action_mask"]
        done = info["episode_done"]
        if done.any():
            lengths.extend(info["episode"]["steps"][done].tolist())
        sim_s += float(np.where(done, env._duration - before, env.t - before).sum())
    wall = time.perf_counter() - t0
    return wall, sim_s, len(lengths), float(np.mean(lengths)) if lengths else float("nan")


def _subprocess(
    num_envs: int,
    steps: int,
    python_loop: bool = False,
    horizon: int = 0,
    tree: Path | None = None,
    scenario: str = SCENARIO,
    call: str = "",
) -> dict:
    """One configuration in a fresh interpreter (one thread) running this file's harness; ``tree``: the
    source tree whose simulator it imports (default: this one); ``call``: another function of this file."""
    here = Path(__file__).resolve()
    call = call or f"_measure({num_envs}, {steps}, {python_loop}, {horizon}, {scenario!r})"
    code = (
        "import importlib.util, json; "
        f"spec = importlib.util.spec_from_file_location('sim_bench_harness', {str(here)!r}); "
        "b = importlib.util.module_from_spec(spec); spec.loader.exec_module(b); "
        f"print(json.dumps(b.{call}))"
    )
    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    tree = tree or here.parents[1]
    env["PYTHONPATH"] = str(tree)
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _before_after(baseline: Path, rounds: int = 3) -> dict:
    """B = 1024 in the baseline tree and in this one, alternately (same machine, same run): the best of the
    rounds per side, and the median over rounds of each round's after / before (the two runs next to each
    other, which the machine's drift over minutes disturbs least)."""
    here = Path(__file__).resolve().parents[1]
    runs: dict[str, list[dict]] = {"before": [], "after": []}
    for _ in range(rounds):
        for side, tree in (("before", baseline), ("after", here)):
            runs[side].append(_subprocess(1024, 200, horizon=EPISODES_HORIZON, tree=tree))
    keys = (
        "agent_decisions_per_s",
        "agent_decisions_per_s_resets_included",
        "reset_ms_per_env",
        "agent_decisions_per_cpu_s",
        "agent_decisions_per_cpu_s_resets_included",
        "reset_cpu_ms_per_env",
    )
    best = {
        side: {k: (min if k.startswith("reset") else max)(r[k] for r in rs) for k in keys} for side, rs in runs.items()
    }
    digests = {
        f"{side}:{scenario}": _subprocess(0, 0, tree=tree, call=f"trajectory_digest({scenario!r})")
        for scenario in (SCENARIO, "walker16")
        for side, tree in (("before", baseline), ("after", here))
    }
    episodes = {
        side: _subprocess(0, 0, tree=tree, call="rule_episodes()")
        for side, tree in (("before", baseline), ("after", here))
    }
    same = [k for k in episodes["after"] if episodes["before"].get(k) == episodes["after"][k]]
    return {
        "baseline_tree": str(baseline),
        "trajectory_digests": digests,
        "trajectories_identical": all(digests[f"before:{s}"] == digests[f"after:{s}"] for s in (SCENARIO, "walker16")),
        "rule_episodes": {
            "check": {"scenarios": RULE_CHECK[0], "rules": RULE_CHECK[1], "episodes": RULE_CHECK[2]},
            "identical": len(same) == len(episodes["after"]),
            "identical_rows": len(same),
            "rows": len(episodes["after"]),
            "differing": sorted(set(episodes["after"]) - set(same)),
        },
        "num_envs": 1024,
        "rounds": rounds,
        "best_of_rounds": best,
        "after_over_before": {k: best["after"][k] / best["before"][k] for k in keys},
        "paired_median_after_over_before": {
            k: float(np.median([a[k] / b[k] for a, b in zip(runs["after"], runs["before"], strict=True)])) for k in keys
        },
        "runs": runs,
    }


def run(quick: bool = False) -> dict:
    load_start = list(os.getloadavg())
    sizes = [1, 64, 256] if quick else [1, 64, 256, 1024]
    rows = []
    for b in sizes:
        steps = max(200, min(600, 80000 // b)) if not quick else max(10, 4000 // b)
        # about two episodes (a random-policy cluster episode is ~730 decision steps)
        rows.append(_subprocess(b, steps, horizon=0 if quick else EPISODES_HORIZON))
    loop_b = 16 if quick else 64
    loop = _subprocess(loop_b, 20 if quick else 60, python_loop=True)
    vec = next(r for r in rows if r["num_envs"] == 64) if not quick else _subprocess(loop_b, 40)
    scale = [_subprocess(b if not quick else 8, 200 if not quick else 10, scenario=name) for name, b in SCALE_ROWS]
    baseline = os.environ.get("BENCH_SIM_BASELINE")
    extra = {"before_after": _before_after(Path(baseline))} if baseline and not quick else {}
    return {
        **extra,
        "scenario": SCENARIO,
        "targets": 2000,
        "results": rows,
        "scale_rows": scale,
        "load_average_1_5_15_start": load_start,
        "load_average_1_5_15": list(os.getloadavg()),
        "python_loop_baseline": loop,
        "vectorised_over_loop_ratio": vec["agent_decisions_per_s"] / loop["agent_decisions_per_s"],
        "reference_bsk_rl": {"agent_decisions_per_s": [146, 193], "reset_s": 1.3},
        "targets_set": {
            "agent_decisions_per_s_b1024": 500000,
            "agent_decisions_per_s_b1024_resets_included": 400000,
            "agent_decisions_per_s_n64": 500000,
            "n64_memory_mb": 4096,
            "reset_ms_per_env": 10,
            "peak_mb": 2048,
        },
    }
