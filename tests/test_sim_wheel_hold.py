"""The attitude controller's holding limit cycle and torque-limited slews, pinned to hand-computed cases.

BSK-RL's rate servo (P = 150 N m s) at its 1 s step on a one-step-old navigation message: the rate
loop e[k+1] = e[k] - g e[k-1], g = P dt / I, is unstable for g > 1 and limit-cycles at the 0.2 N m
wheel torque limit; every wheel then moves kinetic energy both ways at u_max |Omega| (sim.wheel_power).
"""

import math

import numpy as np
import pytest

from interfaces.actions import Action
from sim import ConfigError, VectorConstellation, get_scenario, validate_config
from sim.attitude import momentum_transfer_time_s
from sim.attitude_control import (
    limit_cycle_amplitude_rad_s,
    limit_cycle_period_s,
    limit_cycle_torque_fraction,
    limit_cycle_torque_n_m,
    servo_loop_gain,
)
from sim.wheel_power import dither_activity_j, duty_shift_energy_j, motor_energy_j

J = 0.0796  # HR16 spin inertia [kg m^2]
U = 1.65e-3 * 121.0  # wheel torque limit as the scenario maps it [N m]


def _env(**sat):
    cfg = get_scenario("single")
    cfg = cfg.model_copy(update={"num_targets": 400, "satellite": cfg.satellite.model_copy(update=sat)})
    return VectorConstellation(cfg, num_envs=1, seed=0, autoreset=False)


def test_rate_loop_is_unstable_exactly_where_the_gain_exceeds_one():
    g = servo_loop_gain(np.array([[82.1, 150.0, 300.0]]), np.array([150.0]), np.array([1.0]))
    assert g[0] == pytest.approx([150.0 / 82.1, 1.0, 0.5])
    # the roots of z^2 - z + g have modulus sqrt(g): unstable iff g > 1
    for gi in g[0]:
        assert (np.abs(np.roots([1.0, -1.0, gi])).max() > 1.0 + 1e-12) == (gi > 1.0)
    assert limit_cycle_torque_n_m(g, np.array([0.2]))[0] == pytest.approx([0.2, 0.0, 0.0])
    # g = 1: roots exp(+-i pi / 3), a six-step oscillation
    assert limit_cycle_period_s(np.array([[1.0]]), np.array([1.0]))[0, 0] == pytest.approx(6.0)
    assert np.isinf(limit_cycle_period_s(np.array([[0.2]]), np.array([1.0]))[0, 0])
    # the swing: u_max for a quarter period, A = u T / (4 J_s)
    a = limit_cycle_amplitude_rad_s(np.array([[0.2]]), np.array([[6.0]]), np.array([J]))
    assert a[0, 0] == pytest.approx(0.2 * 6.0 / (4 * J))


def test_the_paper_satellite_limit_cycles_on_every_axis_and_a_gentle_servo_does_not():
    sat = _env().sat
    assert sat.hold_torque[0] == pytest.approx([U] * 3)
    assert np.all(sat.hold_amplitude[0] > 0)
    assert np.all(_env(rate_servo_gain_n_m_s=50.0).sat.hold_torque == 0.0)  # 50 < 82.1 kg m^2 on every axis


def test_dither_activity_fast_and_slow_wheels():
    omega = np.array([[300.0], [-2.0], [0.0]])
    act = dither_activity_j(omega, 0.2, 4.0, np.array([10.0]))
    # |Omega| >= A: u T |Omega|; below: u T (A^2 + Omega^2) / (2 A)
    assert act[:, 0] == pytest.approx([0.2 * 10 * 300, 0.2 * 10 * (16 + 4) / 8, 0.2 * 10 * 16 / 8])


def test_inside_the_cycle_a_net_change_only_shifts_its_duty():
    ke0 = np.array([[1000.0], [1000.0], [0.0]])
    ke1 = np.array([[1500.0], [500.0], [0.0]])  # momentum moved from wheel 1 to wheel 0
    dither = np.array([[2000.0], [2000.0], [0.0]])
    e = motor_energy_j(ke0, ke1, 0.5, 0.0, dither)[0]
    # gains: (2000 + 500) / 2 and (2000 - 500) / 2 over 0.5: the cycle's 2 * 1000 / 0.5 plus nothing net
    assert e == pytest.approx((1250.0 + 750.0) / 0.5)
    assert duty_shift_energy_j(ke0, ke1, 0.5, 0.0).sum() == pytest.approx(0.0)
    assert duty_shift_energy_j(ke0, ke1, 0.5, 0.0)[0, 0] == pytest.approx(500.0)  # half the gain over 0.5
    # a change larger than the cycle's activity falls back to the monotone price
    assert motor_energy_j(ke0, ke1, 0.5, 0.0, np.array([[100.0], [100.0], [0.0]]))[0] == pytest.approx(500.0 / 0.5)


def _settle_sun_pointing(env):
    charge = Action.CHARGE.index(env.k)
    for _ in range(40):
        env.step(np.array([[charge]]))
        if env.slew_start[0, 0] + env.slew_dur[0, 0] <= env.t[0]:
            return charge
    pytest.fail("the sun-pointing slew never ended")


@pytest.mark.parametrize("m2e", [0.0, 0.5])
def test_holding_with_a_fast_wheel_costs_the_limit_cycle(m2e):
    env = _env(wheel_mech_to_elec_efficiency=m2e)
    charge = _settle_sun_pointing(env)
    c = env.attitude_dcm[0, 0]
    omega0 = 300.0
    env._h[:, 0, 0] = c[2] * (J * omega0)  # momentum on the z wheel, no disturbance
    env._torque[:, 0, 0] = 0.0
    env._wheel_ref[:, 0, 0] = np.array([0.0, 0.0, omega0])
    _, _, _, _, info = env.step(np.array([[charge]]))
    dt = float(info["step_duration_s"][0])
    a = env.sat.hold_amplitude[0]
    # |Omega| = 300 rad/s (2865 rpm) is below the saturation band: the cycle's mean |u| is the low fraction
    frac = np.array(env.config.satellite.hold_torque_fraction_low)
    # per wheel u T f(|Omega|) moved both ways; half of it gained: costs / e2m, the other half returns m2e
    activity = U * frac * dt * np.array([a[0] / 2, a[1] / 2, omega0])
    expected = (0.5 * activity).sum() * (1 / 0.5 - m2e)
    assert info["wheel_motor_energy_j"][0, 0] == pytest.approx(expected, rel=1e-6)
    # ~ u |Omega| / (2 eta) on the fast wheel
    assert expected / dt == pytest.approx(U * frac[2] * omega0 / 2 * (1 / 0.5 - m2e), rel=0.05)


def test_the_holding_torque_fraction_rises_over_the_saturation_band():
    low, band = np.array([0.89, 0.885, 0.755]), np.array([3300.0, 3800.0]) * 2 * np.pi / 60
    rpm = np.array([0.0, 3000.0, 3300.0, 3550.0, 3800.0, 5000.0]) * 2 * np.pi / 60
    f = limit_cycle_torque_fraction(low[:, None], rpm, band)
    np.testing.assert_allclose(f[:, :3], low[:, None] * np.ones(3), rtol=1e-15)
    np.testing.assert_allclose(f[:, 3], (low + 1) / 2, rtol=1e-12)  # the band's middle
    np.testing.assert_array_equal(f[:, 4:], 1.0)
    # a zero-width band is a step at its edge
    step = limit_cycle_torque_fraction(0.8, np.array([99.0, 100.0, 101.0]), np.array([100.0, 100.0]))
    np.testing.assert_array_equal(step, [0.8, 0.8, 1.0])


# Basilisk 2.12.1, the paper's spacecraft holding its boresight for 600 s from the wheel speeds given
# (scripts/bsk_hold_power.py): ReactionWheelPower's mean electrical power without the base load [W]
BASILISK_HOLD_W = [((1000.0, -700.0, 400.0), 36.9), ((-853.0, 429.0, -1069.0), 39.9), ((-983.0, -2098.0, -298.0), 60.5),
                   ((-2496.0, 1996.0, 1723.0), 127.4), ((2610.0, 1895.0, -2984.0), 152.2),
                   ((3000.0, -3000.0, 3000.0), 187.3)]  # fmt: skip


@pytest.mark.parametrize("rpm, basilisk_w", BASILISK_HOLD_W)
def test_holding_power_from_given_wheel_speeds_matches_basilisk(rpm, basilisk_w):
    env = _env()
    charge = _settle_sun_pointing(env)
    c = env.attitude_dcm[0, 0]
    omega = np.array(rpm) * 2 * np.pi / 60
    env._h[:, 0, 0] = c.T @ (J * omega)  # body wheel momentum -> inertial, no disturbance
    env._torque[:, 0, 0] = 0.0
    env._wheel_ref[:, 0, 0] = omega
    _, _, _, _, info = env.step(np.array([[charge]]))
    watts = info["wheel_motor_energy_j"][0, 0] / float(info["step_duration_s"][0])
    # within 5 % of Basilisk from 1200 to 5200 rpm (0.97-1.03; u_max at every speed was 1.00-1.24 here)
    assert watts == pytest.approx(basilisk_w, rel=0.05)


def test_momentum_transfer_time_follows_each_wheels_whole_excursion():
    e = np.array([[0.0], [0.0], [1.0]])  # turn about body z
    h0 = np.array([[10.0], [0.0], [-5.0]])
    # h(phi) = (10 cos phi, 10 sin phi, -5): through 90 deg x falls by 10, y rises by 10
    t = momentum_transfer_time_s(h0, e, np.array([np.pi / 2]), 0.2)
    assert t[0] == pytest.approx(10.0 / 0.2)
    # through 150 deg y rises to 10 at 90 deg and falls back to 5: 15 of travel; x travels 10 + 8.66
    t = momentum_transfer_time_s(h0, e, np.array([np.deg2rad(150.0)]), 0.2)
    assert t[0] == pytest.approx((10.0 + 10.0 * np.cos(np.deg2rad(30.0))) / 0.2)
    # momentum along the turn axis never moves
    assert momentum_transfer_time_s(np.array([[0.0], [0.0], [40.0]]), e, np.array([2.0]), 0.2)[0] == pytest.approx(0.0)


def test_fast_wheels_slow_a_slew_to_the_saturated_steering_loop_time():
    slow, fast = _env(), _env()
    w = 3000.0 * 2 * math.pi / 60
    from sim.kernels.steering import boresight_turn
    from sim.wheels import set_wheel_speeds

    set_wheel_speeds(fast, np.arange(1), np.array([[[w, -w, w]]]))
    for env in (slow, fast):
        env._torque[:] = 0.0  # no disturbance: H stays what the slew re-points
        env.step(np.array([[Action.CHARGE.index(env.k)]]))  # nadir -> sun
    assert fast.slew_dur[0, 0] > slow.slew_dur[0, 0] + 30.0
    # the momentum binds: re-pointing it along the eigen-axis path to the whole sun-pointing frame (its x axis
    # along the velocity; it has turned 20 s x the orbit rate since the slew began: 1 %) would take longer
    # than the rest-to-rest slew
    c0, c1 = fast.slew_c0[0, 0], fast._att_settled[:, :, 0, 0]
    h = fast.h_inertial[0, 0]
    axis = fast.slew_axis[0, 0]
    expected = momentum_transfer_time_s(
        (c0 @ h)[:, None], axis[:, None], np.array([np.arccos((np.trace(c1 @ c0.T) - 1) / 2)]), U
    )[0]
    assert expected > slow.slew_dur[0, 0]
    # it binds, so the slew takes as long as BSK-RL's saturated steering loop needs to get the boresight
    # inside the tolerance pointing it alone (sim.kernels.steering), stretched to the whole angle; the
    # whole-frame bound is no bound for that (Basilisk's first sun slew from these wheels takes ~100 s)
    from sim.kernels.steering import NO_TRACK, ready_time

    sat = fast.config.satellite
    theta, tol = np.arccos((np.trace(c1 @ c0.T) - 1) / 2), sat.imaging_pointing_tolerance_rad
    angle, *e = boresight_turn(tuple(c0.ravel()), tuple(c1.ravel()))
    ready = ready_time(
        True, angle, *e, *(c0 @ h), *sat.inertia_kg_m2, sat.wheel_spin_inertia_kg_m2, U, sat.steering_gain_k1,
        sat.steering_gain_k3, sat.slew_rate_rad_s, sat.rate_servo_gain_n_m_s, sat.rate_servo_integral_gain,
        sat.control_step_s, tol, 1200.0, NO_TRACK,
    )  # fmt: skip
    assert 80.0 < ready < 130.0 < expected
    assert fast.slew_dur[0, 0] == pytest.approx(ready * theta / (theta - tol) + sat.settle_time_s, rel=0.03)


@pytest.mark.parametrize(
    "field, value",
    [
        ("rate_servo_gain_n_m_s", -1.0),
        ("control_step_s", 0.0),
        ("hold_saturation_rpm", (3800.0, 3300.0)),
        ("hold_saturation_rpm", (-1.0, 3300.0)),
        ("hold_torque_fraction_low", (1.2, 0.9, 0.8)),
        ("hold_torque_fraction_low", (0.9, float("nan"), 0.8)),
    ],
)
def test_impossible_controller_values_name_the_field(field, value):
    with pytest.raises(ConfigError, match=f"satellite.{field}"):
        validate_config({"satellite": {field: value}})


def test_the_image_fires_when_the_slew_crosses_the_tolerance_without_settling():
    times = []
    for settle in (0.0, 5.0, 30.0):
        env = _env(settle_time_s=settle)
        env.step(np.array([[0]]))  # capture slot 0: slew from nadir toward the first target
        times.append(env.task_image_t[0, 0])
    assert np.isfinite(times[0]) and times[0] == times[1] == times[2]
