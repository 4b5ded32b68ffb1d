"""Task-start kernels: the loops behind :func:`sim.tasking.start_tasks` (see there for the model).

:func:`decode` reads each action as a task; :func:`start` then, in one pass per satellite that starts a
task, forms its pointing frame, the rotation to it and the stored momentum in both frames, times the slew
(bang-coast-bang or momentum-limited), prices its wheel energy, sets the completion times and writes the
task, mode and slew state.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sim.constants import OMEGA_EARTH_RAD_S, R_EARTH_M
from sim.kernels.pointing import HILL, SUN, TARGET, dcm_at, mode_frame, relative_rotation, vec_at
from sim.kernels.slew import (
    duty_shift,
    excursion,
    image_ready,
    kinetic,
    peak_rate,
    slew_time,
    stretch_energy,
)
from sim.kernels.steering import NO_TRACK, boresight_turn, ready_time, target_track

CAPTURE, DOWNLINK, DESATURATE, CHARGE = 0, 1, 2, 3  # sim.tasking's task kinds (that module imports them)
IMAGE_STORE_TICKS = 1  # sim.tasking.IMAGE_STORE_TICKS
SLEW_HORIZON_S = 1200.0
"""A momentum-bound slew not inside the tolerance this long after it starts never is (its image never fires)."""


@njit(cache=True, error_model="numpy")
def decode(act, k, task_of_action, up_tgt, up_open, up_close, kind, tgt, cap_open, cap_close, invalid):
    """Per satellite, its action (B, N) as a task (:func:`sim.tasking.decode_actions`): a capture of slot
    ``a < k`` reads that slot of the next-K lists (K, B, N) (target id, window open and close [s]) and
    is ``invalid`` (charges instead) on an empty slot; any other action is the task
    ``task_of_action[a - k]`` with no target (its window times read slot 0, unused)."""
    b, n = act.shape
    for e in range(b):
        for i in range(n):
            a = act[e, i]
            s = a if a < k else 0
            listed = up_tgt[s, e, i]
            cap_open[e, i], cap_close[e, i] = up_open[s, e, i], up_close[s, e, i]
            bad = a < k and listed < 0
            invalid[e, i] = bad
            if a >= k:
                kind[e, i], tgt[e, i] = task_of_action[a - k], -1
            elif bad:
                kind[e, i], tgt[e, i] = CHARGE, -1
            else:
                kind[e, i], tgt[e, i] = CAPTURE, listed


@njit(cache=True, error_model="numpy")
def on_tick(t, q):
    """Event time rounded up to the simulator tick ``q`` [s] (0: continuous)
    (:meth:`sim.core.VectorConstellation._on_tick`)."""
    if q <= 0 or not np.isfinite(t):
        return t
    return np.ceil(t / q - 1e-9) * q


@njit(cache=True, error_model="numpy")
def start(
    t0, alive, kind, tgt, cap_open, cap_close, tgt_ecef, h, sat_f, inertia, hold_torque, q, fixed_s, storage_bits,
    r_hat, v_hat, sun, cos_t, sin_t, radius, mean_motion,
    task_active, task_kind, task_tgt, task_done_t, task_image_t, task_close_t, mode, mode_tgt, mode_ecef,
    att, c0, slew_start, slew_dur, slew_rate_peak, slew_axis, wheel_ref, slew_energy, slew_wheel_fail,
):  # fmt: skip
    """Start the new tasks at the env times t0 (B,), one pass per satellite: the pointing mode of its task
    ``kind`` (capture: the target, downlink: the Hill frame, else the Sun), its target's ECEF vector
    (``tgt_ecef`` (B, T, 3): one record per target) and pointing DCM; the eigen-axis rotation from the
    attitude now ``att`` to it (angle atan2(|v|, tr R - 1), unit axis) and the momentum ``h`` in both
    body frames with, for the momentum-limited slew time, its parts perpendicular to and across
    (-axis x h) the axis; then the slew (bang-coast-bang
    or momentum-limited), its wheel energy and limit check, the completion times, and the task, mode and
    slew state (written in place). Satellites that continue their task (live, same task) or are dead
    form no pointing. ``sat_f`` (16, N): per-satellite constants in the order of
    :data:`sim.satellites.SAT_FIELDS`; ``inertia``, ``hold_torque`` (N, 3); the geometry at t0: r_hat,
    v_hat (3, B, N), sun (3, B), cos and sin of the Earth rotation angle (B,), radius (N,) [m] and
    ``mean_motion`` (N,) [rad/s] for the saturated slews' target track (:mod:`sim.kernels.steering`)."""
    b, n = kind.shape
    for e in range(b):
        s_e = (sun[0, e], sun[1, e], sun[2, e])
        for i in range(n):
            rate, accel, torque_max, settle, tolerance = sat_f[0, i], sat_f[1, i], sat_f[2, i], sat_f[3, i], sat_f[4, i]
            jw, w_limit, e2m, m2e = sat_f[5, i], sat_f[6, i], sat_f[7, i], sat_f[8, i]
            image_bits, capacity = sat_f[9, i], sat_f[10, i]
            k1, k3, servo_p, servo_ki, step_s = sat_f[11, i], sat_f[12, i], sat_f[13, i], sat_f[14, i], sat_f[15, i]
            k = kind[e, i]
            is_capture = k == CAPTURE
            same = task_active[e, i] and k == task_kind[e, i] and tgt[e, i] == task_tgt[e, i]
            new = alive[e, i] and not same
            fixed_done = t0[e] + fixed_s
            if not new:
                slew_energy[e, i], slew_wheel_fail[e, i] = 0.0, False
                if alive[e, i] and not is_capture:  # re-selected fixed-duration action: restarts (BSK-RL)
                    task_done_t[e, i] = fixed_done
                continue
            # the new task's pointing and the rotation to it from the attitude now
            new_mode = TARGET if is_capture else (HILL if k == DOWNLINK else SUN)
            new_mode_tgt = tgt[e, i] if is_capture else mode_tgt[e, i]
            row = max(new_mode_tgt, 0)
            ecef = (tgt_ecef[e, row, 0], tgt_ecef[e, row, 1], tgt_ecef[e, row, 2])
            cn = mode_frame(
                new_mode, vec_at(r_hat, e, i), vec_at(v_hat, e, i), s_e, ecef, cos_t[e], sin_t[e], radius[i]
            )
            cw = dcm_at(att, e, i)
            trace_m1, vx, vy, vz = relative_rotation(cw, cn)
            length = np.sqrt(vx * vx + vy * vy + vz * vz)
            theta_raw = np.arctan2(length, trace_m1)
            m = np.maximum(length, 1e-300)
            a0, a1, a2 = vx / m, vy / m, vz / m
            g0, g1, g2 = h[0, e, i], h[1, e, i], h[2, e, i]
            hn0, hn1, hn2 = (
                cw[0] * g0 + cw[1] * g1 + cw[2] * g2,
                cw[3] * g0 + cw[4] * g1 + cw[5] * g2,
                cw[6] * g0 + cw[7] * g1 + cw[8] * g2,
            )
            hw0, hw1, hw2 = (
                cn[0] * g0 + cn[1] * g1 + cn[2] * g2,
                cn[3] * g0 + cn[4] * g1 + cn[5] * g2,
                cn[6] * g0 + cn[7] * g1 + cn[8] * g2,
            )
            d = a0 * hn0 + a1 * hn1 + a2 * hn2
            p0, p1, p2 = hn0 - d * a0, hn1 - d * a1, hn2 - d * a2
            s0, s1, s2 = -(a1 * hn2 - a2 * hn1), -(a2 * hn0 - a0 * hn2), -(a0 * hn1 - a1 * hn0)
            axis = (a0, a1, a2)
            h_now, h_new = (hn0, hn1, hn2), (hw0, hw1, hw2)
            perp, side = (p0, p1, p2), (s0, s1, s2)
            repoint = new_mode != mode[e, i] or new_mode_tgt != mode_tgt[e, i] or theta_raw > 1e-9
            theta = theta_raw if repoint else 0.0
            transfer = 0.0  # no slew: the excursions are 0
            rest_s, rest_peak = slew_time(theta, rate, accel), peak_rate(theta, rate, accel)
            if repoint:
                variation = 0.0
                cos_theta, sin_theta = np.cos(theta), np.sin(theta)
                for r in range(3):
                    v = excursion(perp[r], side[r], theta, cos_theta, sin_theta)
                    variation = np.maximum(variation, v)
                transfer = variation / torque_max
                if transfer > rest_s and theta > tolerance:  # momentum-bound: the saturated steering loop
                    # BSK-RL steers the boresight alone (locationPointing) except in the Hill frame (hillPoint)
                    turn_angle, e0, e1, e2 = theta, a0, a1, a2
                    pointing = new_mode != HILL
                    track = NO_TRACK
                    if pointing:
                        turn_angle, e0, e1, e2 = boresight_turn(cw, cn)
                        if new_mode == TARGET:
                            track = target_track(
                                cw, vec_at(r_hat, e, i), vec_at(v_hat, e, i), ecef, cos_t[e], sin_t[e], radius[i],
                                mean_motion[i], R_EARTH_M, OMEGA_EARTH_RAD_S,
                            )  # fmt: skip
                    ready = ready_time(
                        pointing, turn_angle, e0, e1, e2, hn0, hn1, hn2, inertia[i, 0], inertia[i, 1], inertia[i, 2],
                        jw, torque_max, k1, k3, rate, servo_p, servo_ki, step_s, tolerance, SLEW_HORIZON_S, track,
                    )  # fmt: skip
                    transfer = ready * theta / (theta - tolerance)  # the loop's time, stretched to theta
            slew_s = np.maximum(rest_s, transfer)
            dur = slew_s + settle if theta > 1e-9 else 0.0
            peak = np.minimum(rest_peak, 2.0 * theta / np.maximum(slew_s, 1e-300))
            slew_energy[e, i], slew_wheel_fail[e, i] = 0.0, False
            if repoint:
                w_max = 0.0
                energy = 0.0
                for r in range(3):
                    h_rate = inertia[i, r] * (peak * axis[r])
                    w0, w3 = h_now[r] / jw, h_new[r] / jw
                    w1, w2 = (h_now[r] - h_rate) / jw, (h_new[r] - h_rate) / jw
                    w_max = np.maximum(w_max, np.maximum(np.abs(w1), np.abs(w2)))
                    ke0, ke3 = kinetic(w0, jw), kinetic(w3, jw)
                    if hold_torque[i, r] > 0.0:  # the wheel holds in the controller's limit cycle: the duty shift
                        per_wheel = duty_shift(ke0, ke3, e2m, m2e)
                    else:
                        ke1, ke2 = kinetic(w1, jw), kinetic(w2, jw)
                        per_wheel = stretch_energy(ke0, ke1, e2m, m2e, 0.0) + stretch_energy(ke1, ke2, e2m, m2e, 0.0)
                        per_wheel = per_wheel + stretch_energy(ke2, ke3, e2m, m2e, 0.0)
                    energy = per_wheel if r == 0 else energy + per_wheel
                    wheel_ref[r, e, i] = w3
                slew_energy[e, i], slew_wheel_fail[e, i] = energy, w_max >= w_limit
                for r in range(3):
                    slew_axis[r, e, i] = axis[r]
                    for c in range(3):
                        c0[r, c, e, i] = cw[3 * r + c]
                slew_start[e, i], slew_dur[e, i], slew_rate_peak[e, i] = t0[e], dur, peak
            mode[e, i], mode_tgt[e, i] = new_mode, new_mode_tgt
            for r in range(3):
                mode_ecef[r, e, i] = ecef[r]
            if is_capture:
                ready = t0[e] + image_ready(theta, tolerance, rate, accel, transfer, rest_peak, rest_s)
                fire_t = on_tick(np.maximum(np.maximum(ready, t0[e] + q), cap_open[e, i]), q)
                no_room = storage_bits[e, i] + image_bits > capacity
                fires = fire_t <= cap_close[e, i] and not no_room
                image_t = fire_t + IMAGE_STORE_TICKS * q if fires else np.inf
                task_done_t[e, i] = image_t if fires else on_tick(cap_close[e, i], q)
                task_image_t[e, i], task_close_t[e, i] = image_t, cap_close[e, i]
            else:
                task_done_t[e, i], task_image_t[e, i], task_close_t[e, i] = fixed_done, np.inf, np.inf
            task_kind[e, i], task_tgt[e, i] = k, tgt[e, i]
            task_active[e, i] = True
