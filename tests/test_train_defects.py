"""Regression tests for the defects of the paper's training code (described in docs/paper.md).

1. actions after the first episode were computed from stale buffer observations;
2. HAPPO's value normaliser was never updated, and advantages mixed scales;
3. centralised PPO's heads were never trained, and its joint log-probability was wrong;
4. the entropy bonus was not the policy entropy;
5. IPPO silently used a GRU while MAPPO/HAPPO used MLPs;
6. every other episode's data was discarded.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import sim
from ground.rl import ppo_core as core
from ground.rl.nets import MLP, JointActor
from ground.rl.train import Trainer, make_run_config

torch.set_num_threads(1)
SMALL = {"num_envs": 3, "rollout_steps": 40, "ppo_epochs": 2, "num_minibatches": 4, "hidden": [16, 16]}


def _short():
    """Episodes of ~15 decisions, so one rollout spans several episodes per env."""
    return sim.get_scenario("cluster").model_copy(update={"num_targets": 200, "episode_duration_s": 300.0})


class Recorder:
    """Transparent proxy of a VectorConstellation that remembers what step() returned."""

    def __init__(self, env):
        self._env = env
        self.returned_obs: list[np.ndarray] = []
        self.returned_mask: list[np.ndarray] = []
        self.rewards: list[np.ndarray] = []
        self.episode_returns: list[tuple[int, float]] = []

    def __getattr__(self, name):
        return getattr(self._env, name)

    def step(self, actions):
        obs, reward, term, trunc, info = self._env.step(actions)
        self.returned_obs.append(obs.copy())
        self.returned_mask.append(info["action_mask"].copy())
        self.rewards.append(reward.copy())
        for e in np.nonzero(info["episode_done"])[0]:
            self.episode_returns.append((int(e), float(info["episode"]["return"][e])))
        return obs, reward, term, trunc, info


def _trainer(algo="mappo", **over):
    trainer = Trainer(make_run_config(algo, _short(), seed=0, overrides={**SMALL, **over}))
    trainer.env = Recorder(trainer.env)
    return trainer


# ------------------------------------------------------------------ defect 1
@pytest.mark.slow
def test_1_policy_acts_on_the_current_observation_across_episode_resets():
    trainer = _trainer()
    seen: list[torch.Tensor] = []
    act = trainer.algo.act

    def spy(obs, state, mask, generator, deterministic=False):
        seen.append(obs.clone())
        return act(obs, state, mask, generator, deterministic)

    trainer.algo.act = spy
    rec = trainer.env
    expected = [trainer.obs.copy()]
    for _ in range(2):  # two rollouts: the second must start from the first one's last observation
        buf, finished = trainer.collect()
        assert finished, "the rollout should span episode ends"
        start = len(expected) - 1
        expected += rec.returned_obs[start:]
        for t in range(buf.steps):
            assert np.array_equal(buf.obs[t].numpy(), expected[start + t])
            assert np.array_equal(seen[start + t].numpy(), expected[start + t])
    # after every episode end the next decision is made on the fresh episode's first observation
    tf = trainer.env.spec.index("time_fraction")
    done = (buf.terminated | buf.truncated)[:-1]
    t_idx, b_idx = torch.nonzero(done, as_tuple=True)
    assert len(t_idx) > 0
    assert torch.all(buf.obs[t_idx + 1, b_idx, :, tf] == 0.0)


def test_1_masks_are_the_current_masks():
    trainer = _trainer()
    mask0 = trainer.mask.copy()
    buf, _ = trainer.collect()
    masks = [mask0] + trainer.env.returned_mask[:-1]
    for t in range(buf.steps):
        assert np.array_equal(buf.mask[t].numpy(), masks[t])


# ------------------------------------------------------------------ defect 6
@pytest.mark.slow
def test_6_every_episode_and_every_step_is_kept():
    trainer = _trainer()
    rec = trainer.env
    all_rewards, all_done, finished = [], [], []
    for _ in range(3):  # collect() reuses its buffer: keep copies
        buf, fin = trainer.collect()
        all_rewards.append(buf.rewards.clone())
        all_done.append((buf.terminated | buf.truncated).clone())
        finished += fin
    rewards, done = torch.cat(all_rewards), torch.cat(all_done)
    assert rewards.shape[0] == 3 * SMALL["rollout_steps"] == len(rec.rewards)  # every env step recorded
    assert len(finished) == int(done.sum()) == len(rec.episode_returns)  # every episode, none skipped
    # each episode's return is exactly the sum of its buffered rewards
    from_buffer = []
    for b in range(SMALL["num_envs"]):
        acc = 0.0
        for t in range(rewards.shape[0]):
            acc += float(rewards[t, b])
            if done[t, b]:
                from_buffer.append((b, acc))
                acc = 0.0
    by_env = sorted(rec.episode_returns)
    assert [e for e, _ in sorted(from_buffer)] == [e for e, _ in by_env]
    for (_, got), (_, want) in zip(sorted(from_buffer), by_env, strict=True):
        assert got == pytest.approx(want, abs=1e-4)
    assert sorted(e.ret for e in finished) == pytest.approx(sorted(r for _, r in rec.episode_returns), abs=1e-9)


@pytest.mark.slow
def test_6_update_trains_on_every_sample():
    trainer = _trainer()
    sizes: list[int] = []
    loss = trainer.algo.actor_loss

    def spy(mb, weight=None):
        sizes.append(mb["obs"].shape[0])
        return loss(mb, weight)

    trainer.algo.actor_loss = spy
    buf, _ = trainer.collect()
    trainer.algo.update(buf, trainer.generator)
    per_update = SMALL["rollout_steps"] * SMALL["num_envs"]
    assert sum(sizes) == SMALL["ppo_epochs"] * per_update


# ------------------------------------------------------------------ defect 2
@pytest.mark.slow
@pytest.mark.parametrize("algo", ["happo", "mappo", "ippo", "cppo"])
def test_2_value_normaliser_is_updated(algo):
    trainer = _trainer(algo)
    vn = trainer.algo.value_norm
    assert float(vn.debiasing_term) == 0.0
    buf, _ = trainer.collect()
    trainer.algo.update(buf, trainer.generator)
    assert float(vn.debiasing_term) > 0.0
    mean, _ = vn.mean_var()  # after one debiased update: exactly the batch mean of the returns
    assert mean.mean().item() == pytest.approx(buf.returns.mean().item(), rel=1e-4, abs=1e-6)
    buf, _ = trainer.collect()
    before = vn.running_mean.clone()
    trainer.algo.update(buf, trainer.generator)
    assert not torch.equal(before, vn.running_mean)


@pytest.mark.parametrize("algo", ["happo", "mappo"])
def test_2_advantages_use_denormalised_values(algo):
    trainer = _trainer(algo)
    vn = trainer.algo.value_norm
    vn.update(torch.randn(1000, 1) * 10.0 + 50.0)  # a normaliser far from identity
    buf, _ = trainer.collect()
    c = trainer.cfg
    exp_adv, exp_ret = core.compute_gae(
        buf.rewards,
        vn.denormalize(buf.values),
        vn.denormalize(buf.next_values),
        buf.terminated,
        buf.truncated,
        c.gamma,
        c.gae_lambda,
    )
    batch = trainer.algo.prepare(buf)
    assert torch.allclose(buf.advantages, exp_adv, atol=1e-4)
    assert torch.allclose(batch["returns"], exp_ret.reshape(-1, 1), atol=1e-4)
    # the critic regresses normalised targets of those (denormalised-scale) returns
    assert torch.allclose(batch["target"], vn.normalize(batch["returns"]), atol=1e-5)


# ------------------------------------------------------------------ defect 3
@pytest.mark.slow
def test_3_centralised_ppo_trains_every_head():
    trainer = _trainer("cppo")
    actor = trainer.algo.actor
    assert isinstance(actor, JointActor) and len(actor.heads) == 4
    optimised = {id(p) for group in trainer.algo.actor_learners()[0].optimizer.param_groups for p in group["params"]}
    assert {id(p) for p in actor.parameters()} <= optimised
    before = [h.weight.detach().clone() for h in actor.heads]
    buf, _ = trainer.collect()
    trainer.algo.update(buf, trainer.generator)
    for b, h in zip(before, actor.heads, strict=True):
        assert not torch.equal(b, h.weight), "a head was not trained"


@pytest.mark.slow
def test_3_centralised_ppo_ratio_is_of_the_joint_action():
    trainer = _trainer("cppo")
    buf, _ = trainer.collect()
    batch = trainer.algo.prepare(buf)
    mb = {k: v[:50] for k, v in batch.items()}
    with torch.no_grad():  # move the policy so the ratios are not all 1
        for p in trainer.algo.actor.parameters():
            p.add_(0.05 * torch.randn_like(p))
    loss, ent, _ = trainer.algo.actor_loss(mb)
    logits = trainer.algo.actor(mb["state"], mb["mask"])
    joint_new = core.action_log_prob(logits, mb["actions"]).sum(-1, keepdim=True)
    joint_old = mb["log_probs"].sum(-1, keepdim=True)
    expected, _ = core.clipped_surrogate(joint_new, joint_old, mb["adv"], trainer.cfg.clip_coef)
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)
    # entropy of the factorised joint policy = sum of the heads' entropies
    assert ent.item() == pytest.approx(core.entropy(logits).sum(-1).mean().item(), rel=1e-5)


# ------------------------------------------------------------------ defect 4
@pytest.mark.slow
def test_4_entropy_bonus_is_the_policy_entropy():
    trainer = _trainer("mappo", ppo_epochs=1, num_minibatches=1)
    buf, _ = trainer.collect()
    with torch.no_grad():
        flat = buf.flat()
        logits = trainer.algo.logits(flat["obs"], flat["state"], flat["mask"])
        expected = core.entropy(logits).mean().item()
    stats = trainer.algo.update(buf, trainer.generator)
    assert stats["entropy"] == pytest.approx(expected, rel=1e-5)


def test_4_maximising_the_entropy_bonus_gives_uniform_over_valid_actions():
    raw = torch.randn(2, 7, requires_grad=True)
    mask = torch.tensor([[True, True, False, False, True, True, True], [False] * 6 + [True]])
    opt = torch.optim.SGD([raw], lr=1.0)
    for _ in range(300):
        opt.zero_grad()
        (-core.entropy(core.apply_mask(raw, mask)).sum()).backward()
        opt.step()
    h = core.entropy(core.apply_mask(raw, mask))
    assert h[0].item() == pytest.approx(math.log(5), abs=1e-3) and h[1].item() == pytest.approx(0.0, abs=1e-6)


# ------------------------------------------------------------------ defect 5
def test_5_every_algorithm_uses_the_same_feed_forward_networks():
    archs = {}
    for algo in ("cppo", "ippo", "mappo", "happo"):
        trainer = Trainer(make_run_config(algo, _short(), seed=0, overrides=SMALL))
        modules = list(trainer.algo.modules())
        assert not any(isinstance(m, (torch.nn.RNNBase, torch.nn.RNNCellBase)) for m in modules), algo
        widths = {
            tuple(layer.out_features for layer in m.net if isinstance(layer, torch.nn.Linear))
            for m in modules
            if isinstance(m, MLP)
        }
        archs[algo] = widths
    assert all(w == {(16, 16)} for w in archs.values()), archs
