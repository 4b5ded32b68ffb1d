"""Run tracking: provenance in config.json, TensorBoard hparams and per-satellite scalars, plain
progress lines when piped, the --steps rounding notice, and the learning-curve PNG."""

from __future__ import annotations

import io
import json
import subprocess

import numpy as np
import pytest
import torch
import typer
from typer.testing import CliRunner

from ground.cli.train import register
from ground.rl import provenance
from ground.rl.config import parse_override
from ground.rl.progress import PlainProgress, budget_rounding
from ground.rl.train import Trainer, make_run_config, train

torch.set_num_threads(1)
SETS = ["num_envs=8", "rollout_steps=16", "hidden=[16,16]", "ppo_epochs=1", "num_minibatches=2"]
OVERRIDES = dict(parse_override(s) for s in SETS)


def test_provenance_records_git_libraries_machine(tmp_path):
    rec = provenance.collect()
    assert set(rec["libraries"]) == set(provenance.TRACKED_LIBRARIES)
    assert rec["libraries"]["numpy"] == np.__version__
    assert rec["machine"]["cores"] >= 1 and rec["machine"]["python"].startswith("3.")
    assert rec["machine"]["cpu"]
    # outside a git checkout: no git entry, no error
    assert provenance.git_state(tmp_path) is None
    assert "git" not in provenance.collect(tmp_path)


def test_git_state_dirty_flag(tmp_path):
    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    try:
        git("init", "-q")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("git is not installed")
    (tmp_path / "a.txt").write_text("1")
    git("add", "a.txt")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    clean = provenance.git_state(tmp_path)
    assert len(clean["commit"]) == 40 and clean["dirty"] is False
    (tmp_path / "a.txt").write_text("2")
    assert provenance.git_state(tmp_path) == {"commit": clean["commit"], "dirty": True}


def test_budget_rounding_sentence():
    run = make_run_config("ppo", "single", overrides={**OVERRIDES, "total_env_steps": 1000})
    note = budget_rounding(run.train)
    assert note is not None and "1,000" in note and "1,024" in note and "8 updates" in note
    exact = make_run_config("ppo", "single", overrides={**OVERRIDES, "total_env_steps": 1024})
    assert budget_rounding(exact.train) is None


@pytest.mark.slow
def test_run_records_provenance_hparams_and_satellite_scalars(tmp_path, mini_scenario):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"
    result = train("mappo", mini_scenario, steps=1000, out=run, overrides=OVERRIDES)
    assert result.env_steps == 1024
    config = json.loads((run / "config.json").read_text())
    assert config["provenance"]["libraries"]["torch"] == torch.__version__
    assert "git" in config["provenance"]  # the tests run inside the repository's checkout
    summary = json.loads((run / "summary.json").read_text())
    assert summary["requested_env_steps"] == 1000 and summary["env_steps"] == 1024
    assert "1,024" in summary["budget_rounding"]
    assert "provenance" in summary
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    scalars = set(acc.Tags()["scalars"])
    for i in range(4):
        for stat in ("return", "captures", "failures"):
            assert f"satellite/{i}/{stat}" in scalars
    assert "_hparams_/experiment" in acc.summary_metadata
    # per-satellite returns add up to the team's return (no failures in this short run)
    team = acc.Scalars("episode/return")[-1]
    per_sat = sum(acc.Scalars(f"satellite/{i}/return")[-1].value for i in range(4))
    fail = acc.Scalars("episode/failure_rate")[-1].value
    if fail == 0:
        assert per_sat == pytest.approx(team.value, rel=1e-5)
    # provenance does not stop a resume
    from ground.rl.train import load_trainer

    assert load_trainer(run).update == result.updates


def test_satellite_sums_survive_checkpoint(tmp_path, mini_scenario):
    run = make_run_config("mappo", mini_scenario, overrides=OVERRIDES)
    trainer = Trainer(run, tmp_path / "r", tensorboard=False)
    trainer.collect()
    assert trainer.sat_stats.running.any()
    state = trainer.checkpoint()
    other = Trainer(run, tmp_path / "r", tensorboard=False)
    other.restore(state)
    np.testing.assert_array_equal(other.sat_stats.running, trainer.sat_stats.running)


@pytest.mark.slow
def test_plain_progress_lines_when_piped(mini_scenario):
    run = make_run_config("ippo", mini_scenario, overrides={**OVERRIDES, "total_env_steps": 300})
    trainer = Trainer(run, None, tensorboard=False)
    stream = io.StringIO()
    bar = PlainProgress(trainer, stream, every_s=0.0)
    while not trainer.done:
        bar.advance(trainer.train_one())
    lines = stream.getvalue().splitlines()
    assert len(lines) == trainer.num_updates == 3
    assert lines[-1].startswith("ippo cluster-mini: update 3/3") and "(100%)" in lines[-1]


@pytest.mark.slow
def test_train_cli_piped_output_notice_and_learning_curve(tmp_path, mini_scenario):
    from PIL import Image

    app = typer.Typer()
    register(app)
    run = tmp_path / "run"
    args = [
        "train",
        "--algo",
        "ippo",
        "--scenario",
        str(mini_scenario),
        "--steps",
        "300",
        "--out",
        str(run),
        "--baseline-episodes",
        "2",
        *sum((["--set", s] for s in SETS), []),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "note: 300 env steps requested" in res.output and "384 env steps" in res.output
    assert "update 3/3" in res.output  # plain progress line: CliRunner's output is not a terminal
    assert "(requested 300: whole updates)" in res.output
    png = run / "learning_curve.png"
    img = np.asarray(Image.open(png).convert("L"), dtype=float)
    assert img.shape[0] > 300 and img.shape[1] > 500 and img.std() > 5
    base = json.loads((run / "baselines.json").read_text())["returns"]
    assert set(base) == {"random", "greedy"} and base["greedy"]["episodes"] == 2
    # resume end redraws from the cached baselines
    mtime = (run / "baselines.json").stat().st_mtime_ns
    res = CliRunner().invoke(app, ["train", "--resume", str(run), "--steps", "500", "--baseline-episodes", "2"])
    assert res.exit_code == 0, res.output
    assert (run / "baselines.json").stat().st_mtime_ns == mtime
    assert png.exists()


def test_tracker_errors_are_one_line_before_training(tmp_path, mini_scenario):
    app = typer.Typer()
    register(app)
    run = tmp_path / "run"
    base = [
        "train",
        "--algo",
        "ippo",
        "--scenario",
        str(mini_scenario),
        "--steps",
        "128",
        "--out",
        str(run),
        *sum((["--set", s] for s in SETS), []),
    ]
    res = CliRunner().invoke(app, [*base, "--tracker", "wandb"])
    assert res.exit_code == 2 and "--tracker must be one of none, mlflow" in res.output
    assert not run.exists()  # the MLflow tracker itself: tests/test_tracking_mlflow.py
