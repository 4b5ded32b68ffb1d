"""Robust-training ablation: train each arm, evaluate its best.pt on held-out episodes, tabulate.

An ablation file (``ground/configs/ablation-robust.toml``) names the training budget, seeds, the
evaluation scenarios and episodes, and one ``[arms.<name>]`` table per arm (``algo``,
``scenario`` or ``scenario_mix``, ``preset``, ``set`` overrides). :func:`run_ablation` works
through every (arm, seed) and every rule baseline, each step skipped when its result is on disk
and a killed training resumed from its last checkpoint, so the ablation can be stopped and
restarted at any point (``eomarl ablate``). Every policy is evaluated by
:func:`ground.evaluate.evaluate` through the flight supervisor on the same ``episodes``
episodes per scenario (seed ``eval_seed``, distinct from the training seeds and from the
``eval_seed`` of best.pt's selection).
"""

from __future__ import annotations

import csv
import io
import json
import tomllib
from collections.abc import Callable
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ground.io import write_bytes_atomic, write_json_atomic
from ground.rl import checkpoint as ckpt
from interfaces.baselines import RULE_NAMES
from sim.config import ConfigError

PARTS = ("all", "rules", "arms")
"""What one ``eomarl ablate`` process works through."""


class Arm(BaseModel):
    """One training configuration of the ablation."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    algo: str
    scenario: str | None = None
    scenario_mix: str | None = None
    preset: str | None = None
    set: dict = Field(default_factory=dict, description="TrainConfig overrides")
    label: str = ""


class Ablation(BaseModel):
    """An ablation file (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    steps: int = Field(ge=1)
    seeds: tuple[int, ...] = Field(min_length=1)
    scenarios: tuple[str, ...] = Field(min_length=1)
    episodes: int = Field(64, ge=1)
    eval_seed: int = Field(0, ge=0)
    num_envs: int = Field(16, ge=1)
    baselines: tuple[str, ...] = RULE_NAMES
    arms: dict[str, Arm] = Field(min_length=1)


def load_ablation(path: str | Path) -> Ablation:
    """Read and validate an ablation file (ConfigError naming the problem)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"ablation file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"ablation file {path} is not valid TOML: {exc}") from None
    try:
        return Ablation.model_validate(data)
    except ValidationError as exc:
        lines = [f"  {'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors()]
        raise ConfigError(f"invalid ablation file {path}:\n" + "\n".join(lines)) from None


def _eval_all(policy, ab: Ablation) -> dict:
    from flight.config import SupervisorConfig
    from ground.evaluate import evaluate

    out = {}
    for scenario in ab.scenarios:
        r = evaluate(
            policy, scenario, ab.episodes, seed=ab.eval_seed, num_envs=ab.num_envs, supervisor=SupervisorConfig()
        )
        out[scenario] = {
            "return": r["mean"]["return"],
            "return_std": r["std"]["return"],
            "failure_share": r["failure_share"],
            "duplicate_share": r["duplicate_share"],
        }
    return out


def run_ablation(
    ab: Ablation,
    out: str | Path,
    runs: str | Path,
    arms: tuple[str, ...] = (),
    log: Callable[[str], None] = print,
    part: str = "all",
) -> dict:
    """Train and evaluate what is missing, then write ``ablation.json``, ``ablation.csv`` and ``ablation.md``.

    ``out``: results (per-policy evaluation JSON, the tables); ``runs``: run directories;
    ``arms``: only these arms (default all); ``part``: ``all``, ``rules`` (only the rule baselines)
    or ``arms`` (only the arms), so parts can run in parallel processes. Returns the ablation record.
    """
    from ground.rl.train import resume, train

    if part not in PARTS:
        raise ConfigError(f"unknown ablation part {part!r}; use {' | '.join(PARTS)}")
    unknown = [a for a in arms if a not in ab.arms]
    if unknown:
        raise ConfigError(f"unknown arm(s) {', '.join(unknown)}; the file has {', '.join(ab.arms)}")
    out, runs = Path(out), Path(runs)
    evals = out / "evals"
    for name in ab.baselines if part in ("all", "rules") else ():
        path = evals / f"rule-{name}.json"
        if not path.exists():
            log(f"evaluating rule {name}")
            write_json_atomic(path, {"policy": name, "scenarios": _eval_all(name, ab)})
    for arm_name in (arms or tuple(ab.arms)) if part in ("all", "arms") else ():
        arm = ab.arms[arm_name]
        for seed in ab.seeds:
            run_dir = runs / f"{arm_name}-s{seed}"
            path = evals / f"{arm_name}-s{seed}.json"
            if path.exists():
                continue
            if not (run_dir / ckpt.SUMMARY_FILE).exists():
                if (run_dir / ckpt.CHECKPOINT_DIR / ckpt.LAST).exists():
                    log(f"resuming {run_dir}")
                    resume(run_dir, tensorboard=False)
                else:
                    log(f"training {run_dir}")
                    train(
                        arm.algo,
                        arm.scenario,
                        steps=ab.steps,
                        seed=seed,
                        preset=arm.preset,
                        overrides=dict(arm.set),
                        out=run_dir,
                        tensorboard=False,
                        force=True,
                        scenario_mix=arm.scenario_mix,
                    )
            summary = json.loads((run_dir / ckpt.SUMMARY_FILE).read_text())
            log(f"evaluating {run_dir} (best.pt)")
            record = {
                "arm": arm_name,
                "seed": seed,
                "train_wall_s": summary["wall_s"],
                "env_steps": summary["env_steps"],
                "selection": summary.get("best_eval", {}),
                "scenarios": _eval_best(run_dir, ab),
            }
            write_json_atomic(path, record)
    return write_report(ab, out)


def _eval_best(run_dir: Path, ab: Ablation) -> dict:
    from ground.rl.checkpoint import load_policy

    return _eval_all(load_policy(run_dir, "best"), ab)


def write_report(ab: Ablation, out: str | Path) -> dict:
    """Tabulate every evaluation on disk: per (policy, scenario) mean return, failures, duplicates,
    and each arm's ratio to the best rule of that scenario."""
    out = Path(out)
    evals = out / "evals"
    rules = {
        n: json.loads((evals / f"rule-{n}.json").read_text())["scenarios"]
        for n in ab.baselines
        if (evals / f"rule-{n}.json").exists()
    }
    best_rule = {}
    for s in ab.scenarios:
        scored = [(r[s]["return"], n) for n, r in rules.items() if s in r]
        best_rule[s] = {"rule": max(scored)[1], "return": max(scored)[0]} if scored else {"rule": None, "return": None}
    rows = []
    for name, per in rules.items():
        rows += [_row(f"rule:{name}", None, s, per[s], best_rule[s]["return"], None) for s in ab.scenarios if s in per]
    for arm_name in ab.arms:
        for seed in ab.seeds:
            path = evals / f"{arm_name}-s{seed}.json"
            if not path.exists():
                continue
            rec = json.loads(path.read_text())
            for s in ab.scenarios:
                if s in rec["scenarios"]:
                    rows.append(
                        _row(arm_name, seed, s, rec["scenarios"][s], best_rule[s]["return"], rec["train_wall_s"])
                    )
    record = {"ablation": ab.model_dump(mode="json"), "best_rule": best_rule, "rows": rows}
    write_json_atomic(out / "ablation.json", record)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["policy"])
    writer.writeheader()
    writer.writerows(rows)
    write_bytes_atomic(out / "ablation.csv", buf.getvalue().encode())
    record["summary"] = summarise(rows)
    write_json_atomic(out / "ablation.json", record)
    text = summary_markdown(record["summary"]) + "\n" + table_markdown(rows)
    write_bytes_atomic(out / "ablation.md", text.encode())
    return record


def summarise(rows: list[dict]) -> list[dict]:
    """Per policy and seed, over the scenarios: mean and worst ratio to the best rule, the share of
    failed episodes, the duplicate share on the first scenario and the training wall time."""
    out: list[dict] = []
    keys = list(dict.fromkeys((r["policy"], r["seed"]) for r in rows))
    for policy, seed in keys:
        mine = [r for r in rows if r["policy"] == policy and r["seed"] == seed]
        ratios = [r["x_best_rule"] for r in mine if r["x_best_rule"] != ""]
        out.append(
            {
                "policy": policy,
                "seed": seed,
                "scenarios": len(mine),
                "mean_x_best_rule": round(sum(ratios) / len(ratios), 3) if ratios else "",
                "worst_x_best_rule": min(ratios) if ratios else "",
                "failure_share": round(max(r["failure_share"] for r in mine), 4),
                "duplicate_share_first": mine[0]["duplicate_share"],
                "first_scenario": mine[0]["scenario"],
                "train_wall_s": mine[0]["train_wall_s"],
            }
        )
    return out


def summary_markdown(summary: list[dict]) -> str:
    """The per-policy summary as a Markdown table."""
    lines = [
        "| policy | seed | scenarios | mean × best rule | worst × best rule | most failed episodes | "
        "duplicate share (first scenario) | train s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        lines.append(
            f"| {r['policy']} | {r['seed']} | {r['scenarios']} | {r['mean_x_best_rule']} | {r['worst_x_best_rule']} | "
            f"{100 * r['failure_share']:.1f} % | {r['duplicate_share_first']:.2f} ({r['first_scenario']}) | "
            f"{r['train_wall_s']} |"
        )
    return "\n".join(lines) + "\n"


def _row(policy: str, seed: int | None, scenario: str, r: dict, best: float | None, wall: float | None) -> dict:
    return {
        "policy": policy,
        "seed": "" if seed is None else seed,
        "scenario": scenario,
        "return": round(r["return"], 2),
        "return_std": round(r["return_std"], 2),
        "x_best_rule": round(r["return"] / best, 3) if best else "",
        "failure_share": round(r["failure_share"], 4),
        "duplicate_share": round(r["duplicate_share"], 3),
        "train_wall_s": "" if wall is None else round(wall, 1),
    }


def table_markdown(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    head = (
        "| policy | seed | scenario | return (mean ± std) | × best rule | failed episodes | duplicate share | train s |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['policy']} | {r['seed']} | {r['scenario']} | {r['return']:.2f} ± {r['return_std']:.2f} | "
            f"{r['x_best_rule']} | {100 * r['failure_share']:.1f} % | {r['duplicate_share']:.2f} | "
            f"{r['train_wall_s']} |"
        )
    return "\n".join(lines) + "\n"
