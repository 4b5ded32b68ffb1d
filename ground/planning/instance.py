"""One episode as a scheduling instance: the simulator's own windows, slew rule and resources.

Times are integer *ticks* of the simulator's event step (``event_time_step_s``, 1 s by default):
the simulator fires every image on a tick, so image times are integers in these units.

The instance is time-indexed at the simulator's decision granularity. A *node* is (window w,
tick t): the satellite's image of w fires at t, and it decides its next task at once (an image
ends the decision step). From node (u, t) the satellite may pick window v only if v is among
the next K windows of its opportunity list at t (the action space: windows sorted by close
time, closed ones dropped, u's target dropped once imaged), i.e. t >= the close of the K-th
window below v. The image of v then fires at the tick the simulator computes: slew from the
pointing at u's target at t to v's pointing frame through angle theta, ready after
``slew_time(theta - tolerance) + settle`` (at once when theta <= tolerance), at least one tick
later, never before v opens, and it must fire before v closes. Each (node, v) pair is an *edge*
with that exact arrival tick; only nodes reachable from the first decision (t = 0, nadir
pointing, one of the K first windows) are kept. A node does not remember which windows its path
imaged, so a path may return to a window or target: the solver's coupling constraints (one image
per target) forbid it, and the list count ignores the windows the path already took (they would
only make more room on the list).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ground.planning.errors import PlanningError
from sim.attitude import pointing_frame, rotation_angle_axis, slew_time_s
from sim.constants import R_EARTH_M
from sim.core import VectorConstellation
from sim.orbit import ecef_to_eci_components

_CHUNK = 50_000  # edges per vectorised slew computation


@dataclass(frozen=True)
class SatelliteGraph:
    """Time-indexed schedule graph of one satellite.

    Nodes (M,) sorted by tick: ``node_win`` (flat window index), ``node_tick``. Edges (E,) in CSR
    form over their source node: ``succ_ptr`` (M + 1,), ``succ`` (E,) destination nodes.
    ``start_nodes``: nodes the first decision (t = 0) can reach.
    """

    node_win: np.ndarray
    node_tick: np.ndarray
    succ_ptr: np.ndarray
    succ: np.ndarray
    start_nodes: np.ndarray

    @property
    def num_nodes(self) -> int:
        return int(self.node_win.size)

    @property
    def num_edges(self) -> int:
        return int(self.succ.size)


@dataclass(frozen=True)
class EpisodeInstance:
    """A scheduling instance of one episode: windows flat over satellites (W,), one graph per satellite.

    ``win_lo``/``win_hi``: first and last tick an image may fire in the window.
    ``storage_slots`` (N,): images each satellite can still store (-1: not binding).
    """

    scenario: str
    episode: int
    tick_s: float
    num_satellites: int
    priority: np.ndarray
    win_sat: np.ndarray
    win_target: np.ndarray
    win_open_s: np.ndarray
    win_close_s: np.ndarray
    win_lo: np.ndarray
    win_hi: np.ndarray
    graphs: tuple[SatelliteGraph, ...]
    storage_slots: np.ndarray
    notes: tuple[str, ...] = field(default=())

    @property
    def num_windows(self) -> int:
        return int(self.win_sat.size)

    @property
    def num_nodes(self) -> int:
        return sum(g.num_nodes for g in self.graphs)

    @property
    def num_edges(self) -> int:
        return sum(g.num_edges for g in self.graphs)


def pointing_frames(env: VectorConstellation, env_index: int, sat: np.ndarray, t_s: np.ndarray,
                    target: np.ndarray | None) -> np.ndarray:
    """DCMs body <- inertial (3, 3, M) of satellites ``sat`` (M,) at times ``t_s`` [s] (M,),
    imager on target ids ``target`` (M,) of env ``env_index`` (None: nadir), as the simulator points."""
    geo = env._geometry_at(np.asarray(t_s, dtype=np.float64))
    m = np.arange(sat.size)
    r = geo.r_hat[:, m, sat] * env.orbits.a_m[sat]
    v_hat = geo.v_hat[:, m, sat]
    if target is None:
        bore = -r
    else:
        ecef = env.tgt_ecef[env_index, target].T  # (3, M)
        bore = ecef_to_eci_components(ecef, geo.theta[:, 0]) * R_EARTH_M - r
    return pointing_frame(bore, v_hat)


def ready_tick(env: VectorConstellation, sat: np.ndarray, theta: np.ndarray, depart_tick: np.ndarray) -> np.ndarray:
    """First tick an image may fire after a decision at ``depart_tick`` needing a slew through theta [rad]."""
    s = env.sat
    q = env.config.event_time_step_s
    beyond = theta - s.tolerance_rad[sat]
    wait = np.where(beyond > 0, slew_time_s(beyond, s.slew_rate[sat], s.slew_accel[sat]) + s.settle_s[sat], 0.0)
    return np.ceil(depart_tick + np.maximum(wait, q) / q - 1e-9).astype(np.int64)


def _tick_ceil(t_s, q: float) -> np.ndarray:
    return np.ceil(np.asarray(t_s) / q - 1e-9).astype(np.int64)


def _tick_floor(t_s, q: float) -> np.ndarray:
    return np.floor(np.asarray(t_s) / q + 1e-9).astype(np.int64)


def build_instance(env: VectorConstellation, env_index: int) -> EpisodeInstance:
    """The scheduling instance of env ``env_index``'s current episode (call right after reset)."""
    cfg = env.config
    q = cfg.event_time_step_s
    if q <= 0:
        raise PlanningError("the planner needs event_time_step_s > 0 (image times on a tick grid)")
    if not 0 <= env_index < env.num_envs:
        raise PlanningError(f"env_index must be in [0, {env.num_envs}), got {env_index}")
    if (env.t[env_index] != 0.0) or env.imaged_any[env_index].any():
        raise PlanningError("build_instance needs an episode at its start (call reset first)")
    horizon = int(_tick_floor(cfg.episode_duration_s, q))
    sats, targets, opens, closes = [], [], [], []
    for s in range(env.n):
        c = int(env.w_count[env_index, s])
        sats.append(np.full(c, s, dtype=np.int64))
        targets.append(env.w_tgt[env_index, s, :c])
        opens.append(env.w_open[env_index, s, :c])
        closes.append(env.w_close[env_index, s, :c])
    win_sat, win_target = np.concatenate(sats), np.concatenate(targets)
    win_open, win_close = np.concatenate(opens), np.concatenate(closes)
    lo = np.maximum(_tick_ceil(np.maximum(win_open, 0.0), q), 1)
    hi = np.minimum(_tick_floor(win_close, q), horizon)
    graphs = tuple(_satellite_graph(env, env_index, s, np.flatnonzero(win_sat == s), win_target, win_close, lo, hi)
                   for s in range(env.n))
    storage_slots, notes = _resources(env, env_index, win_sat)
    return EpisodeInstance(
        scenario=cfg.name, episode=env_index, tick_s=q, num_satellites=env.n,
        priority=env.tgt_priority[env_index].copy(), win_sat=win_sat, win_target=win_target,
        win_open_s=win_open, win_close_s=win_close, win_lo=lo, win_hi=hi, graphs=graphs,
        storage_slots=storage_slots, notes=notes)


def _window_pairs(idx, win_target, close, lo, hi, q, k):
    """Pairs u -> v (flat window ids) the K-slot list allows at some tick of u, with the first such tick."""
    w = idx.size
    empty = np.zeros(0, dtype=np.int64)
    if w < 2:
        return empty, empty, empty
    c = close[idx]
    # v may close before u only if it closes after u's first tick
    back = max(int((np.arange(w) - np.searchsorted(c, lo[idx] * q, side="right")).max()), 0)
    delta = np.concatenate([np.arange(-back, 0), np.arange(1, k + 1)])
    i = np.repeat(np.arange(w), delta.size)
    j = i + np.tile(delta, w)
    ok = (j >= 0) & (j < w)
    i, j = i[ok], j[ok]
    u, v = idx[i], idx[j]
    ok = (win_target[u] != win_target[v]) & (c[j] > lo[u] * q)
    i, j, u, v = i[ok], j[ok], u[ok], v[ok]
    # the K-th window below v in close order (u excluded: its target is self-imaged) must have closed
    below = np.where((i < j) & (i >= j - k), j - k - 1, j - k)
    min_tick = np.where(below >= 0, _tick_ceil(c[np.maximum(below, 0)], q), 0)
    first = np.maximum(lo[u], min_tick)
    ok = first <= hi[u]
    return u[ok], v[ok], first[ok]


def _satellite_graph(env, env_index, s_index, idx, win_target, win_close, lo, hi) -> SatelliteGraph:
    q = env.config.event_time_step_s
    u, v, first = _window_pairs(idx, win_target, win_close, lo, hi, q, env.config.k)
    # one candidate edge per departure tick in [first, hi_u]
    n = hi[u] - first + 1
    pair = np.repeat(np.arange(u.size), n)
    dep = first[pair] + (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n))
    eu, ev = u[pair], v[pair]
    arrive = np.empty(dep.size, dtype=np.int64)
    for c in range(0, dep.size, _CHUNK):
        sl = slice(c, c + _CHUNK)
        sat = np.full(dep[sl].size, s_index, dtype=np.int64)
        t_s = dep[sl] * q
        theta, _ = rotation_angle_axis(pointing_frames(env, env_index, sat, t_s, win_target[eu[sl]]),
                                       pointing_frames(env, env_index, sat, t_s, win_target[ev[sl]]))
        arrive[sl] = np.maximum(ready_tick(env, sat, theta, dep[sl].astype(np.float64)), lo[ev[sl]])
    ok = arrive <= hi[ev]
    eu, ev, dep, arrive = eu[ok], ev[ok], dep[ok], arrive[ok]
    starts = _start_nodes(env, env_index, s_index, idx, win_target, lo, hi)
    return _reachable_graph(eu, dep, ev, arrive, starts, int(lo.size), int(hi.max(initial=0)) + 1)


def _start_nodes(env, env_index, s_index, idx, win_target, lo, hi):
    """(window, tick) of each first image the decision at t = 0 (nadir pointing, K first windows) allows."""
    cand = idx[:env.config.k]
    if cand.size == 0:
        return cand, cand
    sat = np.full(cand.size, s_index, dtype=np.int64)
    zero = np.zeros(cand.size)
    theta, _ = rotation_angle_axis(pointing_frames(env, env_index, sat, zero, None),
                                   pointing_frames(env, env_index, sat, zero, win_target[cand]))
    tick = np.maximum(ready_tick(env, sat, theta, zero), lo[cand])
    ok = tick <= hi[cand]
    return cand[ok], tick[ok]


def _reachable_graph(eu, dep, ev, arrive, starts, num_windows, span) -> SatelliteGraph:
    """Keep the nodes reachable from the starts (edges go forward in time: one pass in departure order)."""
    key_src = eu * span + dep
    key_dst = ev * span + arrive
    reach = np.zeros(num_windows * span, dtype=bool)
    reach[starts[0] * span + starts[1]] = True
    order = np.argsort(dep, kind="stable")
    live = np.zeros(order.size, dtype=bool)
    src_l, dst_l = key_src[order].tolist(), key_dst[order].tolist()
    for pos in range(len(src_l)):
        if reach[src_l[pos]]:
            reach[dst_l[pos]] = True
            live[pos] = True
    keys = np.flatnonzero(reach)
    node_tick = keys % span
    by_tick = np.argsort(node_tick, kind="stable")
    keys, node_tick = keys[by_tick], node_tick[by_tick]
    node_of = {int(kk): i for i, kk in enumerate(keys)}
    e_src = np.array([node_of[k] for k in key_src[order][live].tolist()], dtype=np.int64)
    e_dst = np.array([node_of[k] for k in key_dst[order][live].tolist()], dtype=np.int64)
    srt = np.argsort(e_src, kind="stable")
    e_src, e_dst = e_src[srt], e_dst[srt]
    ptr = np.zeros(keys.size + 1, dtype=np.int64)
    np.cumsum(np.bincount(e_src, minlength=keys.size), out=ptr[1:])
    start_nodes = np.array([node_of[int(k)] for k in (starts[0] * span + starts[1]).tolist()], dtype=np.int64)
    return SatelliteGraph(keys // span, node_tick, ptr, e_dst, start_nodes)


def _resources(env, env_index, win_sat):
    """Images each satellite can still store, and what the resource check found (notes)."""
    sat = env.sat
    notes = []
    free = sat.storage_capacity_bits - env.storage_bits[env_index]
    slots = np.floor(free / sat.image_bits + 1e-9).astype(np.int64)
    counts = np.bincount(win_sat, minlength=env.n)
    binding = slots < counts
    if binding.any():
        notes.append("storage binding: at most " + ", ".join(str(int(x)) for x in slots) +
                     " images per satellite (no downlink in the model)")
    slots = np.where(binding, slots, -1)
    # energy: binding only if the worst-case drain of a capture-only plan (no sunlight, imager on
    # throughout, a full-rate slew per window) can empty the battery within the episode
    duration = env.config.episode_duration_s
    worst_power = sat.idle_power_w + sat.kind_power_w[:, 0]
    rate = sat.slew_rate * sat.inertia.max(1) / sat.wheel_inertia  # wheel speed at the peak body rate
    slew_j = 2.0 * 0.5 * sat.wheel_inertia * rate**2 / sat.wheel_e2m
    drain = worst_power * duration + slew_j * counts
    if (drain >= env.battery_j[env_index]).any():
        notes.append("energy may bind (worst-case drain " + ", ".join(f"{d / 3.6e3:.0f}" for d in drain) +
                     " Wh vs battery " + ", ".join(f"{b / 3.6e3:.0f}" for b in env.battery_j[env_index]) +
                     " Wh): not modelled, the replay shows whether the plan survives")
    return slots, tuple(notes)
