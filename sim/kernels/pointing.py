"""Pointing kernels: boresights, pointing frames and the attitude along an eigen-axis slew.

The scalar cores of :func:`sim.attitude.pointing_frame`, :meth:`sim.frames.FramesMixin._boresight` and
:func:`sim.attitude.interpolate_attitude` (their docstrings give the model and the references), and the
loops over (env, satellite) built from them. DCMs are component-first, (3, 3, B, N), ``C[i]`` = body
axis i in inertial components; vectors (3, B, N).
"""

from __future__ import annotations

import numpy as np
from numba import njit, vectorize

from sim.constants import R_EARTH_M

NADIR, TARGET, SUN, HILL = 0, 1, 2, 3  # the pointing modes (sim.attitude re-exports them, documented)


@vectorize(["float64(float64, float64)"], cache=True)
def atan2(y, x):
    """atan2(y, x) [rad] elementwise as the kernels evaluate it (libm's, whatever numpy's vector loop of the
    machine is): the array forms of :mod:`sim.attitude` use it, so they agree with the kernels bit for bit."""
    return np.arctan2(y, x)


@njit(cache=True, error_model="numpy")
def boresight(mode, r, v, sun, ecef, cos_t, sin_t, radius):
    """Imager boresight (not normalised) in ``mode`` from the unit position ``r``, velocity ``v``, Sun
    ``sun`` and the target's ECEF unit vector ``ecef`` (3-tuples). Helpers take and return scalars and
    tuples (an array argument in a helper costs numba ~100 ns per call)."""
    rx, ry, rz = r[0] * radius, r[1] * radius, r[2] * radius
    if mode == NADIR:
        return -rx, -ry, -rz
    if mode == SUN:
        return -sun[0], -sun[1], -sun[2]
    if mode == HILL:  # the orbit normal r x v
        return r[1] * v[2] - r[2] * v[1], r[2] * v[0] - r[0] * v[2], r[0] * v[1] - r[1] * v[0]
    x, y, z = ecef
    return (cos_t * x - sin_t * y) * R_EARTH_M - rx, (sin_t * x + cos_t * y) * R_EARTH_M - ry, z * R_EARTH_M - rz


@njit(cache=True, error_model="numpy")
def frame(b, ref):
    """DCM rows (x, y, z), a 9-tuple, with +z along the boresight ``b`` and +x toward ``ref`` (a fixed
    inertial axis where the two are nearly parallel)."""
    bx, by, bz = b
    rx, ry, rz = ref
    m = np.maximum(np.sqrt(bx * bx + by * by + bz * bz), 1e-300)
    zx, zy, zz = bx / m, by / m, bz / m
    d = rx * zx + ry * zy + rz * zz
    fx, fy, fz = rx - d * zx, ry - d * zy, rz - d * zz
    length = np.sqrt(fx * fx + fy * fy + fz * fz)
    if length < 1e-6:  # rare: reference along the boresight
        use_x = np.abs(zx) < 0.9
        ax, ay = (1.0, 0.0) if use_x else (0.0, 1.0)
        d = ax * zx + ay * zy + 0.0 * zz
        fx, fy, fz = ax - d * zx, ay - d * zy, 0.0 - d * zz
        length = np.sqrt(fx * fx + fy * fy + fz * fz)
    m = np.maximum(length, 1e-300)
    xx, xy, xz = fx / m, fy / m, fz / m
    return xx, xy, xz, zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx, zx, zy, zz


@njit(cache=True, error_model="numpy")
def mode_frame(mode, r, v, sun, ecef, cos_t, sin_t, radius):
    """The pointing DCM (9-tuple, rows) of ``mode``: body x toward the velocity, except in HILL, where it
    is radial (y along-track)."""
    return frame(boresight(mode, r, v, sun, ecef, cos_t, sin_t, radius), r if mode == HILL else v)


@njit(cache=True, error_model="numpy")
def relative_rotation(c_from, c_to):
    """tr R - 1 and the axial vector (R23 - R32, R31 - R13, R12 - R21) of R = C_to C_from^T (9-tuples)."""

    f0, f1, f2, f3, f4, f5, f6, f7, f8 = c_from
    t0, t1, t2, t3, t4, t5, t6, t7, t8 = c_to
    # rel(p, q) = C_to[p] . C_from[q]
    r00 = t0 * f0 + t1 * f1 + t2 * f2
    r11 = t3 * f3 + t4 * f4 + t5 * f5
    r22 = t6 * f6 + t7 * f7 + t8 * f8
    r12, r21 = t3 * f6 + t4 * f7 + t5 * f8, t6 * f3 + t7 * f4 + t8 * f5
    r20, r02 = t6 * f0 + t7 * f1 + t8 * f2, t0 * f6 + t1 * f7 + t2 * f8
    r01, r10 = t0 * f3 + t1 * f4 + t2 * f5, t3 * f0 + t4 * f1 + t5 * f2
    trace = r00 + r11 + r22
    return trace - 1.0, r12 - r21, r20 - r02, r01 - r10


@njit(cache=True, error_model="numpy")
def vec_at(a, e, i):
    """(a[0, e, i], a[1, e, i], a[2, e, i])."""
    return a[0, e, i], a[1, e, i], a[2, e, i]


@njit(cache=True, error_model="numpy")
def dcm_at(c, e, i):
    """The DCM c[:, :, e, i] as a 9-tuple of rows."""
    return (
        c[0, 0, e, i], c[0, 1, e, i], c[0, 2, e, i],
        c[1, 0, e, i], c[1, 1, e, i], c[1, 2, e, i],
        c[2, 0, e, i], c[2, 1, e, i], c[2, 2, e, i],
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def put_dcm(c, e, i, m):
    """Write the 9-tuple of rows ``m`` into c[:, :, e, i]."""
    c[0, 0, e, i], c[0, 1, e, i], c[0, 2, e, i] = m[0], m[1], m[2]
    c[1, 0, e, i], c[1, 1, e, i], c[1, 2, e, i] = m[3], m[4], m[5]
    c[2, 0, e, i], c[2, 1, e, i], c[2, 2, e, i] = m[6], m[7], m[8]


@njit(cache=True, error_model="numpy")
def partial_rotation(c, a0, a1, a2, fraction, theta):
    """R(phi) C (9-tuple, rows) for the DCM ``c`` (9-tuple) turned through phi = ``fraction`` (clipped to
    [0, 1]) x ``theta`` [rad] about the unit axis (a0, a1, a2):
    R(phi) = cos(phi) I + (1 - cos(phi)) a a^T - sin(phi) [a x] (Schaub & Junkins Eq. 3.60), formed
    column by column from C (:func:`sim.attitude.interpolate_attitude`)."""
    phi = np.minimum(np.maximum(fraction, 0.0), 1.0) * theta
    cp, sp = np.cos(phi), np.sin(phi)
    x0, x1, x2 = _rotated_column(c[0], c[3], c[6], a0, a1, a2, cp, sp)
    y0, y1, y2 = _rotated_column(c[1], c[4], c[7], a0, a1, a2, cp, sp)
    z0, z1, z2 = _rotated_column(c[2], c[5], c[8], a0, a1, a2, cp, sp)
    return x0, y0, z0, x1, y1, z1, x2, y2, z2


@njit(cache=True, error_model="numpy")
def _rotated_column(r0, r1, r2, a0, a1, a2, cp, sp):
    """One column (r0, r1, r2) of C turned by R(phi) (cosine ``cp``, sine ``sp``; :func:`partial_rotation`)."""
    ac = r0 * a0 + r1 * a1 + r2 * a2
    return (
        cp * r0 + (1.0 - cp) * a0 * ac - sp * (a1 * r2 - a2 * r1),
        cp * r1 + (1.0 - cp) * a1 * ac - sp * (a2 * r0 - a0 * r2),
        cp * r2 + (1.0 - cp) * a2 * ac - sp * (a0 * r1 - a1 * r0),
    )


@njit(cache=True, error_model="numpy")
def frames(mode, ecef, r_hat, v_hat, sun, cos_t, sin_t, radius, out):
    """Pointing DCMs (3, 3, B, N) of every satellite's ``mode`` (B, N) into ``out``; ``sun`` (3, B),
    ``cos_t``/``sin_t`` (B,) of the Earth rotation angle, ``radius`` (N,) [m]."""
    b, n = mode.shape
    for e in range(b):
        s = (sun[0, e], sun[1, e], sun[2, e])
        for i in range(n):
            m = mode_frame(
                mode[e, i], vec_at(r_hat, e, i), vec_at(v_hat, e, i), s, vec_at(ecef, e, i), cos_t[e], sin_t[e],
                radius[i],
            )  # fmt: skip
            put_dcm(out, e, i, m)


@njit(cache=True, error_model="numpy")
def attitude_and_wheels(
    mode, ecef, r_hat, v_hat, sun, cos_t, sin_t, radius, c0, t, slew_start, slew_dur, h, rate_peak, axis, inertia,
    wheel_inertia, settled, att, wheel,
):  # fmt: skip
    """Per satellite at the env times t (B,): the pointing DCM of its ``mode`` (as :func:`frames`) into
    ``settled``, the attitude (3, 3, B, N) along its slew in progress (the pointing elsewhere) into ``att``,
    and the wheel speeds (C H - I omega) / J_s [rad/s] (3, B, N) into ``wheel``.

    The slew fraction is (t - start) / duration (1 without a slew); along the slew the attitude is
    R(phi) C0 with phi = fraction x theta, theta = atan2(|v|, tr R - 1) of the rotation from the slew's
    start ``c0`` to the pointing now, R(phi) = cos(phi) I + (1 - cos(phi)) a a^T - sin(phi) [a x]
    (Schaub & Junkins Eq. 3.60), formed row by row from C0; the body rate while it turns is the slew's
    peak rate about its ``axis``; ``inertia`` (N, 3) [kg m^2], ``wheel_inertia`` (N,) [kg m^2].
    """
    b, n = mode.shape
    for e in range(b):
        s = (sun[0, e], sun[1, e], sun[2, e])
        for i in range(n):
            cs = mode_frame(
                mode[e, i], vec_at(r_hat, e, i), vec_at(v_hat, e, i), s, vec_at(ecef, e, i), cos_t[e], sin_t[e],
                radius[i],
            )  # fmt: skip
            put_dcm(settled, e, i, cs)
            f = (t[e] - slew_start[e, i]) / slew_dur[e, i] if slew_dur[e, i] > 0 else 1.0
            moving = f < 1.0
            m = cs
            if moving:
                c = dcm_at(c0, e, i)
                m = c
                trace_m1, vx, vy, vz = relative_rotation(c, cs)
                length = np.sqrt(vx * vx + vy * vy + vz * vz)
                theta = np.arctan2(length, trace_m1)
                if theta >= 1e-9:
                    ln = np.maximum(length, 1e-300)
                    m = partial_rotation(c, vx / ln, vy / ln, vz / ln, f, theta)
            put_dcm(att, e, i, m)
            h0, h1, h2 = h[0, e, i], h[1, e, i], h[2, e, i]
            for row in range(3):
                rate = rate_peak[e, i] * axis[row, e, i] if moving else 0.0
                w = m[3 * row] * h0 + m[3 * row + 1] * h1 + m[3 * row + 2] * h2
                wheel[row, e, i] = (w - inertia[i, row] * rate) / wheel_inertia[i]


@njit(cache=True, error_model="numpy")
def boresights(mode, ecef, r_hat, v_hat, sun, cos_t, sin_t, radius, out):
    """Boresights (3, B, N) (not normalised) of every satellite's ``mode`` into ``out`` (as :func:`frames`)."""
    b, n = mode.shape
    for e in range(b):
        s = (sun[0, e], sun[1, e], sun[2, e])
        for i in range(n):
            bx, by, bz = boresight(
                mode[e, i], vec_at(r_hat, e, i), vec_at(v_hat, e, i), s, vec_at(ecef, e, i), cos_t[e], sin_t[e],
                radius[i],
            )  # fmt: skip
            out[0, e, i], out[1, e, i], out[2, e, i] = bx, by, bz


@njit(cache=True, error_model="numpy")
def frame_columns(b, ref, out):
    """:func:`frame` of every column of the boresights ``b`` and references ``ref`` (3, M) into ``out``
    (3, 3, M) (:func:`sim.attitude.pointing_frame`)."""
    for k in range(b.shape[1]):
        m = frame((b[0, k], b[1, k], b[2, k]), (ref[0, k], ref[1, k], ref[2, k]))
        out[0, 0, k], out[0, 1, k], out[0, 2, k] = m[0], m[1], m[2]
        out[1, 0, k], out[1, 1, k], out[1, 2, k] = m[3], m[4], m[5]
        out[2, 0, k], out[2, 1, k], out[2, 2, k] = m[6], m[7], m[8]


@njit(cache=True, error_model="numpy")
def _dcm_col(c, k):
    """The DCM c[:, :, k] of a flat (3, 3, M) array as a 9-tuple of rows."""
    return (
        c[0, 0, k], c[0, 1, k], c[0, 2, k],
        c[1, 0, k], c[1, 1, k], c[1, 2, k],
        c[2, 0, k], c[2, 1, k], c[2, 2, k],
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def rotation_columns(c_from, c_to, trace_m1, v):
    """:func:`relative_rotation` of every column pair (3, 3, M): tr R - 1 into ``trace_m1`` (M,) and the
    axial vector into ``v`` (3, M) (:func:`sim.attitude.rotation_angle_axis`)."""
    for k in range(trace_m1.shape[0]):
        trace_m1[k], v[0, k], v[1, k], v[2, k] = relative_rotation(_dcm_col(c_from, k), _dcm_col(c_to, k))


@njit(cache=True, error_model="numpy")
def interpolate_columns(c_from, c_to, fraction, theta, axis, out):
    """The attitude a ``fraction`` (M,) of the way from ``c_from`` to ``c_to`` (3, 3, M), rotation angle
    ``theta`` (M,) [rad] about the unit ``axis`` (3, M), into ``out``: ``c_to`` from fraction 1 on,
    ``c_from`` for a rotation below 1e-9 rad, else :func:`partial_rotation`
    (:func:`sim.attitude.interpolate_attitude`)."""
    for k in range(fraction.shape[0]):
        if fraction[k] >= 1.0:
            m = _dcm_col(c_to, k)
        elif theta[k] < 1e-9:
            m = _dcm_col(c_from, k)
        else:
            m = partial_rotation(_dcm_col(c_from, k), axis[0, k], axis[1, k], axis[2, k], fraction[k], theta[k])
        out[0, 0, k], out[0, 1, k], out[0, 2, k] = m[0], m[1], m[2]
        out[1, 0, k], out[1, 1, k], out[1, 2, k] = m[3], m[4], m[5]
        out[2, 0, k], out[2, 1, k], out[2, 2, k] = m[6], m[7], m[8]
