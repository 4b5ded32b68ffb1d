"""Loading a checkpoint never executes code from it: planted pickle payloads do not run, typed errors come back."""

from __future__ import annotations

import io
import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from ground.rl import checkpoint as ckpt
from ground.rl import state_tree
from ground.rl.config import parse_override
from ground.rl.train import resume, train
from sim.core import VectorConstellation

torch.set_num_threads(1)
SETS = ["num_envs=4", "rollout_steps=8", "hidden=[8,8]", "ppo_epochs=1", "num_minibatches=1", "checkpoint_every=1"]
OVERRIDES = dict(parse_override(s) for s in SETS)


class _Payload:
    """Unpickling this creates ``marker`` (what an attacker's os.system payload would do)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _payload_bytes(marker: Path) -> bytes:
    return pickle.dumps(_Payload(marker), protocol=pickle.HIGHEST_PROTOCOL)


@pytest.fixture
def run(tmp_path, tiny_scenario) -> Path:
    out = tmp_path / "run"
    train("mappo", tiny_scenario, steps=2 * 4 * 8, seed=3, overrides=OVERRIDES, out=out, tensorboard=False)
    return out


def test_payload_is_live(tmp_path):
    """The planted bytes really do run code when unpickled (so the tests below can fail)."""
    marker = tmp_path / "pwned"
    pickle.loads(_payload_bytes(marker))
    assert marker.exists()


@pytest.mark.slow
def test_checkpoint_is_plain_data(run):
    """The whole file loads with weights_only=True and the simulator state is JSON + uint8 arrays."""
    last = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert last["version"] == ckpt.VERSION == 2
    env = last["train"]["env"]
    tree = json.loads(env["tree"])
    assert tree["format"] == state_tree.FORMAT and tree["class"] == "sim.core.VectorConstellation"
    assert all(a.dtype == torch.uint8 for a in env["arrays"])
    assert '"t":"rng"' in env["tree"]  # the numpy generators, as their bit-generator state


@pytest.mark.slow
def test_old_pickled_checkpoint_is_refused_without_running_it(run, tmp_path):
    marker = tmp_path / "pwned"
    path = run / "checkpoints" / "last.pt"
    state = torch.load(path, weights_only=True)
    state["version"] = 1
    state["train"]["env"] = torch.frombuffer(bytearray(_payload_bytes(marker)), dtype=torch.uint8)
    torch.save(state, path)
    with pytest.raises(ckpt.CheckpointVersionError, match="format version 1, which is unsupported"):
        resume(run, tensorboard=False)
    with pytest.raises(ckpt.CheckpointVersionError, match="pickle"):
        ckpt.load_policy(run)
    assert not marker.exists()


@pytest.mark.slow
@pytest.mark.parametrize("where", ["env", "array", "tree"])
def test_payload_in_a_current_checkpoint_does_not_run(run, tmp_path, where):
    marker = tmp_path / "pwned"
    path = run / "checkpoints" / "last.pt"
    state = torch.load(path, weights_only=True)
    blob = torch.frombuffer(bytearray(_payload_bytes(marker)), dtype=torch.uint8)
    if where == "env":  # the simulator state replaced by a pickle, as version 1 stored it
        state["train"]["env"] = blob
    elif where == "array":  # the pickle as one of the state's arrays
        state["train"]["env"]["arrays"][0] = blob
    else:  # a JSON node naming os.system as a class
        tree = json.loads(state["train"]["env"]["tree"])
        tree["attrs"]["sat"]["class"] = "posix.system"
        state["train"]["env"]["tree"] = json.dumps(tree)
    torch.save(state, path)
    with pytest.raises(ckpt.CheckpointError, match="simulator state"):
        resume(run, tensorboard=False)
    assert not marker.exists()


@pytest.mark.slow
def test_a_pickled_object_as_the_whole_file_is_refused(run, tmp_path):
    marker = tmp_path / "pwned"
    path = run / "checkpoints" / "last.pt"
    buf = io.BytesIO()
    torch.save({"format": ckpt.FORMAT, "version": ckpt.VERSION, "meta": _Payload(marker)}, buf)
    path.write_bytes(buf.getvalue())
    for load in (lambda: resume(run, tensorboard=False), lambda: ckpt.load_policy(run)):
        with pytest.raises(ckpt.CheckpointError, match="unreadable"):
            load()
    assert not marker.exists()


@pytest.mark.slow
def test_state_tree_round_trip_and_refusals():
    rng = np.random.default_rng(0)
    a = VectorConstellation("cluster-random-wheels", num_envs=2, seed=5)
    for _ in range(30):
        a.step(rng.integers(0, a.n_actions, (2, a.n)))
    saved = state_tree.capture(a, skip=("config", "spec"))
    b = VectorConstellation("cluster-random-wheels", num_envs=2, seed=5)
    state_tree.restore(b, saved)
    for _ in range(50):
        act = rng.integers(0, a.n_actions, (2, a.n))
        assert np.array_equal(a.step(act)[0], b.step(act)[0])
    other = VectorConstellation("cluster-random-wheels", num_envs=3, seed=5)
    with pytest.raises(state_tree.StateTreeError, match="shape|items"):
        state_tree.restore(other, saved)
    tree = json.loads(saved["tree"])
    tree["attrs"]["_rngs"]["items"][0]["state"]["items"]["bit_generator"]["v"] = "os.system"
    with pytest.raises(state_tree.StateTreeError, match="bit generator"):
        state_tree.restore(
            VectorConstellation("cluster-random-wheels", num_envs=2, seed=5),
            {"tree": json.dumps(tree), "arrays": saved["arrays"]},
        )
    del tree["attrs"]["battery_j"]
    with pytest.raises(state_tree.StateTreeError, match="lacks"):
        state_tree.restore(
            VectorConstellation("cluster-random-wheels", num_envs=2, seed=5),
            {"tree": json.dumps(tree), "arrays": saved["arrays"]},
        )
    with pytest.raises(state_tree.StateTreeError, match="cannot be stored"):
        state_tree.capture(_holder(np.array([None, 1], dtype=object)))


def _holder(value):
    class Holder:
        pass

    h = Holder()
    h.value = value
    return h
