"""Turn a sweep's run directories into CSV files (``results/STUDY/`` or ``SWEEP/report/``).

A *condition* is everything of a trial but its seed and algorithm (a scenario, and for
generic sweeps the swept hyperparameter values); statistics are over seeds per (condition,
algorithm).

Files (all plain CSV, one header row):

``run_curves/<condition>/<algo>-s<seed>.csv``
    per-run learning curve, one row per update: env_steps, wall_s, episodes, ep_return
    (mean return of the episodes that ended in that update), ep_return_recent (mean of the
    last 32 finished episodes: the curve we plot), ep_unique_captures, ep_failure_rate,
    ep_length, entropy.
``curves.csv``
    aggregated curves on a grid of ``curve_bins`` equal env-step bins: condition, algo,
    env_steps (bin end), n_seeds (seeds with a finished episode in the bin), episodes,
    return_mean / return_std (over seeds, population std, of each seed's mean return of the
    episodes that *ended* in the bin: the plotted curve), recent_mean / recent_std (the
    trainer's rolling 32-episode return at the bin's last update), failure_mean, unique_mean.
``baselines.csv``
    condition, scenario, policy (random | greedy | earliest | spread | resource-greedy), episodes, return_mean,
    return_std, unique_captures_mean, failures_mean, steps_mean.
``summary.csv``
    one row per condition x algorithm: final return (mean return of the training episodes
    that ended in the last 20 % of the env-step budget) mean/std over seeds (population std)
    and the half-width of its 95 % confidence interval (Student t, sample std, n - 1
    degrees of freedom; blank for one seed), the same mean/std for
    the episodes that ended in (16k, 20k] env steps (the end of the paper's x axis), the
    number of *drops* per run (updates after the first 10 % whose ep_return falls below
    85 % of the previous update's rolling return), the training failure rate (share of all
    training episodes ended by a satellite failure), wall time per run (the trainer's
    ``wall_s``), and the returns of the four rule baselines.
``runs.csv``
    the grid: condition, scenario, algo, seed, status, env steps, wall time, run directory,
    and the git commit / source hashes the run was trained with (``code.json``, see
    :func:`ground.experiments.worker.code_version`; blank where not recorded).
``action_freq.csv`` / ``action_freq_mean.csv`` / ``coordination.csv`` (coordination study)
    per (algo, seed, satellite, action) counts and shares of decision steps; their mean and
    std over seeds; per (algo, seed) evaluation return, unique and total images, duplicate
    share (1 - unique / total images), images per satellite, and the *specialisation*
    index: mean pairwise total-variation distance between the satellites' distributions
    over the 4 capture slots (0 = all satellites prefer the same slots, 1 = disjoint).

The jobs live in their own modules, every name re-exported here: :mod:`.aggregate_csv` (files),
:mod:`.aggregate_stats` (statistics over seeds), :mod:`.aggregate_curves` (learning curves),
:mod:`.aggregate_coordination` (the coordination study's tables).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ground.experiments.aggregate_coordination import (
    COORD_HEADER,
    FREQ_HEADER,
    FREQ_MEAN_HEADER,
    coordination_tables,
    specialisation,
)
from ground.experiments.aggregate_csv import RUN_COLUMNS, format_cell, read_csv, read_metrics, write_csv
from ground.experiments.aggregate_curves import (
    CURVE_HEADER,
    DROP_FRACTION,
    PAPER_STEPS,
    aggregate_curves,
    binned_returns,
    copy_run_curves,
    episodes_per_update,
    run_stats,
)
from ground.experiments.aggregate_stats import ci95, nanmean, nanstd, t_quantile_975
from ground.experiments.sweepfile import Trial, config_hash
from ground.experiments.worker import run_status
from ground.rl import checkpoint as ckpt
from interfaces.baselines import RULE_NAMES

__all__ = [
    "BASELINE_HEADER",
    "BASELINE_POLICIES",
    "COORD_HEADER",
    "CURVE_HEADER",
    "DROP_FRACTION",
    "FREQ_HEADER",
    "FREQ_MEAN_HEADER",
    "PAPER_STEPS",
    "RUNS_HEADER",
    "RUN_COLUMNS",
    "SUMMARY_HEADER",
    "aggregate_curves",
    "baseline_column",
    "baselines",
    "binned_returns",
    "ci95",
    "conditions_of",
    "coordination_tables",
    "copy_run_curves",
    "episodes_per_update",
    "format_cell",
    "read_csv",
    "read_metrics",
    "run_stats",
    "runs_index",
    "specialisation",
    "summarise",
    "t_quantile_975",
    "write_all",
    "write_csv",
]


# ---------------------------------------------------------------------- baselines
def conditions_of(trials: list[Trial]) -> list[Trial]:
    """The first trial of every condition, in sweep order."""
    seen: dict[str, Trial] = {}
    for t in trials:
        seen.setdefault(t.condition.key, t)
    return list(seen.values())


BASELINE_POLICIES = RULE_NAMES
"""The rules of :mod:`interfaces.baselines` whose returns every study and sweep reports."""


def baseline_column(policy: str) -> str:
    """The summary.csv column of a rule's mean episode return (``resource-greedy`` -> ``resource_greedy_return``)."""
    return f"{policy.replace('-', '_')}_return"


def baselines(trials: list[Trial], episodes: int, cache_dir: Path, log=print) -> list[tuple]:
    """Rule-baseline returns per condition (on the trials' own scenario configs), cached in
    ``cache_dir`` by scenario, episodes and simulator source hash."""
    from ground.experiments.baselines import play
    from ground.experiments.worker import code_version
    from ground.io import write_json_atomic
    from sim import validate_config

    sim_code = code_version()["sim_sha1"]  # a simulator edit invalidates the cache
    rows = []
    for first in conditions_of(trials):
        cond = first.condition
        scen = validate_config(first.run_config["scenario_config"])
        for policy in BASELINE_POLICIES:
            key = config_hash(
                {
                    "scenario": scen.model_dump(mode="json"),
                    "policy": policy,
                    "episodes": episodes,
                    "seed": 0,
                    "sim": sim_code,
                }
            )
            path = Path(cache_dir) / f"{scen.name}-{policy}-{key}.json"
            if path.exists():
                result = json.loads(path.read_text())
            else:
                log(f"  baseline {policy} on {scen.name} ({episodes} episodes)")
                result = play(scen, policy, episodes, seed=0)
                write_json_atomic(path, result)
            mean, std = result["mean"], result["std"]
            rows.append(
                (
                    cond.key,
                    cond.scenario,
                    policy,
                    result["episodes"],
                    mean["return"],
                    std["return"],
                    mean["unique_captures"],
                    mean["failures"],
                    mean["steps"],
                )
            )
    return rows


BASELINE_HEADER = (
    "condition",
    "scenario",
    "policy",
    "episodes",
    "return_mean",
    "return_std",
    "unique_captures_mean",
    "failures_mean",
    "steps_mean",
)


def summarise(trials: list[Trial], curves, baseline_rows) -> list[tuple]:
    base = {(r[0], r[2]): r[4] for r in baseline_rows}
    algos = list(dict.fromkeys(t.algo for t in trials))
    rows = []
    for cond in (t.condition for t in conditions_of(trials)):
        for algo in algos:
            stats = [run_stats(m) for (c, a, _s), m in sorted(curves.items()) if c == cond.key and a == algo]
            if not stats:
                continue
            col = {k: [s[k] for s in stats] for k in stats[0]}
            rows.append(
                (
                    cond.key,
                    cond.scenario,
                    algo,
                    len(stats),
                    int(max(col["env_steps"])),
                    nanmean(col["final"]),
                    nanstd(col["final"]),
                    ci95(col["final"]),
                    nanmean(col["at_20k"]),
                    nanstd(col["at_20k"]),
                    float(np.mean(col["drops"])),
                    nanmean(col["failure_rate"]),
                    nanmean(col["wall_s"]),
                    float(np.nanmax(col["wall_s"])),
                    *(base.get((cond.key, p), math.nan) for p in BASELINE_POLICIES),
                )
            )
    return rows


SUMMARY_HEADER = (
    "condition",
    "scenario",
    "algo",
    "n_seeds",
    "env_steps",
    "final_return_mean",
    "final_return_std",
    "final_return_ci95",
    "return_20k_mean",
    "return_20k_std",
    "drops_per_run",
    "train_failure_rate",
    "wall_s_mean",
    "wall_s_max",
    *(baseline_column(p) for p in BASELINE_POLICIES),
)


# ---------------------------------------------------------------------- all of it
RUNS_HEADER = (
    "condition",
    "scenario",
    "algo",
    "seed",
    "status",
    "env_steps",
    "wall_s",
    "run_dir",
    "commit",
    "source_sha1",
    "sim_sha1",
    "trainer_sha1",
)


def runs_index(specs: list[Trial]) -> list[tuple]:
    """Which run directory each grid cell used, its status and the code it was trained with."""
    rows = []
    for spec in specs:
        code = {}
        if (spec.run_dir / "code.json").exists():
            code = json.loads((spec.run_dir / "code.json").read_text())
        summary = {}
        if (spec.run_dir / ckpt.SUMMARY_FILE).exists():
            summary = json.loads((spec.run_dir / ckpt.SUMMARY_FILE).read_text())
        try:
            where = spec.run_dir.resolve().relative_to(Path.cwd().resolve()).as_posix()
        except ValueError:
            where = spec.run_dir.as_posix()
        rows.append(
            (
                spec.condition.key,
                spec.condition.scenario,
                spec.algo,
                spec.seed,
                run_status(spec.run_dir, spec.evaluate is not None),
                summary.get("env_steps", ""),
                summary.get("wall_s", ""),
                where,
                code.get("commit", ""),
                code.get("source_sha1", ""),
                code.get("sim_sha1", ""),
                code.get("trainer_sha1", ""),
            )
        )
    return rows


def write_all(
    trials: list[Trial],
    out: Path,
    cache_dir: Path,
    curve_bins: int = 20,
    total_env_steps: int | None = None,
    baseline_episodes: int = 32,
    log=print,
) -> dict:
    """Write every CSV of a sweep (or study) into ``out``; returns {name: path}.

    ``total_env_steps``: the x range of the binned curves (default: each group's longest run).
    """
    out = Path(out)
    curves = copy_run_curves(trials, out)
    paths = {"runs": write_csv(out / "runs.csv", RUNS_HEADER, runs_index(trials))}
    paths["curves"] = write_csv(out / "curves.csv", CURVE_HEADER, aggregate_curves(curves, curve_bins, total_env_steps))
    base = baselines(trials, baseline_episodes, cache_dir, log)
    paths["baselines"] = write_csv(out / "baselines.csv", BASELINE_HEADER, base)
    paths["summary"] = write_csv(out / "summary.csv", SUMMARY_HEADER, summarise(trials, curves, base))
    if any(t.evaluate for t in trials):
        freq, mean, coord = coordination_tables(trials)
        paths["action_freq"] = write_csv(out / "action_freq.csv", FREQ_HEADER, freq)
        paths["action_freq_mean"] = write_csv(out / "action_freq_mean.csv", FREQ_MEAN_HEADER, mean)
        paths["coordination"] = write_csv(out / "coordination.csv", COORD_HEADER, coord)
    return paths
