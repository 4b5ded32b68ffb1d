"""One sweep trial on a Ray worker: train (or resume) a run directory, report every update to Tune.

:func:`train_trial` is the Ray Tune trainable of :mod:`ground.experiments.runner`. Given a
trial (:class:`ground.experiments.sweepfile.Trial` as JSON) it

1. takes the run directory's lock (``.lock``, our pid; a lock left by a dead process is
   taken over, a live one is waited for: a worker of a killed driver is still shutting down);
2. trains: resumes from ``checkpoints/last.pt`` if there is one, else starts afresh (the
   partial files of a run that died before its first checkpoint are removed first), and
   reports each update's metrics to Tune (the early-stopping schedulers rank by them);
3. for a study that evaluates actions (coordination), plays the final policy and counts
   every satellite's actions (``eval_actions.json``, see :func:`action_frequencies`);
4. reports the final metrics (from ``summary.json``) last: a scheduler that stops a trial on
   its final result (ASHA at its largest rung) stops a finished trial, never one that has
   not written its summary or evaluation yet.

A finished run (``summary.json``) is not trained again: its final metrics are reported once.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ground.experiments.errors import RunBusyError
from ground.io import pid_alive, write_json_atomic
from ground.rl import checkpoint as ckpt

EVAL_FILE = "eval_actions.json"
LOCK_FILE = ".lock"
LOCK_WAIT_S = 60.0
REPORTED = (
    "update",
    "env_steps",
    "wall_s",
    "episodes",
    "ep_return",
    "ep_return_recent",
    "ep_failure_rate",
    "ep_unique_captures",
    "steps_per_s",
)


def _try_lock(run_dir: Path) -> bool:
    """Create ``.lock`` with our pid; take over a lock whose process is gone."""
    path = run_dir / LOCK_FILE
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and pid != os.getpid() and pid_alive(pid):
                return False
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return True
    return False


def acquire_lock(run_dir: Path, wait_s: float = LOCK_WAIT_S) -> None:
    """Hold ``run_dir/.lock``, waiting up to ``wait_s`` for a live holder to exit (RunBusyError after)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    deadline = time.monotonic() + wait_s
    while not _try_lock(run_dir):
        if time.monotonic() > deadline:
            holder = (run_dir / LOCK_FILE).read_text().strip()
            raise RunBusyError(f"{run_dir} is being trained by another live process (pid {holder})")
        time.sleep(0.5)


def release_lock(run_dir: Path) -> None:
    path = run_dir / LOCK_FILE
    try:
        if int(path.read_text().strip() or 0) == os.getpid():
            path.unlink()
    except (OSError, ValueError):
        pass


def run_status(run_dir: Path, needs_eval: bool = False) -> str:
    """``done`` (summary.json, and eval_actions.json where needed), ``partial`` (a last.pt) or ``new``."""
    run_dir = Path(run_dir)
    if (run_dir / ckpt.SUMMARY_FILE).exists() and (not needs_eval or (run_dir / EVAL_FILE).exists()):
        return "done"
    if (run_dir / ckpt.CHECKPOINT_DIR / ckpt.LAST).exists():
        return "partial"
    return "new"


def _metrics(row: dict) -> dict:
    """The reported subset of a metrics row (NaN where no episode has ended yet)."""
    return {key: math.nan if row.get(key) is None else row[key] for key in REPORTED}


def train_run(
    run_dir: Path, run_config: dict, report: Callable[[dict], None] | None = None, max_updates: int | None = None
) -> bool:
    """Train (or resume) the run to its budget, calling ``report(metrics)`` after every update but the
    last (see :func:`run_trial`); True when finished."""
    from ground.rl.train import RunConfig, Trainer, load_trainer, write_run_config

    if (run_dir / ckpt.SUMMARY_FILE).exists():
        return True
    if (run_dir / ckpt.CHECKPOINT_DIR / ckpt.LAST).exists():
        trainer = load_trainer(run_dir, tensorboard=True)
        print(f"resuming {run_dir} at update {trainer.update} ({trainer.env_steps} env steps)", flush=True)
    else:
        for name in (ckpt.METRICS_FILE, ckpt.SUMMARY_FILE, ckpt.CONFIG_FILE):
            (run_dir / name).unlink(missing_ok=True)
        for stale in (run_dir / ckpt.TB_DIR).glob("*") if (run_dir / ckpt.TB_DIR).exists() else []:
            if stale.is_file():
                stale.unlink()
        run = RunConfig.model_validate(run_config)
        trainer = Trainer(run, run_dir, tensorboard=True)
        write_run_config(run_dir, run)  # the config plus provenance (git commit, libraries, machine)
        print(
            f"starting {run_dir}: {run.algo} on {run.scenario}, seed {run.seed}, {run.train.total_env_steps} env steps",
            flush=True,
        )

    def on_update(row: dict) -> None:
        if report is not None and not trainer.done:  # the last update is reported once summary.json exists
            report(_metrics(row))

    result = trainer.fit(max_updates, on_update=on_update)
    print(
        f"trained to update {result.updates} ({result.env_steps} env steps, {result.wall_s:.1f} s), "
        f"recent return {result.recent_return:.2f}",
        flush=True,
    )
    return trainer.done


def final_metrics(run_dir: Path) -> dict:
    """The last metrics row of a finished run (from summary.json), as reported to Tune."""
    summary = json.loads((run_dir / ckpt.SUMMARY_FILE).read_text())
    return _metrics({**summary.get("last", {}), "ep_return_recent": summary.get("recent_return")})


def run_trial(trial: dict, report: Callable[[dict], None] | None = None) -> str:
    """Bring one trial to ``done`` (train, then evaluate where asked); returns its status after."""
    run_dir = Path(trial["run_dir"])
    acquire_lock(run_dir)
    try:
        if not (run_dir / CODE_FILE).exists():
            write_json_atomic(run_dir / CODE_FILE, code_version())
        if not train_run(run_dir, trial["run_config"], report):
            return run_status(run_dir, trial.get("evaluate") is not None)
        ev = trial.get("evaluate")
        if ev and not (run_dir / EVAL_FILE).exists():
            result = action_frequencies(run_dir, int(ev["episodes"]), int(ev["seed"]))
            write_json_atomic(run_dir / EVAL_FILE, result)
            print(f"wrote {run_dir / EVAL_FILE}", flush=True)
        if report is not None:  # only now: a scheduler that stops the trial on it finds it finished
            report(final_metrics(run_dir))
        return run_status(run_dir, ev is not None)
    finally:
        release_lock(run_dir)


def train_trial(config: dict) -> None:
    """The Ray Tune trainable: ``config["trial"]`` is a Trial as JSON."""
    from ray import tune

    run_trial(config["trial"], report=tune.report)


def action_frequencies(run_dir: Path, episodes: int, seed: int, num_envs: int = 16) -> dict:
    """Play ``episodes`` episodes with the run's final policy (sampled actions) and count actions.

    The episodes are played by the one episode runner (:func:`sim.rollout.run_episodes`) with the
    policy from the one factory (:func:`ground.policies.policy_factory`, seeded with ``seed``).
    Counts are over the steps where a satellite is alive; each decision step every satellite
    submits an action (re-selecting its current task continues it), so ``freq`` is the share
    of a satellite's decision steps spent on each action, as in the paper's Fig. 3.
    Also counts each satellite's successful images and the team's unique and total images
    (duplicates = total - unique: images of targets someone had already imaged).
    """
    from ground.evaluate import episode_rows
    from ground.policies import policy_factory
    from interfaces.actions import action_count
    from sim import validate_config
    from sim.rollout import episode_quota, run_episodes

    policy = ckpt.load_policy(run_dir, "last")
    cfg = validate_config(policy.scenario_config)
    b = max(1, min(num_envs, episodes))
    quota = episode_quota(episodes, b)
    _, sampled = policy_factory(policy, seed=seed, deterministic=False)
    tally = _ActionTally(cfg.num_satellites, action_count(cfg.k), quota)

    def factory(env):
        act = sampled(env)

        def decide(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
            tally.alive = env.alive.copy()  # who decides this step (before it runs)
            return act(obs, mask)

        return decide

    result = run_episodes(cfg, factory, episodes, seed=seed, num_envs=b, on_step=tally.on_step)
    counts = tally.counts
    totals = counts.sum(1, keepdims=True)
    return {
        "policy": str(run_dir),
        "algo": policy.algo,
        "scenario": cfg.name,
        "episodes": int(episodes),
        "seed": int(seed),
        "deterministic": False,
        "action_counts": counts.tolist(),
        "action_freq": (counts / np.maximum(totals, 1)).tolist(),
        "images_per_satellite": tally.images.tolist(),
        "per_episode": episode_rows(result),
    }


class _ActionTally:
    """Per-satellite action counts and images of the envs still inside their episode quota."""

    def __init__(self, n: int, n_actions: int, quota: np.ndarray) -> None:
        self.quota = quota
        self.finished = np.zeros(len(quota), dtype=int)
        self.alive = np.ones((len(quota), n), dtype=bool)
        self.counts = np.zeros((n, n_actions), dtype=np.int64)
        self.images = np.zeros(n, dtype=np.int64)

    def on_step(self, env, actions: np.ndarray, reward: np.ndarray, info: dict) -> None:
        active = self.finished < self.quota
        alive = self.alive & active[:, None]
        for sat in range(env.n):
            self.counts[sat] += np.bincount(actions[alive[:, sat], sat], minlength=self.counts.shape[1])
        self.images += (info["captured"] & active[:, None]).sum(0)
        self.finished += info["episode_done"]


CODE_FILE = "code.json"


def code_version() -> dict:
    """The git commit and a hash of the simulator and trainer sources as this process loaded them.

    The working tree is shared and may hold uncommitted edits; the hashes tell apart runs
    trained on different code even at the same commit: ``sim_sha1`` (sim/ and interfaces/),
    ``trainer_sha1`` (the training loop, algorithms, hyperparameter defaults) and
    ``source_sha1`` (all of sim/, interfaces/, ground/ except the experiments package).
    """
    import hashlib

    from ground.rl.provenance import git_state

    root = Path(__file__).resolve().parents[2]

    def tree_hash(paths) -> str:
        digest = hashlib.sha1()
        for path in sorted(paths):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
        return digest.hexdigest()[:12]

    sim = [p for sub in ("sim", "interfaces") for p in (root / sub).rglob("*.py") if "__pycache__" not in p.parts]
    trainer = list((root / "ground" / "rl").rglob("*.py")) + [root / "ground" / "configs" / "algorithms.toml"]
    trainer = [p for p in trainer if "__pycache__" not in p.parts]
    everything = [
        p
        for sub in ("sim", "interfaces", "ground")
        for p in (root / sub).rglob("*.py")
        if "experiments" not in p.parts and "__pycache__" not in p.parts
    ]
    commit = (git_state(root) or {}).get("commit", "")
    return {
        "commit": commit,
        "source_sha1": tree_hash(everything),
        "sim_sha1": tree_hash(sim),
        "trainer_sha1": tree_hash([p for p in trainer if p.exists()]),
    }
