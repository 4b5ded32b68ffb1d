"""``eomarl train --tracker mlflow``: a short run writes an MLflow run that the MLflow client reads
back (params with provenance, every TensorBoard scalar per update, per satellite too, the run's
files as artifacts), offline in the run directory or where MLFLOW_TRACKING_URI points; a resume
continues the same MLflow run; a missing package or unusable store is a one-line error."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest
import torch
import typer
from typer.testing import CliRunner

from ground.cli.train import register

pytestmark = pytest.mark.slow  # trains runs tracked in an MLflow file store


mlflow = pytest.importorskip("mlflow", reason="mlflow is the optional tracking extra; install it to run these tests")
from mlflow.tracking import MlflowClient  # noqa: E402

torch.set_num_threads(1)
SETS = ["num_envs=8", "rollout_steps=16", "hidden=[16,16]", "ppo_epochs=1", "num_minibatches=2"]


@pytest.fixture
def app() -> typer.Typer:
    cli = typer.Typer()
    register(cli)
    return cli


@pytest.fixture
def train_args(tmp_path, monkeypatch, mini_scenario):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)

    def args(run: Path, steps: int = 384, tensorboard: bool = False) -> list[str]:
        return [
            "train",
            "--algo",
            "ippo",
            "--scenario",
            str(mini_scenario),
            "--steps",
            str(steps),
            "--out",
            str(run),
            "--baseline-episodes",
            "1",
            *([] if tensorboard else ["--no-tensorboard"]),
            "--tracker",
            "mlflow",
            *sum((["--set", s] for s in SETS), []),
        ]

    return args


def _csv_points(run: Path, column: str) -> list[tuple[int, float]]:
    """(env steps, value) of every update whose ``column`` is filled in metrics.csv."""
    with open(run / "metrics.csv", newline="") as f:
        return [(int(r["env_steps"]), float(r[column])) for r in csv.DictReader(f) if r[column] != ""]


def _history(client: MlflowClient, run_id: str, key: str) -> list[tuple[int, float]]:
    return sorted((m.step, m.value) for m in client.get_metric_history(run_id, key))


def _assert_same(got: list[tuple[int, float]], expected: list[tuple[int, float]], what: str) -> None:
    assert [s for s, _ in got] == [s for s, _ in expected], what
    assert [v for _, v in got] == pytest.approx([v for _, v in expected], rel=1e-6), what


def test_short_run_writes_a_readable_mlflow_run(tmp_path, app, train_args):
    run = tmp_path / "run"
    res = CliRunner().invoke(app, train_args(run, tensorboard=True))
    assert res.exit_code == 0, res.output
    assert "mlflow: logged config.json, summary.json, baselines.json, learning_curve.png" in res.output
    run_id = (run / "mlflow_run_id.txt").read_text().strip()
    client = MlflowClient(tracking_uri=(run / "mlruns").resolve().as_uri())
    got = client.get_run(run_id)
    assert got.info.status == "FINISHED"
    assert client.get_experiment(got.info.experiment_id).name == "eomarl"
    params, tags = got.data.params, got.data.tags
    assert params["algo"] == "ippo" and params["num_envs"] == "8" and params["num_satellites"] == "4"
    config = json.loads((run / "config.json").read_text())
    assert params["provenance.libraries.torch"] == torch.__version__ == config["provenance"]["libraries"]["torch"]
    assert params["provenance.machine.cores"] == str(config["provenance"]["machine"]["cores"])
    assert tags["mlflow.source.git.commit"] == config["provenance"]["git"]["commit"]  # tests run in the checkout
    # metrics: every TensorBoard scalar under its name, the same points (x = env steps)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    tags_tb = set(acc.Tags()["scalars"])
    assert {f"satellite/{i}/{stat}" for i in range(4) for stat in ("return", "captures", "failures")} <= tags_tb
    assert set(got.data.metrics) == tags_tb
    for tag in tags_tb:
        expected = sorted((e.step, e.value) for e in acc.Scalars(tag))
        _assert_same(_history(client, run_id, tag), expected, tag)
    assert [step for step, _ in _history(client, run_id, "train/lr")] == [128, 256, 384]
    _assert_same(_history(client, run_id, "train/lr"), _csv_points(run, "lr"), "lr")
    # artifacts: the run's own files, byte for byte
    names = {f.path for f in client.list_artifacts(run_id)}
    assert names == {"config.json", "summary.json", "baselines.json", "learning_curve.png"}
    local = mlflow.artifacts.download_artifacts(
        run_id=run_id, artifact_path="config.json", dst_path=str(tmp_path / "dl"), tracking_uri=client.tracking_uri
    )
    assert Path(local).read_bytes() == (run / "config.json").read_bytes()


def test_resume_continues_the_same_mlflow_run_and_env_uri_is_honoured(tmp_path, app, train_args, monkeypatch):
    store = tmp_path / "elsewhere"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store.resolve().as_uri())
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    run = tmp_path / "run"
    res = CliRunner().invoke(app, train_args(run, steps=256))
    assert res.exit_code == 0, res.output
    assert not (run / "mlruns").exists() and store.is_dir()
    run_id = (run / "mlflow_run_id.txt").read_text().strip()
    res = CliRunner().invoke(app, ["train", "--resume", str(run), "--steps", "384", "--tracker", "mlflow"])
    assert res.exit_code == 0, res.output
    assert (run / "mlflow_run_id.txt").read_text().strip() == run_id
    client = MlflowClient(tracking_uri=store.resolve().as_uri())
    assert [m.step for m in client.get_metric_history(run_id, "train/lr")] == [128, 256, 384]
    assert client.get_run(run_id).info.status == "FINISHED"
    assert len(client.search_runs([client.get_experiment_by_name("eomarl").experiment_id])) == 1


def test_missing_package_is_one_line_before_training(tmp_path, app, train_args, monkeypatch):
    monkeypatch.setitem(sys.modules, "mlflow", None)  # import mlflow now raises ImportError
    run = tmp_path / "run"
    res = CliRunner().invoke(app, train_args(run))
    assert res.exit_code == 2
    assert "--tracker mlflow needs the mlflow package" in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert not run.exists()


def test_unusable_store_is_one_line(tmp_path, app, train_args, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", (blocker / "store").as_uri())
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    res = CliRunner().invoke(app, train_args(tmp_path / "run"))
    assert res.exit_code == 2, res.output
    assert "mlflow tracking store" in res.output and "cannot be used" in res.output
    assert "Traceback" not in res.output
