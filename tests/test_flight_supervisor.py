"""flight.supervisor: every safety rule on its own, their order, and the safe-mode machine."""

from __future__ import annotations

import numpy as np
import pytest

from flight.config import SafeModeConfig, SupervisorConfig
from flight.peer import example_telemetry
from flight.supervisor import Rule, SafeMode, Supervisor
from interfaces.actions import Action
from interfaces.mavlink.dialect import SafeModeReason
from interfaces.observation import DEFAULT_SPEC, action_mask, encode

K = DEFAULT_SPEC.k
CHARGE, DESAT, DOWNLINK = (a.index(K) for a in (Action.CHARGE, Action.DESATURATE, Action.DOWNLINK))
NOW = 1000.0


def review(tel, proposed, *, config=None, safe_mode=False, **kw):
    sup = Supervisor(DEFAULT_SPEC, config or SupervisorConfig())
    return sup.review(tel, action_mask(tel), proposed, safe_mode=safe_mode, obs=encode(tel), **kw)


def test_nominal_proposals_pass_unchanged():
    tel = example_telemetry(NOW)
    for action in range(DEFAULT_SPEC.n_actions):
        v = review(tel, action)
        assert v.action == action and v.rule is Rule.NONE and not v.overridden and v.fired == ()


def test_battery_below_threshold_forces_charge():
    tel = example_telemetry(NOW, battery_charge_j=np.float64(0.05 * 1.44e6))
    v = review(tel, 0)
    assert v.action == CHARGE and v.rule is Rule.BATTERY_LOW and v.overridden
    assert "battery 0.050 < 0.1" in v.detail
    assert review(tel, CHARGE).rule is Rule.NONE  # already charging: no override
    off = review(tel, 0, config=SupervisorConfig(battery_rule=False))
    assert off.action == 0 and off.rule is Rule.NONE


def test_battery_threshold_is_configurable_and_strict():
    tel = example_telemetry(NOW, battery_charge_j=np.float64(0.3 * 1.44e6))
    assert review(tel, 0).action == 0
    assert review(tel, 0, config=SupervisorConfig(battery_min_fraction=0.4)).rule is Rule.BATTERY_LOW
    at = example_telemetry(NOW, battery_charge_j=np.float64(0.1 * 1.44e6))
    assert review(at, 0).action == 0  # exactly at the threshold is not below it


def test_wheel_above_threshold_forces_desaturate():
    tel = example_telemetry(NOW, wheel_speed_rad_s=np.array([10.0, -0.9 * 628.3, 0.0]))
    v = review(tel, 1)
    assert v.action == DESAT and v.rule is Rule.WHEEL_OVERSPEED and "wheel 0.900 > 0.85" in v.detail
    assert review(tel, DESAT).rule is Rule.NONE
    assert review(tel, 1, config=SupervisorConfig(wheel_max_fraction=0.95)).action == 1
    assert review(tel, 1, config=SupervisorConfig(wheel_rule=False)).action == 1


def test_battery_rule_wins_over_wheel_rule():
    tel = example_telemetry(NOW, battery_charge_j=np.float64(1.0), wheel_speed_rad_s=np.array([600.0, 0, 0]))
    v = review(tel, 0)
    assert v.action == CHARGE and v.rule is Rule.BATTERY_LOW


def test_downlink_only_inside_a_station_window():
    outside = example_telemetry(NOW, station_open_s=np.float64(NOW + 100.0), station_close_s=np.float64(NOW + 400.0))
    assert not action_mask(outside)[DOWNLINK]
    v = review(outside, DOWNLINK)
    assert v.action == CHARGE and v.rule is Rule.DOWNLINK_NO_WINDOW
    assert review(example_telemetry(NOW), DOWNLINK).action == DOWNLINK  # window open now
    no_window = example_telemetry(NOW, station_open_s=np.float64(np.inf), station_close_s=np.float64(np.inf))
    assert review(no_window, DOWNLINK).rule is Rule.DOWNLINK_NO_WINDOW


def test_capture_only_of_a_listed_opportunity():
    ids = np.array([100, -1, 102, -1], dtype=np.int64)
    tel = example_telemetry(NOW, target_id=ids)
    assert review(tel, 0).action == 0 and review(tel, 2).action == 2
    for slot in (1, 3):
        v = review(tel, slot)
        assert v.action == CHARGE and v.rule is Rule.CAPTURE_NOT_LISTED


def test_greedy_fallback_picks_a_valid_action():
    tel = example_telemetry(NOW, target_id=np.array([100, -1, 102, -1], dtype=np.int64))
    v = review(tel, 1, config=SupervisorConfig(fallback="greedy"))
    assert v.rule is Rule.CAPTURE_NOT_LISTED and action_mask(tel)[v.action] and v.action != 1


def test_out_of_range_proposal_is_masked():
    tel = example_telemetry(NOW)
    for bad in (-1, DEFAULT_SPEC.n_actions, 99):
        v = review(tel, bad)
        assert v.action == CHARGE and v.rule is Rule.MASKED


def test_safe_mode_charges_but_still_desaturates_an_overspeed_wheel():
    tel = example_telemetry(NOW)
    v = review(tel, 0, safe_mode=True)
    assert v.action == CHARGE and v.rule is Rule.SAFE_MODE
    assert review(tel, CHARGE, safe_mode=True).rule is Rule.NONE
    fast = example_telemetry(NOW, wheel_speed_rad_s=np.array([600.0, 0, 0]))
    v = review(fast, 0, safe_mode=True)
    assert v.action == DESAT and v.fired == (Rule.SAFE_MODE, Rule.WHEEL_OVERSPEED)


def test_no_proposal_charges_with_the_given_rule():
    tel = example_telemetry(NOW)
    v = review(tel, None)
    assert v.action == CHARGE and v.rule is Rule.POLICY_FAULT and v.overridden
    assert review(tel, None, no_proposal=Rule.POLICY_OVERRUN).rule is Rule.POLICY_OVERRUN
    fast = example_telemetry(NOW, wheel_speed_rad_s=np.array([600.0, 0, 0]))
    assert review(fast, None).action == DESAT
    safe = Supervisor(DEFAULT_SPEC).safe_answer(Rule.STALE_TELEMETRY)
    assert safe.action == CHARGE and safe.rule is Rule.STALE_TELEMETRY and safe.overridden


@pytest.mark.parametrize("k", [1, 2, 3])
def test_rules_follow_the_spec_numbering(k):
    from interfaces.observation import default_spec

    spec = default_spec(k)
    tel = example_telemetry(NOW, k=k, battery_charge_j=np.float64(1.0))
    v = Supervisor(spec).review(tel, action_mask(tel), 0)
    assert v.action == Action.CHARGE.index(k)


# --------------------------------------------------------------------------- safe mode


def test_link_loss_enters_at_once_and_clears_on_the_next_good_snapshot():
    sm = SafeMode()
    t = sm.link_lost()
    assert sm.active and sm.reason is SafeModeReason.LINK_LOSS and t.entered
    assert sm.link_lost() is None  # already in
    (t,) = sm.good_snapshot()
    assert not sm.active and not t.entered and t.reason is SafeModeReason.LINK_LOSS
    assert sm.last_reason is SafeModeReason.LINK_LOSS and sm.entries == 1


def test_invalid_telemetry_needs_consecutive_good_snapshots_to_recover():
    sm = SafeMode(SafeModeConfig(invalid_snapshots_to_safe=2, recovery_snapshots=3))
    assert sm.bad_snapshot(SafeModeReason.INVALID_TELEMETRY) is None  # 1 of 2
    sm.good_snapshot()  # resets the count
    assert sm.bad_snapshot(SafeModeReason.INVALID_TELEMETRY) is None
    assert sm.bad_snapshot(SafeModeReason.INVALID_TELEMETRY).entered
    assert sm.good_snapshot() == [] and sm.good_snapshot() == []
    sm.bad_snapshot(SafeModeReason.INVALID_TELEMETRY)  # recovery starts over
    assert sm.good_snapshot() == [] and sm.good_snapshot() == [] and sm.active
    assert [t.reason for t in sm.good_snapshot()] == [SafeModeReason.INVALID_TELEMETRY] and not sm.active


def test_policy_fault_and_overrun_recover_after_healthy_decisions():
    sm = SafeMode(SafeModeConfig(overruns_to_safe=2, recovery_decisions=2))
    assert sm.policy_fault().reason is SafeModeReason.POLICY_FAULT
    assert sm.overrun() is None
    assert sm.overrun().reason is SafeModeReason.DEADLINE_OVERRUN
    assert sm.reasons == (SafeModeReason.POLICY_FAULT, SafeModeReason.DEADLINE_OVERRUN)
    assert sm.reason is SafeModeReason.DEADLINE_OVERRUN
    assert sm.healthy_decision() == []
    left = sm.healthy_decision()
    assert {t.reason for t in left} == {SafeModeReason.POLICY_FAULT, SafeModeReason.DEADLINE_OVERRUN}
    assert not sm.active


def test_every_active_reason_must_recover():
    sm = SafeMode(SafeModeConfig(recovery_decisions=1))
    sm.link_lost()
    sm.policy_fault()
    sm.good_snapshot()
    assert sm.active and sm.reason is SafeModeReason.POLICY_FAULT
    sm.healthy_decision()
    assert not sm.active


def test_ground_command_only_leaves_on_ground_command():
    sm = SafeMode()
    sm.command(True)
    for _ in range(10):
        sm.good_snapshot()
        sm.healthy_decision()
    assert sm.active and sm.reason is SafeModeReason.GROUND_COMMAND
    sm.policy_fault()
    left = sm.command(False)
    assert not sm.active and {t.reason for t in left} == {SafeModeReason.GROUND_COMMAND, SafeModeReason.POLICY_FAULT}


def test_restored_safe_mode():
    sm = SafeMode(restore=SafeModeReason.POLICY_FAULT)
    assert sm.active and sm.reason is SafeModeReason.POLICY_FAULT
    assert not SafeMode(restore=SafeModeReason.NONE).active
