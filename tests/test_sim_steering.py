"""The closed-loop slew (sim.kernels.steering): Basilisk's MRP steering + rate servo with saturating wheels.

Analytic and limiting cases here; the agreement with Basilisk itself is asserted on the committed
cross-check results (tests/test_crosscheck.py, results/crosscheck/slew.json)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import VectorConstellation, attitude
from sim.config import SatelliteConfig
from sim.kernels.steering import NO_TRACK, boresight_turn, ready_time
from sim.scenarios import get_scenario

SAT = SatelliteConfig()
INERTIA = tuple(float(v) for v in SAT.inertia_kg_m2)
JS = SAT.wheel_spin_inertia_kg_m2
U_MAX = SAT.slew_accel_rad_s2 * max(INERTIA)
TOL = SAT.imaging_pointing_tolerance_rad
RPM = 2.0 * math.pi / 60.0


def _ready(theta, axis, wheel_rpm, u_max=U_MAX, k1=SAT.steering_gain_k1, horizon=1200.0, boresight=False):
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    h = JS * np.asarray(wheel_rpm, dtype=np.float64) * RPM
    return ready_time(
        boresight, theta, *a, *h, *INERTIA, JS, u_max, k1, SAT.steering_gain_k3, SAT.slew_rate_rad_s,
        SAT.rate_servo_gain_n_m_s, SAT.rate_servo_integral_gain, SAT.control_step_s, TOL, horizon, NO_TRACK,
    )  # fmt: skip


@pytest.mark.parametrize("deg", [40.0, 62.0, 120.0])
def test_from_resting_wheels_the_loop_is_the_rest_to_rest_slew(deg):
    """No stored momentum: the steering law saturates at omega_max and the servo at u_max, the
    bang-coast-bang profile of sim.attitude (whose acceleration is that of the largest inertia, the z axis
    here); the two reach the tolerance within 12 % (the steering law's approach is smoother)."""
    theta = math.radians(deg)
    rest = attitude.image_ready_s(np.array([theta]), TOL, SAT.slew_rate_rad_s, SAT.slew_accel_rad_s2, 0.0)[0]
    assert _ready(theta, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)) == pytest.approx(rest, rel=0.12)
    # pointing the boresight alone through the same angle (about y: the inertias differ) takes as long
    # as the frame slew about that axis
    frame = _ready(theta, (0.0, 1.0, 0.0), (0.0, 0.0, 0.0))
    assert _ready(theta, (0.0, 1.0, 0.0), (0.0, 0.0, 0.0), boresight=True) == pytest.approx(frame, abs=2.0)


def test_inside_the_tolerance_at_the_start_is_ready_at_once():
    assert _ready(0.5 * TOL, (1.0, 0.0, 0.0), (3000.0, -3000.0, 3000.0)) == 0.0


def test_fast_wheels_slow_the_slew_far_past_the_eigen_axis_bound():
    """62 deg from (3000, -3000, 3000) rpm toward a whole frame: the eigen-axis momentum bound says
    ~110 s, the clipped loop (and Basilisk, 242 s: results/crosscheck/slew.json) more than twice that."""
    theta, axis = math.radians(62.0), np.array([0.0, 1.0, 0.0])
    h = JS * np.array([3000.0, -3000.0, 3000.0]) * RPM
    transfer = attitude.momentum_transfer_time_s(h[:, None], axis[:, None], np.array([theta]), U_MAX)
    bound = attitude.image_ready_s(np.array([theta]), TOL, SAT.slew_rate_rad_s, SAT.slew_accel_rad_s2, transfer)[0]
    closed = _ready(theta, axis, (3000.0, -3000.0, 3000.0))
    assert closed > 2.0 * bound
    assert 200.0 < closed < 300.0
    # pointing the boresight alone leaves the roll free to take up the gyroscopic motion: far quicker
    # (Basilisk: 83 s)
    assert 60.0 < _ready(theta, axis, (3000.0, -3000.0, 3000.0), boresight=True) < 0.5 * closed


def test_a_loop_that_never_gets_inside_reports_infinity():
    """Wheels too weak to re-point the stored momentum: the error never falls inside the tolerance."""
    assert _ready(math.radians(90.0), (1.0, 1.0, 0.0), (3000.0, -3000.0, 3000.0), u_max=1e-3, horizon=600.0) == math.inf


def test_more_authority_gets_inside_sooner():
    slow = _ready(math.radians(80.0), (1.0, -0.5, 0.2), (2500.0, 1000.0, -2000.0))
    fast = _ready(math.radians(80.0), (1.0, -0.5, 0.2), (2500.0, 1000.0, -2000.0), u_max=4.0 * U_MAX)
    assert fast < slow


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def test_boresight_turn_of_known_rotations():
    eye = tuple(np.eye(3).ravel())
    angle, *axis = boresight_turn(eye, tuple(_rot_x(math.radians(30.0)).ravel()))
    assert angle == pytest.approx(math.radians(30.0))
    assert np.allclose(np.abs(axis), (1.0, 0.0, 0.0))
    # a roll about the boresight turns nothing; a tilt after a roll turns by the tilt
    assert boresight_turn(eye, tuple(_rot_z(1.0).ravel()))[0] == pytest.approx(0.0, abs=1e-12)
    assert boresight_turn(eye, tuple((_rot_x(0.4) @ _rot_z(1.0)).ravel()))[0] == pytest.approx(0.4)
    assert boresight_turn(eye, tuple(_rot_x(math.pi).ravel()))[0] == pytest.approx(math.pi)


def _after_charge_then_capture(wheel_rpm, **sat_overrides) -> tuple[float, float]:
    """A single satellite from nadir with the given wheel speeds: the duration [s] of the sun slew of a
    charge action at t = 0, and 20 s later (the charge ended, mid-slew) the seconds from a capture
    decision to its image."""
    from interfaces.actions import Action
    from sim.wheels import set_wheel_speeds

    cfg = get_scenario("single")
    if sat_overrides:
        cfg = cfg.model_copy(update={"satellite": cfg.satellite.model_copy(update=sat_overrides)})
    env = VectorConstellation(cfg, num_envs=1, seed=1)
    set_wheel_speeds(env, np.array([0]), np.array([[wheel_rpm]], dtype=np.float64) * RPM)
    env.step(np.array([[Action.CHARGE.index(env.k)]]))
    sun_slew = float(env.slew_dur[0, 0])
    env.step(np.array([[0]]))
    return sun_slew, float(env.task_image_t[0, 0] - env.slew_start[0, 0])


def test_the_simulator_waits_for_the_saturated_loop_with_fast_wheels():
    rest_slew, rest_image = _after_charge_then_capture((0.0, 0.0, 0.0))
    fast_slew, fast_image = _after_charge_then_capture((3000.0, -3000.0, 3000.0))
    assert rest_slew < 100.0 and rest_image < 30.0
    assert fast_slew > rest_slew + 30.0
    assert fast_image >= rest_image
    # the scenario's steering gains reach the loop
    assert _after_charge_then_capture((3000.0, -3000.0, 3000.0), steering_gain_k1=0.05)[0] != fast_slew


def test_a_tracked_target_is_where_the_simulator_puts_it_later():
    """The slew loop's target track (start body frame) against the simulator's own geometry 0-120 s on:
    the satellite on its orbit, the target turning with the Earth (J2 drift over two minutes: < 1e-4 rad)."""
    from sim.constants import OMEGA_EARTH_RAD_S, R_EARTH_M
    from sim.kernels.steering import target_track, track_advance, track_direction, track_step

    env = VectorConstellation("single", num_envs=1, seed=5)
    geo0 = env._geometry_at(env.t)
    c_now = tuple(env._att[:, :, 0, 0].ravel())
    ecef = env.tgt_ecef[0, 7]
    track = target_track(
        c_now, tuple(geo0.r_hat[:, 0, 0]), tuple(geo0.v_hat[:, 0, 0]), tuple(ecef), float(geo0.cos_theta.ravel()[0]),
        float(geo0.sin_theta.ravel()[0]), float(env._radius[0]), float(env._mean_motion[0]), R_EARTH_M,
        OMEGA_EARTH_RAD_S,
    )  # fmt: skip
    c = env._att[:, :, 0, 0]
    ce, se, cn, sn = track_step(track, 1.0)
    state, directions = (*track[1:4], 1.0, 0.0), {}
    for k in range(121):  # the loop's 1 s recurrence
        directions[float(k)] = track_direction(track, *state)
        state = track_advance(track, *state, ce, se, cn, sn)
    for dt in (0.0, 30.0, 120.0):
        geo = env._geometry_at(env.t + dt)
        ct, st = float(geo.cos_theta.ravel()[0]), float(geo.sin_theta.ravel()[0])
        target = R_EARTH_M * np.array([ct * ecef[0] - st * ecef[1], st * ecef[0] + ct * ecef[1], ecef[2]])
        los = target - env._radius[0] * geo.r_hat[:, 0, 0]
        expected = c @ (los / np.linalg.norm(los))
        assert np.arccos(np.clip(np.dot(directions[dt], expected), -1.0, 1.0)) < 1e-4, dt


def test_the_loop_follows_the_target_as_it_moves():
    """A target 300 km ahead on the ground track (~31 deg off nadir), seen from a body frame far from it:
    with resting wheels following its motion changes the time to the tolerance by a few seconds only;
    with fast wheels the gyroscopic drift meets a moving target elsewhere than a fixed direction."""
    from sim.constants import OMEGA_EARTH_RAD_S, R_EARTH_M
    from sim.kernels.steering import target_track, track_direction

    env = VectorConstellation("single", num_envs=1, seed=5)
    geo0 = env._geometry_at(env.t)
    c_now = tuple(np.eye(3).ravel())  # body = inertial
    r, v = geo0.r_hat[:, 0, 0], geo0.v_hat[:, 0, 0]
    point = np.cos(0.047) * r + np.sin(0.047) * v
    ct, st = float(geo0.cos_theta.ravel()[0]), float(geo0.sin_theta.ravel()[0])
    ecef = (ct * point[0] + st * point[1], -st * point[0] + ct * point[1], point[2])
    track = target_track(
        c_now, tuple(r), tuple(v), ecef, ct, st, float(env._radius[0]), float(env._mean_motion[0]), R_EARTH_M,
        OMEGA_EARTH_RAD_S,
    )  # fmt: skip
    d = np.array(track_direction(track, *track[1:4], 1.0, 0.0))
    theta, axis = float(np.arccos(d[2])), np.cross([0.0, 0.0, 1.0], d)
    axis = axis / np.linalg.norm(axis)
    gains = (SAT.rate_servo_gain_n_m_s, SAT.rate_servo_integral_gain, SAT.control_step_s, TOL, 1200.0)
    times = {}
    for rpm in ((0.0, 0.0, 0.0), (3000.0, -3000.0, 3000.0)):
        h = JS * np.array(rpm) * RPM
        args = (*axis, *h, *INERTIA, JS, U_MAX, SAT.steering_gain_k1, SAT.steering_gain_k3, SAT.slew_rate_rad_s)
        times[rpm[0]] = (
            ready_time(True, theta, *args, *gains, NO_TRACK),
            ready_time(True, theta, *args, *gains, track),
        )
    rest, fast = times[0.0], times[3000.0]
    assert all(math.isfinite(t) for t in rest + fast)
    assert abs(rest[1] - rest[0]) <= 5.0
    assert abs(fast[1] - fast[0]) > 20.0
