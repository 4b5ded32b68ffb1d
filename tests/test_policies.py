"""The one episode runner (sim.rollout) and the one policy factory (ground.policies)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

import sim
from flight.config import SupervisorConfig
from ground.cli.train import register
from ground.evaluate import evaluate
from ground.experiments.baselines import play
from ground.policies import parse_policy, policy_factory
from interfaces.actions import Action
from sim.config import ConfigError
from sim.rollout import duplicate_share, episode_quota, failure_share, run_episodes


def _mini(**update) -> sim.ScenarioConfig:
    return sim.get_scenario("cluster").model_copy(
        update={"name": "cluster-mini", "num_targets": 200, "episode_duration_s": 600.0, **update}
    )


@pytest.mark.slow
def test_runner_is_seeded_and_splits_episodes_over_envs():
    assert episode_quota(5, 3).tolist() == [2, 2, 1]
    a = run_episodes(_mini(), "random", 5, seed=2, num_envs=3)
    assert a["return"].shape == (5,) and not a["cut_short"].any()
    b = run_episodes(_mini(), "random", 5, seed=2, num_envs=3)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    c = run_episodes(_mini(), "random", 5, seed=3, num_envs=3)
    assert not np.array_equal(a["return"], c["return"])
    # env i's first episode is the same whether it plays one or two
    one = run_episodes(_mini(), "random", 3, seed=2, num_envs=3)
    assert one["return"][0] == a["return"][0] and one["return"][2] == a["return"][4]
    with pytest.raises(ConfigError, match="episodes must be >= 1"):
        run_episodes(_mini(), "random", 0)
    with pytest.raises(ConfigError, match="unknown baseline policy 'smart'"):
        run_episodes(_mini(), "smart", 1)


def test_runner_stops_runaway_episodes():
    r = run_episodes(_mini(), "random", 3, seed=0, num_envs=2, max_steps=5)
    assert r["cut_short"].all() and (r["steps"] == 5).all()


def test_shares():
    r = {"captures": np.array([4.0, 6.0]), "unique_captures": np.array([2.0, 3.0]), "failures": np.array([0, 2])}
    assert duplicate_share(r) == pytest.approx(0.5) and failure_share(r) == 0.5
    assert duplicate_share({"captures": np.zeros(2), "unique_captures": np.zeros(2)}) == 0.0


@pytest.mark.slow
def test_one_greedy_everywhere():
    """eval, the experiments' baselines and the runner play the very same greedy policy."""
    cfg = _mini()
    ev = evaluate("greedy", cfg, episodes=4, seed=5, num_envs=2)
    pl = play(cfg, "greedy", 4, seed=5, num_envs=2)
    ro = run_episodes(cfg, "greedy", 4, seed=5, num_envs=2)
    assert ev["per_episode"]["return"] == [r["return"] for r in pl["per_episode"]] == ro["return"].tolist()


def test_factory_names_and_errors():
    assert parse_policy("spread") == ("rule", "spread")
    assert parse_policy("bundle:bundles/x") == ("bundle", "bundles/x")
    assert parse_policy("checkpoint:runs/a") == ("checkpoint", "runs/a")
    for bad in ("smart", "bundle:", "onnx:x"):
        with pytest.raises(ConfigError, match="unknown policy"):
            parse_policy(bad)
    label, factory = policy_factory("resource-greedy", seed=1)
    env = sim.VectorConstellation(_mini(), num_envs=2, seed=0)
    obs, info = env.reset(seed=0)
    assert label == "resource-greedy" and factory(env)(obs, info["action_mask"]).shape == (2, 4)


@pytest.mark.slow
def test_supervisor_applied_in_process_changes_what_is_commanded():
    charge = Action.CHARGE.index(4)
    always_charge = SupervisorConfig(load_power_w=1e6)  # no battery lasts to the eclipse end
    label, factory = policy_factory("greedy", supervisor=always_charge)
    assert label == "greedy+supervisor"
    env = sim.VectorConstellation(_mini(), num_envs=2, seed=0)
    obs, info = env.reset(seed=0)
    assert (factory(env)(obs, info["action_mask"]) == charge).all()
    r = evaluate("greedy", _mini(), episodes=2, seed=0, num_envs=2, supervisor=always_charge)
    assert r["supervisor"] and r["mean"]["unique_captures"] == 0.0
    nominal = evaluate("greedy", _mini(), episodes=2, seed=0, num_envs=2, supervisor=SupervisorConfig())
    assert nominal["mean"]["return"] == evaluate("greedy", _mini(), episodes=2, seed=0, num_envs=2)["mean"]["return"]


@pytest.mark.slow
def test_eval_cli_prints_baselines_beside_the_policy(tmp_path):
    app = typer.Typer()
    register(app)
    out = tmp_path / "spread.json"
    res = CliRunner().invoke(
        app,
        [
            "eval",
            "--baseline",
            "spread",
            "--scenario",
            "single",
            "--episodes",
            "1",
            "--num-envs",
            "1",
            "--baselines",
            "--supervisor",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "duplicate" in res.output and "failed %" in res.output
    data = json.loads(out.read_text())
    assert data["policy"] == "spread+supervisor" and data["supervisor"]
    assert [b["policy"] for b in data["baselines"]] == [
        "random+supervisor",
        "greedy+supervisor",
        "earliest+supervisor",
        "resource-greedy+supervisor",
    ]
    assert all(b["per_episode"]["return"] for b in data["baselines"])
    res = CliRunner().invoke(app, ["eval", "--baseline", "smart", "--scenario", "single"])
    assert res.exit_code == 2 and "unknown policy 'smart'" in res.output


@pytest.mark.slow
def test_baselines_command_writes_the_table(tmp_path):
    app = typer.Typer()
    register(app)
    res = CliRunner().invoke(
        app, ["baselines", "--scenario", "single", "--episodes", "1", "--num-envs", "1", "--out", str(tmp_path)]
    )
    assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "baselines.json").read_text())
    assert [(r["policy"], r["supervisor"]) for r in data["rows"]][:2] == [("random", False), ("random", True)]
    assert len(data["rows"]) == 10 and "| single | earliest | yes |" in (tmp_path / "baselines.md").read_text()


@pytest.mark.slow
def test_supervised_envs_do_not_share_supervisor_state():
    """A supervisor remembers the last snapshot (measured load): each env needs its own, so env 0 of
    a batch of two plays exactly as env 0 alone (child 0 of the same seed sequence)."""
    from pathlib import Path

    configs = Path(__file__).resolve().parents[1] / "ground" / "configs"
    stress = configs / "scenarios" / "cluster-random-limited-battery.toml"
    scenario = str(stress)
    _, factory = policy_factory("greedy", supervisor=SupervisorConfig())
    pair = run_episodes(scenario, factory, 2, seed=5, num_envs=2)
    alone = run_episodes(scenario, factory, 1, seed=5, num_envs=1)
    for key in ("return", "unique_captures", "failures", "steps", "sim_time_s"):
        assert pair[key][0] == alone[key][0], key


def test_supervised_commands_what_the_flight_decision_function_decides():
    """The in-process supervisor is the flight decision function: each satellite's command equals
    flight.decision.decide on its raw telemetry (which encodes it again: the env's observation is
    that encoding), with a supervisor of its own."""
    from flight.decision import decide
    from flight.supervisor import Supervisor
    from ground.supervised import Proposal, satellite_telemetry, supervised
    from interfaces.baselines import random_actions

    config = SupervisorConfig(battery_min_fraction=0.9, wheel_max_fraction=0.05)  # rules that fire
    rng = np.random.default_rng(3)
    proposed: list[np.ndarray] = []

    def inner(obs, mask):
        proposed.append(random_actions(mask, rng))
        return proposed[-1]

    env = sim.VectorConstellation(_mini(), num_envs=2, seed=1)
    act = supervised(lambda e: inner, config)(env)
    reference = [[Supervisor(env.spec, config) for _ in range(env.n)] for _ in range(env.num_envs)]
    proposal = Proposal(env.spec)
    obs, info = env.reset(seed=1)
    overridden = 0
    for _ in range(20):
        tel = env.telemetry()
        out = act(obs, info["action_mask"])
        for b in range(env.num_envs):
            for n in range(env.n):
                proposal.action = int(proposed[-1][b, n])
                decision = decide(satellite_telemetry(tel, b, n), proposal, reference[b][n])
                assert out[b, n] == decision.verdict.action
                overridden += decision.verdict.overridden
        obs, _, _, _, info = env.step(out)
    assert overridden > 0
