"""Trainers at 4 to 64 satellites: time, memory and parameters per PPO update against N.

For N = 4 (``cluster``), 16, 32 and 64 (``walker16/32/64``) and four trainers, one process
builds a :class:`ground.rl.train.Trainer` at a small fixed rollout (``num_envs`` 4 x the
configured 64 steps, the configured 5 epochs x 4 minibatches) and times ``updates`` PPO updates, each split into the
rollout (``collect``) and the update (one warm-up update per trainer at the smallest N warms the
process; ``warmup_cpu_s`` in those rows shows what a first update costs):

- ``mappo-onehot``: MAPPO, one shared actor told apart by a one-hot agent id (the default);
- ``mappo-embed``: MAPPO, the shared actor with a learned agent embedding (``agent_embedding``
  = :data:`EMBED_DIM`) instead;
- ``ippo``: one actor and one critic per satellite;
- ``happo``: one actor per satellite, updated one after another (the M factor).

Each row has wall and CPU seconds (``time.process_time``, torch on one thread), parameter
counts of the actors and the critics, the optimiser steps per update, the bytes of the
rollout buffer and of parameters + gradients + Adam moments, and the resident memory
(``peak_rss_mb``: the process's peak since the row began, reset through
``/proc/self/clear_refs``; rows run in increasing N in one process, so freed memory reused by
the allocator can hide part of a row's growth). ``/proc/loadavg`` is recorded per row: on the
shared 2-core machine wall time drops with load, CPU time much less.

``one_hot_compute_bound``: the two shared actors again at N = 64 with 16 envs, where the update
is compute-bound rather than overhead-bound (full run only): both trainers update on their own
rollout :data:`AB_ROUNDS` times, alternately, and the medians are compared. The one-hot id makes
the actor's input obs_dim + N wide, so its cost per agent-sample grows with N.

``scaling`` fits, per trainer, the log-log slope of CPU seconds per update (and of parameters)
against N between 16 and 64: 1 is linear, 2 quadratic. ``python -m bench.train_scale_bench
--render`` rewrites the table in docs/constellations.md from bench/results/train_scale.json.
"""

from __future__ import annotations

import gc
import math
import time
from pathlib import Path

from bench.doc_block import render_main, write_block

ROOT = Path(__file__).resolve().parent.parent
RESULT = ROOT / "bench" / "results" / "train_scale.json"
DOC = ROOT / "docs" / "constellations.md"
START, END = "<!-- train-scale:start -->", "<!-- train-scale:end -->"

SCALES: tuple[tuple[str, int], ...] = (("cluster", 4), ("walker16", 16), ("walker32", 32), ("walker64", 64))
QUICK_SCALES = SCALES[:2]
LARGE = ("walker64", 16)
"""Scenario and envs of the one-hot check (a compute-bound update)."""
AB_ROUNDS = 3
EMBED_DIM = 16
NUM_ENVS = 4
VARIANTS: dict[str, tuple[str, dict]] = {
    "mappo-onehot": ("mappo", {"share_actor": True, "agent_embedding": 0}),
    "mappo-embed": ("mappo", {"share_actor": True, "agent_embedding": EMBED_DIM}),
    "ippo": ("ippo", {}),
    "happo": ("happo", {}),
}


def _loadavg() -> list[float]:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return []


def _status_mb(key: str) -> float | None:
    """``VmRSS`` / ``VmHWM`` of this process in MB (None off Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _reset_peak_rss() -> bool:
    """Reset this process's peak RSS (``VmHWM``) to its current RSS (Linux >= 4.0)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _optimizer_steps(learners) -> int:
    """Adam steps taken so far, summed over the learners (each learner's first parameter)."""
    total = 0
    for learner in learners:
        state = learner.optimizer.state.get(learner.params[0], {})
        total += int(state.get("step", 0))
    return total


def _count(learners) -> int:
    return sum(p.numel() for learner in learners for p in learner.params)


def measure(
    scenario: str,
    variant: str,
    updates: int = 1,
    num_envs: int = NUM_ENVS,
    warmup: bool = True,
    overrides: dict | None = None,
) -> dict:
    """Time ``updates`` PPO updates of ``variant`` on ``scenario`` after an optional warm-up update.

    ``overrides``: further training-config keys (e.g. a shorter ``rollout_steps`` for a test).
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; known: {', '.join(VARIANTS)}")
    if updates < 1:
        raise ValueError(f"updates must be >= 1, got {updates}")
    import torch

    from ground.rl.train import Trainer, make_run_config

    algo_name, variant_keys = VARIANTS[variant]
    gc.collect()
    rss_start = _status_mb("VmRSS")
    peak_reset = _reset_peak_rss()
    load_start = _loadavg()
    t0 = time.perf_counter()
    trainer = Trainer(
        make_run_config(
            algo_name, scenario, seed=0, overrides={"num_envs": num_envs, **variant_keys, **(overrides or {})}
        )
    )
    build_s = time.perf_counter() - t0
    algo, cfg, n = trainer.algo, trainer.cfg, trainer.dims.n
    warmup_cpu = None
    if warmup:
        c0 = time.process_time()
        trainer.train_one()
        warmup_cpu = time.process_time() - c0
    collect_wall = collect_cpu = update_wall = update_cpu = 0.0
    steps_before = _optimizer_steps(algo.learners())
    for _ in range(updates):
        w0, c0 = time.perf_counter(), time.process_time()
        buf, _ = trainer.collect()
        w1, c1 = time.perf_counter(), time.process_time()
        algo.update(buf, trainer.generator)
        w2, c2 = time.perf_counter(), time.process_time()
        collect_wall += w1 - w0
        collect_cpu += c1 - c0
        update_wall += w2 - w1
        update_cpu += c2 - c1
    opt_steps = (_optimizer_steps(algo.learners()) - steps_before) // updates
    actor_params, critic_params = _count(algo.actor_learners()), _count(algo.critic_learners())
    params = actor_params + critic_params
    buffer_bytes = sum(
        t.numel() * t.element_size() for t in vars(trainer.buffer).values() if isinstance(t, torch.Tensor)
    )
    peak = _status_mb("VmHWM") if peak_reset else None
    row = {
        "variant": variant,
        "algo": algo_name,
        "scenario": scenario,
        "satellites": n,
        "obs_dim": trainer.dims.obs_dim,
        "num_envs": cfg.num_envs,
        "rollout_steps": cfg.rollout_steps,
        "ppo_epochs": cfg.ppo_epochs,
        "num_minibatches": cfg.num_minibatches,
        "agent_steps_per_update": cfg.batch_env_steps * n,
        "updates": updates,
        "warmup": warmup,
        "warmup_cpu_s": warmup_cpu,
        "build_s": build_s,
        "collect_wall_s": collect_wall / updates,
        "collect_cpu_s": collect_cpu / updates,
        "update_wall_s": update_wall / updates,
        "update_cpu_s": update_cpu / updates,
        "update_cpu_ms_per_satellite": 1e3 * update_cpu / updates / n,
        "collect_cpu_ms_per_satellite": 1e3 * collect_cpu / updates / n,
        "optimizer_steps_per_update": opt_steps,
        "params_actor": actor_params,
        "params_critic": critic_params,
        "params_total": params,
        "params_actor_per_satellite": actor_params / n,
        "rollout_buffer_mb": buffer_bytes / 2**20,
        "train_state_mb": 4 * params * 4 / 2**20,  # float32 parameters, gradients, Adam m and v
        "tensor_mb": 4 * params * 4 / 2**20 + buffer_bytes / 2**20,
        "rss_start_mb": rss_start,
        "peak_rss_mb": peak,
        "rss_growth_mb": None if peak is None or rss_start is None else max(0.0, peak - rss_start),
        "load_average_start": load_start,
        "load_average_end": _loadavg(),
    }
    del trainer, algo, buf
    gc.collect()
    return row


def _slope(rows: list[dict], key: str, lo: int, hi: int) -> float | None:
    """Log-log slope of ``key`` against N between satellites ``lo`` and ``hi`` (None if either is missing)."""
    by_n = {r["satellites"]: r[key] for r in rows}
    if lo not in by_n or hi not in by_n or not by_n[lo] or not by_n[hi] or min(by_n[lo], by_n[hi]) <= 0:
        return None
    return math.log(by_n[hi] / by_n[lo]) / math.log(hi / lo)


def scaling(rows: list[dict]) -> dict:
    """Per variant, log-log slopes (16 -> 64, or the two largest N measured) and HAPPO's cost vs MAPPO."""
    sizes = sorted({r["satellites"] for r in rows})
    lo, hi = (16, 64) if {16, 64} <= set(sizes) else (sizes[-2], sizes[-1]) if len(sizes) > 1 else (0, 0)
    out: dict = {"slope_between": [lo, hi], "variants": {}}
    for variant in VARIANTS:
        vrows = [r for r in rows if r["variant"] == variant]
        if not vrows:
            continue
        out["variants"][variant] = {
            key: _slope(vrows, key, lo, hi)
            for key in (
                "update_cpu_s",
                "collect_cpu_s",
                "params_actor",
                "params_critic",
                "params_total",
                "tensor_mb",
            )
        }
    happo = {}
    for n in sizes:
        at = {r["variant"]: r for r in rows if r["satellites"] == n}
        if "happo" in at and "mappo-embed" in at:
            happo[str(n)] = {
                "update_cpu_over_mappo_embed": at["happo"]["update_cpu_s"] / at["mappo-embed"]["update_cpu_s"],
                "update_cpu_over_ippo": at["happo"]["update_cpu_s"] / at["ippo"]["update_cpu_s"]
                if "ippo" in at
                else None,
                "sequential_actor_updates": n,
                "optimizer_steps_happo": at["happo"]["optimizer_steps_per_update"],
                "optimizer_steps_mappo": at["mappo-embed"]["optimizer_steps_per_update"],
            }
    out["happo_vs_mappo"] = happo
    out["onehot_over_embed_update_cpu"] = {
        str(n): at["mappo-onehot"]["update_cpu_s"] / at["mappo-embed"]["update_cpu_s"]
        for n in sizes
        if {"mappo-onehot", "mappo-embed"} <= set(at := {r["variant"]: r for r in rows if r["satellites"] == n})
    }
    return out


def _log(row: dict) -> None:
    print(
        f"  {row['scenario']:9s} B={row['num_envs']:<3d} {row['variant']:13s} update {row['update_cpu_s']:6.2f} CPU s "
        f"({row['update_wall_s']:6.2f} wall), collect {row['collect_cpu_s']:6.2f} CPU s, "
        f"params {row['params_total']:,}, load {row['load_average_end'][:1]}",
        flush=True,
    )


def one_hot_check(scenario: str, num_envs: int, rounds: int = AB_ROUNDS, overrides: dict | None = None) -> dict:
    """Update CPU seconds of the one-hot and the embedding shared actor, measured alternately ``rounds`` times."""
    import statistics

    from ground.rl.train import Trainer, make_run_config

    variants = ("mappo-onehot", "mappo-embed")
    trainers, buffers = {}, {}
    for variant in variants:
        algo, keys = VARIANTS[variant]
        run_cfg = make_run_config(algo, scenario, seed=0, overrides={"num_envs": num_envs, **keys, **(overrides or {})})
        trainers[variant] = Trainer(run_cfg)
        buffers[variant], _ = trainers[variant].collect()
    times: dict[str, list[float]] = {v: [] for v in variants}
    load_start = _loadavg()
    for _ in range(rounds):
        for variant in variants:
            trainer = trainers[variant]
            c0 = time.process_time()
            trainer.algo.update(buffers[variant], trainer.generator)
            times[variant].append(time.process_time() - c0)
    medians = {v: statistics.median(t) for v, t in times.items()}
    out = {
        "scenario": scenario,
        "satellites": trainers[variants[0]].dims.n,
        "num_envs": num_envs,
        "agent_samples_per_minibatch": buffers[variants[0]].steps
        * num_envs
        * trainers[variants[0]].dims.n
        // trainers[variants[0]].cfg.num_minibatches,
        "rounds": rounds,
        "update_cpu_s": times,
        "update_cpu_s_median": medians,
        "params_actor": {v: sum(p.numel() for p in trainers[v].algo.actor.parameters()) for v in variants},
        "update_cpu_onehot_over_embed": medians["mappo-onehot"] / medians["mappo-embed"],
        "load_average_start": load_start,
        "load_average_end": _loadavg(),
    }
    del trainers, buffers
    gc.collect()
    return out


def run(quick: bool) -> dict:
    """Every variant at every scale (quick: N = 4 and 16), then the one-hot check at a compute-bound batch."""
    import torch

    torch.set_num_threads(1)
    scales = QUICK_SCALES if quick else SCALES
    load_start = _loadavg()
    rows = []
    for i, (scenario, _) in enumerate(scales):
        for variant in VARIANTS:
            # the process (and each trainer's code paths) is warmed up once, at the smallest N
            rows.append(measure(scenario, variant, updates=1, warmup=i == 0))
            _log(rows[-1])
    one_hot = None
    if not quick:  # at 4 envs the update is overhead-bound; at 16 it is compute-bound
        one_hot = one_hot_check(*LARGE)
        print(f"  one-hot / embedding update CPU at {LARGE}: {one_hot['update_cpu_onehot_over_embed']:.2f}", flush=True)
    result = {
        "scales": [list(s) for s in scales],
        "num_envs": NUM_ENVS,
        "embed_dim": EMBED_DIM,
        "torch_threads": 1,
        "load_average_1_5_15_start": load_start,
        "rows": rows,
        "scaling": scaling(rows),
    }
    if one_hot:
        result["one_hot_compute_bound"] = one_hot
    result["load_average_1_5_15_end"] = _loadavg()
    return result


def render(result: dict) -> str:
    """The markdown table of docs/constellations.md (between the train-scale markers)."""
    rows = result["rows"]
    meta = result.get("_meta", {})
    first = rows[0]
    load = result.get("load_average_1_5_15_start", [])
    lines = [
        f"Measured {meta.get('date', '?')[:10]} (`bench/results/train_scale.json`, "
        f"`python -m bench.run train_scale_bench`): {first['num_envs']} envs x {first['rollout_steps']} steps per "
        f"update, {first['ppo_epochs']} epochs x {first['num_minibatches']} minibatches, 128x128 MLPs, torch on one "
        f"thread, one update timed (a warm-up update per trainer at N = 4); load average "
        f"{load[0] if load else '?'} on the 2 cores at the start, so read CPU seconds (wall seconds are in the "
        "JSON). Tensors: parameters, gradients and Adam moments (float32) plus the rollout buffer; peak RSS: "
        "the whole process (torch and the simulator included), rows in increasing N.",
        "",
        "| N | trainer | update CPU s | per satellite | collect CPU s | Adam steps | actor params | "
        "critic params | tensors | peak RSS |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        peak = "-" if r["peak_rss_mb"] is None else f"{r['peak_rss_mb']:.0f} MB"
        lines.append(
            f"| {r['satellites']} | {r['variant']} | {r['update_cpu_s']:.2f} | "
            f"{r['update_cpu_ms_per_satellite']:.0f} ms | {r['collect_cpu_s']:.2f} | "
            f"{r['optimizer_steps_per_update']} | {r['params_actor']:,} | {r['params_critic']:,} | "
            f"{r['tensor_mb']:.1f} MB | {peak} |"
        )
    sc = result["scaling"]
    lo, hi = sc["slope_between"]
    lines += [
        "",
        f"Log-log slope against N from {lo} to {hi} satellites (1: linear, 2: quadratic):",
        "",
        "| trainer | update CPU | collect CPU | actor params | critic params | tensors |",
        "|---|---|---|---|---|---|",
    ]

    def fmt(x):
        return "-" if x is None else f"{x:.2f}"

    for variant, s in sc["variants"].items():
        lines.append(
            f"| {variant} | {fmt(s['update_cpu_s'])} | {fmt(s['collect_cpu_s'])} | {fmt(s['params_actor'])} | "
            f"{fmt(s['params_critic'])} | {fmt(s['tensor_mb'])} |"
        )
    happo = sc.get("happo_vs_mappo", {})
    if happo:
        parts = []
        for n, h in happo.items():
            vs_ippo = "" if h["update_cpu_over_ippo"] is None else f", {h['update_cpu_over_ippo']:.2f}x IPPO's"
            parts.append(
                f"N = {n}: {h['update_cpu_over_mappo_embed']:.1f}x{vs_ippo}, "
                f"{h['optimizer_steps_happo']} vs {h['optimizer_steps_mappo']} Adam steps"
            )
        lines += ["", "HAPPO's update CPU time over MAPPO's (embedding): " + "; ".join(parts) + "."]
    big = result.get("one_hot_compute_bound")
    if big:
        med = big["update_cpu_s_median"]
        lines += [
            "",
            f"One-hot id against the embedding at N = {big['satellites']} with {big['num_envs']} envs (a mostly "
            f"compute-bound update, {big['agent_samples_per_minibatch']:,} agent-samples per minibatch; median of "
            f"{big['rounds']} alternating updates): {med['mappo-onehot']:.2f} vs {med['mappo-embed']:.2f} CPU s "
            f"per update, **{big['update_cpu_onehot_over_embed']:.2f}x**.",
        ]
    return "\n".join(lines)


def write_doc(result: dict, doc: Path = DOC) -> None:
    """Replace the block between the markers in ``doc`` (appending a section if absent)."""
    write_block(doc, START, END, render(result), "Trainers at 16-64 satellites")


def main() -> None:
    render_main(__doc__.splitlines()[0], RESULT, DOC, render, write_doc)


if __name__ == "__main__":
    main()
