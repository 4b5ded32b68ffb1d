"""Power and wheel kernels: the panel's solar input over a step (:func:`sim.power.solar_energy_j`), the
disturbance and desaturation torques (:func:`sim.wheels.apply_torques`) and the wheels' tracking motor
energy (:func:`sim.wheels.tracking_energy_j`); see those for the models and references."""

from __future__ import annotations

import numpy as np
from numba import njit

from sim.kernels.pointing import NADIR, SUN, boresight, vec_at
from sim.kernels.slew import activity, dither, electrical, hold_fraction, kinetic
from sim.kernels.tasking import DESATURATE


@njit(cache=True, error_model="numpy")
def sunlit(t_a, t_b, ecl_start, ecl_end, i):
    """Seconds of [t_a, t_b] outside every eclipse window of satellite i (rows of (N, E), +inf padded)."""
    shadow = 0.0
    for k in range(ecl_start.shape[1]):
        gap = np.maximum(np.minimum(ecl_end[i, k], t_b) - np.maximum(ecl_start[i, k], t_a), 0.0)
        shadow = gap if k == 0 else shadow + gap
    return np.maximum(t_b - t_a, 0.0) - shadow


@njit(cache=True, error_model="numpy")
def solar_energy(
    mode, ecef, r_hat, v_hat, sun, cos_t, sin_t, radius, t0, t1, slew_start, slew_dur, ecl_start, ecl_end,
    panel_peak, flux_scale, out,
):  # fmt: skip
    """Energy [J] (B, N) the panel collects over [t0, t1] (B,) into ``out``, with the geometry (as
    :func:`sim.kernels.pointing.frames`) at the interval midpoint: full flux while sun-pointing once
    the slew has ended, cos(incidence) = max(0, -boresight . sun) otherwise, outside the eclipses.
    ``panel_peak`` (N,) [W] at 1 AU, ``flux_scale`` (B,) the flux at the Sun's distance relative to it."""
    b, n = mode.shape
    for e in range(b):
        s = (sun[0, e], sun[1, e], sun[2, e])
        for i in range(n):
            sun_mode = mode[e, i] == SUN
            m = NADIR if sun_mode else mode[e, i]
            bx, by, bz = boresight(
                m, vec_at(r_hat, e, i), vec_at(v_hat, e, i), s, vec_at(ecef, e, i), cos_t[e], sin_t[e], radius[i]
            )
            d = bx * s[0] + by * s[1] + bz * s[2]
            cos_panel = np.maximum(0.0, -d / np.sqrt(bx * bx + by * by + bz * bz))
            slew_end = np.minimum(np.maximum(slew_start[e, i] + slew_dur[e, i], t0[e]), t1[e])
            t_a = slew_end if sun_mode else t1[e]
            lit_before = sunlit(t0[e], t_a, ecl_start, ecl_end, i)
            lit_after = sunlit(t_a, t1[e], ecl_start, ecl_end, i)
            out[e, i] = panel_peak[i] * flux_scale[e] * (lit_before * cos_panel + lit_after)


@njit(cache=True, error_model="numpy")
def apply_torques(h, torque, dt, alive, task_kind, desat_torque):
    """Add the disturbance torque over dt (B,) [s] to the momentum h (3, B, N) and remove the
    desaturation impulse along -h (in place)."""
    b, n = alive.shape
    for e in range(b):
        for i in range(n):
            h0 = h[0, e, i] + torque[0, e, i] * dt[e]
            h1 = h[1, e, i] + torque[1, e, i] * dt[e]
            h2 = h[2, e, i] + torque[2, e, i] * dt[e]
            desat_time = dt[e] if alive[e, i] and task_kind[e, i] == DESATURATE else 0.0
            h_norm = np.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
            scale = 1.0
            if h_norm > 0:
                scale = np.maximum(0.0, 1.0 - desat_torque[i] * desat_time / np.maximum(h_norm, 1e-300))
            h[0, e, i], h[1, e, i], h[2, e, i] = h0 * scale, h1 * scale, h2 * scale


@njit(cache=True, error_model="numpy")
def tracking_energy(att_settled, h, wheel_ref, dt, jw, hold_u, hold_a, hold_low, hold_band, e2m, m2e, out):
    """Motor energy [J] (B, N) into ``out`` of moving the settled wheel speeds from ``wheel_ref`` (3, B, N)
    to those of the pointing now (H in ``att_settled`` over J_s) under the holding limit cycle (torque
    limit ``hold_u``, swing ``hold_a`` (N, 3); its mean |u| the fraction :func:`hold_fraction` of the limit,
    ``hold_low`` (N, 3) below the band ``hold_band`` (N, 2) [rad/s] of the wheel-speed norm, at the
    step's mean speeds) over dt (B,) [s]; ``wheel_ref`` becomes the settled speeds."""
    b, n = out.shape
    for e in range(b):
        for i in range(n):
            g0, g1, g2 = h[0, e, i], h[1, e, i], h[2, e, i]
            c = att_settled[:, :, e, i]
            w_set0 = (c[0, 0] * g0 + c[0, 1] * g1 + c[0, 2] * g2) / jw[i]
            w_set1 = (c[1, 0] * g0 + c[1, 1] * g1 + c[1, 2] * g2) / jw[i]
            w_set2 = (c[2, 0] * g0 + c[2, 1] * g1 + c[2, 2] * g2) / jw[i]
            m0, m1, m2 = (
                0.5 * (wheel_ref[0, e, i] + w_set0),
                0.5 * (wheel_ref[1, e, i] + w_set1),
                0.5 * (wheel_ref[2, e, i] + w_set2),
            )
            speed = np.sqrt(m0 * m0 + m1 * m1 + m2 * m2)  # the wheel-speed vector's norm over the step
            act_sum, d_sum = 0.0, 0.0
            for r in range(3):
                w_set = w_set0 if r == 0 else (w_set1 if r == 1 else w_set2)
                w_ref = wheel_ref[r, e, i]
                torque = hold_u[i, r] * hold_fraction(hold_low[i, r], speed, hold_band[i, 0], hold_band[i, 1])
                held = dither(0.5 * (w_ref + w_set), torque, hold_a[i, r], dt[e])
                d = kinetic(w_set, jw[i]) - kinetic(w_ref, jw[i])
                moved = activity(d, held)
                act_sum = moved if r == 0 else act_sum + moved
                d_sum = d if r == 0 else d_sum + d
                wheel_ref[r, e, i] = w_set
            out[e, i] = electrical(act_sum, d_sum, e2m[i], m2e[i])


@njit(cache=True, error_model="numpy")
def sunlit_rows(t_a, t_b, ecl_start, ecl_end, out):
    """:func:`sunlit` of every (env, satellite): intervals [t_a, t_b] (B, N), windows (N, E), into ``out``."""
    b, n = out.shape
    for e in range(b):
        for i in range(n):
            out[e, i] = sunlit(t_a[e, i], t_b[e, i], ecl_start, ecl_end, i)
