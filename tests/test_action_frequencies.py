"""The coordination study's action counts: played by the one episode runner, consistent with its episodes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ground.experiments.worker import action_frequencies
from ground.rl.config import parse_override
from ground.rl.train import train

pytestmark = pytest.mark.slow  # trains a small run first

torch.set_num_threads(1)
SETS = ["num_envs=4", "rollout_steps=8", "hidden=[8,8]", "ppo_epochs=1", "num_minibatches=1"]


@pytest.fixture(scope="module")
def run(tmp_path_factory, tiny_scenario):
    d = tmp_path_factory.mktemp("freq")
    overrides = dict(parse_override(s) for s in SETS)
    train("mappo", tiny_scenario, steps=64, seed=3, overrides=overrides, out=d / "run", tensorboard=False)
    return d / "run"


def test_counts_cover_every_alive_decision_of_the_played_episodes(run):
    r = action_frequencies(run, episodes=5, seed=7, num_envs=2)
    counts = np.asarray(r["action_counts"])
    eps = r["per_episode"]
    assert counts.shape == (2, 7) and len(eps) == 5 and r["algo"] == "mappo"
    steps = sum(e["steps"] for e in eps)
    # a satellite decides every step it is alive: all steps when no satellite failed
    assert (counts.sum(1) <= steps).all()
    if all(e["failures"] == 0 for e in eps):
        assert (counts.sum(1) == steps).all()
    assert sum(r["images_per_satellite"]) == sum(e["captures"] for e in eps)
    np.testing.assert_allclose(np.asarray(r["action_freq"]).sum(1), 1.0)


def test_same_seed_same_counts_other_seed_other_counts(run):
    a = action_frequencies(run, episodes=3, seed=1, num_envs=2)
    assert action_frequencies(run, episodes=3, seed=1, num_envs=2) == a
    assert action_frequencies(run, episodes=3, seed=2, num_envs=2)["action_counts"] != a["action_counts"]
