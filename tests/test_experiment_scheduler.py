"""The study scheduler: runs are separate processes, interrupted runs resume, finished ones are skipped.

Smoke budgets only (two updates of tiny networks on short episodes).
"""

from __future__ import annotations

import csv
import json
import os

from typer.testing import CliRunner

from ground.experiments import run_study
from ground.experiments.scheduler import expand, run_all, run_status
from ground.experiments.studies import get_study, load_budget


def _updates(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        return [(int(r["update"]), int(r["env_steps"])) for r in csv.DictReader(f)]


def test_interrupted_runs_resume_and_finished_runs_are_skipped(tmp_path):
    study, budget = get_study("single-resources"), load_budget("single-resources", "smoke")
    specs = expand(study, budget, tmp_path)[:2]  # default condition, seeds 1 and 2
    logs = []
    first = run_all(specs, jobs=2, log=logs.append, worker_args=("--max-updates", "1"))
    assert [o.result for o in first] == ["stopped", "stopped"]
    assert all(run_status(s.run_dir) == "partial" for s in specs)
    assert all(_updates(s.run_dir) == [(1, 128)] for s in specs)
    pids = {json.loads((s.run_dir / "job.json").read_text())["run_id"] for s in specs}
    assert pids == {"default/ppo-s1", "default/ppo-s2"}

    second = run_all(specs, jobs=1, log=logs.append)
    assert [(o.before, o.result) for o in second] == [("partial", "finished"), ("partial", "finished")]
    assert all(_updates(s.run_dir) == [(1, 128), (2, 256)] for s in specs)
    assert "resuming" in (specs[0].run_dir / "worker.log").read_text()
    assert not (specs[0].run_dir / ".lock").exists()
    stamp = [os.stat(s.run_dir / "summary.json").st_mtime_ns for s in specs]

    third = run_all(specs, jobs=2, log=logs.append)
    assert [o.result for o in third] == ["skipped", "skipped"]
    assert [os.stat(s.run_dir / "summary.json").st_mtime_ns for s in specs] == stamp
    assert any("2 finished already (skipped)" in m for m in logs)


def test_run_dir_that_died_before_its_first_checkpoint_restarts(tmp_path):
    study, budget = get_study("single-resources"), load_budget("single-resources", "smoke")
    spec = expand(study, budget, tmp_path)[0]
    spec.run_dir.mkdir(parents=True)
    (spec.run_dir / "metrics.csv").write_text("update,env_steps\n1,128\n")  # torn leftovers, no last.pt
    (spec.run_dir / ".lock").write_text("999999999")  # stale lock of a dead process
    [out] = run_all([spec], jobs=1, log=lambda m: None)
    assert (out.before, out.result) == ("new", "finished")
    assert _updates(spec.run_dir) == [(1, 128), (2, 256)]


def test_coordination_smoke_via_cli(tmp_path):
    """`eomarl experiment coordination --config smoke`: runs, baselines, CSVs, curves and heatmaps."""
    from ground.cli import app

    out, runs = tmp_path / "results" / "coordination", tmp_path / "runs"
    # the smoke budget with one seed (4 runs instead of 8 keeps the test fast)
    smoke = tmp_path / "smoke1.toml"
    smoke.write_text("seeds = [1]\ntotal_env_steps = 256\nbaseline_episodes = 2\neval_episodes = 2\n"
                     "checkpoint_every = 1\n[defaults]\ntrain = { num_envs = 4, rollout_steps = 32, ppo_epochs = 1, "
                     "num_minibatches = 1, hidden = [32, 32] }\nscenario = { num_targets = 300, "
                     "episode_duration_s = 1800.0 }\n")
    res = CliRunner().invoke(app, ["experiment", "coordination", "--config", str(smoke), "--jobs", "2",
                                   "--out", str(out), "--runs", str(runs)])
    assert res.exit_code == 0, res.output
    for name in ("curves.csv", "baselines.csv", "summary.csv", "action_freq.csv", "action_freq_mean.csv",
                 "coordination.csv", "learning_curves.png", "action_frequencies.png"):
        assert (out / name).exists(), name
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["algo"] for r in rows) == ["cppo", "happo", "ippo", "mappo"]
    assert all(r["n_seeds"] == "1" for r in rows)
    with open(out / "action_freq.csv", newline="") as f:
        freq = list(csv.DictReader(f))
    assert len(freq) == 4 * 1 * 4 * 7  # algos x seeds x satellites x actions
    for algo in ("mappo",):
        for sat in "1234":
            shares = [float(r["freq_pct"]) for r in freq if r["algo"] == algo and r["seed"] == "1"
                      and r["satellite"] == sat]
            assert abs(sum(shares) - 100.0) < 1e-3
    # a rerun trains nothing
    again = run_study("coordination", smoke, jobs=2, out=out, runs_root=runs, log=lambda m: None)
    assert {o.result for o in again.outcomes} == {"skipped"}
