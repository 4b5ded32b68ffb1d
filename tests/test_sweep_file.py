"""Sweep files: validation, grid and random expansion, readable trial directories (no Ray, no training)."""

from __future__ import annotations

import pytest

from ground.experiments.sweepfile import load_sweep
from sim.config import ConfigError

BASE = 'algo = ["ppo"]\nscenario = "single"\nseeds = [1, 2]\n'
TRAIN = "[train]\ntotal_env_steps = 128\nnum_envs = 2\n"


def _sweep(tmp_path, text: str, name: str = "s.toml"):
    """A sweep of ``text`` (top-level keys first, then tables) and a tiny [train] table."""
    path = tmp_path / name
    path.write_text(text + ("" if "[train]" in text else TRAIN))
    return load_sweep(path)


def test_grid_random_and_seed_axes(tmp_path):
    text = (
        BASE.replace("seeds = [1, 2]", "seeds = 3") + "num_samples = 2\nsample_seed = 7\n"
        '[grid]\n"train.hidden" = [[16], [32, 32]]\n'
        '[random]\n"train.ent_coef" = { loguniform = [1e-4, 1e-1] }\n'
        '"scenario.num_targets" = { randint = [50, 60] }\n'
    )
    sweep = _sweep(tmp_path, text)
    trials = sweep.trials(tmp_path / "out")
    assert len(trials) == 2 * 2 * 3  # grid x samples x seeds
    assert sorted({t.seed for t in trials}) == [1, 2, 3]
    assert len({t.condition.key for t in trials}) == 4 and len({t.name for t in trials}) == 12
    for t in trials:
        assert 1e-4 <= t.run_config["train"]["ent_coef"] <= 1e-1
        assert 50 <= t.run_config["scenario_config"]["num_targets"] <= 60
        assert list(t.run_config["train"]["hidden"]) == t.params["train.hidden"]
        assert t.run_dir == tmp_path / "out" / t.name and t.name.startswith("single/ppo-")
    # the seeds of one condition share its hyperparameters; the draws are reproducible
    again = _sweep(tmp_path, text, "t.toml").trials(tmp_path / "out")
    assert [t.name for t in again] == [t.name for t in trials]
    one = [t for t in trials if t.condition.key == trials[0].condition.key]
    assert len({t.run_config["train"]["ent_coef"] for t in one}) == 1 and len(one) == 3


def test_profiles_labels_and_readable_names(tmp_path):
    text = (
        'algo = ["ppo", "mappo"]\nseeds = [1]\n'
        'scenario = [{ key = "a", scenario = "single", label = "A" }, "cluster"]\n'
        '[grid]\n"train.actor_lr" = [1e-4]\n[train]\ntotal_env_steps = 100_000\n'
        "[profile.quick]\ntrain = { total_env_steps = 64, num_envs = 2 }\n"
    )
    (tmp_path / "s.toml").write_text(text)
    sweep = load_sweep(tmp_path / "s.toml", profile="quick")
    assert sweep.name == "s" and sweep.total_env_steps == 64 and sweep.train["num_envs"] == 2
    names = [t.name for t in sweep.trials(tmp_path)]
    assert names[0].startswith("single/ppo-actor_lr=0.0001-s1-") and names[-1].startswith("cluster/mappo-")
    assert sweep.trials(tmp_path)[0].condition.label == "A (actor_lr=0.0001)"
    with pytest.raises(ConfigError, match="no \\[profile.full\\]"):
        load_sweep(tmp_path / "s.toml", profile="full")


@pytest.mark.parametrize(
    "extra, match",
    [
        ("bogus = 1\n", "unknown keys \\['bogus'\\]"),
        ('[grid]\n"train.nope" = [1]\n', "train.nope"),
        ('[grid]\n"train.num_envs" = []\n', "non-empty list"),
        ('[random]\n"train.ent_coef" = { normal = [0, 1] }\n', "uniform \\| loguniform"),
        ('[random]\n"train.ent_coef" = { loguniform = [0, 1] }\n', "positive low bound"),
        ('[early_stop]\nscheduler = "hyperband"\n', "asha, median"),
        ("[resources]\nretries = -1\n", "resources.retries"),
        ("[resources]\ncpu = 1\n", "unknown keys \\['cpu'\\] in \\[resources\\]"),
        ('[grid]\n"train.num_envs" = [0]\n', "num_envs"),
        ("[resources]\ngpus_per_trial = 1\n", "train.device"),
    ],
)
def test_bad_sweep_files_name_the_problem(tmp_path, extra, match):
    with pytest.raises(ConfigError, match=match):
        _sweep(tmp_path, BASE + extra)


def test_bad_axes_and_missing_keys(tmp_path):
    with pytest.raises(ConfigError, match="missing \\['seeds'\\]"):
        _sweep(tmp_path, 'algo = "ppo"\nscenario = "single"\n')
    with pytest.raises(ConfigError, match="unknown algorithm"):
        _sweep(tmp_path, BASE.replace('["ppo"]', '["dqn"]'))
    with pytest.raises(ConfigError, match="seeds must be distinct"):
        _sweep(tmp_path, BASE.replace("[1, 2]", "[1, 1]"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        _sweep(tmp_path, "algo = [")
    with pytest.raises(ConfigError, match="no sweep file 'nope'"):
        load_sweep("nope")
    with pytest.raises(ConfigError, match="scenario"):
        _sweep(tmp_path, BASE.replace('"single"', '"no-such-scenario"'))


def test_builtin_sweeps_load():
    smoke = load_sweep("smoke")
    assert len(smoke.trials("/tmp/x")) == 4 and smoke.retries >= 1


@pytest.mark.slow
def test_early_stopping_schedulers_rank_by_env_steps(tmp_path):
    from ray.tune.schedulers import AsyncHyperBandScheduler, MedianStoppingRule

    from ground.experiments.runner import _scheduler

    asha = _sweep(tmp_path, BASE + '[early_stop]\nscheduler = "asha"\ngrace_env_steps = 32\nreduction_factor = 2\n')
    s = _scheduler(asha, asha.trials(tmp_path))
    assert isinstance(s, AsyncHyperBandScheduler) and s._time_attr == "env_steps"
    assert [m for m, _ in s._brackets[0]._rungs] == [128, 64, 32] and s._max_t == 128  # rungs at 32, 64, 128 env steps
    median = _sweep(tmp_path, BASE + '[early_stop]\nscheduler = "median"\n')
    assert isinstance(_scheduler(median, median.trials(tmp_path)), MedianStoppingRule)
    assert _scheduler(load_sweep("smoke"), load_sweep("smoke").trials(tmp_path)) is None


def test_plan_keeps_finished_and_early_stopped_trials(tmp_path):
    """What a rerun does with each trial: done and stopped are kept, the others (re)start."""
    import json

    from ground.experiments.runner import plan

    sweep = load_sweep("smoke")
    out = tmp_path / "sweep"
    trials, outcomes, ledger = plan(sweep, out)
    assert [o.before for o in outcomes] == ["new"] * 4
    (trials[0].run_dir).mkdir(parents=True)
    (trials[0].run_dir / "summary.json").write_text("{}")
    (trials[1].run_dir / "checkpoints").mkdir(parents=True)
    (trials[1].run_dir / "checkpoints" / "last.pt").write_bytes(b"")
    ledger.update(trials[2].name, state="stopped")
    ledger.update(trials[3].name, state="failed", attempts=3, error="RuntimeError: x")
    _, outcomes, _ = plan(sweep, out)
    assert [o.before for o in outcomes] == ["done", "partial", "stopped", "new"]
    assert outcomes[3].attempts == 3
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["states"][trials[0].name]["state"] == "done" and len(doc["trials"]) == 4


@pytest.mark.slow
def test_cli_errors_are_one_line(tmp_path):
    from typer.testing import CliRunner

    from ground.cli import app

    cases = [
        (["sweep", str(tmp_path / "missing.toml")], "sweep file not found"),
        (["sweep", "smoke", "--max-concurrent", "-1"], "--max-concurrent must be >= 0"),
        (["sweep", "smoke", "--address", "auto", "--num-cpus", "2"], "--num-cpus sizes a local Ray"),
        (["sweep", "smoke", "--out", str(tmp_path / "o"), "--address", "127.0.0.1:1"], "no Ray head answers"),
        (["sweep", "report", str(tmp_path)], "holds no sweep"),
        (["sweep", "report", str(tmp_path / "nope")], "no such directory"),
        (["eval", "--policy", "random", "--scenario", "single", "--address", "auto"], "--address needs --ray"),
    ]
    for args, message in cases:
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert message in res.output and "Traceback" not in res.output, (args, res.output)


def test_report_table_shows_every_rule_baseline(tmp_path):
    """`eomarl sweep report`: a column per rule (random, greedy, earliest, spread, resource-greedy) from summary.csv."""
    from types import SimpleNamespace

    from rich.console import Console

    from ground.cli.sweep import report_table
    from ground.experiments.aggregate import SUMMARY_HEADER

    values = {
        "condition": "single",
        "scenario": "single",
        "algo": "ppo",
        "n_seeds": "2",
        "final_return_mean": "5",
        "final_return_std": "1",
        "final_return_ci95": "2",
        "random_return": "1.25",
        "greedy_return": "2.5",
        "earliest_return": "3.0625",
        "spread_return": "3.75",
        "resource_greedy_return": "4.125",
        "train_failure_rate": "0",
        "wall_s_mean": "9",
    }
    summary = tmp_path / "summary.csv"
    summary.write_text(",".join(SUMMARY_HEADER) + "\n" + ",".join(values.get(k, "") for k in SUMMARY_HEADER) + "\n")
    console = Console(width=250, record=True)
    console.print(report_table(SimpleNamespace(name="s", files={"summary": summary})))
    text = console.export_text()
    header = next(line for line in text.splitlines() if "condition" in line)
    assert all(p in header for p in ("random", "greedy", "earliest", "spread", "resource-greedy"))
    assert all(v in text for v in ("1.25", "2.50", "3.06", "3.75", "4.12"))


def test_report_table_percent_of_bound_and_mismatches(tmp_path):
    """`eomarl sweep report --bound`: % of bound on the bound's scenario, "-" elsewhere, one-line errors."""
    import json
    from types import SimpleNamespace

    from rich.console import Console

    from ground.cli.sweep import report_table
    from ground.experiments.aggregate import SUMMARY_HEADER
    from ground.planning.errors import PlanningError

    rows = [
        {
            "condition": c,
            "scenario": c,
            "algo": "ppo",
            "n_seeds": "1",
            "final_return_mean": m,
            "final_return_std": "0",
            "final_return_ci95": "",
            "train_failure_rate": "0",
            "wall_s_mean": "1",
        }
        for c, m in (("single", "30"), ("cluster", "7"))
    ]
    summary = tmp_path / "summary.csv"
    summary.write_text(
        "\n".join([",".join(SUMMARY_HEADER), *(",".join(r.get(k, "") for k in SUMMARY_HEADER) for r in rows)]) + "\n"
    )
    report = SimpleNamespace(name="s", files={"summary": summary}, baseline_episodes=2)
    bound = tmp_path / "bound.json"
    bound.write_text(json.dumps({"scenario": "single", "seed": 0, "episodes": 3, "bound": [40.0, 20.0, 99.0]}))
    console = Console(width=250, record=True)
    console.print(report_table(report, bound))
    lines = console.export_text().splitlines()
    assert "% of bound" in next(line for line in lines if "condition" in line)
    assert "100.0" in next(line for line in lines if "single" in line)  # 30 / mean(40, 20): the first 2 episodes
    assert "100.0" not in next(line for line in lines if "cluster" in line)
    rows[0]["greedy_return"] = "15"  # a baseline beside: its own % of the bound (15 / 30)
    summary.write_text(
        "\n".join([",".join(SUMMARY_HEADER), *(",".join(r.get(k, "") for k in SUMMARY_HEADER) for r in rows)]) + "\n"
    )
    console = Console(width=250, record=True)
    console.print(report_table(report, bound))
    assert "15.00 (50 %)" in next(line for line in console.export_text().splitlines() if "single" in line)
    for data, message in (
        ({"scenario": "walker", "seed": 0, "bound": [1.0, 1.0]}, "for scenario 'walker'"),
        ({"scenario": "single", "seed": 0, "bound": [1.0]}, "covers 1 episodes, need 2"),
        ({"scenario": "single", "seed": 4, "bound": [1.0, 1.0]}, "for seed 4"),
    ):
        bound.write_text(json.dumps(data))
        with pytest.raises(PlanningError, match=message):
            report_table(report, bound)
    bound.write_text("not json")
    with pytest.raises(PlanningError, match="not JSON"):
        report_table(report, bound)
    # one file per scenario: both rows get their own % of bound; two files for one scenario are refused
    other = tmp_path / "bound_cluster.json"
    other.write_text(json.dumps({"scenario": "cluster", "seed": 0, "bound": [14.0, 14.0]}))
    bound.write_text(json.dumps({"scenario": "single", "seed": 0, "bound": [40.0, 20.0]}))
    console = Console(width=250, record=True)
    console.print(report_table(report, [bound, other]))
    lines = console.export_text().splitlines()
    assert "100.0" in next(line for line in lines if "single" in line)
    assert "50.0" in next(line for line in lines if "cluster" in line)  # 7 / 14
    with pytest.raises(PlanningError, match="second bound file for scenario 'single'"):
        report_table(report, [bound, bound])


def test_experiment_bound_file_is_checked_before_anything_trains(tmp_path):
    """`eomarl experiment STUDY --bound F`: a bound file of another scenario is a one-line error, exit 2."""
    import json

    from typer.testing import CliRunner

    from ground.cli.app import app

    bound = tmp_path / "bound.json"
    bound.write_text(json.dumps({"scenario": "walker", "seed": 0, "bound": [1.0] * 64}))
    out = CliRunner().invoke(
        app,
        [
            "experiment",
            "single-resources",
            "--out",
            str(tmp_path / "out"),
            "--runs",
            str(tmp_path / "runs"),
            "--bound",
            str(bound),
        ],
    )
    assert out.exit_code == 2, out.output
    assert "for scenario 'walker'" in out.output and "Traceback" not in out.output
    assert not (tmp_path / "runs").exists()
