"""The simulator's inter-satellite intent link: broadcasts, range, line of sight, latency, loss, seeding."""

from __future__ import annotations

import numpy as np
import pytest

from interfaces.actions import Action
from interfaces.baselines import rule_policy
from sim import VectorConstellation
from sim.config import ConfigError, IslConfig, validate_config
from sim.constants import R_EARTH_M
from sim.isl import link_visible, splitmix64, uniform_from_hash
from sim.scenarios import get_scenario


def _cluster(**isl) -> object:
    return get_scenario("cluster").model_copy(update={"observation": "eomarl-v2", "isl": IslConfig(**isl)})


def _claimed(env, obs):
    return obs[..., [env.spec.index(f"target_{i}_claimed") for i in range(env.k)]]


def _leader_captures(env):
    """Satellite 0 captures its first listed target, the others charge; one step."""
    act = np.full((env.num_envs, env.n), Action.CHARGE.index(env.k))
    act[:, 0] = 0
    return env.step(act)


def test_neighbours_see_the_leaders_claim():
    env = VectorConstellation(_cluster(), num_envs=1, seed=3)  # its first capture is feasible
    tgt = env.telemetry().target_id[:, 0, 0].copy()
    obs, *_, info = _leader_captures(env)
    assert (env.isl.stats["sent"] == 1).all() and (env.isl.stats["delivered"] == 3).all()
    claims = env.isl.claims(env)
    assert (claims.target_id[:, 1:, 0] == tgt[:, None]).all()  # receivers 1..3 hold sender 0's claim
    assert (claims.target_id[:, 0, :] == -1).all()  # nobody else announced
    listed = env.telemetry().target_id
    flags = _claimed(env, obs)
    assert ((flags == 1.0) == (listed == tgt[:, None, None]) & (np.arange(4) > 0)[None, :, None]).all()


@pytest.mark.slow
def test_v2_with_a_perfect_link_runs_the_v1_episodes():
    """Greedy ignores claims: with sharing on (no yield events), the same seeded episodes and rewards as eomarl-v1."""
    v1 = VectorConstellation("cluster", num_envs=3, seed=5)
    v2 = VectorConstellation(_cluster(loss_probability=0.3, yield_on_conflict=False), num_envs=3, seed=5)
    p1, p2 = rule_policy("greedy", v1.spec), rule_policy("greedy", v2.spec)
    o1, i1 = v1.reset(seed=5)
    o2, i2 = v2.reset(seed=5)
    idx = [v2.spec.index(f) for f in v1.spec.fields]
    for _ in range(60):
        np.testing.assert_array_equal(o2[..., idx], o1)
        o1, r1, *_, i1 = v1.step(p1(o1, i1["action_mask"]))
        o2, r2, *_, i2 = v2.step(p2(o2, i2["action_mask"]))
        np.testing.assert_array_equal(r1, r2)
    assert v2.isl.stats["sent"].sum() > 0


def test_total_loss_and_no_range_deliver_nothing():
    for isl, counter in (({"loss_probability": 1.0}, "lost"), ({"range_m": 1.0}, "out_of_range")):
        env = VectorConstellation(_cluster(**isl), num_envs=2, seed=1)
        obs, info = env.reset(seed=1)
        pol = rule_policy("greedy", env.spec)
        for _ in range(30):
            obs, *_, info = env.step(pol(obs, info["action_mask"]))
            assert (_claimed(env, obs) == 0).all()
        assert env.isl.stats["delivered"].sum() == 0 and env.isl.stats[counter].sum() > 0


def test_latency_delays_delivery():
    env = VectorConstellation(_cluster(latency_s=20.0), num_envs=1, seed=3)
    obs, *_ = _leader_captures(env)  # the step ends at the leader's capture (8 s), before the message lands
    assert env.t[0] < 20.0 and (_claimed(env, obs) == 0).all()
    while env.t[0] < 20.0:  # every charge runs 20 s from its selection: the next step ends at 28 s
        obs, *_ = env.step(np.full((1, 4), Action.CHARGE.index(4)))
    assert env.t[0] < 40.0 and _claimed(env, obs)[0, 1:].max() == 1.0


@pytest.mark.slow
def test_loss_draws_are_seeded_and_independent_of_the_batch():
    def claims(b):
        env = VectorConstellation(_cluster(loss_probability=0.5), num_envs=b, seed=11)
        obs, info = env.reset(seed=11)
        pol = rule_policy("spread", env.spec)
        out = []
        for _ in range(40):
            obs, *_, info = env.step(pol(obs, info["action_mask"]))
            out.append(obs[0].copy())
        return np.stack(out), env.isl.stats["lost"][0], env.isl.stats["delivered"][0]

    one, lost, delivered = claims(1)
    three, lost3, delivered3 = claims(3)
    np.testing.assert_array_equal(one, three)
    assert lost == lost3 and delivered == delivered3 and lost > 0 and delivered > 0


def test_link_geometry_limb_and_range():
    r = R_EARTH_M + 500e3
    pos = np.array([[r, -r, 0.0, r], [0.0, 0.0, r, 1000e3], [0.0, 0.0, 0.0, 0.0]])[:, None, :]  # (3, 1, 4)
    vis = link_visible(pos, range_m=5000e3, min_radius_m=R_EARTH_M + 100e3)[0]
    assert not vis[0, 1]  # opposite sides: through the Earth
    assert not vis[0, 2]  # 90 deg apart at 500 km: the path dips below 100 km altitude
    assert vis[0, 3] and vis[3, 0]  # 1000 km apart along the orbit
    assert not vis.diagonal().any()
    assert not link_visible(pos, range_m=500e3, min_radius_m=R_EARTH_M)[0, 0, 3]


def test_hash_uniforms_are_uniform():
    u = uniform_from_hash(splitmix64(np.arange(200000, dtype=np.uint64)))
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.005 and abs((u < 0.3).mean() - 0.3) < 0.005


def test_v1_scenarios_carry_no_link_state():
    env = VectorConstellation("cluster", num_envs=2, seed=0)
    assert not env.isl.enabled and env.isl.claims(env) is None


@pytest.mark.parametrize(
    ("field", "value"), [("loss_probability", 1.5), ("range_m", 0.0), ("latency_s", -1.0), ("claim_grace_s", -2.0)]
)
def test_bad_isl_fields_name_the_field(field, value):
    with pytest.raises(ConfigError, match=f"isl.{field}"):
        validate_config({"observation": "eomarl-v2", "isl": {field: value}})


def test_two_satellites_on_one_target_only_the_loser_yields():
    """Satellites 0 and 1 pick the same target at the same decision: 1 sees 0's claim, 0 does not.

    Without yield events the step runs to the first task end (the charges, 20 s); with them (the
    default) the winning claim's arrival (0.1 s) ends the step on the next 1 s tick, and only the
    loser's task is contested."""
    charge = Action.CHARGE.index(4)
    act = np.array([[3, 3, charge, charge]])  # slot 3 images at 76 s, the charges end at 20 s
    quiet = VectorConstellation(_cluster(yield_on_conflict=False), num_envs=1, seed=3)
    obs, *_ = quiet.step(act)
    assert quiet.t[0] == 20.0 and (quiet.task_tgt[0, :2] >= 0).all()
    assert _claimed(quiet, obs)[0, :, 3].tolist() == [0.0, 1.0, 1.0, 1.0]
    env = VectorConstellation(_cluster(), num_envs=1, seed=3)
    obs, reward, *_ = env.step(act)
    assert env.t[0] == 1.0 and reward[0] == 0.0
    assert _claimed(env, obs)[0, :, 3].tolist() == [0.0, 1.0, 1.0, 1.0]
    assert np.isinf(env.isl.yield_t).all()  # the event happened
    obs, *_ = env.step(act)  # both re-select: nobody is told again, the step runs to the charges' end
    assert env.t[0] == 21.0


def test_claim_greedy_settles_a_shared_target_in_one_round_per_satellite():
    """All four pick one target; claim-greedy then moves the losers, one winner per 1 s round."""
    env = VectorConstellation(_cluster(), num_envs=1, seed=3)
    policy = rule_policy("claim-greedy", env.spec)
    obs, info = env.reset(seed=3)
    targets, times = [], []
    for _ in range(4):  # the first decision: all four on the best target (nothing claimed yet)
        obs, *_, info = env.step(policy(obs, info["action_mask"]))
        targets.append(env.task_tgt[0].tolist())
        times.append(float(env.t[0]))
    assert [len(set(t)) for t in targets] == [1, 2, 3, 4]  # one winner per 1 s round
    assert times[:3] == [1.0, 2.0, 3.0] and times[3] > 4.0  # settled: the step runs to a task's end


def test_an_imaged_target_stays_claimed_after_its_sender_moves_on():
    """A sender's next intent supersedes only its claims still ahead: a capture made stays claimed."""
    env = VectorConstellation(_cluster(), num_envs=1, seed=3)
    charge = Action.CHARGE.index(4)
    first = env.telemetry().target_id[0, 0, 0]
    captured = -1
    while captured < 0:  # satellite 0 images its first target, the others charge
        act = np.full((1, 4), charge)
        act[0, 0] = 0 if captured < 0 and env.task_tgt[0, 0] in (-1, first) else charge
        *_, info = env.step(act)
        captured = info["captured_target"][0, 0]
    act = np.full((1, 4), charge)
    act[0, 0] = 1  # its next intent: another target, still ahead
    *_, info = env.step(act)
    env.step(np.full((1, 4), charge))
    claims = env.isl.claims(env)
    held = set(claims.target_id[0, 1].tolist())
    assert captured in held and env.task_tgt[0, 0] in held
    # a change of mind before the image drops the abandoned claim
    act[0, 0] = 2
    env.step(act)
    env.step(np.full((1, 4), charge))
    held = set(env.isl.claims(env).target_id[0, 2].tolist()) - {-1}
    assert captured in held and len(held) == 2
