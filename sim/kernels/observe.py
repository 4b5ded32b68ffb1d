"""Observation and action-mask kernel: the simulator's state straight to ``encode(telemetry())``.

The batched simulator shows its users what the flight runtime would see: raw telemetry
(:meth:`sim.telemetry_view.TelemetryViewsMixin.telemetry`) turned into observations by the one
encoder, :func:`interfaces.observation.encode`, and the action mask of
:func:`interfaces.observation.action_mask`. Built as arrays, that is a few dozen (B, N) and (B, N, K)
temporaries a step; this loop reads the same state once per (env, satellite) and writes the same
float32 features and the same mask, the encoder's expressions in its order (float64 arithmetic,
rounded to float32, clipped to the field's bounds in float32), so the two agree bit for bit
(tests/test_sim_observe_kernel.py holds them to it for every layout it serves). Layouts with
intent-claim features are not served here: their claims come from the inter-satellite link model
and go through the encoder.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# feature codes (interfaces.observation's field names; sim.telemetry_view.feature_codes maps a layout onto them)
BATTERY, STORAGE, WHEEL_X, WHEEL_Y, WHEEL_Z = 0, 1, 2, 3, 4
STATION_OPEN, STATION_CLOSE, ECLIPSE_START, ECLIPSE_END, TIME_FRACTION = 5, 6, 7, 8, 9
TARGET_PRIORITY, TARGET_OPEN, TARGET_CLOSE = 10, 11, 12


@njit(cache=True, error_model="numpy", inline="always")
def _time_feature(when, now, scale, low, high):
    """interfaces.time_features.time_feature: (when - now) / scale, NaN and +inf -> high, -inf -> low."""
    rel = (when - now) / scale
    if rel != rel:
        return high
    if rel < low:
        rel = low
    return high if rel > high else rel


@njit(cache=True, error_model="numpy", inline="always")
def _current(open_, close, base, width, p):
    """sim.opportunities.WindowList.current for one pointer: (open, close) [s], (inf, inf) past the end."""
    if p >= width:
        return np.inf, np.inf
    return open_[base + p], close[base + p]


@njit(cache=True, error_model="numpy")
def observe_and_mask(
    envs, codes, slots, low, high, time_low, time_high, scale, t, duration, battery_j, battery_cap, storage_bits,
    storage_cap, wheel, wheel_limit, up_tgt, up_open, up_close, up_prio, gs_open, gs_close,
    gs_width, gs_ptr, ecl_open, ecl_close, ecl_width, ecl_ptr, alive, charge_action, obs, mask,
):  # fmt: skip
    """Observations ``obs`` (E, N, D) float32 and masks ``mask`` (E, N, K + 3) of the envs ``envs`` (E,).

    Feature ``j`` is ``codes[j]`` (of target slot ``slots[j]``), clipped to [``low[j]``, ``high[j]``]
    (float32); time features [s] are (when - now) / ``scale`` clipped to [``time_low``, ``time_high``]
    before that, an empty target slot encodes priority 0 and ``time_high``. State: env times ``t`` (B,)
    [s], episode length ``duration`` [s], battery [J] and storage [bit] (B, N) with their capacities (N,),
    wheel speeds (3, B, N) and limits (N,) [rad/s], the next-K lists (K, B, N) (target ids, -1 empty;
    window open and close [s], the targets' priorities), and the station and
    eclipse window lists (flat (N * width,), pointers (B, N)). The mask: listed captures; downlink while
    the station window is open; desaturate and charge always; a satellite not ``alive`` only charges.
    """
    n = battery_j.shape[1]
    k = up_tgt.shape[0]
    d = codes.shape[0]
    src = np.empty(d, dtype=np.int64)  # where feature j's value lies in `value`
    for j in range(d):
        src[j] = codes[j] if codes[j] < TARGET_PRIORITY else TARGET_PRIORITY + 3 * slots[j] + codes[j] - TARGET_PRIORITY
    value = np.empty(TARGET_PRIORITY + 3 * k)
    for row in range(envs.shape[0]):
        e = envs[row]
        now = t[e]
        for i in range(n):
            gs_o, gs_c = _current(gs_open, gs_close, i * gs_width, gs_width, gs_ptr[e, i])
            ec_o, ec_c = _current(ecl_open, ecl_close, i * ecl_width, ecl_width, ecl_ptr[e, i])
            value[BATTERY] = battery_j[e, i] / battery_cap[i]
            value[STORAGE] = storage_bits[e, i] / storage_cap[i]
            for w in range(3):
                value[WHEEL_X + w] = wheel[w, e, i] / wheel_limit[i]
            value[STATION_OPEN] = _time_feature(gs_o, now, scale, time_low, time_high)
            value[STATION_CLOSE] = _time_feature(gs_c, now, scale, time_low, time_high)
            value[ECLIPSE_START] = _time_feature(ec_o, now, scale, time_low, time_high)
            value[ECLIPSE_END] = _time_feature(ec_c, now, scale, time_low, time_high)
            value[TIME_FRACTION] = now / duration
            for s in range(k):
                tid = up_tgt[s, e, i]
                at = TARGET_PRIORITY + 3 * s
                if tid < 0:
                    value[at], value[at + 1], value[at + 2] = 0.0, time_high, time_high
                else:
                    value[at] = up_prio[s, e, i]
                    value[at + 1] = _time_feature(up_open[s, e, i], now, scale, time_low, time_high)
                    value[at + 2] = _time_feature(up_close[s, e, i], now, scale, time_low, time_high)
            for j in range(d):
                f = np.float32(value[src[j]])
                if f <= low[j]:  # numpy's maximum / minimum return the bound on a tie (+0 for -0)
                    f = low[j]
                if f >= high[j]:
                    f = high[j]
                obs[row, i, j] = f
            live = alive[e, i]
            for s in range(k):
                mask[row, i, s] = live and up_tgt[s, e, i] >= 0
            mask[row, i, k] = live and gs_o <= now and now < gs_c
            mask[row, i, k + 1] = live
            mask[row, i, k + 2] = live
            mask[row, i, charge_action] = True
