"""Physics agreement: the same episode in our simulator and in Basilisk/BSK-RL, measured.

For one scenario and seed, both simulators get the same orbit elements, epoch, targets,
stations and initial resources (:class:`ground.crosscheck.bsk_env.EpisodeDraw`). Then:

- **positions**: our J2 circular orbit against Basilisk's full dynamics (degree-10 gravity,
  drag, attitude) at every step end of the scripted run, and against a 1 s point-mass+SH
  trajectory (what BSK-RL computes windows from); errors also in our radial/in-track/cross frame;
- **eclipses**: our cylindrical-shadow edges against the 50 % illumination crossings of
  Basilisk's conical ``eclipse`` module (1 s samples), and against BSK-RL's own 30 s list;
- **access windows**: every target and ground-station window of every satellite, matched by
  overlap (per satellite, per target / per station), open and close edge errors;
- **battery and storage** under :func:`script_action`, a fixed time-phased action script that
  both simulators follow (charge, capture, desaturate, downlink), compared on a 10 s grid.

Needs ``bsk`` and ``bsk-rl`` (``make crosscheck``); the comparison maths is in
:mod:`ground.crosscheck.compare`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ground.crosscheck import compare
from interfaces.actions import Action
from interfaces.observation import action_mask
from sim.access import point_windows
from sim.config import ScenarioConfig
from sim.orbit import central_angle_rad, eci_state
from sim.scenarios import get_scenario
from sim.stations import BSK_STATIONS, station_unit_vectors

SCRIPT_PHASES_S = (1800.0, 5400.0, 6000.0)
"""Script phases: charge until 1800 s, capture until 5400 s, desaturate until 6000 s, then
downlink inside station access and capture outside it."""
SCRIPT_PHASE_NAMES = ("charge", "capture", "desaturate", "downlink/capture")


def script_action(t: float, mask: np.ndarray, k: int) -> int:
    """The fixed action script (one satellite): a function of time and the action mask only.

    Capture means the first listed opportunity (slot 0), charge when none is listed.
    """
    capture = 0 if mask[0] else Action.CHARGE.index(k)
    if t < SCRIPT_PHASES_S[0]:
        return Action.CHARGE.index(k)
    if t < SCRIPT_PHASES_S[1]:
        return capture
    if t < SCRIPT_PHASES_S[2]:
        return Action.DESATURATE.index(k)
    return Action.DOWNLINK.index(k) if mask[Action.DOWNLINK.index(k)] else capture


def physics_config(
    scenario: str | ScenarioConfig, num_targets: int | None = None, initial_battery_fraction: float = 0.5
) -> ScenarioConfig:
    """The scenario with a half-full battery (so charging shows) and optionally fewer targets."""
    cfg = get_scenario(scenario)
    sat = cfg.satellite.model_copy(update={"initial_battery_fraction": initial_battery_fraction})
    update = {"satellite": sat}
    if num_targets is not None:
        update["num_targets"] = int(num_targets)
    return cfg.model_copy(update=update)


def _our_windows(env) -> tuple[list, list, list]:
    """(target windows, station windows, eclipses) of env 0 as (key, open, close) lists."""
    n, dur = env.n, env.config.episode_duration_s
    tw = []
    for i in range(n):
        for w in range(int(env.w_count[0, i])):
            tw.append(((i, int(env.w_tgt[0, i, w])), env.w_open[0, i, w], env.w_close[0, i, w]))
    lam = central_angle_rad(env.orbits.a_m[0], math.radians(env.config.station_min_elevation_deg))
    gs = point_windows(
        env._params, station_unit_vectors()[None], np.zeros(n, dtype=np.int64), float(np.cos(lam)), 0.0, dur
    )
    sw = [
        ((int(r), BSK_STATIONS[int(p)][0]), o, c)
        for r, p, o, c in zip(gs.row, gs.point, gs.open_s, gs.close_s, strict=True)
    ]
    ecl = [  # the env's list runs past the episode by the observation horizon: the run's span only
        (i, s, e) for i in range(n) for s, e in zip(env.ecl_start[i], env.ecl_end[i], strict=True) if s < dur
    ]
    return tw, sw, ecl


def _bsk_windows(bsk) -> tuple[list, list]:
    from ground.crosscheck.bsk_env import target_index

    tw, sw = [], []
    for i, sat in enumerate(bsk.satellites):
        for opp in sat.opportunities:
            o, c = opp["window"]
            if opp["type"] == "target":
                tw.append(((i, target_index(opp["object"])), o, c))
            elif opp["type"] == "ground_station":
                sw.append(((i, str(opp["object"]).removeprefix("GroundStation")), o, c))
    return tw, sw


def _dense_trajectory(sat, utc: str, t_end: float, dt: float = 1.0):
    """1 s point-mass + degree-10 trajectory with Basilisk's conical eclipse model."""
    from bsk_rl.utils.orbital import TrajectorySimulator

    traj = TrajectorySimulator(utc, rN=np.asarray(sat.trajectory.rN_init), vN=np.asarray(sat.trajectory.vN_init), dt=dt)
    traj.extend_to(t_end)
    return traj.times, np.asarray(traj._r_BN_N_log), np.asarray(traj._illuminationFactor_log)


def _bskrl_eclipses(sat, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    traj = sat.trajectory
    t = 0.0
    while t < t_end:
        traj.next_eclipse(t)
        t += 1000.0
    return np.array(traj._eclipse_starts), np.array(traj._eclipse_ends)


def run_physics(scenario: str, seed: int = 0, num_targets: int | None = None) -> dict:
    """Run one scenario in both simulators and return {"summary": ..., "series": ...}."""
    from ground.crosscheck.bsk_env import EpisodeDraw, build_env, spice_utc
    from sim.core import VectorConstellation

    wall0 = time.time()
    cfg = physics_config(scenario, num_targets)
    ours = VectorConstellation(cfg, num_envs=1, seed=seed, autoreset=False)
    bsk = build_env(cfg, ours.orbits_j2000)
    bsk.reset(EpisodeDraw.from_sim(ours, 0, seed=seed))
    n, k, dur = ours.n, ours.k, cfg.episode_duration_s
    utc = spice_utc(cfg.epoch_utc)

    # --- windows and eclipses computed at reset
    tw_o, sw_o, ecl_o = _our_windows(ours)
    tw_b, sw_b = _bsk_windows(bsk)
    target_match = compare.match_windows(tw_o, tw_b, 0.0, dur)
    station_match = compare.match_windows(sw_o, sw_b, 0.0, dur)

    ecl_err, ecl_bskrl_err, traj_err_km = [], [], []
    penumbra_s = []
    for i, sat in enumerate(bsk.satellites):
        t_d, r_d, illum = _dense_trajectory(sat, utc, dur)
        down, up = compare.crossings(t_d, illum, 0.5)
        ours_s = np.array([s for j, s, _ in ecl_o if j == i])
        ours_e = np.array([e for j, _, e in ecl_o if j == i])
        inside = lambda x: x[(x > 1.0) & (x < dur - 1.0)]  # noqa: E731
        ecl_err += [compare.match_events(inside(ours_s), down), compare.match_events(inside(ours_e), up)]
        pd, _ = compare.crossings(t_d, illum, 0.999)
        ud, _ = compare.crossings(t_d, illum, 0.001)
        if pd.size and ud.size:
            penumbra_s.append(float(np.median(ud[: min(len(ud), len(pd))] - pd[: min(len(ud), len(pd))])))
        b_s, b_e = _bskrl_eclipses(sat, dur)
        ecl_bskrl_err += [compare.match_events(inside(ours_s), b_s), compare.match_events(inside(ours_e), b_e)]
        r_o = eci_state(ours._params, t_d[:, None])[0] @ ours.pole_frame  # pole frame -> J2000
        traj_err_km.append(np.linalg.norm(r_d - r_o[:, i], axis=-1) / 1e3)

    # --- the scripted run, both simulators
    def run_ours():
        rec = {"t": [0.0], "battery": [ours.battery_j[0].copy()], "storage": [ours.storage_bits[0].copy()]}
        captures = 0
        while True:
            mask = ours.action_masks()[0]
            t = float(ours.t[0])
            act = np.array([[script_action(t, mask[i], k) for i in range(n)]])
            _, _, term, trunc, info = ours.step(act)
            captures += int(info["captured"].sum())
            rec["t"].append(float(ours.t[0]))
            rec["battery"].append(ours.battery_j[0].copy())
            rec["storage"].append(ours.storage_bits[0].copy())
            if term[0] or trunc[0]:
                out = {key: np.array(v) for key, v in rec.items()}
                out["images"] = captures
                return out

    def run_bsk():
        from ground.crosscheck.adapter import satellite_telemetry

        env = bsk.env
        sats = bsk.satellites

        def snap(rec):
            rec["t"].append(float(env.simulator.sim_time))
            rec["battery"].append([s.dynamics.battery_charge for s in sats])
            rec["storage"].append([s.dynamics.storage_level for s in sats])
            rec["r"].append([s.dynamics.r_BN_N for s in sats])

        rec = {"t": [], "battery": [], "storage": [], "r": []}
        snap(rec)
        steps = 0
        while True:
            actions = {}
            for s in sats:
                if s.name in env.agents:
                    tel = satellite_telemetry(s, env, k)
                    actions[s.name] = script_action(float(tel.mission_time_s), action_mask(tel), k)
            _, _, term, trunc, _ = env.step(actions)
            steps += 1
            snap(rec)
            if any(term.values()) or any(trunc.values()) or not env.agents:
                out = {key: np.array(v, dtype=np.float64) for key, v in rec.items()}
                out["steps"] = steps
                out["images"] = int(sum(s.imaged for s in sats))  # BSK-RL's image events
                return out

    t0 = time.time()
    ro = run_ours()
    rb = run_bsk()
    bsk_script_s = time.time() - t0

    # positions at Basilisk's step ends (full dynamics)
    r_o, v_o = (x @ ours.pole_frame for x in eci_state(ours._params, rb["t"][:, None]))  # -> J2000
    dyn_err = np.linalg.norm(rb["r"] - r_o, axis=-1) / 1e3  # (T, N) km
    ric = compare.ric_errors(r_o, v_o, rb["r"]) / 1e3
    # battery / storage on a common grid
    t_end = min(ro["t"][-1], rb["t"][-1])
    grid = np.arange(0.0, t_end + 1e-9, 10.0)
    bat_o, bat_b = compare.resample(ro["t"], ro["battery"], grid), compare.resample(rb["t"], rb["battery"], grid)
    sto_o, sto_b = compare.resample(ro["t"], ro["storage"], grid), compare.resample(rb["t"], rb["storage"], grid)
    image_bits = float(ours.sat.image_bits[0])
    d_bat = (bat_o - bat_b) / 3600.0
    d_sto = sto_o - sto_b

    bounds = (0.0, *SCRIPT_PHASES_S, float(grid[-1]))
    phase_err = {}
    for name, a, b in zip(SCRIPT_PHASE_NAMES, bounds[:-1], bounds[1:], strict=True):
        ia, ib = np.searchsorted(grid, [a, b - 1e-9])
        ib = min(ib, len(grid) - 1)
        gain_o = (bat_o[ib] - bat_o[ia]) / 3600.0
        gain_b = (bat_b[ib] - bat_b[ia]) / 3600.0
        phase_err[name] = {
            "ours_wh": float(gain_o.mean()),
            "bsk_wh": float(gain_b.mean()),
            "error_wh": float(np.abs(gain_o - gain_b).max()),
        }

    summary = {
        "scenario": cfg.name,
        "seed": seed,
        "satellites": n,
        "targets": cfg.num_targets,
        "episode_s": dur,
        "epoch_utc": cfg.epoch_utc,
        "position": {
            "dynamics_max_km": float(dyn_err.max()),
            "dynamics_rms_km": float(np.sqrt(np.mean(dyn_err**2))),
            "dynamics_final_km": float(dyn_err[-1].max()),
            "trajectory_max_km": float(max(e.max() for e in traj_err_km)),
            "ric_max_km": [float(np.abs(ric[..., j]).max()) for j in range(3)],
        },
        "eclipse": {
            "edges": compare.error_stats(np.concatenate(ecl_err)),
            "vs_bskrl": compare.error_stats(np.concatenate(ecl_bskrl_err)),
            "penumbra_duration_s": float(np.median(penumbra_s)) if penumbra_s else float("nan"),
            "count_ours": len(ecl_o),
        },
        "target_windows": target_match.summary(),
        "station_windows": station_match.summary(),
        "battery": {
            "max_abs_wh": float(np.abs(d_bat).max()),
            "final_wh": float(d_bat[-1].mean()),
            "rms_wh": float(np.sqrt(np.mean(d_bat**2))),
            "phases": phase_err,
        },
        "storage": {
            "max_abs_bits": float(np.abs(d_sto).max()),
            "final_bits": float(d_sto[-1].mean()),
            "max_abs_images": float(np.abs(d_sto).max() / image_bits),
            "images_ours": ro["images"],
            "images_bsk": rb["images"],
        },
        "steps": {"ours": int(len(ro["t"]) - 1), "bsk": int(rb["steps"])},
        "wall_s": {"total": time.time() - wall0, "bsk_script": bsk_script_s},
    }
    summary["violations"] = compare.check_tolerances(summary)
    dec = max(1, len(grid) // 400)
    series = {
        "pos_t": _r(rb["t"]),
        "pos_err_km": _r(dyn_err.max(-1)),
        "pos_in_track_km": _r(ric[..., 1].mean(-1)),
        "pos_radial_km": _r(ric[..., 0].mean(-1)),
        "grid_t": _r(grid[::dec]),
        "battery_ours_wh": _r(bat_o[::dec] / 3600.0),
        "battery_bsk_wh": _r(bat_b[::dec] / 3600.0),
        "storage_ours_gbit": _r(sto_o[::dec] / 1e9),
        "storage_bsk_gbit": _r(sto_b[::dec] / 1e9),
        "target_edge_err_s": _r(np.concatenate([target_match.open_err_s, target_match.close_err_s])),
        "station_edge_err_s": _r(np.concatenate([station_match.open_err_s, station_match.close_err_s])),
    }
    return {"summary": summary, "series": series}


def _r(a: np.ndarray, digits: int = 3) -> list:
    a = np.asarray(a, dtype=np.float64)
    return (
        [None if not np.isfinite(x) else round(float(x), digits) for x in a.ravel()]
        if a.ndim == 1
        else [_r(row, digits) for row in a]
    )
