"""BSK-RL satellite state -> our raw telemetry -> our observation (the policy-transfer adapter).

A policy trained in our simulator sees ``interfaces.observation.encode(SatelliteTelemetry)``.
Here the same record is filled from a BSK-RL satellite, field by field:

=======================  ==============================================================
telemetry field          BSK-RL source
=======================  ==============================================================
battery_charge_j         ``dynamics.battery_charge`` (powerMonitor storage level, W s)
storage_bits             ``dynamics.storage_level``
wheel_speed_rad_s        ``dynamics.wheel_speeds``; limit ``maxWheelSpeed`` rpm -> rad/s
target_*                 the next K opportunities of type ``target`` that pass the
                         satellite's access filter (not yet imaged by it), ordered by close
                         time: exactly the list ``act.Image(k)`` indexes into
station_open/close_s     the current-or-next ground-station window, overlapping station
                         windows merged (as our simulator does)
eclipse_start/end_s      ``trajectory.next_eclipse`` (BSK-RL's 30 s-sampled eclipse list);
                         inside an eclipse the start is the one that began it; none
                         found (BSK-RL: start = end): inf, inf
mission_time_s           ``simulator.sim_time``; duration ``env.time_limit``
=======================  ==============================================================

Masks come from :func:`interfaces.observation.action_mask` on that telemetry, as on board.
"""

from __future__ import annotations

import numpy as np

from interfaces.telemetry import SatelliteTelemetry

RPM_TO_RAD_S = 2.0 * np.pi / 60.0


def _target_index(obj) -> int:
    return int(str(obj.name).rsplit("-", 1)[1])


def merged_next_window(windows: list[tuple[float, float]], t: float) -> tuple[float, float]:
    """Union overlapping (open, close) windows and return the current-or-next one (close > t).

    ``(inf, inf)`` when none is left. Pure function (unit-tested without bsk).
    """
    if not windows:
        return np.inf, np.inf
    ws = sorted((float(a), float(b)) for a, b in windows)
    merged = [list(ws[0])]
    for a, b in ws[1:]:
        if a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    for a, b in merged:
        if b > t:
            return a, b
    return np.inf, np.inf


def eclipse_bounds(
    starts: list[float], ends: list[float], next_start: float, next_end: float, t: float
) -> tuple[float, float]:
    """(start, end) of the current-or-next eclipse [s] from BSK-RL's transition lists.

    BSK-RL's ``next_eclipse`` returns the next start and the next end, which belong to
    different eclipses while the satellite is in shadow (end < start): then the start is
    the last one at or before t. An eclipse that was already on when the trajectory began has
    no recorded start: it is the current end less the next eclipse's duration (the shadow's
    length changes by seconds per orbit). Where BSK-RL finds no transition in its search it
    returns the same time for both (``(1.0, 1.0)``): no eclipse ahead, ``(inf, inf)`` as the
    telemetry contract has it (``interfaces.telemetry``).
    """
    if next_start == next_end:
        return np.inf, np.inf
    if next_end < next_start:
        past = [s for s in starts if s <= t]
        if past:
            return max(past), next_end
        following = [e for e in ends if e > next_start]
        duration = (min(following) - next_start) if following else 0.0
        return min(next_end - duration, t), next_end
    return next_start, next_end


def satellite_telemetry(sat, env, k: int) -> SatelliteTelemetry:
    """Raw telemetry of one BSK-RL ImagingSatellite (batch shape ``()``)."""
    dyn = sat.dynamics
    t = float(sat.simulator.sim_time)
    targets = []
    stations = []
    keep = sat.default_access_filter
    for opp in sat.upcoming_opportunities:
        if opp["type"] == "target":
            if len(targets) < k and keep(opp):
                targets.append(opp)
        elif opp["type"] == "ground_station":
            stations.append(opp["window"])
    tid = np.full(k, -1, dtype=np.int64)
    prio = np.zeros(k)
    t_open = np.full(k, np.inf)
    t_close = np.full(k, np.inf)
    for j, opp in enumerate(targets):
        tid[j] = _target_index(opp["object"])
        prio[j] = float(opp["object"].priority)
        t_open[j], t_close[j] = opp["window"]
    gs_o, gs_c = merged_next_window(stations, t)
    traj = sat.trajectory
    e_s, e_e = traj.next_eclipse(t)
    e_s, e_e = eclipse_bounds(traj._eclipse_starts, traj._eclipse_ends, e_s, e_e, t)
    return SatelliteTelemetry(
        battery_charge_j=np.asarray(max(float(dyn.battery_charge), 0.0)),
        battery_capacity_j=np.asarray(float(dyn.powerMonitor.storageCapacity)),
        storage_bits=np.asarray(max(float(dyn.storage_level), 0.0)),
        storage_capacity_bits=np.asarray(float(dyn.storageUnit.storageCapacity)),
        wheel_speed_rad_s=np.asarray(dyn.wheel_speeds, dtype=np.float64),
        wheel_speed_limit_rad_s=np.asarray(float(dyn.maxWheelSpeed) * RPM_TO_RAD_S),
        target_id=tid,
        target_priority=prio,
        target_open_s=t_open,
        target_close_s=t_close,
        station_open_s=np.asarray(gs_o),
        station_close_s=np.asarray(gs_c),
        eclipse_start_s=np.asarray(float(e_s)),
        eclipse_end_s=np.asarray(float(e_e)),
        mission_time_s=np.asarray(t),
        mission_duration_s=np.asarray(float(env.time_limit)),
    )


def stack_telemetry(records: list[SatelliteTelemetry]) -> SatelliteTelemetry:
    """Stack per-satellite records into one with batch shape (N,)."""
    from dataclasses import fields

    return SatelliteTelemetry(
        **{f.name: np.stack([np.asarray(getattr(r, f.name)) for r in records]) for f in fields(SatelliteTelemetry)}
    )
