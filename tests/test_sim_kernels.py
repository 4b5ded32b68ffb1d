"""The compiled step kernels (sim.kernels) against analytic and hand-computed cases of their models, and the
array functions of sim.attitude / sim.wheel_power (their adapters) against the kernels' loops."""

from __future__ import annotations

import numpy as np
import pytest

from sim.attitude import (
    HILL,
    image_ready_s,
    interpolate_attitude,
    momentum_transfer_time_s,
    peak_slew_rate,
    pointing_frame,
    rotation_angle_axis,
    slew_time_s,
    time_along_slew_s,
)
from sim.attitude_control import limit_cycle_torque_fraction
from sim.kernels import pointing as kp
from sim.kernels import power as kpw
from sim.kernels import slew
from sim.vec3 import cross
from sim.wheel_power import (
    dither_activity_j,
    duty_shift_energy_j,
    kinetic_energy_j,
    motor_energy_j,
    path_energy_j,
    wheel_energy_j,
)

B, N = 16, 4


def _dcms(rng) -> np.ndarray:
    """Random proper rotation matrices, component-first (3, 3, B, N)."""
    q = rng.normal(size=(B, N, 3, 3))
    u, _, vt = np.linalg.svd(q)
    c = u @ vt
    c[..., 2, :] *= np.sign(np.linalg.det(c))[..., None]
    return np.ascontiguousarray(np.moveaxis(c, (2, 3), (0, 1)))


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=0)


def _assert_frame(c: np.ndarray, bore: np.ndarray, ref: np.ndarray) -> None:
    """c is a proper rotation with +z on the boresight and +x toward the reference: x . ref > 0, y . ref = 0."""
    gram = np.einsum("ik...,jk...->ij...", c, c)
    np.testing.assert_allclose(
        np.moveaxis(gram, (0, 1), (-2, -1)), np.broadcast_to(np.eye(3), (B, N, 3, 3)), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(np.moveaxis(c, (0, 1), (-2, -1))), 1.0, atol=1e-12)
    np.testing.assert_allclose(c[2], _unit(bore), atol=1e-12)
    assert ((c[0] * ref).sum(0) > 0).all()
    np.testing.assert_allclose((c[1] * ref).sum(0), 0.0, atol=1e-9 * np.abs(ref).max())


def test_frames_are_the_pointing_frames_of_the_modes():
    rng = np.random.default_rng(0)
    r = _unit(rng.normal(size=(3, B, N)))
    v = _unit(cross(r, rng.normal(size=(3, B, N))))
    sun, ecef = rng.normal(size=(3, B)), rng.normal(size=(3, B, N))
    ang = rng.uniform(0, 6.3, B)
    cos_t, sin_t, radius = np.cos(ang), np.sin(ang), np.full(N, 6.9e6)
    mode = rng.integers(0, 4, (B, N))
    bore, got = np.empty((3, B, N)), np.empty((3, 3, B, N))
    kp.boresights(mode, ecef, r, v, sun, cos_t, sin_t, radius, bore)
    kp.frames(mode, ecef, r, v, sun, cos_t, sin_t, radius, got)
    ref = np.where(mode == HILL, r, v)
    _assert_frame(got, bore, ref)
    assert np.array_equal(got, pointing_frame(bore, ref))  # the array form is the kernel's, broadcast
    nadir = np.empty((3, 3, B, N))  # nadir with the velocity reference: rows (v, -r x v, -r)
    kp.frames(np.zeros((B, N), dtype=np.int64), ecef, r, v, sun, cos_t, sin_t, radius, nadir)
    np.testing.assert_allclose(nadir, np.stack([v, cross(-r, v), -r]), atol=1e-12)
    hill = np.empty((3, 3, B, N))  # Hill frame: rows (r, v, r x v)
    kp.frames(np.full((B, N), HILL), ecef, r, v, sun, cos_t, sin_t, radius, hill)
    np.testing.assert_allclose(hill, np.stack([r, v, cross(r, v)]), atol=1e-12)
    parallel = np.empty((3, 3, B, N))  # reference along the boresight: x toward the fixed axis e_x or e_y
    kp.frames(np.zeros((B, N), dtype=np.int64), ecef, r, r, sun, cos_t, sin_t, radius, parallel)
    axis = np.where(np.abs(r[0]) < 0.9, np.array([1.0, 0, 0])[:, None, None], np.array([0, 1.0, 0])[:, None, None])
    _assert_frame(parallel, -r, axis)
    assert np.array_equal(pointing_frame(-r * radius, r), parallel)


def test_slew_attitude_turns_about_the_eigen_axis_and_the_wheels_hold_c_h_minus_i_omega():
    rng = np.random.default_rng(1)
    c0 = _dcms(rng)
    r = _unit(rng.normal(size=(3, B, N)))
    v = _unit(cross(r, rng.normal(size=(3, B, N))))
    sun, ecef, ang = rng.normal(size=(3, B)), rng.normal(size=(3, B, N)), rng.uniform(0, 6.3, B)
    geometry = (r, v, sun, np.cos(ang), np.sin(ang), np.full(N, 6.9e6))
    mode = rng.integers(0, 4, (B, N))
    frac = rng.uniform(-0.2, 1.2, (B, N))
    h, axis, inertia = rng.normal(size=(3, B, N)), rng.normal(size=(3, B, N)), rng.uniform(50, 150, (N, 3))
    peak, wheel_inertia = rng.uniform(0, 0.05, (B, N)), rng.uniform(0.1, 0.2, N)
    t, start, dur = np.zeros(B), -frac * 10.0, np.where(rng.uniform(size=(B, N)) < 0.2, 0.0, 10.0)
    got_frac = np.where(dur > 0, (t[:, None] - start) / np.where(dur > 0, dur, 1.0), 1.0)  # no slew: settled
    settled, att, wheel = np.empty((3, 3, B, N)), np.empty((3, 3, B, N)), np.empty((3, B, N))
    kp.attitude_and_wheels(
        mode, ecef, *geometry, c0, t, start, dur, h, peak, axis, inertia, wheel_inertia, settled, att, wheel
    )
    frames = np.empty((3, 3, B, N))
    kp.frames(mode, ecef, *geometry, frames)
    assert np.array_equal(settled, frames)  # the pointing of each mode
    trace_m1, v_axial = np.empty((B, N)), np.empty((3, B, N))
    kp.rotation_columns(c0.reshape(3, 3, -1), settled.reshape(3, 3, -1), trace_m1.reshape(-1), v_axial.reshape(3, -1))
    theta = kp.atan2(np.linalg.norm(v_axial, axis=0), trace_m1)
    moving = got_frac < 1.0
    assert (got_frac[dur == 0] == 1.0).all() and (got_frac < 1.0).sum() > B * N // 2  # slews and settled rows
    assert np.array_equal(att[:, :, ~moving], settled[:, :, ~moving])
    assert np.array_equal(att[:, :, got_frac <= 0], c0[:, :, got_frac <= 0])
    # the geodesic: fraction f of the way is f theta from the start and (1 - f) theta from the end
    full = np.arccos(np.clip((np.einsum("ik...,ik...->...", settled, c0) - 1) / 2, -1, 1))
    from_start = np.arccos(np.clip((np.einsum("ik...,ik...->...", att, c0) - 1) / 2, -1, 1))
    to_end = np.arccos(np.clip((np.einsum("ik...,ik...->...", settled, att) - 1) / 2, -1, 1))
    f = np.clip(got_frac, 0, 1)
    np.testing.assert_allclose(theta[moving], full[moving], atol=1e-7)
    np.testing.assert_allclose(from_start[moving], (f * full)[moving], atol=1e-7)
    np.testing.assert_allclose(to_end[moving], ((1 - f) * full)[moving], atol=1e-7)
    angle, eigen_axis = rotation_angle_axis(c0, settled)
    assert np.array_equal(theta[moving], angle[moving])
    whole = kp.partial_rotation(tuple(c0[:, :, 0, 0].reshape(-1)), *eigen_axis[:, 0, 0], 1.0, angle[0, 0])
    np.testing.assert_allclose(np.reshape(whole, (3, 3)), settled[:, :, 0, 0], atol=1e-12)  # the whole turn
    assert np.array_equal(att[:, :, moving], interpolate_attitude(c0, settled, got_frac)[:, :, moving])
    rate = np.where(moving, peak * axis, 0.0)
    want_w = ((att * h[None]).sum(1) - inertia.T[:, None, :] * rate) / wheel_inertia
    np.testing.assert_allclose(wheel, want_w, rtol=1e-12, atol=1e-12)


def test_slew_cores_follow_the_bang_coast_bang_profile():
    rng = np.random.default_rng(2)
    theta = np.concatenate([[0.0, 1e-12, 0.25, 0.2501], rng.uniform(0, np.pi, 300)])
    rate, accel = 0.05, 0.01  # triangular up to w^2 / alpha = 0.25 rad
    peak, total = peak_slew_rate(theta, rate, accel), slew_time_s(theta, rate, accel)
    tri = theta <= rate**2 / accel
    np.testing.assert_allclose(peak, np.where(tri, np.sqrt(theta * accel), rate), rtol=1e-15)
    np.testing.assert_allclose(total[tri], 2.0 * peak[tri] / accel, rtol=1e-12)  # theta = alpha (T / 2)^2
    np.testing.assert_allclose(theta, peak * (total - peak / accel), rtol=1e-12, atol=1e-18)  # area under w(t)
    assert slew.slew_time(0.25, rate, accel) == pytest.approx(10.0) and slew.slew_time(1.25, rate, accel) == 30.0
    # the time along the slew inverts the distance covered at time t of the profile
    t = rng.uniform(0, 1, theta.size) * total
    t_a = peak / accel
    dist = np.where(
        t < t_a,
        0.5 * accel * t**2,
        np.where(t < total - t_a, 0.5 * peak * t_a + peak * (t - t_a), theta - 0.5 * accel * (total - t) ** 2),
    )
    along = time_along_slew_s(dist, theta, rate, accel, peak, total)
    np.testing.assert_allclose(along[theta > 1e-6], t[theta > 1e-6], rtol=1e-6, atol=1e-6)
    assert np.array_equal(
        along,
        [
            slew.time_along(*a)
            for a in zip(dist, theta, [rate] * theta.size, [accel] * theta.size, peak, total, strict=True)
        ],
    )
    assert np.array_equal(time_along_slew_s(theta, theta, rate, accel), total)
    assert time_along_slew_s(np.array([-1.0]), np.array([1.0]), rate, accel)[0] == 0.0
    # the image comes once theta - tolerance is turned, or that fraction of a longer momentum-limited slew
    tol, transfer = 0.01, rng.uniform(0, 200, theta.size)
    ready = image_ready_s(theta, tol, rate, accel, transfer, peak, total)
    beyond = theta - tol
    want = np.maximum(time_along_slew_s(beyond, theta, rate, accel), transfer * beyond / np.maximum(theta, 1e-300))
    assert np.array_equal(ready, np.where(beyond > 0, want, 0.0))
    assert slew.image_ready(0.005, tol, rate, accel, 100.0, 0.0, 0.0) == 0.0
    assert slew.image_ready(1.01, tol, rate, accel, 1000.0, rate, 30.2) == pytest.approx(1000.0 / 1.01)


def test_momentum_excursion_is_the_total_variation_of_each_wheel_component():
    rng = np.random.default_rng(3)
    h, axis = rng.normal(size=(3, 200)) * 20, _unit(rng.normal(size=(3, 200)))
    theta = rng.uniform(0, np.pi, 200)
    perp, side = h - (axis[0] * h[0] + axis[1] * h[1] + axis[2] * h[2]) * axis, -cross(axis, h)
    got = np.array(
        [
            max(slew.excursion(perp[r, k], side[r, k], theta[k], np.cos(theta[k]), np.sin(theta[k])) for r in range(3))
            for k in range(200)
        ]
    )
    phi = np.linspace(0.0, 1.0, 20001)[:, None] * theta  # the body components sampled along the slew
    path = np.cos(phi)[:, None] * perp + np.sin(phi)[:, None] * side
    sampled = np.abs(np.diff(path, axis=0)).sum(0).max(0)
    np.testing.assert_allclose(got, sampled, rtol=1e-6)
    assert np.array_equal(got / 0.2, momentum_transfer_time_s(h, axis, theta, 0.2))
    assert momentum_transfer_time_s(np.zeros((3, 1)), axis[:, :1], theta[:1], 0.2)[0] == 0.0


J = 0.15  # wheel spin inertia [kg m^2]


@pytest.mark.parametrize(("m2e", "brake_j"), [(0.0, 0.0), (0.3, -0.3 * 750.0), (-1.0, 750.0 / 0.5)])
def test_wheel_energy_cores_by_hand(m2e, brake_j):
    ke = slew.kinetic(100.0, J)  # 0 -> 100 rad/s: 750 J of kinetic energy, 1500 J at e2m = 0.5
    assert ke == pytest.approx(750.0)
    assert slew.stretch_energy(0.0, ke, 0.5, m2e, 0.0) == pytest.approx(1500.0)
    assert slew.stretch_energy(ke, 0.0, 0.5, m2e, 0.0) == pytest.approx(brake_j)
    # a 100 J limit cycle on top of a 40 J gain: G = 70 J, L = 30 J
    loss = 30.0 / 0.5 if m2e < 0 else -m2e * 30.0
    assert slew.stretch_energy(10.0, 50.0, 0.5, m2e, 100.0) == pytest.approx(70.0 / 0.5 + loss)
    assert slew.duty_shift(10.0, 50.0, 0.5, m2e) == pytest.approx(0.0 if m2e < 0 else 20.0 * (2.0 + m2e))
    assert slew.dither(-300.0, 0.2, 50.0, 10.0) == pytest.approx(0.2 * 10.0 * 300.0)  # |Omega| >= A
    assert slew.dither(30.0, 0.2, 50.0, 10.0) == pytest.approx(0.2 * 10.0 * (50.0**2 + 30.0**2) / 100.0)
    assert slew.dither(0.0, 0.2, 0.0, 10.0) == 0.0
    knots = [np.array([[0.0], [100.0], [-100.0]]), np.array([[100.0], [0.0], [100.0]])]
    per_wheel = path_energy_j(knots, J, 0.5, m2e, per_wheel=True)[:, 0]
    np.testing.assert_allclose(per_wheel, [1500.0, brake_j, 0.0], atol=1e-9)


def test_wheel_energy_arrays_are_the_cores_broadcast():
    rng = np.random.default_rng(4)
    w = rng.uniform(-400, 400, (4, 3, 50))
    e2m, m2e = rng.uniform(0.3, 0.9, 50), rng.uniform(-1, 1, 50)
    ke = [kinetic_energy_j(k, J) for k in w]
    dither = dither_activity_j(w[0], 0.2, rng.uniform(0, 300, (3, 1)), rng.uniform(0, 60, 50))
    per_wheel = wheel_energy_j(ke[0], ke[1], e2m, m2e, dither)
    for r, k in [(0, 0), (1, 7), (2, 49)]:
        assert ke[1][r, k] == slew.kinetic(w[1, r, k], J)
        assert per_wheel[r, k] == slew.stretch_energy(ke[0][r, k], ke[1][r, k], e2m[k], m2e[k], dither[r, k])
    np.testing.assert_allclose(motor_energy_j(ke[0], ke[1], e2m, m2e, dither), per_wheel.sum(0), rtol=1e-12)
    shift = duty_shift_energy_j(ke[0], ke[3], e2m, m2e)
    np.testing.assert_allclose(shift, np.where(m2e < 0, 0.0, (ke[3] - ke[0]) * (1 / e2m + m2e) / 2), rtol=1e-12)


def test_tracking_energy_moves_the_wheels_to_the_settled_speeds_under_the_limit_cycle():
    rng = np.random.default_rng(5)
    settled, h, ref = _dcms(rng), rng.normal(size=(3, B, N)) * 30, rng.uniform(-300, 300, (3, B, N))
    dt, jw = rng.uniform(0, 60, B), np.full(N, J)
    hold_u, hold_a = np.full((N, 3), 0.2), rng.uniform(0, 50, (N, 3))
    hold_low, band = rng.uniform(0.5, 1.0, (N, 3)), np.array([[300.0, 400.0]] * N)  # norms spread over the band
    e2m, m2e = np.full(N, 0.5), np.zeros(N)
    got, ref0 = np.empty((B, N)), ref.copy()
    kpw.tracking_energy(settled, h, ref, dt, jw, hold_u, hold_a, hold_low, band, e2m, m2e, got)
    w_set = (settled[:, 0] * h[0] + settled[:, 1] * h[1] + settled[:, 2] * h[2]) / jw
    mean = 0.5 * (ref0 + w_set)
    fraction = limit_cycle_torque_fraction(hold_low.T[:, None, :], np.linalg.norm(mean, axis=0), band)
    assert fraction.min() < 0.99 and (fraction == 1.0).any()
    torque = hold_u.T[:, None, :] * fraction
    dither = dither_activity_j(mean, torque, hold_a.T[:, None, :], dt[:, None])
    want = motor_energy_j(kinetic_energy_j(ref0, jw), kinetic_energy_j(w_set, jw), e2m, m2e, dither)
    np.testing.assert_allclose(got, want, rtol=1e-13)
    assert np.array_equal(ref, w_set)
    # by hand, m2e = 0: each wheel pays (max(D, |dKE|) + dKE) / 2 / e2m
    d_ke = 0.5 * J * (w_set**2 - ref0**2)
    w = np.abs(mean)
    a = hold_a.T[:, None, :]
    d = torque * dt[:, None] * np.where(w >= a, w, (a**2 + w**2) / (2 * a))
    np.testing.assert_allclose(got, ((np.maximum(d, np.abs(d_ke)) + d_ke) / 2 / 0.5).sum(0), rtol=1e-10)


def test_geometry_pass_equals_the_ephemeris_functions_bit_for_bit():
    """The per-env geometry kernel is sun_position, earth_rotation_angle and solar_flux_scale evaluated
    in one pass: the same numbers to the last bit, at times through a year."""
    from sim import VectorConstellation
    from sim.ephemeris import earth_rotation_angle, solar_flux_scale, sun_position
    from sim.orbit import eci_state_components

    env = VectorConstellation("cluster", num_envs=2, seed=0)
    t = np.array([0.0, 0.5, 1234.5678, 5700.0, 86400.0 * 91.3, 86400.0 * 200.7])
    geo = env._geometry_at(t)
    sun, distance = sun_position(env.jd0 + t / 86400.0, env.pole_frame)
    theta = earth_rotation_angle(env.theta0, t)
    np.testing.assert_array_equal(geo.sun[:, :, 0], sun.T)
    np.testing.assert_array_equal(geo.theta[:, 0], theta)
    np.testing.assert_array_equal(geo.cos_theta[:, 0], np.cos(theta))
    np.testing.assert_array_equal(geo.sin_theta[:, 0], np.sin(theta))
    np.testing.assert_array_equal(geo.flux_scale[:, 0], solar_flux_scale(distance))
    assert 0.96 < geo.flux_scale.min() < 0.97 < 1.03 < geo.flux_scale.max() < 1.04  # July and January
    # inside an episode the shared-rate states are the direct form to CommonRateStates.applies' 1e-6 rad
    r_hat, v_hat = eci_state_components(env._params, t[:4, None])
    np.testing.assert_allclose(geo.r_hat[:, :4], r_hat, rtol=0, atol=1e-6)
    np.testing.assert_allclose(geo.v_hat[:, :4], v_hat, rtol=0, atol=1e-6)
