"""Run directories, atomic checkpoints, bit-for-bit --resume (also after SIGKILL), clear errors."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import typer
from typer.testing import CliRunner

from ground.cli.train import register
from ground.rl import checkpoint as ckpt
from ground.rl.config import parse_override
from ground.rl.train import Trainer, load_trainer, make_run_config, resume, train

pytestmark = pytest.mark.slow  # trains, kills and resumes runs

torch.set_num_threads(1)
SETS = ["num_envs=8", "rollout_steps=16", "hidden=[16,16]", "ppo_epochs=2", "num_minibatches=2", "checkpoint_every=1"]
OVERRIDES = dict(parse_override(s) for s in SETS)
UPDATE_STEPS = 8 * 16


def _rows(run: Path) -> list[dict]:
    with open(run / ckpt.METRICS_FILE, newline="") as f:
        return list(csv.DictReader(f))


def _deterministic(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("wall_s", "steps_per_s")} for r in rows]


def _assert_same_state(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_run_directory_layout(tmp_path, mini_scenario):
    run = tmp_path / "run"
    result = train("mappo", mini_scenario, steps=3 * UPDATE_STEPS, seed=2, overrides=OVERRIDES, out=run)
    assert result.updates == 3 and result.env_steps == 3 * UPDATE_STEPS
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == "mappo" and config["scenario"] == "cluster-mini" and config["seed"] == 2
    assert config["train"]["num_envs"] == 8 and config["scenario_config"]["num_targets"] == 200
    rows = _rows(run)
    assert [int(r["update"]) for r in rows] == [1, 2, 3]
    for col in (
        "ep_return",
        "ep_unique_captures",
        "ep_priority_captured",
        "ep_failure_rate",
        "policy_loss",
        "value_loss",
        "entropy",
        "approx_kl",
        "clip_frac",
        "explained_variance",
        "steps_per_s",
    ):
        assert col in rows[0]
    assert list((run / "tb").glob("events.out.tfevents.*"))
    assert (run / "checkpoints" / "last.pt").exists() and (run / "checkpoints" / "best.pt").exists()
    assert not list((run / "checkpoints").glob(".*tmp*"))
    assert json.loads((run / "summary.json").read_text())["env_steps"] == 3 * UPDATE_STEPS
    last = ckpt.read_checkpoint(run / "checkpoints" / "last.pt")
    assert last["meta"]["update"] == 3 and "train" in last
    assert "train" not in ckpt.read_checkpoint(run / "checkpoints" / "best.pt")
    with pytest.raises(ckpt.CheckpointError, match="--resume"):
        train("mappo", mini_scenario, steps=UPDATE_STEPS, seed=2, overrides=OVERRIDES, out=run)


@pytest.mark.parametrize("algo", ["mappo", "happo"])
def test_resume_is_bit_for_bit(tmp_path, mini_scenario, algo):
    steps = 5 * UPDATE_STEPS
    straight = train(
        algo, mini_scenario, steps=steps, seed=7, overrides=OVERRIDES, out=tmp_path / "a", tensorboard=False
    )
    run = make_run_config(algo, mini_scenario, seed=7, overrides={**OVERRIDES, "total_env_steps": steps})
    b = tmp_path / "b"
    b.mkdir()
    (b / "config.json").write_text(json.dumps(run.model_dump(mode="json")))
    Trainer(run, b, tensorboard=False).fit(max_updates=2)  # "crash" after update 2
    resumed = load_trainer(b, tensorboard=False)
    assert resumed.update == 2
    resumed.fit()
    _assert_same_state(straight.algo.state_dict(), resumed.algo.state_dict())
    assert _deterministic(_rows(tmp_path / "a")) == _deterministic(_rows(b))
    opt_a = [lr.optimizer.state_dict() for lr in straight.algo.learners()]
    opt_b = [lr.optimizer.state_dict() for lr in resumed.algo.learners()]
    for sa, sb in zip(opt_a, opt_b, strict=True):
        for pa, pb in zip(sa["state"].values(), sb["state"].values(), strict=True):
            assert all(torch.equal(pa[k], pb[k]) for k in pa)


def test_sigkill_mid_run_then_resume(tmp_path, mini_scenario):
    run, total = tmp_path / "killed", 40 * UPDATE_STEPS
    cmd = [
        sys.executable,
        "-m",
        "ground.cli.train",
        "--algo",
        "mappo",
        "--scenario",
        str(mini_scenario),
        "--seed",
        "3",
        "--steps",
        str(total),
        "--out",
        str(run),
        "--no-progress",
        "--no-tensorboard",
    ]
    for s in SETS:
        cmd += ["--set", s]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if (run / "metrics.csv").exists() and len(_rows(run)) >= 4:
                break
            time.sleep(0.02)
        assert proc.poll() is None, f"training ended before the kill: {proc.stderr.read().decode()[-2000:]}"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # the checkpoint left behind is intact and loadable
    state = ckpt.read_checkpoint(run / "checkpoints" / "last.pt")
    killed_at = state["meta"]["update"]
    assert 3 <= killed_at < 40
    assert ckpt.load_policy(run).env_steps == killed_at * UPDATE_STEPS
    # resume in a fresh process, to the end
    done = subprocess.run(
        [sys.executable, "-m", "ground.cli.train", "--resume", str(run), "--no-progress", "--no-tensorboard"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert [int(r["update"]) for r in _rows(run)] == list(range(1, 41))
    final = ckpt.read_checkpoint(run / "checkpoints" / "last.pt")
    assert final["meta"]["env_steps"] == total
    # and it is exactly where an uninterrupted run gets
    straight = train(
        "mappo", mini_scenario, steps=total, seed=3, overrides=OVERRIDES, out=tmp_path / "straight", tensorboard=False
    )
    _assert_same_state(straight.algo.state_dict(), final["model"])
    assert _deterministic(_rows(tmp_path / "straight")) == _deterministic(_rows(run))


# ------------------------------------------------------------------ errors
@pytest.fixture
def small_run(tmp_path, mini_scenario) -> Path:
    run = tmp_path / "small"
    train("mappo", mini_scenario, steps=2 * UPDATE_STEPS, seed=1, overrides=OVERRIDES, out=run, tensorboard=False)
    return run


def test_corrupt_or_truncated_checkpoint_is_a_clear_error(small_run):
    last = small_run / "checkpoints" / "last.pt"
    data = last.read_bytes()
    last.write_bytes(data[: len(data) // 2])
    with pytest.raises(ckpt.CheckpointError, match="unreadable"):
        ckpt.load_policy(small_run)
    with pytest.raises(ckpt.CheckpointError, match="unreadable"):
        resume(small_run, tensorboard=False)
    last.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ckpt.CheckpointError, match="unreadable"):
        ckpt.load_policy(small_run)
    torch.save({"weights": torch.zeros(3)}, last)
    with pytest.raises(ckpt.CheckpointError, match="not an eomarl ground checkpoint"):
        ckpt.load_policy(small_run)


def test_missing_checkpoint_and_run_dir(tmp_path, small_run):
    with pytest.raises(ckpt.CheckpointError, match="no checkpoint"):
        ckpt.load_policy(tmp_path / "nowhere")
    with pytest.raises(ckpt.CheckpointError, match="not a run directory"):
        resume(tmp_path / "nowhere")
    (small_run / "checkpoints" / "last.pt").unlink()
    with pytest.raises(ckpt.CheckpointError, match="no checkpoint"):
        resume(small_run, tensorboard=False)


def test_mismatched_checkpoint_is_a_clear_error(tmp_path, mini_scenario, small_run):
    other = tmp_path / "other"
    train("ippo", mini_scenario, steps=UPDATE_STEPS, seed=1, overrides=OVERRIDES, out=other, tensorboard=False)
    (small_run / "checkpoints" / "last.pt").write_bytes((other / "checkpoints" / "last.pt").read_bytes())
    with pytest.raises(ckpt.CheckpointError, match="does not match its config.json: algo"):
        resume(small_run, tensorboard=False)
    # a state dict that does not fit the architecture its metadata names
    state = ckpt.read_checkpoint(other / "checkpoints" / "last.pt")
    state["meta"]["algo"] = "mappo"
    torch.save(state, other / "checkpoints" / "last.pt")
    with pytest.raises(ckpt.CheckpointError, match="does not match the mappo architecture"):
        ckpt.load_policy(other)
    # best.pt has no training state to resume from
    with pytest.raises(ckpt.CheckpointError, match="best.pt"):
        best = small_run / "checkpoints" / "best.pt"
        (small_run / "checkpoints" / "last.pt").write_bytes(best.read_bytes())
        resume(small_run, tensorboard=False)


def test_cli_errors_are_one_line_not_a_traceback(tmp_path, small_run):
    app = typer.Typer()
    register(app)
    runner = CliRunner()
    (small_run / "checkpoints" / "last.pt").write_bytes(b"garbage")
    for args in (
        ["eval", str(small_run), "--episodes", "1"],
        ["train", "--resume", str(small_run)],
        ["train", "--algo", "dqn", "--scenario", "cluster"],
        ["eval", str(tmp_path / "nope")],
    ):
        out = runner.invoke(app, args)
        assert out.exit_code == 2, (args, out.output)
        assert "error:" in out.output and "Traceback" not in out.output, out.output
