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
    off = review(tel, 0, config=SupervisorConfig(battery_rule=False, energy_rule=False))
    assert off.action == 0 and off.rule is Rule.NONE
    assert review(tel, 0, config=SupervisorConfig(battery_rule=False)).rule is Rule.ENERGY_RESERVE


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
    no_margin = {"wheel_margin_rule": False}
    assert review(tel, 1, config=SupervisorConfig(wheel_max_fraction=0.95, **no_margin)).action == 1
    assert review(tel, 1, config=SupervisorConfig(wheel_rule=False, **no_margin)).action == 1
    assert review(tel, 1, config=SupervisorConfig(wheel_max_fraction=0.95)).rule is Rule.WHEEL_MARGIN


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


# -- look-ahead rules ---------------------------------------------------------------------------

SMALL = 50 * 3600.0  # a 50 Wh battery [J]


def test_energy_reserve_charges_for_the_coming_eclipse():
    # eclipse from now+1000 s to now+3000 s: 11.2 W x 2000 s = 22.4 kJ, plus 5 % of 180 kJ = 31.4 kJ
    low = example_telemetry(NOW, battery_capacity_j=np.float64(SMALL), battery_charge_j=np.float64(30e3))
    v = review(low, 0)
    assert v.action == CHARGE and v.rule is Rule.ENERGY_RESERVE and "31400 J" in v.detail
    ok = example_telemetry(NOW, battery_capacity_j=np.float64(SMALL), battery_charge_j=np.float64(32e3))
    assert review(ok, 0).action == 0
    assert review(low, CHARGE).rule is Rule.NONE
    assert review(low, 0, config=SupervisorConfig(energy_rule=False)).action == 0
    assert review(low, 0, config=SupervisorConfig(load_power_w=10.0)).action == 0  # 20 kJ + 9 kJ = 29 kJ


def test_energy_reserve_inside_an_eclipse_counts_what_remains_and_stops_at_mission_end():
    inside = dict(
        battery_capacity_j=np.float64(SMALL),
        eclipse_start_s=np.float64(NOW - 500.0),
        eclipse_end_s=np.float64(NOW + 1000.0),
    )
    # 11.2 W x 1000 s + 9 kJ = 20.2 kJ
    assert review(example_telemetry(NOW, battery_charge_j=np.float64(20e3), **inside), 0).rule is Rule.ENERGY_RESERVE
    assert review(example_telemetry(NOW, battery_charge_j=np.float64(21e3), **inside), 0).action == 0
    # the mission ends 100 s from now: 1.12 kJ + 9 kJ (19 kJ would not last the eclipse)
    end = dict(inside, mission_duration_s=np.float64(NOW + 100.0))
    assert review(example_telemetry(NOW, battery_charge_j=np.float64(19e3), **end), 0).action == 0
    assert review(example_telemetry(NOW, battery_charge_j=np.float64(19e3), **inside), 0).action == CHARGE
    none = dict(
        battery_capacity_j=np.float64(SMALL), eclipse_start_s=np.float64(np.inf), eclipse_end_s=np.float64(np.inf)
    )
    assert review(example_telemetry(NOW, battery_charge_j=np.float64(19e3), **none), 0).action == 0
    assert Supervisor.eclipse_energy_j(example_telemetry(NOW, **none), 11.2) == 0.0


def test_wheel_margin_looks_at_the_norm_of_the_wheel_speeds():
    # no single wheel above 0.85 x 628.3, but the norm 0.75 + slew 0.13 = 0.88 > 0.85
    w = 0.75 * 628.3 / np.sqrt(3.0)
    tel = example_telemetry(NOW, wheel_speed_rad_s=np.array([w, -w, w]))
    v = review(tel, 2)
    assert v.action == DESAT and v.rule is Rule.WHEEL_MARGIN and "after a slew 0.880" in v.detail
    assert review(tel, 2, config=SupervisorConfig(slew_wheel_fraction=0.05)).action == 2
    assert review(tel, 2, config=SupervisorConfig(wheel_margin_rule=False)).action == 2
    calm = example_telemetry(NOW, wheel_speed_rad_s=np.array([0.4 * 628.3, 0.0, 0.0]))
    assert review(calm, 2).action == 2
    assert Supervisor.wheel_after_slew_fraction(calm, 0.13) == pytest.approx(0.53)


def test_wheel_margin_wins_over_energy_reserve_but_battery_low_wins_over_both():
    w = 0.8 * 628.3
    tel = example_telemetry(
        NOW,
        battery_capacity_j=np.float64(SMALL),
        battery_charge_j=np.float64(25e3),
        wheel_speed_rad_s=np.array([w, 0.0, 0.0]),
    )
    assert review(tel, 0).rule is Rule.WHEEL_MARGIN  # a slew to the sun could saturate the wheel
    empty = example_telemetry(
        NOW,
        battery_capacity_j=np.float64(SMALL),
        battery_charge_j=np.float64(10e3),
        wheel_speed_rad_s=np.array([w, 0.0, 0.0]),
    )
    assert review(empty, 0).rule is Rule.BATTERY_LOW


def test_storage_headroom_refuses_captures_that_cannot_be_stored():
    full = example_telemetry(NOW, storage_bits=np.float64(4e12 - 1e9))  # 1 Gbit free < 2 Gbit
    v = review(full, 0)
    assert v.action == DOWNLINK and v.rule is Rule.STORAGE_HEADROOM  # a window is open now
    closed = example_telemetry(
        NOW,
        storage_bits=np.float64(4e12 - 1e9),
        station_open_s=np.float64(NOW + 50.0),
        station_close_s=np.float64(NOW + 80.0),
    )
    assert review(closed, 0).action == CHARGE
    assert review(full, DESAT).action == DESAT  # only captures need room
    assert review(full, 0, config=SupervisorConfig(storage_headroom_bits=5e8)).action == 0
    assert review(full, 0, config=SupervisorConfig(storage_rule=False)).action == 0


def test_energy_reserve_uses_the_measured_drain_and_desaturates_when_the_wheels_draw():
    sup = Supervisor(DEFAULT_SPEC, SupervisorConfig())
    fast = np.array([0.4 * 628.3, 0.0, 0.0])
    kw = dict(battery_capacity_j=np.float64(SMALL), wheel_speed_rad_s=fast)
    first = example_telemetry(NOW, battery_charge_j=np.float64(120e3), **kw)
    assert sup.review(first, action_mask(first), 0).action == 0  # 22.4 kJ + 9 kJ needed: fine
    # 100 s later 20 kJ less: 200 W drain, 2000 s of eclipse need 400 kJ > 100 kJ
    second = example_telemetry(NOW + 100.0, battery_charge_j=np.float64(100e3), **kw)
    v = sup.review(second, action_mask(second), 0)
    assert sup.measured_load_w == pytest.approx(200.0)
    assert v.action == DESAT and v.rule is Rule.ENERGY_RESERVE and "200.0 W" in v.detail
    # a drain under 2 x 11.2 W: charge (the measurement still counts: 20 W x 2000 s + 9 kJ = 49 kJ)
    mild = Supervisor(DEFAULT_SPEC, SupervisorConfig())
    for t, e in ((NOW, 48e3), (NOW + 100.0, 46e3)):
        tel = example_telemetry(t, battery_charge_j=np.float64(e), **kw)
        v = mild.review(tel, action_mask(tel), 0)
    assert v.action == CHARGE and v.rule is Rule.ENERGY_RESERVE and "20.0 W" in v.detail
    # slow wheels: the measured drain is not attributed to anything, the always-on load counts
    slow = Supervisor(DEFAULT_SPEC, SupervisorConfig())
    kw["wheel_speed_rad_s"] = np.array([10.0, 0.0, 0.0])
    for t, e in ((NOW, 120e3), (NOW + 100.0, 100e3)):
        tel = example_telemetry(t, battery_charge_j=np.float64(e), **kw)
        v = slow.review(tel, action_mask(tel), 0)
    assert v.action == 0 and slow.measured_load_w == pytest.approx(200.0)
    # time going back (a new mission) forgets the measurement
    again = example_telemetry(NOW - 500.0, battery_charge_j=np.float64(100e3), **kw)
    assert slow.review(again, action_mask(again), 0).action == 0 and slow.measured_load_w == 0.0


def test_energy_reserve_counts_the_holding_power_of_moderately_fast_wheels():
    # in eclipse, charging, wheels at ~10 % of the limit (the example's 71 rad/s norm): the attitude
    # hold costs ~35 W on top of the 11.2 W base load (measured in the simulator's stress case);
    # 1500 s of eclipse left: 11.2 W needs 16.8 + 9 = 25.8 kJ, the measured 46 W needs 69 + 9 = 78 kJ
    kw = dict(
        battery_capacity_j=np.float64(SMALL), eclipse_start_s=np.float64(NOW - 100.0),
        eclipse_end_s=np.float64(NOW + 1500.0),
    )  # fmt: skip
    sup = Supervisor(DEFAULT_SPEC, SupervisorConfig())
    for t, e in ((NOW - 20.0, 60.92e3), (NOW, 60e3)):  # 920 J in 20 s: 46 W
        tel = example_telemetry(t, battery_charge_j=np.float64(e), **kw)
        v = sup.review(tel, action_mask(tel), CHARGE)
    assert sup.measured_load_w == pytest.approx(46.0)
    assert v.action == DESAT and v.rule is Rule.ENERGY_RESERVE and "46.0 W" in v.detail  # dump the held momentum
    # the former threshold (20 % of the limit) ignored the measurement at these wheel speeds
    old = Supervisor(DEFAULT_SPEC, SupervisorConfig(wheel_load_fraction=0.2))
    for t, e in ((NOW - 20.0, 60.92e3), (NOW, 60e3)):
        tel = example_telemetry(t, battery_charge_j=np.float64(e), **kw)
        v = old.review(tel, action_mask(tel), CHARGE)
    assert v.action == CHARGE and v.rule is Rule.NONE
