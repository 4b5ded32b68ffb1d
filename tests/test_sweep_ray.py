"""Sweeps on a local Ray limited to 2 CPUs: a smoke sweep, a study, a crashing trial, a SIGKILLed driver.

Tiny budgets (a few updates of 32x32 networks on short episodes). The in-process tests share
one local Ray (started by a fixture, shut down after the module); the SIGKILL test runs the
driver as a child process with a Ray of its own. Afterwards no Ray process or temporary
folder of ours may be left.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ground.cli import app
from ground.experiments.runner import RAY_TMP_PREFIX, read_ledger
from ground.experiments.sweepfile import load_sweep

pytestmark = [pytest.mark.slow, pytest.mark.ray]


TINY = (
    'algo = "ppo"\nscenario = "single"\nseeds = [1, 2]\n'
    "[train]\ntotal_env_steps = {steps}\nnum_envs = 4\nrollout_steps = 32\nppo_epochs = 1\nnum_minibatches = 1\n"
    "hidden = [32, 32]\ncheckpoint_every = 1\n"
    "[scenario_overrides]\nnum_targets = 300\nepisode_duration_s = 1800.0\n"
    "[resources]\nretries = {retries}\n[baselines]\nepisodes = 2\n[report]\ncurve_bins = 2\n"
)


def _ray_processes(marker: str) -> list[int]:
    """Pids of live processes whose command line mentions ``marker`` (a Ray temp folder)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmd = (entry / "cmdline").read_bytes().decode(errors="replace")
            except OSError:
                continue
            if marker in cmd:
                pids.append(int(entry.name))
    return pids


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray with 2 CPUs for the in-process tests of this module (the runner reuses it)."""
    import ray

    tmp = tempfile.mkdtemp(prefix=f"{RAY_TMP_PREFIX}{os.getpid()}-")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=tmp, log_to_driver=False, logging_level="WARNING")
    yield
    ray.shutdown()
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)
    deadline = time.time() + 30
    while _ray_processes(tmp) and time.time() < deadline:
        time.sleep(0.5)
    assert not _ray_processes(tmp), "Ray processes left behind"


def _rows(run_dir: Path) -> list[tuple[int, int]]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return [(int(r["update"]), int(r["env_steps"])) for r in csv.DictReader(f)]


def test_smoke_sweep_completes_writes_run_dirs_and_report(local_ray, tmp_path):
    out = tmp_path / "smoke"
    res = CliRunner().invoke(app, ["sweep", "smoke", "--out", str(out), "--max-concurrent", "2"])
    assert res.exit_code == 0, res.output
    trials = load_sweep("smoke").trials(out)
    assert len(trials) == 4
    for t in trials:  # the `eomarl train` run-directory layout
        for name in ("config.json", "metrics.csv", "summary.json", "checkpoints/last.pt", "checkpoints/best.pt"):
            assert (t.run_dir / name).exists(), (t.name, name)
        assert any((t.run_dir / "tb").iterdir())
        assert _rows(t.run_dir) == [(1, 128), (2, 256)]
    ledger = read_ledger(out)
    assert {s["state"] for s in ledger["states"].values()} == {"done"}
    for name in ("summary.csv", "curves.csv", "baselines.csv", "learning_curves.png"):
        assert (out / "report" / name).exists(), name
    with open(out / "report" / "summary.csv", newline="") as f:
        summary = list(csv.DictReader(f))
    assert [(r["condition"], r["n_seeds"]) for r in summary] == [
        ("single,actor_lr=0.0005", "2"),
        ("single,actor_lr=0.001", "2"),
    ]
    assert all(r["final_return_ci95"] and r["greedy_return"] for r in summary)
    bound = tmp_path / "bound.json"  # a bound of another scenario: one line, exit code 2
    bound.write_text(json.dumps({"scenario": "walker", "seed": 0, "episodes": 2, "bound": [1.0, 1.0]}))
    bad = CliRunner().invoke(app, ["sweep", "report", str(out), "--bound", str(bound)])
    assert bad.exit_code == 2 and "is for scenario 'walker'" in bad.output and "Traceback" not in bad.output
    # eval works on any trial
    ev = CliRunner().invoke(app, ["eval", str(trials[0].run_dir), "--episodes", "2", "--num-envs", "2"])
    assert ev.exit_code == 0, ev.output
    # a rerun trains nothing
    stamp = [os.stat(t.run_dir / "summary.json").st_mtime_ns for t in trials]
    again = CliRunner().invoke(app, ["sweep", "run", "smoke", "--out", str(out), "--no-report"])
    assert again.exit_code == 0 and "4 finished already" in again.output
    assert [os.stat(t.run_dir / "summary.json").st_mtime_ns for t in trials] == stamp


def test_crashing_trial_is_retried_then_reported(local_ray, tmp_path):
    sweep_file = tmp_path / "crash.toml"
    sweep_file.write_text(TINY.format(steps=128, retries=1))
    out = tmp_path / "crash"
    good, bad = load_sweep(sweep_file).trials(out)
    bad.run_dir.mkdir(parents=True)  # a run whose checkpoint is corrupt: every attempt fails to load it
    (bad.run_dir / "config.json").write_text(json.dumps(bad.run_config))
    (bad.run_dir / "checkpoints").mkdir()
    (bad.run_dir / "checkpoints" / "last.pt").write_bytes(b"not a checkpoint")
    res = CliRunner().invoke(app, ["sweep", str(sweep_file), "--out", str(out), "--no-report"])
    assert res.exit_code == 1, res.output
    assert "crashed" in res.output and "retrying" in res.output and "1 trials failed" in res.output
    state = read_ledger(out)["states"]
    assert state[good.name]["state"] == "done"
    assert state[bad.name]["state"] == "failed" and state[bad.name]["attempts"] == 2  # 1 try + 1 retry
    assert "unreadable" in state[bad.name]["error"]
    assert not (bad.run_dir / ".lock").exists()
    report = CliRunner().invoke(app, ["sweep", "report", str(out)])  # the report names the failed trial
    assert report.exit_code == 0 and "1 failed trials left out" in report.output


def test_study_runs_on_ray(local_ray, tmp_path):
    """`eomarl experiment coordination` with one seed: trials, evaluation, CSVs and figures."""
    budget = tmp_path / "one-seed.toml"
    budget.write_text(
        "seeds = [1]\ntrain = { total_env_steps = 128, num_envs = 4, rollout_steps = 32, ppo_epochs = 1, "
        "num_minibatches = 1, hidden = [32, 32], checkpoint_every = 1 }\n"
        "scenario_overrides = { num_targets = 300, episode_duration_s = 1800.0 }\n"
        "baselines = { episodes = 2 }\nreport = { curve_bins = 2 }\nstudy = { eval_episodes = 2 }\n"
    )
    out, runs = tmp_path / "results", tmp_path / "runs"
    res = CliRunner().invoke(
        app, ["experiment", "coordination", "--config", str(budget), "--out", str(out), "--runs", str(runs)]
    )
    assert res.exit_code == 0, res.output
    for name in ("summary.csv", "action_freq.csv", "coordination.csv", "learning_curves.png", "action_frequencies.png"):
        assert (out / name).exists(), name
    with open(out / "summary.csv", newline="") as f:
        assert sorted(r["algo"] for r in csv.DictReader(f)) == ["cppo", "happo", "ippo", "mappo"]
    assert len(list((runs / "one-seed" / "coordination" / "cluster-hetero-storage").glob("*/eval_actions.json"))) == 4


def test_sigkilled_driver_resumes_without_rerunning_finished_trials(tmp_path):
    sweep_file = tmp_path / "kill.toml"
    sweep_file.write_text(TINY.format(steps=128 * 24, retries=0))
    out = tmp_path / "kill"
    trials = load_sweep(sweep_file).trials(out)
    cmd = [
        sys.executable,
        "-m",
        "ground.cli",
        "sweep",
        str(sweep_file),
        "--out",
        str(out),
        "--num-cpus",
        "2",
        "--max-concurrent",
        "1",
        "--no-report",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    driver = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    deadline = time.time() + 240
    done = partial = None
    while time.time() < deadline and driver.poll() is None:
        done = next((t for t in trials if (t.run_dir / "summary.json").exists()), None)
        partial = next(
            (
                t
                for t in trials
                if (t.run_dir / "checkpoints" / "last.pt").exists() and not (t.run_dir / "summary.json").exists()
            ),
            None,
        )
        if done and partial and len(_rows(partial.run_dir)) >= 2:
            break
        time.sleep(0.05)
    assert done and partial, driver.communicate()[0].decode()[-3000:]
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    marker = f"{RAY_TMP_PREFIX}{driver.pid}-"
    stop = time.time() + 60  # Ray's reaper stops the killed driver's cluster
    while _ray_processes(marker) and time.time() < stop:
        time.sleep(0.5)
    assert not _ray_processes(marker), "the killed driver's Ray processes survived it"
    finished_stamp = os.stat(done.run_dir / "summary.json").st_mtime_ns
    finished_rows = _rows(done.run_dir)
    before = len(_rows(partial.run_dir))

    rerun = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert rerun.returncode == 0, rerun.stdout[-3000:] + rerun.stderr[-3000:]
    assert "1 finished already" in rerun.stdout and "1 to resume" in rerun.stdout, rerun.stdout
    assert os.stat(done.run_dir / "summary.json").st_mtime_ns == finished_stamp  # not rerun
    assert _rows(done.run_dir) == finished_rows
    rows = _rows(partial.run_dir)  # resumed from its checkpoint: every update once, in order
    assert rows == [(u, 128 * u) for u in range(1, 25)] and before >= 2
    assert {s["state"] for s in read_ledger(out)["states"].values()} == {"done"}
    assert not list(Path(tempfile.gettempdir()).glob(marker + "*"))  # the dead driver's Ray folder is removed


def test_evaluation_fans_out_on_ray(local_ray, tmp_path):
    """`eomarl eval --ray`: chunks of episodes as Ray tasks, the same numbers on every run, a 95 % CI."""
    from ground.experiments.ray_eval import chunk_sizes, evaluate_on_ray

    assert chunk_sizes(10, 4) == [4, 3, 3] and chunk_sizes(3, 50) == [3]
    kwargs = dict(scenario=tmp_path / "short.toml", episodes=6, seed=5, num_envs=2, chunk_episodes=2)
    (tmp_path / "short.toml").write_text("num_targets = 300\nepisode_duration_s = 600.0\n")
    a = evaluate_on_ray("greedy", **kwargs)
    b = evaluate_on_ray("greedy", **kwargs)
    assert a["per_episode"] == b["per_episode"] and len(a["per_episode"]["return"]) == 6
    assert [c["seed"] for c in a["chunks"]] == [5, 6, 7] and a["ci95"]["return"] >= 0
    from ground.evaluate import evaluate

    first = evaluate("greedy", tmp_path / "short.toml", episodes=2, seed=5, num_envs=2)
    assert a["per_episode"]["return"][:2] == first["per_episode"]["return"]  # chunk 0 is a plain evaluation
    res = CliRunner().invoke(
        app,
        [
            "eval",
            "--policy",
            "random",
            "--scenario",
            str(tmp_path / "short.toml"),
            "--episodes",
            "4",
            "--num-envs",
            "2",
            "--ray",
            "--chunk-episodes",
            "2",
            "--json",
            str(tmp_path / "e.json"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "95 % CI over 4 episodes, 2 Ray tasks" in res.output and (tmp_path / "e.json").exists()


def test_ray_evaluation_equals_single_process_for_every_factory_policy(local_ray, tmp_path):
    """`eomarl eval --ray`: spread with the supervisor and --baselines give the numbers of the plain path."""
    scenario = tmp_path / "short.toml"
    scenario.write_text("num_targets = 300\nepisode_duration_s = 600.0\n")
    common = [
        "eval",
        "--policy",
        "spread",
        "--supervisor",
        "--baselines",
        "--scenario",
        str(scenario),
        "--episodes",
        "2",
        "--num-envs",
        "2",
        "--seed",
        "3",
    ]
    outs = {}
    for tag, extra in (("plain", []), ("ray", ["--ray", "--chunk-episodes", "2"])):
        res = CliRunner().invoke(app, [*common, *extra, "--json", str(tmp_path / f"{tag}.json")])
        assert res.exit_code == 0, res.output
        outs[tag] = json.loads((tmp_path / f"{tag}.json").read_text())
    plain, on_ray = outs["plain"], outs["ray"]
    assert on_ray["policy"] == plain["policy"] == "spread+supervisor" and on_ray["chunks"] == [
        {"episodes": 2, "seed": 3}
    ]

    def rows(r):
        return [
            (b["policy"], b["per_episode"], b["failure_share"], b["duplicate_share"], b["captures_total"])
            for b in [r, *r["baselines"]]
        ]

    assert rows(on_ray) == rows(plain)
    assert [b["policy"] for b in on_ray["baselines"]] == [
        "random+supervisor",
        "greedy+supervisor",
        "earliest+supervisor",
        "resource-greedy+supervisor",
    ]
    from ground.evaluate import evaluate
    from ground.experiments.ray_eval import evaluate_on_ray

    split = evaluate_on_ray("resource-greedy", scenario, episodes=3, seed=4, num_envs=2, chunk_episodes=2)
    parts = [evaluate("resource-greedy", scenario, episodes=n, seed=s, num_envs=2) for n, s in ((2, 4), (1, 5))]
    assert split["per_episode"]["return"] == [v for p in parts for v in p["per_episode"]["return"]]
    unique = sum(v for p in parts for v in p["per_episode"]["unique_captures"])
    captures = sum(p["captures_total"] for p in parts)
    assert split["captures_total"] == captures and split["duplicate_share"] == pytest.approx(1 - unique / captures)
