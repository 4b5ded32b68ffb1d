"""One study run in its own process: ``python -m ground.experiments.worker RUN_DIR [--max-updates N]``.

Reads ``RUN_DIR/job.json`` (written by the scheduler), then

1. trains: resumes from ``checkpoints/last.pt`` if there is one, else starts afresh (any
   partial files of a run that died before its first checkpoint are removed first);
2. for the coordination study, evaluates the final policy and counts every satellite's
   actions (``eval_actions.json``, see :func:`action_frequencies`).

Exit status 0 on success (also when ``--max-updates`` stopped it early), 3 if another
process holds the run directory's lock, 1 on an error (traceback in ``worker.log``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from ground.experiments.scheduler import EVAL_FILE, JOB_FILE, LOCK_FILE
from ground.io import pid_alive, write_json_atomic
from ground.rl import checkpoint as ckpt


def acquire_lock(run_dir: Path) -> bool:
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


def train_run(run_dir: Path, run_config: dict, max_updates: int | None = None) -> bool:
    """Train (or resume) the run to its budget; returns True when it is finished."""
    from ground.rl.train import RunConfig, Trainer, load_trainer, write_run_config

    if (run_dir / ckpt.SUMMARY_FILE).exists():
        return True
    if (run_dir / ckpt.CHECKPOINT_DIR / ckpt.LAST).exists():
        trainer = load_trainer(run_dir, tensorboard=False)
        print(f"resuming {run_dir} at update {trainer.update} ({trainer.env_steps} env steps)", flush=True)
    else:
        for name in (ckpt.METRICS_FILE, ckpt.SUMMARY_FILE, ckpt.CONFIG_FILE):
            (run_dir / name).unlink(missing_ok=True)
        run = RunConfig.model_validate(run_config)
        trainer = Trainer(run, run_dir, tensorboard=False)
        write_run_config(run_dir, run)  # the config plus provenance (git commit, libraries, machine)
        print(f"starting {run_dir}: {run.algo} on {run.scenario}, seed {run.seed}, "
              f"{run.train.total_env_steps} env steps", flush=True)
    result = trainer.fit(max_updates)
    print(f"trained to update {result.updates} ({result.env_steps} env steps, {result.wall_s:.1f} s), "
          f"recent return {result.recent_return:.2f}", flush=True)
    return trainer.done


def action_frequencies(run_dir: Path, episodes: int, seed: int, num_envs: int = 16) -> dict:
    """Play ``episodes`` episodes with the run's final policy (sampled actions) and count actions.

    Counts are over the steps where a satellite is alive; each decision step every satellite
    submits an action (re-selecting its current task continues it), so ``freq`` is the share
    of a satellite's decision steps spent on each action, as in the paper's Fig. 3.
    Also counts each satellite's successful images and the team's unique and total images
    (duplicates = total - unique: images of targets someone had already imaged).
    """
    import torch

    from sim import VectorConstellation, validate_config
    from sim.config import GB_TO_BITS

    policy = ckpt.load_policy(run_dir, "last")
    cfg = validate_config(policy.scenario_config)
    b = max(1, min(num_envs, episodes))
    env = VectorConstellation(cfg, num_envs=b, seed=seed)
    gen = torch.Generator().manual_seed(seed)
    quota = np.full(b, episodes // b) + (np.arange(b) < episodes % b)
    finished = np.zeros(b, dtype=int)
    counts = np.zeros((env.n, env.n_actions), dtype=np.int64)
    images = np.zeros(env.n, dtype=np.int64)
    episodes_out: list[dict] = []
    obs, info = env.reset(seed=seed)
    while (finished < quota).any():
        active = finished < quota
        actions = policy.act(obs, info["action_mask"], deterministic=False, generator=gen)
        alive = env.alive.copy() & active[:, None]
        for sat in range(env.n):
            counts[sat] += np.bincount(actions[alive[:, sat], sat], minlength=env.n_actions)
        obs, _, _, _, info = env.step(actions)
        images += (info["captured"] & active[:, None]).sum(0)
        for e in np.nonzero(info["episode_done"] & active)[0]:
            ep = info["episode"]
            episodes_out.append({
                "return": float(ep["return"][e]),
                "unique_captures": float(ep["unique_captures"][e]),
                "captures": float(ep["captures"][e]),
                "downlinked_gb": float(ep["downlinked_bits"][e]) / GB_TO_BITS,
                "failures": float(ep["failures"][e]),
                "steps": float(ep["steps"][e]),
            })
            finished[e] += 1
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
        "images_per_satellite": images.tolist(),
        "per_episode": episodes_out,
    }


CODE_FILE = "code.json"


def code_version() -> dict:
    """The git commit and a hash of the simulator and trainer sources as this process loaded them.

    The working tree is shared and may hold uncommitted edits; the hashes tell apart runs
    trained on different code even at the same commit: ``sim_sha1`` (sim/ and interfaces/),
    ``trainer_sha1`` (the training loop, algorithms, hyperparameter defaults) and
    ``source_sha1`` (all of sim/, interfaces/, ground/ except the experiments package).
    """
    import hashlib
    import subprocess

    root = Path(__file__).resolve().parents[2]

    def tree_hash(paths) -> str:
        digest = hashlib.sha1()
        for path in sorted(paths):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
        return digest.hexdigest()[:12]

    sim = [p for sub in ("sim", "interfaces") for p in (root / sub).rglob("*.py") if "__pycache__" not in p.parts]
    trainer = [root / "ground" / name for name in ("train.py", "ppo_core.py", "nets.py", "config.py", "checkpoint.py",
                                                   "logger.py")]
    trainer += list((root / "ground" / "algos").glob("*.py")) + [root / "ground" / "configs" / "algorithms.toml"]
    everything = [p for sub in ("sim", "interfaces", "ground") for p in (root / sub).rglob("*.py")
                  if "experiments" not in p.parts and "__pycache__" not in p.parts]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {"commit": commit, "source_sha1": tree_hash(everything), "sim_sha1": tree_hash(sim),
            "trainer_sha1": tree_hash([p for p in trainer if p.exists()])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--max-updates", type=int, default=None, help="stop after this many updates (tests)")
    args = parser.parse_args(argv)
    run_dir: Path = args.run_dir
    job = json.loads((run_dir / JOB_FILE).read_text())
    if not acquire_lock(run_dir):
        print(f"{run_dir} is locked by another live process; not touching it", flush=True)
        return 3
    try:
        if not (run_dir / CODE_FILE).exists():
            write_json_atomic(run_dir / CODE_FILE, code_version())
        if not train_run(run_dir, job["run_config"], args.max_updates):
            return 0
        ev = job.get("evaluate")
        if ev and not (run_dir / EVAL_FILE).exists():
            result = action_frequencies(run_dir, int(ev["episodes"]), int(ev["seed"]))
            write_json_atomic(run_dir / EVAL_FILE, result)
            print(f"wrote {run_dir / EVAL_FILE}", flush=True)
        return 0
    finally:
        (run_dir / LOCK_FILE).unlink(missing_ok=True)


if __name__ == "__main__":
    sys.exit(main())
