"""Expand a study into runs and execute them as separate OS processes, at most ``jobs`` at once.

Each run has its own run directory (the trainer's layout, :mod:`ground.rl.checkpoint`) under
``runs_root/<scenario>/<algo>-s<seed>-<hash>``; the hash covers the whole resolved
:class:`ground.rl.train.RunConfig` (scenario, hyperparameters, budget), so the same run asked
for by two studies (the single-satellite default) is trained once, and a changed budget
never reuses a stale directory. The scheduler writes ``job.json`` there and starts
``python -m ground.experiments.worker RUN_DIR`` (output in ``worker.log``). Status of a run:

- ``done``: ``summary.json`` exists (and ``eval_actions.json`` where the study evaluates): skipped;
- ``partial``: ``checkpoints/last.pt`` exists: the worker resumes it bit for bit;
- ``new``: anything else: the worker starts it from scratch.

A worker holds ``RUN_DIR/.lock`` (its pid) while it runs, so two schedulers never train the
same directory at once.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ground.experiments.studies import Budget, Condition, Study
from ground.io import write_json_atomic
from ground.rl import checkpoint as ckpt

JOB_FILE = "job.json"
EVAL_FILE = "eval_actions.json"
LOG_FILE = "worker.log"
LOCK_FILE = ".lock"


def scenario_config(condition: Condition, budget: Budget):
    """The condition's preset with the budget's scenario overrides, validated."""
    from sim import get_scenario, validate_config

    base = get_scenario(condition.scenario)
    if not budget.scenario:
        return base
    return validate_config({**base.model_dump(mode="json"), **budget.scenario})


@dataclass(frozen=True)
class RunSpec:
    """One cell of a study's grid."""

    study: str
    condition: Condition
    algo: str
    seed: int
    run_dir: Path
    run_config: dict  # ground.rl.train.RunConfig as JSON
    evaluate: dict | None  # {"episodes": n, "seed": s} for action-frequency evaluation

    @property
    def run_id(self) -> str:
        return f"{self.condition.key}/{self.algo}-s{self.seed}"

    def status(self) -> str:
        return run_status(self.run_dir, self.evaluate is not None)


def run_status(run_dir: Path, needs_eval: bool = False) -> str:
    run_dir = Path(run_dir)
    if (run_dir / ckpt.SUMMARY_FILE).exists() and (not needs_eval or (run_dir / EVAL_FILE).exists()):
        return "done"
    if (run_dir / ckpt.CHECKPOINT_DIR / ckpt.LAST).exists():
        return "partial"
    return "new"


def config_hash(run_config: dict) -> str:
    text = json.dumps(run_config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha1(text.encode()).hexdigest()[:8]


def expand(study: Study, budget: Budget, runs_root: str | Path) -> list[RunSpec]:
    """Every (condition, algorithm, seed) run of ``study`` under ``budget``."""
    from ground.rl.train import make_run_config

    specs = []
    for cond in study.conditions:
        scen = scenario_config(cond, budget)
        for algo in study.algos:
            for seed in budget.seeds:
                run = make_run_config(algo, scen, seed, budget.preset, None, budget.train_overrides())
                data = run.model_dump(mode="json")
                run_dir = Path(runs_root) / cond.scenario / f"{algo}-s{seed}-{config_hash(data)}"
                evaluate = (
                    {"episodes": budget.eval_episodes, "seed": 10_000 + seed} if study.evaluate_actions else None
                )
                specs.append(RunSpec(study.name, cond, algo, seed, run_dir, data, evaluate))
    return specs


@dataclass
class RunOutcome:
    spec: RunSpec
    before: str  # status before this invocation: done | partial | new
    result: str  # skipped | finished | failed | busy
    wall_s: float = 0.0
    message: str = ""


def _tail(path: Path, lines: int = 8) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def run_all(
    specs: list[RunSpec],
    jobs: int = 2,
    log: Callable[[str], None] = print,
    worker_args: tuple[str, ...] = (),
    poll_s: float = 0.1,
) -> list[RunOutcome]:
    """Run every unfinished spec in its own process, ``jobs`` at a time; skip finished ones.

    ``worker_args`` are passed to every worker (tests use ``--max-updates N`` to leave runs
    half done). Failures do not stop the other runs; they are reported in the outcomes.
    """
    jobs = max(1, int(jobs))
    outcomes: dict[int, RunOutcome] = {}
    queue: list[int] = []
    for i, spec in enumerate(specs):
        before = spec.status()
        outcomes[i] = RunOutcome(spec, before, "skipped")
        if before != "done":
            queue.append(i)
    skipped = len(specs) - len(queue)
    log(f"{len(specs)} runs: {skipped} finished already (skipped), "
        f"{sum(outcomes[i].before == 'partial' for i in queue)} to resume, "
        f"{sum(outcomes[i].before == 'new' for i in queue)} to start; {jobs} at a time")
    running: dict[int, tuple[subprocess.Popen, float, object]] = {}
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    done_count = 0
    try:
        while queue or running:
            while queue and len(running) < jobs:
                i = queue.pop(0)
                spec = specs[i]
                spec.run_dir.mkdir(parents=True, exist_ok=True)
                write_json_atomic(
                    spec.run_dir / JOB_FILE,
                    {"study": spec.study, "run_id": spec.run_id, "run_config": spec.run_config,
                     "evaluate": spec.evaluate},
                )
                logf = open(spec.run_dir / LOG_FILE, "a")
                cmd = [sys.executable, "-m", "ground.experiments.worker", str(spec.run_dir), *worker_args]
                proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT, env=env)
                running[i] = (proc, time.perf_counter(), logf)
                verb = "resume" if outcomes[i].before == "partial" else "start"
                log(f"  {verb:6s} {spec.run_id} -> {spec.run_dir}")
            time.sleep(poll_s)
            for i in list(running):
                proc, start, logf = running[i]
                rc = proc.poll()
                if rc is None:
                    continue
                logf.close()
                del running[i]
                out = outcomes[i]
                out.wall_s = time.perf_counter() - start
                done_count += 1
                if rc == 0:
                    out.result = "finished" if out.spec.status() == "done" else "stopped"
                elif rc == 3:
                    out.result, out.message = "busy", "another process holds this run directory"
                else:
                    out.result, out.message = "failed", _tail(out.spec.run_dir / LOG_FILE)
                log(f"  {out.result:8s} {out.spec.run_id} ({out.wall_s:.1f} s) "
                    f"[{done_count}/{len(specs) - skipped}]" + (f"\n{out.message}" if out.result == "failed" else ""))
    finally:
        for proc, _, logf in running.values():  # interrupted: stop our own children, keep checkpoints
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
            logf.close()
    return [outcomes[i] for i in range(len(specs))]
