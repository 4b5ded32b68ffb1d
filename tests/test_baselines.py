"""interfaces.baselines: each rule pinned on hand-made observations, and the zero-time guard."""

from __future__ import annotations

import numpy as np
import pytest

from interfaces.actions import Action
from interfaces.baselines import (
    RULE_NAMES,
    ResourceRules,
    earliest_actions,
    greedy_actions,
    random_actions,
    resource_greedy_actions,
    rule_policy,
    spread_actions,
)
from interfaces.errors import SpecError
from interfaces.observation import DEFAULT_SPEC as SPEC

K = SPEC.k
DOWNLINK, DESAT, CHARGE = (a.index(K) for a in (Action.DOWNLINK, Action.DESATURATE, Action.CHARGE))


def obs(
    priorities=(0.9, 0.5, 0.7, 0.2), battery=0.8, storage=0.1, wheels=(0.1, 0.0, 0.0), eclipse=(1.0, 1.4), time=0.1
) -> np.ndarray:
    """One satellite's observation; ``eclipse`` = (start, end) in time_scale units from now."""
    o = np.zeros(SPEC.obs_dim, dtype=np.float32)
    o[SPEC.index("battery_fraction")] = battery
    o[SPEC.index("storage_fraction")] = storage
    for axis, w in zip("xyz", wheels, strict=True):
        o[SPEC.index(f"wheel_speed_fraction_{axis}")] = w
    for i, p in enumerate(priorities):
        o[SPEC.index(f"target_{i}_priority")] = p
        o[SPEC.index(f"target_{i}_open")] = 0.0
        o[SPEC.index(f"target_{i}_close")] = 0.1 * (i + 1)
    o[SPEC.index("eclipse_start")], o[SPEC.index("eclipse_end")] = eclipse
    o[SPEC.index("time_fraction")] = time
    return o


def mask(listed=(True, True, True, True), downlink=False) -> np.ndarray:
    return np.array([*listed, downlink, True, True])


def test_random_picks_only_valid_actions_and_is_seeded():
    m = np.stack([mask((False, True, False, False)), mask(downlink=True)] * 50)
    a = random_actions(m, np.random.default_rng(3))
    assert m[np.arange(len(m)), a].all()
    assert (a == random_actions(m, np.random.default_rng(3))).all()


def test_greedy_rules_in_order():
    assert greedy_actions(obs(), mask(), SPEC) == 0  # best priority
    assert greedy_actions(obs(), mask((False, True, True, True)), SPEC) == 2  # best listed
    assert greedy_actions(obs(), mask((False,) * 4), SPEC) == CHARGE  # nothing listed
    assert greedy_actions(obs(storage=0.6), mask(downlink=True), SPEC) == DOWNLINK
    assert greedy_actions(obs(storage=0.6), mask(), SPEC) == 0  # no station: keep capturing
    assert greedy_actions(obs(storage=0.6, wheels=(0, -0.75, 0)), mask(downlink=True), SPEC) == DESAT
    assert greedy_actions(obs(battery=0.2, wheels=(0.9, 0, 0)), mask(), SPEC) == CHARGE


def test_earliest_takes_the_first_listed_target_whatever_its_priority():
    low_first = obs(priorities=(0.1, 0.9, 0.8, 0.7))
    assert earliest_actions(low_first, mask(), SPEC) == 0  # greedy: slot 1
    assert greedy_actions(low_first, mask(), SPEC) == 1
    assert earliest_actions(low_first, mask((False, False, True, True)), SPEC) == 2  # first listed
    assert earliest_actions(low_first, mask((False,) * 4), SPEC) == CHARGE
    # greedy's resource rules
    assert earliest_actions(obs(storage=0.6), mask(downlink=True), SPEC) == DOWNLINK
    assert earliest_actions(obs(wheels=(0.0, 0.0, -0.8)), mask(), SPEC) == DESAT
    assert earliest_actions(obs(battery=0.2), mask(), SPEC) == CHARGE
    batch = np.stack([low_first, obs()])
    assert earliest_actions(batch, np.stack([mask((False, True, True, True)), mask()]), SPEC).tolist() == [1, 0]


def test_spread_gives_each_satellite_its_own_rank():
    team = np.stack([obs()] * 4)  # identical lists: priorities 0.9, 0.5, 0.7, 0.2 -> ranks 0, 2, 1, 3
    assert spread_actions(team, np.stack([mask()] * 4), SPEC).tolist() == [0, 2, 1, 3]
    # a batch of envs: the satellite axis is the second to last
    batch = np.stack([team, team])
    assert spread_actions(batch, np.stack([np.stack([mask()] * 4)] * 2), SPEC).tolist() == [[0, 2, 1, 3]] * 2


def test_spread_ties_and_short_lists():
    ties = np.stack([obs(priorities=(0.5, 0.5, 0.5, 0.5))] * 3)
    assert spread_actions(ties, np.stack([mask()] * 3), SPEC).tolist() == [0, 1, 2]  # ties: list order
    short = np.stack([obs()] * 4)
    m = np.stack([mask((False, True, True, False))] * 4)  # two listed: slots 2 (0.7) and 1 (0.5)
    assert spread_actions(short, m, SPEC).tolist() == [2, 1, 2, 1]  # rank k mod 2
    empty = np.stack([mask((False,) * 4)] * 2)
    assert spread_actions(np.stack([obs()] * 2), empty, SPEC).tolist() == [CHARGE, CHARGE]
    # resource rules as greedy's
    low = np.stack([obs(), obs(battery=0.1)])
    assert spread_actions(low, np.stack([mask()] * 2), SPEC).tolist() == [0, CHARGE]
    assert spread_actions(obs(), mask(), SPEC, sat_index=1) == 2
    with pytest.raises(SpecError, match="sat_index"):
        spread_actions(obs(), mask(), SPEC)


def test_resource_greedy_keeps_energy_for_the_eclipse():
    r = ResourceRules()
    # an eclipse from 0.1 to 0.5 (time_scale units): needs floor + drain * 0.4 = 0.15 + 0.18 = 0.33
    soon = (0.1, 0.5)
    assert resource_greedy_actions(obs(battery=0.30, eclipse=soon), mask(), SPEC, r) == CHARGE
    assert resource_greedy_actions(obs(battery=0.36, eclipse=soon), mask(), SPEC, r) == 0
    # the same eclipse far ahead: only the floor counts
    assert resource_greedy_actions(obs(battery=0.30, eclipse=(0.9, 1.3)), mask(), SPEC, r) == 0
    # inside the eclipse: what remains of it (0.2) -> 0.15 + 0.09 = 0.24
    inside = (-0.2, 0.2)
    assert resource_greedy_actions(obs(battery=0.22, eclipse=inside), mask(), SPEC, r) == CHARGE
    assert resource_greedy_actions(obs(battery=0.26, eclipse=inside), mask(), SPEC, r) == 0
    assert resource_greedy_actions(obs(battery=0.14, eclipse=(2.0, 2.0)), mask(), SPEC, r) == CHARGE  # floor


def test_resource_greedy_wheels_storage_and_downlink():
    assert resource_greedy_actions(obs(wheels=(0.0, 0.65, 0.0)), mask(), SPEC) == DESAT  # greedy: capture
    assert greedy_actions(obs(wheels=(0.0, 0.65, 0.0)), mask(), SPEC) == 0
    idle = mask((False,) * 4)
    assert resource_greedy_actions(obs(wheels=(0.4, 0, 0)), idle, SPEC) == DESAT  # idle in sunlight
    assert resource_greedy_actions(obs(wheels=(0.4, 0, 0), eclipse=(-0.1, 0.1), battery=0.9), idle, SPEC) == CHARGE
    assert resource_greedy_actions(obs(storage=0.01), mask((False,) * 4, downlink=True), SPEC) == DOWNLINK
    assert resource_greedy_actions(obs(storage=0.01), mask(downlink=True), SPEC) == 0
    assert resource_greedy_actions(obs(storage=0.55), mask(downlink=True), SPEC) == DOWNLINK
    assert resource_greedy_actions(obs(storage=0.99), mask(), SPEC) == CHARGE  # full, no station
    assert resource_greedy_actions(obs(storage=0.99), mask(downlink=True), SPEC) == DOWNLINK


def test_rule_policy_guard_charges_once_when_time_stands_still():
    policy = rule_policy("greedy", SPEC)
    first = obs(time=0.2)
    assert policy(first, mask()) == 0
    assert policy(first, mask()) == CHARGE and policy.guard_steps == 1  # same time after a capture
    assert policy(first, mask()) == 0  # after the charge the capture is tried again
    assert policy(obs(time=0.3), mask()) == 0 and policy.guard_steps == 1
    unguarded = rule_policy("greedy", SPEC, guard=False)
    assert unguarded(first, mask()) == 0 and unguarded(first, mask()) == 0 and unguarded.guard_steps == 0
    rnd = rule_policy("random", SPEC, seed=1)
    assert rnd(first, mask()) == rule_policy("random", SPEC, seed=1)(first, mask())


def test_rule_policy_names():
    assert set(RULE_NAMES) == {"random", "greedy", "earliest", "spread", "resource-greedy"}
    team = np.stack([obs()] * 4)
    assert rule_policy("spread", SPEC)(team, np.stack([mask()] * 4)).tolist() == [0, 2, 1, 3]
    with pytest.raises(SpecError, match="unknown rule policy 'smart'"):
        rule_policy("smart", SPEC)
