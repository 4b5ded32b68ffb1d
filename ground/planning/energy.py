"""Energy in the schedule: each satellite's battery along its planned timeline, from the simulator's power model.

The simulator (:mod:`sim.power`) charges the battery by the panel's input and drains it by the
loads over every step, clipped to [0, capacity]; it fails the satellite when the charge reaches 0.
The panel normal is the body -z axis (opposite the imager), so its input is the peak power x the
sunlit seconds (the simulator's eclipse windows) x cos(incidence), with the boresight of the
task's pointing: at the target while capturing, the Hill frame while downlinking (imager on the
orbit normal, :mod:`sim.frames`), and full input once the slew to the Sun has ended while charging
(before that, as at nadir). The loads are the bus
and wheel base load always, the imager while capturing, the transmitter while downlinking, and
the wheel motor energy of the slews and the holding limit cycle.

In the schedule graph every edge is a stretch of the satellite's timeline in one task: an edge
into an image node is a capture (pointing at that target from the decision to the image, in
steps of at most ``max_step_duration_s`` as the simulator splits it), an edge into a downlink
node is the downlink action repeated from the decision to the downlink's end (Hill frame,
transmitter on), an edge into a charge node is charging from the decision to the charge's end (Sun pointing).
After the last node of a path the satellite charges to the episode end (the replay does).

Two accountings of the same timeline (``hi`` and ``lo``):

- *optimistic* (for the bound, a relaxation): no wheel motor energy (it is >= 0 when braking
  recovers nothing, ``wheel_mech_to_elec_efficiency`` <= 0; a positive one is credited its most,
  the wheels' kinetic energy at their speed limit), the slew to the Sun as short as at rest,
  the battery checked at the edges' ends only, and it must stay above 0;
- *conservative* (for the plans): no input during a slew to the Sun (and the input a slew
  overrunning its 20 s action loses afterwards charged to it), every step's load taken before its
  input (the charge checked at its lowest inside an edge), and the charge kept above a reserve
  (``RESERVE_FRACTION`` of the capacity: the wheel motor energy, not modelled because it depends
  on the stored momentum, and the attitude and step timing the replay differs by).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ground.planning.pointing import panel_cosine, pointing_frames, sun_frames
from sim.attitude import rotation_angle_axis, slew_time_s
from sim.core import VectorConstellation

DOWNLINK_NODE = -1
CHARGE_NODE = -2
"""``node_win`` of a downlink node and of a charge node (image nodes carry their window >= 0)."""
RESERVE_FRACTION = 0.10
"""Charge the plans keep in the battery, fraction of its capacity (conservative accounting)."""
_CHUNK = 50_000


@dataclass(frozen=True)
class PowerModel:
    """The power budget of one satellite of one episode on the tick grid (energies in J, powers in W).

    ``lit_cum`` / ``nadir_cum`` / ``hill_cum`` (span + 1,): sunlit seconds and the panel's input with
    the imager at nadir / in the downlink's Hill frame over [0, t q] for tick t; ``tail_hi`` /
    ``tail_lo`` (span,): the lowest change of charge from tick t on while charging to the end
    (optimistic / conservative, <= 0).
    """

    env: VectorConstellation
    env_index: int
    sat: int
    tick_s: float
    capacity_j: float
    start_j: float
    reserve_j: float
    credit_j: float
    idle_w: float
    instrument_w: float
    transmitter_w: float
    peak_w: float
    slew_settle_s: float
    lit_cum: np.ndarray
    nadir_cum: np.ndarray
    hill_cum: np.ndarray
    tail_hi: np.ndarray
    tail_lo: np.ndarray
    charge_ticks: int
    max_step_ticks: int

    def lit(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Sunlit seconds in [a q, b q] for ticks a <= b."""
        return self.lit_cum[b] - self.lit_cum[a]


def may_bind(env: VectorConstellation, env_index: int, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per satellite: can energy bind at all (the worst-case drain of a capture-only plan, no sunlight,
    imager on throughout, a full-rate slew per window, empties the battery), and that drain [J]."""
    sat = env.sat
    worst_power = sat.idle_power_w + sat.kind_power_w[:, 0]
    rate = sat.slew_rate * sat.inertia.max(1) / sat.wheel_inertia  # wheel speed at the peak body rate
    slew_j = 2.0 * 0.5 * sat.wheel_inertia * rate**2 / sat.wheel_e2m
    drain = worst_power * env.config.episode_duration_s + slew_j * counts
    return drain >= env.battery_j[env_index], drain


def power_model(
    env: VectorConstellation, env_index: int, s: int, horizon: int, reserve_fraction: float = RESERVE_FRACTION
) -> PowerModel:
    """The :class:`PowerModel` of satellite ``s`` of env ``env_index`` over ticks [0, horizon]; plans
    keep ``reserve_fraction`` of the capacity."""
    cfg, sat = env.config, env.sat
    q = cfg.event_time_step_s
    span = horizon + 1
    ticks = np.arange(span + 1) * q
    start, end = env.ecl_start[s], env.ecl_end[s]
    ok = np.isfinite(start)
    start, end = np.maximum(start[ok], 0.0), np.minimum(end[ok], 1e12)
    shadow = np.clip(np.minimum(end[None, :], ticks[:, None]) - start[None, :], 0.0, None).sum(1)
    lit_cum = ticks - shadow
    lit = np.diff(lit_cum)
    geo = env._geometry_at(((np.arange(span) + 0.5) * q).astype(np.float64))
    cos_nadir = np.maximum(0.0, (geo.r_hat[:, :, s] * geo.sun[:, :, 0]).sum(0))  # -(-r_hat) . sun
    # the panel's peak at the largest flux of the horizon (the Sun's distance moves it by < 1e-4 in an
    # episode): optimistic, so the bound stays a bound
    peak = float(sat.panel_peak_w[s]) * float(geo.flux_scale.max())
    nadir_cum = np.concatenate([[0.0], np.cumsum(peak * lit * cos_nadir)])
    normal = np.cross(geo.r_hat[:, :, s], geo.v_hat[:, :, s], axis=0)  # the Hill frame's imager axis
    cos_hill = np.maximum(0.0, -(normal * geo.sun[:, :, 0]).sum(0) / np.linalg.norm(normal, axis=0))
    hill_cum = np.concatenate([[0.0], np.cumsum(peak * lit * cos_hill)])
    idle = float(sat.idle_power_w[s])
    # charging from tick t on: lowest prefix of (full input - idle load), optimistic
    net = np.concatenate([[0.0], np.cumsum(peak * lit - idle * q)])
    suffix_min = np.minimum.accumulate(net[::-1])[::-1]
    tail_hi = np.minimum(0.0, suffix_min[:span] - net[:span])
    settle = float(sat.settle_s[s])
    slew_max = float(slew_time_s(np.asarray(np.pi), sat.slew_rate[s], sat.slew_accel[s])) + settle
    lag = int(np.ceil(slew_max / q))
    # conservative: no input during the slew to the Sun, then the optimistic tail from its end
    later = tail_hi[np.minimum(np.arange(span) + lag, span - 1)]
    tail_lo = np.minimum(-idle * lag * q + later, 0.0)
    m2e = float(sat.wheel_m2e[s])
    credit = max(m2e, 0.0) * 3 * 0.5 * float(sat.wheel_inertia[s]) * float(sat.wheel_limit_rad_s[s]) ** 2
    cap = float(sat.battery_capacity_j[s])
    return PowerModel(
        env=env,
        env_index=env_index,
        sat=s,
        tick_s=q,
        capacity_j=cap,
        start_j=float(env.battery_j[env_index, s]),
        reserve_j=reserve_fraction * cap,
        credit_j=credit,
        idle_w=idle,
        instrument_w=float(sat.kind_power_w[s, 0]),
        transmitter_w=float(sat.kind_power_w[s, 1]),
        peak_w=peak,
        slew_settle_s=settle,
        lit_cum=lit_cum,
        nadir_cum=nadir_cum,
        hill_cum=hill_cum,
        tail_hi=tail_hi,
        tail_lo=tail_lo,
        charge_ticks=max(int(round(cfg.fixed_action_duration_s / q)), 1),
        max_step_ticks=max(int(np.floor(cfg.max_step_duration_s / q + 1e-9)), 1),
    )


def edge_energies(
    pm: PowerModel,
    src_tick: np.ndarray,
    src_win: np.ndarray,
    dst_tick: np.ndarray,
    dst_win: np.ndarray,
    win_target: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Change of charge [J] over edges from nodes (tick, window: >= 0 image, -1 downlink, -2 charge;
    a source at tick 0 with window -1 is the first decision, at nadir) to nodes (tick, window):
    (optimistic total, conservative total, conservative lowest point inside the edge), each (E,)."""
    hi = np.zeros(src_tick.size)
    lo = np.zeros(src_tick.size)
    dip = np.zeros(src_tick.size)
    img = dst_win >= 0
    if img.any():
        i = np.flatnonzero(img)
        h, d = _capture(pm, src_tick[i], dst_tick[i], win_target[dst_win[i]])
        hi[i], lo[i], dip[i] = h, h, d
    down = dst_win == DOWNLINK_NODE
    if down.any():
        i = np.flatnonzero(down)
        h, d = _downlink(pm, src_tick[i], dst_tick[i])
        hi[i], lo[i], dip[i] = h, h, d
    chg = dst_win == CHARGE_NODE
    if chg.any():
        i = np.flatnonzero(chg)
        hi[i], lo[i], dip[i] = _charge(pm, src_tick[i], src_win[i], dst_tick[i], win_target)
    return hi, lo, dip


def _substeps(t0: np.ndarray, t1: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split each [t0, t1] (ticks) into steps of at most ``step`` ticks: (edge id, start, end) per step."""
    n = np.maximum((t1 - t0 + step - 1) // step, 1)
    eid = np.repeat(np.arange(t0.size), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    a = t0[eid] + k * step
    return eid, a, np.minimum(a + step, t1[eid])


def _totals(eid: np.ndarray, size: int, inp: np.ndarray, load: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per edge the total change (input - load) and its lowest point with each step's load before its input."""
    net = inp - load
    total = np.bincount(eid, weights=net, minlength=size)
    csum = np.cumsum(net)
    first = np.flatnonzero(np.r_[True, eid[1:] != eid[:-1]])
    before = csum - net - np.repeat(csum[first] - net[first], np.diff(np.r_[first, eid.size]))
    low = np.minimum.reduceat(before - load, first)
    return total, np.minimum(low, 0.0)


def _capture(pm: PowerModel, t0: np.ndarray, t1: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = pm.tick_s
    eid, a, b = _substeps(t0, t1, pm.max_step_ticks)
    cos = np.empty(eid.size)
    for c in range(0, eid.size, _CHUNK):
        sl = slice(c, c + _CHUNK)
        mid = 0.5 * (a[sl] + b[sl]) * q
        sat = np.full(mid.size, pm.sat, dtype=np.int64)
        cos[sl] = panel_cosine(pm.env, pm.env_index, sat, mid, target[eid[sl]])
    inp = pm.peak_w * pm.lit(a, b) * cos
    load = (pm.idle_w + pm.instrument_w) * (b - a) * q
    return _totals(eid, t0.size, inp, load)


def _downlink(pm: PowerModel, t0: np.ndarray, t1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    eid, a, b = _substeps(t0, t1, pm.charge_ticks)
    inp = pm.hill_cum[b] - pm.hill_cum[a]
    load = (pm.idle_w + pm.transmitter_w) * (b - a) * pm.tick_s
    return _totals(eid, t0.size, inp, load)


def _charge(pm: PowerModel, t0, src_win, t1, win_target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = pm.tick_s
    env, sat = pm.env, np.full(t0.size, pm.sat, dtype=np.int64)
    slew = np.zeros(t0.size)
    moved = src_win != CHARGE_NODE
    if moved.any():
        i = np.flatnonzero(moved)
        t_s = t0[i] * q
        img = src_win[i] >= 0
        frames = pointing_frames(env, pm.env_index, sat[i], t_s, None)
        if img.any():
            tgt = win_target[np.maximum(src_win[i], 0)]
            frames = np.where(img, pointing_frames(env, pm.env_index, sat[i], t_s, tgt), frames)
        theta, _ = rotation_angle_axis(frames, sun_frames(env, pm.env_index, sat[i], t_s))
        rate, accel = env.sat.slew_rate[pm.sat], env.sat.slew_accel[pm.sat]
        slew[i] = np.where(theta > 1e-9, slew_time_s(theta, rate, accel) + pm.slew_settle_s, 0.0)
    load = pm.idle_w * (t1 - t0) * q
    end_hi = np.minimum(t0 + np.floor(slew / q + 1e-9).astype(np.int64), t1)
    inp_hi = pm.nadir_cum[end_hi] - pm.nadir_cum[t0] + pm.peak_w * pm.lit(end_hi, t1)
    end_lo = t0 + np.ceil(slew / q - 1e-9).astype(np.int64)
    horizon = pm.lit_cum.size - 1
    overrun = pm.peak_w * pm.lit(t1, np.clip(end_lo, t1, horizon))
    inp_lo = pm.peak_w * pm.lit(np.minimum(end_lo, t1), t1) - overrun
    return inp_hi - load, inp_lo - load, np.minimum(-load - overrun, 0.0)


def path_min_soc(pm: PowerModel, node_tick, node_win, path, win_target, conservative: bool = True) -> float:
    """Lowest charge [J] along a path of nodes (ticks, windows) from the first decision, then charging
    to the end; -inf where the battery runs empty (in the optimistic accounting: at or below 0)."""
    nodes = np.asarray(path, dtype=np.int64)
    src_t = np.concatenate([[0], node_tick[nodes]]) if nodes.size else np.zeros(1, dtype=np.int64)
    src_w = np.concatenate([[DOWNLINK_NODE], node_win[nodes]]) if nodes.size else np.array([DOWNLINK_NODE])
    hi, lo, dip = edge_energies(pm, src_t[:-1], src_w[:-1], src_t[1:], src_w[1:], win_target)
    soc, low = pm.start_j, pm.start_j
    total = lo if conservative else hi
    for k in range(total.size):
        low = min(low, soc + (dip[k] if conservative else min(total[k], 0.0)))
        soc = min(pm.capacity_j, soc + total[k])
        low = min(low, soc)
    tail = pm.tail_lo if conservative else pm.tail_hi
    low = min(low, soc + float(tail[int(src_t[-1])]))
    return float(low) if low > 0 else float("-inf")
