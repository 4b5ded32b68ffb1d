"""The closed-loop slew of BSK-RL's attitude flight software, integrated: Basilisk's guidance, MRP steering
law, ``rateServoFullNonlinear`` rate servo and reaction wheels that saturate at u_max, from rest.

Where the wheels store much momentum, each degree the body turns re-points it, and the servo's gyroscopic
feed-forward (omega* x H, with |H| up to ~45 N m s at 5000 rpm against u_max = 0.2 N m) saturates every wheel
for most of the slew; the eigen-axis bound of :func:`sim.attitude.momentum_transfer_time_s` (each wheel at
u_max along the shortest path to the whole frame) then says little about what the clipped control law
achieves (a 62 deg slew from (3000, -3000, 3000) rpm: 112 s by the bound; in Basilisk 2.12.1 242 s to a
whole frame, 83 s for the boresight alone). This module integrates that loop:

- kinematics and dynamics (Schaub & Junkins, Analytical Mechanics of Space Systems, Eq. 3.165 and
  Sec. 4.5): sigma' = B(sigma) omega / 4 (MRP), I omega' = -omega x H - u and J_s (omega_i + Omega_i)' = u_i
  with H = I omega + J_s (omega + Omega) (three wheels on the body axes, Basilisk's balanced-wheel model);
- guidance: a whole frame fixed in inertial space (``inertial3D``-like; BSK-RL's Hill-frame downlink), or
  body +z pointed at a fixed direction (``locationPointing`` then ``attTrackingError``, as BSK-RL points
  the imager at a target and the panel at the Sun): the error is the smallest rotation of +z onto it, its
  rate the finite difference over the step plus the body rate about the direction
  (``useBoresightRateDamping``), the reference rate the body rate less that;
- flight software (Basilisk ``mrpSteering``, ``rateServoFullNonlinear``, ``rwMotorTorque``; BSK-RL's
  gains K1 = 0.25, K3 = 3, omega_max = 3 deg/s, P = 150 N m s, Ki = 5, integral limit 2 / Ki x 0.1):
  every control step the commanded rate omega*_i = -(2 omega_max / pi) atan(pi / (2 omega_max)
  (K1 sigma_i + K3 sigma_i^3)) and its body derivative omega*', the servo torque
  u = P (omega_B/R - omega*) + Ki z - (omega* + omega_R/N) x H - I (omega*' - omega x omega_R/N) (z: the
  integrated rate error, each component clipped to the limit) held for the step and clipped per wheel to
  +-u_max (Basilisk's ``ReactionWheelStateEffector``), the dynamics integrated over the step with one RK4
  step (Basilisk's default integrator at BSK-RL's 1 s ``sim_rate``); MRPs switch to the shadow set at
  |sigma| > 1.

Checked against Basilisk itself (``eomarl crosscheck slew``, results/crosscheck/slew.json): the time to
the tolerance agrees within a few control steps from resting and from fast wheels, for both guidances.
"""

from __future__ import annotations

import numpy as np
from numba import njit

INTEGRAL_LIMIT_FACTOR = 0.2
"""BSK-RL's servo integral limit is 2 / Ki x 0.1 = this / Ki [rad]."""


@njit(cache=True, error_model="numpy")
def _b_times(s0, s1, s2, v0, v1, v2):
    """B(s) v / 4 for the MRP s: the MRP rate of body rate v (Schaub & Junkins Eq. 3.165)."""
    a = 1.0 - (s0 * s0 + s1 * s1 + s2 * s2)
    return (
        0.25 * ((a + 2.0 * s0 * s0) * v0 + 2.0 * (s0 * s1 - s2) * v1 + 2.0 * (s0 * s2 + s1) * v2),
        0.25 * (2.0 * (s1 * s0 + s2) * v0 + (a + 2.0 * s1 * s1) * v1 + 2.0 * (s1 * s2 - s0) * v2),
        0.25 * (2.0 * (s2 * s0 - s1) * v0 + 2.0 * (s2 * s1 + s0) * v1 + (a + 2.0 * s2 * s2) * v2),
    )


@njit(cache=True, error_model="numpy")
def _derivatives(s0, s1, s2, w0, w1, w2, o0, o1, o2, u0, u1, u2, i0, i1, i2, js, r0, r1, r2, rj):
    """Rates of (sigma, omega, Omega) under the wheel torques u [N m] (held), a 9-tuple; ``r0..r2``, ``rj``:
    the reciprocals of the inertias and of the wheel spin inertia."""
    ds0, ds1, ds2 = _b_times(s0, s1, s2, w0, w1, w2)
    h0, h1, h2 = i0 * w0 + js * (w0 + o0), i1 * w1 + js * (w1 + o1), i2 * w2 + js * (w2 + o2)
    dw0 = -(w1 * h2 - w2 * h1 + u0) * r0
    dw1 = -(w2 * h0 - w0 * h2 + u1) * r1
    dw2 = -(w0 * h1 - w1 * h0 + u2) * r2
    return ds0, ds1, ds2, dw0, dw1, dw2, u0 * rj - dw0, u1 * rj - dw1, u2 * rj - dw2


@njit(cache=True, error_model="numpy")
def _steering(s, k1, k3, w_max):
    """MRP steering: the commanded rate omega*_i and its body derivative for one component ``s`` given
    the MRP rate factor later (returns omega*_i and d omega*_i / d sigma_i)."""
    c = 0.5 * np.pi / w_max
    x = c * (k1 * s + k3 * s * s * s)
    return -np.arctan(x) / c, -(3.0 * k3 * s * s + k1) / (x * x + 1.0)


@njit(cache=True, error_model="numpy")
def boresight_turn(c_from, c_to):
    """The smallest rotation (angle [rad], unit axis in the ``c_from`` body frame) that turns body +z (the
    boresight of :func:`sim.kernels.pointing.frame`) of DCM ``c_from`` onto that of ``c_to`` (9-tuples, rows):
    the error Basilisk's ``locationPointing`` steers out (it leaves the rotation about the boresight free)."""
    t6, t7, t8 = c_to[6], c_to[7], c_to[8]
    bx = c_from[0] * t6 + c_from[1] * t7 + c_from[2] * t8
    by = c_from[3] * t6 + c_from[4] * t7 + c_from[5] * t8
    bz = c_from[6] * t6 + c_from[7] * t7 + c_from[8] * t8
    length = np.sqrt(bx * bx + by * by)  # |z x b|, z x b = (-by, bx, 0)
    if length < 1e-12:
        return (0.0 if bz > 0.0 else np.pi), 1.0, 0.0, 0.0
    return np.arctan2(length, bz), -by / length, bx / length, 0.0


@njit(cache=True, error_model="numpy")
def _dcm(s0, s1, s2):
    """DCM (9-tuple, rows) of the MRP s (Schaub & Junkins Eq. 3.152)."""
    ss = s0 * s0 + s1 * s1 + s2 * s2
    f = 1.0 / ((1.0 + ss) * (1.0 + ss))
    a = 1.0 - ss
    return (
        (4.0 * (s0 * s0 - s1 * s1 - s2 * s2) + a * a) * f,
        (8.0 * s0 * s1 + 4.0 * s2 * a) * f,
        (8.0 * s0 * s2 - 4.0 * s1 * a) * f,
        (8.0 * s1 * s0 - 4.0 * s2 * a) * f,
        (4.0 * (-s0 * s0 + s1 * s1 - s2 * s2) + a * a) * f,
        (8.0 * s1 * s2 + 4.0 * s0 * a) * f,
        (8.0 * s2 * s0 + 4.0 * s1 * a) * f,
        (8.0 * s2 * s1 - 4.0 * s0 * a) * f,
        (4.0 * (-s0 * s0 - s1 * s1 + s2 * s2) + a * a) * f,
    )


@njit(cache=True, error_model="numpy")
def _rate_of(s0, s1, s2, d0, d1, d2):
    """The body rate 4 B(s)^-1 d of the MRP rate d (B^-1 = B^T / (1 + |s|^2)^2)."""
    ss = s0 * s0 + s1 * s1 + s2 * s2
    a = 1.0 - ss
    f = 4.0 / ((1.0 + ss) * (1.0 + ss))
    return (
        f * ((a + 2.0 * s0 * s0) * d0 + 2.0 * (s1 * s0 + s2) * d1 + 2.0 * (s2 * s0 - s1) * d2),
        f * (2.0 * (s0 * s1 - s2) * d0 + (a + 2.0 * s1 * s1) * d1 + 2.0 * (s2 * s1 + s0) * d2),
        f * (2.0 * (s0 * s2 + s1) * d0 + 2.0 * (s1 * s2 - s0) * d1 + (a + 2.0 * s2 * s2) * d2),
    )


NO_TRACK = (0.0,) * 16
"""The ``track`` argument of :func:`ready_time` for a direction fixed in inertial space."""


@njit(cache=True, error_model="numpy")
def target_track(c_now, r, v, ecef, cos_t, sin_t, radius, mean_motion, earth_radius, earth_rate):
    """The ``track`` of :func:`ready_time` for a ground target, in the body frame ``c_now`` (9-tuple, rows)
    at the slew's start: the target's position [m] (from its ECEF unit vector ``ecef`` and the Earth angle's
    cosine and sine), the Earth's axis, the satellite's unit position ``r`` and velocity ``v``, orbit radius
    [m], mean motion [rad/s], the Earth's rotation rate [rad/s] (circular orbit, the inertial z axis the
    pole)."""
    x, y, z = ecef
    tx, ty, tz = (cos_t * x - sin_t * y) * earth_radius, (sin_t * x + cos_t * y) * earth_radius, z * earth_radius

    def body(a0, a1, a2):
        return (
            c_now[0] * a0 + c_now[1] * a1 + c_now[2] * a2,
            c_now[3] * a0 + c_now[4] * a1 + c_now[5] * a2,
            c_now[6] * a0 + c_now[7] * a1 + c_now[8] * a2,
        )

    t = body(tx, ty, tz)
    k = body(0.0, 0.0, 1.0)
    rb = body(r[0], r[1], r[2])
    vb = body(v[0], v[1], v[2])
    return (1.0, t[0], t[1], t[2], k[0], k[1], k[2], rb[0], rb[1], rb[2], vb[0], vb[1], vb[2], radius, mean_motion,
            earth_rate)  # fmt: skip


@njit(cache=True, error_model="numpy")
def track_step(track, dt):
    """Cosine and sine of the Earth's and of the orbit's turn over one control step ``dt`` [s] (the loop
    advances the target and the satellite by them, no trigonometry per step)."""
    return np.cos(track[15] * dt), np.sin(track[15] * dt), np.cos(track[14] * dt), np.sin(track[14] * dt)


@njit(cache=True, error_model="numpy")
def track_direction(track, px, py, pz, cu, su):
    """Unit direction (start body frame) from the satellite to the target at ``(px, py, pz)`` [m], the
    satellite at orbit angle (cosine ``cu``, sine ``su``) past its start along its circular orbit."""
    r = track[13]
    dx = px - r * (cu * track[7] + su * track[10])
    dy = py - r * (cu * track[8] + su * track[11])
    dz = pz - r * (cu * track[9] + su * track[12])
    m = np.maximum(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-300)
    return dx / m, dy / m, dz / m


@njit(cache=True, error_model="numpy")
def track_advance(track, px, py, pz, cu, su, ce, se, cn, sn):
    """The target turned with the Earth about its axis (Rodrigues, cosine ``ce``, sine ``se``) and the
    satellite's orbit angle advanced (``cn``, ``sn``) by one control step."""
    k0, k1, k2 = track[4], track[5], track[6]
    kp = k0 * px + k1 * py + k2 * pz
    qx = ce * px + se * (k1 * pz - k2 * py) + (1.0 - ce) * kp * k0
    qy = ce * py + se * (k2 * px - k0 * pz) + (1.0 - ce) * kp * k1
    qz = ce * pz + se * (k0 * py - k1 * px) + (1.0 - ce) * kp * k2
    return qx, qy, qz, cu * cn - su * sn, su * cn + cu * sn


@njit(cache=True, error_model="numpy")
def ready_time(
    boresight, theta, a0, a1, a2, h0, h1, h2, i0, i1, i2, js, u_max, k1, k3, w_max, p, ki, dt, tolerance, horizon,
    track,
):  # fmt: skip
    """Time [s] after a slew from rest through ``theta`` [rad] about the unit body axis ``a`` at which the
    pointing error is first inside ``tolerance`` [rad] on a control step (``dt`` [s]); +inf where it is not
    within ``horizon`` [s].

    ``boresight`` False: the reference is that rotated frame, fixed in inertial space (Basilisk's
    ``inertial3D`` / ``hillPoint`` guidance), the error its whole rotation. True: only body +z is pointed,
    at the direction the rotation takes it to (``a`` perpendicular to z; Basilisk's ``locationPointing`` as
    BSK-RL runs it, before ``attTrackingError``): the error is the smallest rotation of +z onto it, its rate
    the finite difference of that error over the step (zero on the first), plus the body rate about the
    direction (``useBoresightRateDamping``), and the reference rate is the body rate less that. ``track``
    (:func:`target_track`, boresight only): the direction follows a ground target as the satellite flies
    and the Earth turns; :data:`NO_TRACK`: it stays fixed in inertial space.
    ``h``: the wheels' momentum at the start, body frame [N m s]; ``i``: principal inertia [kg m^2]; ``js``
    wheel spin inertia [kg m^2]; ``u_max`` [N m]; the gains as in the module docstring (``w_max`` [rad/s],
    ``p`` [N m s], ``ki`` [N m])."""
    if boresight:  # attitude relative to the start; the direction to point at, start body frame
        s0, s1, s2 = 0.0, 0.0, 0.0
        st = np.sin(theta)
        x0, x1, x2 = st * a1, -st * a0, np.cos(theta)  # cos(theta) z + sin(theta) a x z
    else:  # sigma_B/R: the rotation from the reference back to the body
        q = -np.tan(0.25 * theta)
        s0, s1, s2 = q * a0, q * a1, q * a2
        x0, x1, x2 = 0.0, 0.0, 1.0
    w0, w1, w2 = 0.0, 0.0, 0.0
    o0, o1, o2 = h0 / js, h1 / js, h2 / js
    r_i0, r_i1, r_i2, r_js = 1.0 / i0, 1.0 / i1, 1.0 / i2, 1.0 / js
    z0, z1, z2 = 0.0, 0.0, 0.0
    old0, old1, old2 = 0.0, 0.0, 0.0
    tracking = boresight and track[0] > 0.0
    px, py, pz, cu, su = track[1], track[2], track[3], 1.0, 0.0  # the target, the satellite's orbit angle
    ce, se, cn, sn = track_step(track, dt)
    z_lim = INTEGRAL_LIMIT_FACTOR / ki if ki > 0.0 else 0.0
    inside = np.tan(0.25 * tolerance)
    steps = int(np.ceil(horizon / dt))
    for k in range(steps):
        ss = s0 * s0 + s1 * s1 + s2 * s2
        if ss > 1.0:  # shadow set
            s0, s1, s2, ss = -s0 / ss, -s1 / ss, -s2 / ss, 1.0 / ss
        # guidance: the error g = sigma_B/R, the error rate (r0, r1, r2) and the reference rate n = omega_R/N
        if boresight:
            if tracking:
                x0, x1, x2 = track_direction(track, px, py, pz, cu, su)
                px, py, pz, cu, su = track_advance(track, px, py, pz, cu, su, ce, se, cn, sn)
            c = _dcm(s0, s1, s2)
            r0 = c[0] * x0 + c[1] * x1 + c[2] * x2
            r1 = c[3] * x0 + c[4] * x1 + c[5] * x2
            r2 = c[6] * x0 + c[7] * x1 + c[8] * x2
            off = np.sqrt(r0 * r0 + r1 * r1)  # |z x r| = sin(phi), z x r = (-r1, r0, 0), cos(phi) = r2
            q = 0.0
            if off > 1e-12:  # -tan(phi / 4) / sin(phi) from the half angle: tan(phi/4) = sin(phi/2) / (1 + cos(phi/2))
                if r2 >= 0.0:
                    ch = np.sqrt(0.5 * (1.0 + r2))
                    sh = 0.5 * off / ch
                else:
                    sh = np.sqrt(0.5 * (1.0 - r2))
                    ch = 0.5 * off / sh
                q = -sh / (1.0 + ch) / off
            g0, g1, g2 = -r1 * q, r0 * q, 0.0
            e0, e1, e2 = 0.0, 0.0, 0.0
            if k > 0:
                e0, e1, e2 = _rate_of(g0, g1, g2, (g0 - old0) / dt, (g1 - old1) / dt, (g2 - old2) / dt)
            old0, old1, old2 = g0, g1, g2
            along = w0 * r0 + w1 * r1 + w2 * r2
            e0, e1, e2 = e0 + along * r0, e1 + along * r1, e2 + along * r2
            n0, n1, n2 = w0 - e0, w1 - e1, w2 - e2
        else:
            g0, g1, g2 = s0, s1, s2
            e0, e1, e2 = w0, w1, w2
            n0, n1, n2 = 0.0, 0.0, 0.0
        gg = g0 * g0 + g1 * g1 + g2 * g2
        if gg < inside * inside:
            return k * dt
        c0, f0 = _steering(g0, k1, k3, w_max)
        c1, f1 = _steering(g1, k1, k3, w_max)
        c2, f2 = _steering(g2, k1, k3, w_max)
        p0, p1, p2 = _b_times(g0, g1, g2, c0, c1, c2)
        p0, p1, p2 = f0 * p0, f1 * p1, f2 * p2  # omega*', the body derivative of the commanded rate
        e0, e1, e2 = e0 - c0, e1 - c1, e2 - c2  # rate error omega_B/R - omega*
        if k > 0 and ki > 0.0:  # the servo's first call integrates nothing (dt = 0)
            z0, z1, z2 = z0 + dt * e0, z1 + dt * e1, z2 + dt * e2
            z0 = z0 * z_lim / np.abs(z0) if np.abs(z0) > z_lim else z0
            z1 = z1 * z_lim / np.abs(z1) if np.abs(z1) > z_lim else z1
            z2 = z2 * z_lim / np.abs(z2) if np.abs(z2) > z_lim else z2
        hb0, hb1, hb2 = i0 * w0 + js * (w0 + o0), i1 * w1 + js * (w1 + o1), i2 * w2 + js * (w2 + o2)
        c0, c1, c2 = c0 + n0, c1 + n1, c2 + n2  # omega* relative to inertial space
        # rateServoFullNonlinear: P de + Ki z - omega* x H - I (omega*' - omega x omega_R/N)
        u0 = p * e0 + ki * z0 - (c1 * hb2 - c2 * hb1) - i0 * (p0 - (w1 * n2 - w2 * n1))
        u1 = p * e1 + ki * z1 - (c2 * hb0 - c0 * hb2) - i1 * (p1 - (w2 * n0 - w0 * n2))
        u2 = p * e2 + ki * z2 - (c0 * hb1 - c1 * hb0) - i2 * (p2 - (w0 * n1 - w1 * n0))
        u0, u1, u2 = min(max(u0, -u_max), u_max), min(max(u1, -u_max), u_max), min(max(u2, -u_max), u_max)
        # one RK4 step with the torques held
        d1 = _derivatives(s0, s1, s2, w0, w1, w2, o0, o1, o2, u0, u1, u2, i0, i1, i2, js, r_i0, r_i1, r_i2, r_js)
        hd = 0.5 * dt
        d2 = _derivatives(
            s0 + hd * d1[0], s1 + hd * d1[1], s2 + hd * d1[2], w0 + hd * d1[3], w1 + hd * d1[4], w2 + hd * d1[5],
            o0 + hd * d1[6], o1 + hd * d1[7], o2 + hd * d1[8], u0, u1, u2, i0, i1, i2, js, r_i0, r_i1, r_i2,
            r_js,
        )  # fmt: skip
        d3 = _derivatives(
            s0 + hd * d2[0], s1 + hd * d2[1], s2 + hd * d2[2], w0 + hd * d2[3], w1 + hd * d2[4], w2 + hd * d2[5],
            o0 + hd * d2[6], o1 + hd * d2[7], o2 + hd * d2[8], u0, u1, u2, i0, i1, i2, js, r_i0, r_i1, r_i2,
            r_js,
        )  # fmt: skip
        d4 = _derivatives(
            s0 + dt * d3[0], s1 + dt * d3[1], s2 + dt * d3[2], w0 + dt * d3[3], w1 + dt * d3[4], w2 + dt * d3[5],
            o0 + dt * d3[6], o1 + dt * d3[7], o2 + dt * d3[8], u0, u1, u2, i0, i1, i2, js, r_i0, r_i1, r_i2,
            r_js,
        )  # fmt: skip
        f = dt / 6.0
        s0 += f * (d1[0] + 2.0 * d2[0] + 2.0 * d3[0] + d4[0])
        s1 += f * (d1[1] + 2.0 * d2[1] + 2.0 * d3[1] + d4[1])
        s2 += f * (d1[2] + 2.0 * d2[2] + 2.0 * d3[2] + d4[2])
        w0 += f * (d1[3] + 2.0 * d2[3] + 2.0 * d3[3] + d4[3])
        w1 += f * (d1[4] + 2.0 * d2[4] + 2.0 * d3[4] + d4[4])
        w2 += f * (d1[5] + 2.0 * d2[5] + 2.0 * d3[5] + d4[5])
        o0 += f * (d1[6] + 2.0 * d2[6] + 2.0 * d3[6] + d4[6])
        o1 += f * (d1[7] + 2.0 * d2[7] + 2.0 * d3[7] + d4[7])
        o2 += f * (d1[8] + 2.0 * d2[8] + 2.0 * d3[8] + d4[8])
    return np.inf
