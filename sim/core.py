"""The batched, event-driven constellation simulator every API is a view of.

``VectorConstellation(config, num_envs=B)`` steps B independent episodes of an N-satellite
scenario at once; every state variable is a numpy array shaped (B, N, ...). One call of
:meth:`VectorConstellation.step` is one decision step (BSK-RL semantics,
``../shared/design/bsk-defaults.md``):

- every satellite submits an action (see :mod:`interfaces.actions`); re-selecting the task a
  satellite is already doing continues it, anything else starts a new task (and a slew);
- the step runs until the first *event* of any live satellite: an image taken, a capture
  failed because the target's window closed, or a fixed-duration action (20 s) finished,
  capped by ``max_step_duration_s`` and the episode end;
- reward (team, shared): the priority of each target imaged for the first time by any
  satellite (n satellites imaging it in the same step share it, p/n each), -100 for each
  satellite that fails (battery empty, any wheel at its speed limit). A failure terminates
  the episode (``team_terminates_on_failure``), the time limit truncates it.

Subsystem models: :mod:`sim.orbit` (J2 circular orbits), :mod:`sim.access` (windows),
:mod:`sim.attitude` (slews, wheels), power and storage below (SI units throughout).
Observations are built by :func:`interfaces.observation.encode` from raw telemetry, exactly
as the flight runtime builds them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from interfaces.observation import action_mask, encode, get_spec, global_state
from interfaces.telemetry import SatelliteTelemetry
from sim.access import eclipse_windows, pack_windows, point_windows
from sim.attitude import (
    NADIR,
    SUN,
    TARGET,
    interpolate_attitude,
    peak_slew_rate,
    pointing_frame,
    rotation_angle,
    rotation_axis,
    slew_time_s,
    wheel_speeds,
)
from sim.config import ScenarioConfig
from sim.constants import R_EARTH_M
from sim.ephemeris import earth_rotation_angle, gmst_rad, julian_date, sun_direction_eci
from sim.orbit import CircularOrbits, central_angle_rad, ecef_to_eci, eci_state
from sim.scenarios import get_scenario
from sim.stations import station_unit_vectors

# task kinds (internal); CAPTURE covers every capture slot
CAPTURE, DOWNLINK, DESATURATE, CHARGE = 0, 1, 2, 3
_RESET_CHUNK_ROWS = 32  # satellite rows per vectorised window computation (keeps arrays in cache)
_POINTER_STEP = 4  # windows tested per pointer-advance pass
_LOOKAHEAD_WIDE = 64  # fallback look-ahead for rows with many self-imaged windows ahead
_LOOKAHEAD = 8  # windows scanned past the pointer when listing the next K opportunities
_EPS_S = 1e-9


@dataclass(frozen=True)
class SatelliteArrays:
    """Per-satellite constants, shaped (N,) (or (N, 3)), SI units."""

    battery_capacity_j: np.ndarray
    storage_capacity_bits: np.ndarray
    image_bits: np.ndarray
    downlink_rate_bps: np.ndarray
    wheel_limit_rad_s: np.ndarray
    wheel_inertia: np.ndarray
    inertia: np.ndarray  # (N, 3)
    panel_peak_w: np.ndarray
    idle_power_w: np.ndarray
    kind_power_w: np.ndarray  # (N, 4): extra load per task kind
    slew_rate: np.ndarray
    slew_accel: np.ndarray
    settle_s: np.ndarray
    tolerance_rad: np.ndarray
    desat_torque: np.ndarray

    @classmethod
    def from_config(cls, cfg: ScenarioConfig) -> SatelliteArrays:
        sats = cfg.satellites()

        def arr(f):
            return np.array([f(s) for s in sats], dtype=np.float64)

        return cls(
            battery_capacity_j=arr(lambda s: s.battery_capacity_j),
            storage_capacity_bits=arr(lambda s: s.storage_capacity_bits),
            image_bits=arr(lambda s: s.image_bits),
            downlink_rate_bps=arr(lambda s: s.downlink_rate_bps),
            wheel_limit_rad_s=arr(lambda s: s.wheel_limit_rad_s),
            wheel_inertia=arr(lambda s: s.wheel_spin_inertia_kg_m2),
            inertia=np.array([s.inertia_kg_m2 for s in sats], dtype=np.float64),
            panel_peak_w=arr(lambda s: s.panel_peak_power_w),
            idle_power_w=arr(lambda s: s.base_power_w + s.wheel_power_w),
            kind_power_w=np.array([[s.instrument_power_w, s.transmitter_power_w, s.desat_power_w, 0.0]
                                   for s in sats], dtype=np.float64),
            slew_rate=arr(lambda s: s.slew_rate_rad_s),
            slew_accel=arr(lambda s: s.slew_accel_rad_s2),
            settle_s=arr(lambda s: s.settle_time_s),
            tolerance_rad=arr(lambda s: s.imaging_pointing_tolerance_rad),
            desat_torque=arr(lambda s: s.desat_torque_n_m),
        )


def build_orbits(cfg: ScenarioConfig, theta0: float) -> CircularOrbits:
    """Orbit elements of every satellite of the constellation (paper supplement Table 2)."""
    c = cfg.constellation
    n = c.num_satellites
    a = np.full(n, R_EARTH_M + c.altitude_m)
    inc = np.full(n, np.deg2rad(c.inclination_deg))
    k = np.arange(n)
    if c.kind in ("single", "cluster"):
        raan = np.full(n, np.deg2rad(c.raan_deg))
        u = np.deg2rad(c.arg_latitude_deg - k * c.cluster_spacing_deg)  # satellite k trails the leader
    elif c.kind == "walker":  # i: t/p/f (Walker 1984)
        per_plane = n // c.walker_planes
        plane = k // per_plane
        slot = k % per_plane
        raan = np.deg2rad(c.raan_deg + plane * 360.0 / c.walker_planes)
        u = np.deg2rad(c.arg_latitude_deg + slot * 360.0 / per_plane + plane * c.walker_phasing * 360.0 / n)
    else:
        a = np.array([R_EARTH_M + e.altitude_m for e in c.elements])
        inc = np.deg2rad([e.inclination_deg for e in c.elements])
        raan = np.deg2rad([e.raan_deg for e in c.elements])
        u = np.deg2rad([e.arg_latitude_deg for e in c.elements])
    return CircularOrbits(a, inc, np.asarray(raan, float), np.asarray(u, float), theta0)


class VectorConstellation:
    """B independent episodes of one scenario, stepped together (the trainers' API).

    Arrays: observations (B, N, obs_dim) float32, action masks (B, N, K+3) bool, global state
    (B, N * obs_dim), rewards (B,) team reward (also broadcast per satellite in ``info``),
    terminations/truncations (B,). With ``autoreset`` a finished env is reset inside
    :meth:`step`; its last observation is in ``info["final_obs"]`` and its episode statistics
    in ``info["episode"]`` (entries valid where ``info["episode_done"]``).
    """

    def __init__(self, config: ScenarioConfig | str, num_envs: int = 1, seed: int | None = None,
                 autoreset: bool = True) -> None:
        self.config = get_scenario(config)
        cfg = self.config
        self.num_envs = int(num_envs)
        if self.num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.autoreset = autoreset
        self.n = cfg.num_satellites
        self.k = cfg.k
        self.spec = get_spec(cfg.observation, cfg.k)
        self.obs_dim = self.spec.obs_dim
        self.n_actions = self.spec.n_actions
        self.sat = SatelliteArrays.from_config(cfg)
        self.jd0 = julian_date(cfg.epoch_utc)
        self.theta0 = gmst_rad(self.jd0)
        self.orbits = build_orbits(cfg, self.theta0)
        self._params = self.orbits.params()
        self._lam_img = float(central_angle_rad(self.orbits.a_m[0], np.deg2rad(cfg.imaging_min_elevation_deg)))
        self._cos_img = float(np.cos(self._lam_img))
        self._duration = cfg.episode_duration_s
        self._precompute_orbit_windows()
        self._rngs: list[np.random.Generator] = []
        self._alloc(width=64)
        self.reset(seed=seed)

    # ------------------------------------------------------------------ set-up
    def _precompute_orbit_windows(self) -> None:
        """Ground-station and eclipse windows depend only on the orbits: compute them once."""
        cfg, n = self.config, self.n
        stations = station_unit_vectors()[None]
        lam_gs = central_angle_rad(self.orbits.a_m[0], np.deg2rad(cfg.station_min_elevation_deg))
        gs = point_windows(self._params, stations, np.zeros(n, dtype=np.int64), float(np.cos(lam_gs)),
                           0.0, self._duration)
        self.gs_open, self.gs_close, _, _ = pack_windows(gs, n, sort_by="open", merge_overlaps=True)
        ecl = eclipse_windows(self._params, self.jd0, 0.0, self._duration)
        self.ecl_start, self.ecl_end, _, _ = pack_windows(ecl, n, sort_by="open")

    def _alloc(self, width: int) -> None:
        b, n, t = self.num_envs, self.n, self.config.num_targets
        self.w_open = np.full((b, n, width), np.inf)
        self.w_close = np.full((b, n, width), np.inf)
        self.w_tgt = np.full((b, n, width), -1, dtype=np.int64)
        self.w_count = np.zeros((b, n), dtype=np.int64)
        self.tgt_ecef = np.zeros((b, t, 3))
        self.tgt_priority = np.zeros((b, t))
        self.imaged_any = np.zeros((b, t), dtype=bool)
        self.imaged_self = np.zeros((b, n, t), dtype=bool)
        self.t = np.zeros(b)
        self.battery_j = np.zeros((b, n))
        self.storage_bits = np.zeros((b, n))
        self.h_inertial = np.zeros((b, n, 3))
        self.torque_dist = np.zeros((b, n, 3))
        self.alive = np.ones((b, n), dtype=bool)
        self.ptr = np.zeros((b, n), dtype=np.int64)
        self.task_active = np.zeros((b, n), dtype=bool)
        self.task_kind = np.full((b, n), CHARGE, dtype=np.int64)
        self.task_tgt = np.full((b, n), -1, dtype=np.int64)
        self.task_done_t = np.zeros((b, n))
        self.task_image_t = np.full((b, n), np.inf)
        self.task_close_t = np.full((b, n), np.inf)
        self.mode = np.full((b, n), NADIR, dtype=np.int64)
        self.mode_tgt = np.zeros((b, n), dtype=np.int64)
        self.slew_c0 = np.broadcast_to(np.eye(3), (b, n, 3, 3)).copy()
        self.attitude_dcm = self.slew_c0.copy()  # body <- inertial DCM at the current time
        self.slew_start = np.zeros((b, n))
        self.slew_dur = np.zeros((b, n))
        self.slew_rate_peak = np.zeros((b, n))
        self.slew_axis = np.zeros((b, n, 3))
        self.up_tgt = np.full((b, n, self.k), -1, dtype=np.int64)
        self.up_open = np.full((b, n, self.k), np.inf)
        self.up_close = np.full((b, n, self.k), np.inf)
        self.wheel_speed = np.zeros((b, n, 3))
        self._stats = {key: np.zeros(b) for key in _STAT_KEYS}

    def _grow_windows(self, width: int) -> None:
        extra = width - self.w_open.shape[2]
        pad = ((0, 0), (0, 0), (0, extra))
        self.w_open = np.pad(self.w_open, pad, constant_values=np.inf)
        self.w_close = np.pad(self.w_close, pad, constant_values=np.inf)
        self.w_tgt = np.pad(self.w_tgt, pad, constant_values=-1)

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        """Reset every env; ``seed`` reseeds env i with SeedSequence(seed).spawn(B)[i]."""
        seqs = np.random.SeedSequence(seed).spawn(self.num_envs)
        self._rngs = [np.random.default_rng(s) for s in seqs]
        self._reset_envs(np.arange(self.num_envs))
        obs, mask = self._observe_and_mask()
        return obs, self.info(mask)

    def _reset_envs(self, envs: np.ndarray) -> None:
        cfg, n, m = self.config, self.n, envs.size
        rnd = cfg.randomization
        # one generator per env keeps env i's episodes independent of the batch size (batch == single
        # env, element for element); a few vectorised draws per env, the window maths below is batched
        draws = [self._draw_episode(self._rngs[e]) for e in envs]
        z = np.stack([d["z"] for d in draws])
        lon = np.stack([d["lon"] for d in draws])
        rho = np.sqrt(1.0 - z * z)
        pts = np.stack([rho * np.cos(lon), rho * np.sin(lon), z], axis=-1)  # (M, T, 3)
        self.tgt_ecef[envs] = pts
        self.tgt_priority[envs] = np.stack([d["priority"] for d in draws])
        w_open, w_close, w_tgt, count = self._target_windows(pts)
        if w_open.shape[1] > self.w_open.shape[2]:
            self._grow_windows(max(w_open.shape[1], int(self.w_open.shape[2] * 1.5)))
        width = self.w_open.shape[2]
        pad = ((0, 0), (0, width - w_open.shape[1]))
        self.w_open[envs] = np.pad(w_open, pad, constant_values=np.inf).reshape(m, n, width)
        self.w_close[envs] = np.pad(w_close, pad, constant_values=np.inf).reshape(m, n, width)
        self.w_tgt[envs] = np.pad(w_tgt, pad, constant_values=-1).reshape(m, n, width)
        self.w_count[envs] = count.reshape(m, n)

        sat = self.sat
        batt_frac = np.stack([d["battery"] for d in draws]) if rnd.battery else \
            np.broadcast_to([s.initial_battery_fraction for s in cfg.satellites()], (m, n))
        stor_frac = np.stack([d["storage"] for d in draws]) if rnd.storage else \
            np.broadcast_to([s.initial_storage_fraction for s in cfg.satellites()], (m, n))
        self.battery_j[envs] = batt_frac * sat.battery_capacity_j
        self.storage_bits[envs] = stor_frac * sat.storage_capacity_bits
        self.t[envs] = 0.0
        self.imaged_any[envs] = False
        self.imaged_self[envs] = False
        self.alive[envs] = True
        self.ptr[envs] = 0
        self.task_active[envs] = False
        self.task_kind[envs] = CHARGE
        self.task_tgt[envs] = -1
        self.mode[envs] = NADIR
        self.mode_tgt[envs] = 0
        self.slew_dur[envs] = 0.0
        self.slew_start[envs] = 0.0
        self.slew_rate_peak[envs] = 0.0
        c0 = self._mode_frames(envs, self.t[envs])
        self.slew_c0[envs] = c0
        # initial wheel speeds are body-frame; store the inertial total momentum they imply
        omega0 = np.stack([d["wheels"] for d in draws]) if rnd.wheel_speeds else np.zeros((m, n, 3))
        h_body = omega0 * sat.wheel_inertia[None, :, None]
        self.h_inertial[envs] = np.einsum("mnji,mnj->mni", c0, h_body)
        self.torque_dist[envs] = np.stack([d["torque"] for d in draws]) if rnd.attitude_disturbance else 0.0
        for key in _STAT_KEYS:
            self._stats[key][envs] = 0.0
        self._refresh(envs)

    def _target_windows(self, pts: np.ndarray):
        """Packed target windows of M envs' target sets (M, T, 3), computed in cache-sized chunks."""
        n, m = self.n, pts.shape[0]
        chunk = max(1, _RESET_CHUNK_ROWS // n)
        parts = []
        for lo in range(0, m, chunk):
            sub = pts[lo:lo + chunk]
            rows = _tile_params(self._params, sub.shape[0])
            wins = point_windows(rows, sub, np.repeat(np.arange(sub.shape[0]), n), self._cos_img, 0.0,
                                 self._duration)
            parts.append(pack_windows(wins, sub.shape[0] * n, sort_by="close"))
        width = max(p[0].shape[1] for p in parts)

        def cat(i, fill):
            return np.concatenate([np.pad(p[i], ((0, 0), (0, width - p[i].shape[1])), constant_values=fill)
                                   for p in parts])

        return cat(0, np.inf), cat(1, np.inf), cat(2, -1), np.concatenate([p[3] for p in parts])

    def _draw_episode(self, rng: np.random.Generator) -> dict:
        cfg, n = self.config, self.n
        rnd = cfg.randomization
        t = cfg.num_targets
        wheel_max = rnd.wheel_speed_range_rpm * 2 * np.pi / 60
        return {
            "z": rng.uniform(-1.0, 1.0, t),
            "lon": rng.uniform(0.0, 2 * np.pi, t),
            "priority": rng.uniform(0.0, 1.0, t),
            "battery": rng.uniform(*rnd.battery_range, n),
            "storage": rng.uniform(*rnd.storage_range, n),
            "wheels": rng.uniform(-wheel_max, wheel_max, (n, 3)),
            "torque": rng.normal(0.0, rnd.disturbance_torque_std_n_m, (n, 3)),
        }

    # ------------------------------------------------------------------ geometry
    def _sat_state(self, envs: np.ndarray | slice, t: np.ndarray):
        """ECI position [m] and velocity direction of every satellite of ``envs`` at env times t."""
        return eci_state(self._params, np.asarray(t)[:, None])

    def _sun(self, t: np.ndarray) -> np.ndarray:
        return sun_direction_eci(self.jd0 + np.asarray(t) / 86400.0)

    def _target_eci(self, envs, tgt: np.ndarray, t: np.ndarray) -> np.ndarray:
        ecef = np.take_along_axis(self.tgt_ecef[envs], tgt.reshape(tgt.shape[0], -1, 1), axis=1)
        theta = earth_rotation_angle(self.theta0, t)[:, None]
        return ecef_to_eci(ecef, theta) * R_EARTH_M

    def _boresight(self, envs, t, mode, tgt) -> tuple[np.ndarray, np.ndarray]:
        """Imager boresight (not normalised) for the given modes at env times t, and the velocity direction."""
        r, v = self._sat_state(envs, t)
        tgt_dir = self._target_eci(envs, np.maximum(tgt, 0), t) - r
        sun = np.broadcast_to(-self._sun(t)[:, None, :], r.shape)
        bore = np.where((mode == NADIR)[..., None], -r, np.where((mode == TARGET)[..., None], tgt_dir, sun))
        return bore, v

    def _frames(self, envs, t, mode, tgt) -> np.ndarray:
        """Pointing DCMs (M, N, 3, 3) for the given modes at env times t."""
        return pointing_frame(*self._boresight(envs, t, mode, tgt))

    def _mode_frames(self, envs, t) -> np.ndarray:
        return self._frames(envs, t, self.mode[envs], self.mode_tgt[envs])

    def _attitude(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Current DCM of every satellite at env times t (following any slew in progress)."""
        envs = slice(None)
        target = self._mode_frames(envs, t)
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(self.slew_dur > 0, (t[:, None] - self.slew_start) / self.slew_dur, 1.0)
        moving = frac < 1.0
        if moving.any():  # only satellites still slewing need the eigen-axis interpolation
            target[moving] = interpolate_attitude(self.slew_c0[moving], target[moving], frac[moving])
        return target, frac

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every env by one decision step. ``actions``: (B, N) ints in [0, K+3)."""
        b, n, k = self.num_envs, self.n, self.k
        act = np.asarray(actions, dtype=np.int64).reshape(b, n)
        if ((act < 0) | (act >= self.n_actions)).any():
            raise ValueError(f"actions must lie in [0, {self.n_actions}), got {act.min()}..{act.max()}")
        sat, cfg = self.sat, self.config
        t0 = self.t.copy()
        alive = self.alive
        is_cap = act < k
        slot = np.clip(act, 0, k - 1)[..., None]
        cap_tgt = np.take_along_axis(self.up_tgt, slot, -1)[..., 0]
        cap_open = np.take_along_axis(self.up_open, slot, -1)[..., 0]
        cap_close = np.take_along_axis(self.up_close, slot, -1)[..., 0]
        invalid = is_cap & (cap_tgt < 0)
        kind = np.where(is_cap, CAPTURE, act - k + 1)
        kind = np.where(invalid, CHARGE, kind)
        tgt = np.where(kind == CAPTURE, cap_tgt, -1)
        same = self.task_active & (kind == self.task_kind) & (tgt == self.task_tgt)
        new = alive & ~same

        # --- start new tasks: pointing mode, slew, completion time
        c_now = self.attitude_dcm  # computed when time last moved (same t0)
        # BSK-RL: capture points the imager at the target, downlink at nadir; charge and
        # desaturate point the solar panel at the Sun
        new_mode = np.select([kind == CAPTURE, kind == DOWNLINK], [TARGET, NADIR], SUN)
        new_mode_tgt = np.where(kind == CAPTURE, tgt, self.mode_tgt)
        c_new = self._frames(slice(None), t0, new_mode, new_mode_tgt)
        theta = rotation_angle(c_now, c_new)
        repoint = new & ((new_mode != self.mode) | (new_mode_tgt != self.mode_tgt) | (theta > 1e-9))
        theta = np.where(repoint, theta, 0.0)
        dur = np.where(theta > 1e-9, slew_time_s(theta, sat.slew_rate, sat.slew_accel) + sat.settle_s, 0.0)
        peak = peak_slew_rate(theta, sat.slew_rate, sat.slew_accel)
        axis = rotation_axis(c_now, c_new)
        # slew start: the stored momentum seen in the old and new body frames plus the slew's I*omega
        h_rate = sat.inertia * (peak[..., None] * axis)
        jw = sat.wheel_inertia[:, None]
        w_start = np.abs((np.einsum("bnij,bnj->bni", c_now, self.h_inertial) - h_rate) / jw).max(-1)
        w_end = np.abs((np.einsum("bnij,bnj->bni", c_new, self.h_inertial) - h_rate) / jw).max(-1)
        slew_wheel_fail = repoint & (np.maximum(w_start, w_end) >= sat.wheel_limit_rad_s)

        self.slew_c0 = np.where(repoint[..., None, None], c_now, self.slew_c0)
        self.slew_start = np.where(repoint, t0[:, None], self.slew_start)
        self.slew_dur = np.where(repoint, dur, self.slew_dur)
        self.slew_rate_peak = np.where(repoint, peak, self.slew_rate_peak)
        self.slew_axis = np.where(repoint[..., None], axis, self.slew_axis)
        self.mode = np.where(new, new_mode, self.mode)
        self.mode_tgt = np.where(new, new_mode_tgt, self.mode_tgt)

        beyond_tol = theta - sat.tolerance_rad
        ready = t0[:, None] + np.where(
            beyond_tol > 0, slew_time_s(beyond_tol, sat.slew_rate, sat.slew_accel) + sat.settle_s, 0.0)
        # an image takes at least one tick (Basilisk checks the imaging event after the action is
        # set), and with no room for it the imager keeps trying until the window closes (BSK-RL)
        ready = np.maximum(ready, t0[:, None] + cfg.event_time_step_s)
        image_t = self._on_tick(np.maximum(ready, cap_open))
        no_room = self.storage_bits + sat.image_bits > sat.storage_capacity_bits
        image_t = np.where(no_room, np.inf, image_t)
        cap_done_t = np.where(image_t <= cap_close, image_t, self._on_tick(cap_close))
        fixed_done_t = t0[:, None] + cfg.fixed_action_duration_s
        self.task_done_t = np.where(new, np.where(kind == CAPTURE, cap_done_t, fixed_done_t), self.task_done_t)
        self.task_image_t = np.where(new, np.where(kind == CAPTURE, image_t, np.inf), self.task_image_t)
        self.task_close_t = np.where(new, np.where(kind == CAPTURE, cap_close, np.inf), self.task_close_t)
        self.task_kind = np.where(new, kind, self.task_kind)
        self.task_tgt = np.where(new, tgt, self.task_tgt)
        self.task_active = self.task_active | new

        # --- the step ends at the first event of any live satellite
        horizon = np.where(alive, self.task_done_t, np.inf).min(axis=1)
        t1 = np.minimum(np.minimum(horizon, t0 + cfg.max_step_duration_s), self._duration)
        t1 = np.maximum(t1, t0)
        dt = (t1 - t0)[:, None]

        # --- power (Eq.: dE/dt = P_solar - P_load; panel normal is -boresight)
        energy_in = self._solar_energy(t0, t1)
        load = sat.idle_power_w + np.take_along_axis(
            np.broadcast_to(sat.kind_power_w, (b, n, 4)), self.task_kind[..., None], -1)[..., 0]
        energy_out = load * dt
        battery = self.battery_j + energy_in - energy_out
        battery_fail = alive & (battery <= 0.0)
        self.battery_j = np.where(alive, np.clip(battery, 0.0, sat.battery_capacity_j), self.battery_j)

        # --- storage: downlink drains inside a station window, captures add images
        in_gs = _overlap(t0, t1, self.gs_open, self.gs_close)
        downlinked = np.where(alive & (self.task_kind == DOWNLINK),
                              np.minimum(self.storage_bits, sat.downlink_rate_bps * in_gs), 0.0)
        self.storage_bits = self.storage_bits - downlinked
        finished = alive & self.task_active & (self.task_done_t <= t1[:, None] + _EPS_S)
        cap_finished = finished & (self.task_kind == CAPTURE)
        window_ok = self.task_image_t <= self.task_close_t
        room = self.storage_bits + sat.image_bits <= sat.storage_capacity_bits
        success = cap_finished & window_ok & room
        self.storage_bits = self.storage_bits + np.where(success, sat.image_bits, 0.0)

        # --- wheels: disturbance adds momentum, desaturation removes it
        self.h_inertial = self.h_inertial + self.torque_dist * dt[..., None]
        desat_time = np.where(alive & (self.task_kind == DESATURATE), dt, 0.0)
        h_norm = np.linalg.norm(self.h_inertial, axis=-1)
        scale = np.where(h_norm > 0, np.maximum(0.0, 1.0 - sat.desat_torque * desat_time / np.maximum(h_norm, 1e-300)),
                         1.0)
        self.h_inertial = self.h_inertial * scale[..., None]

        # --- reward: first capture of a target by anyone; simultaneous captures share it
        env_idx = np.arange(b)[:, None]
        tgt_safe = np.maximum(self.task_tgt, 0)
        first = success & ~self.imaged_any[env_idx, tgt_safe]
        same_tgt = (self.task_tgt[:, :, None] == self.task_tgt[:, None, :]) & first[:, None, :]
        sharers = np.maximum(same_tgt.sum(-1), 1)
        prio = self.tgt_priority[env_idx, tgt_safe]
        sat_capture_reward = np.where(first, prio / sharers, 0.0)
        self.imaged_any[env_idx, tgt_safe] |= success
        self.imaged_self[env_idx, np.arange(n)[None, :], tgt_safe] |= success
        self.task_active = self.task_active & ~finished

        # --- advance time, refresh attitude/wheels, failures
        self.t = t1
        self._refresh(slice(None))
        wheel_fail = alive & (np.abs(self.wheel_speed).max(-1) >= sat.wheel_limit_rad_s)
        failed = alive & (battery_fail | wheel_fail | slew_wheel_fail)
        self.alive = alive & ~failed
        n_failed = failed.sum(1)
        reward = sat_capture_reward.sum(1) + cfg.failure_penalty * n_failed
        terminated = (n_failed > 0) if cfg.team_terminates_on_failure else ~self.alive.any(1)
        truncated = ~terminated & (self.t >= self._duration - 1e-6)

        st = self._stats
        st["return"] += reward
        # a target shared by several satellites in one step is one unique capture
        earlier = np.tril(np.ones((n, n), dtype=bool), -1)
        st["unique_captures"] += (first & ~(same_tgt & earlier).any(-1)).sum(1)
        st["priority_captured"] += sat_capture_reward.sum(1)
        st["captures"] += success.sum(1)
        st["downlinked_bits"] += downlinked.sum(1)
        st["failures"] += n_failed
        st["steps"] += 1
        st["invalid_actions"] += (invalid & alive).sum(1)
        st["sim_time_s"] = self.t.copy()

        info = {
            "sat_capture_reward": sat_capture_reward,
            "sat_failed": failed,
            "battery_failed": battery_fail & failed,
            "wheel_failed": (wheel_fail | slew_wheel_fail) & failed,
            "captured": success,
            "captured_target": np.where(success, self.task_tgt, -1),
            "downlinked_bits": downlinked,
            "energy_in_j": energy_in,
            "energy_out_j": energy_out,
            "step_duration_s": dt[:, 0],
            "invalid_action": invalid,
        }
        done = terminated | truncated
        info["episode_done"] = done
        info["episode"] = {key: val.copy() for key, val in st.items()}
        obs, mask = self._observe_and_mask()
        if self.autoreset and done.any():
            info["final_obs"] = obs.copy()
            info["final_state"] = global_state(obs)
            self._reset_envs(np.nonzero(done)[0])
            obs, mask = self._observe_and_mask()
        info.update(self.info(mask))
        return obs, reward, terminated, truncated, info

    def _on_tick(self, t: np.ndarray) -> np.ndarray:
        """Event times rounded up to the simulator tick (``event_time_step_s``; 0: continuous).

        Basilisk/BSK-RL integrate in fixed 1 s steps and check events at each tick, so events of
        satellites a few ms apart (the paper's 12 m cluster) fall on the same tick and the image
        is shared; a continuous-time model would always let the leader win by 1.6 ms.
        """
        q = self.config.event_time_step_s
        if q <= 0:
            return t
        with np.errstate(invalid="ignore"):
            return np.where(np.isfinite(t), np.ceil(t / q - 1e-9) * q, t)

    def _solar_energy(self, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
        """Energy [J] the panel collects over [t0, t1] per satellite.

        The panel normal is the body -z axis (opposite the imager boresight). Sun-pointing: full
        flux once the slew has ended. Nadir/target pointing (and sun-pointing before its slew
        ends, taken as nadir): cos(incidence) = max(0, -boresight . s_hat) with the pointing frame
        evaluated at the interval midpoint. Shadow time comes from the eclipse windows (exact).
        """
        sat = self.sat
        mid = 0.5 * (t0 + t1)
        pointed = np.where(self.mode == SUN, NADIR, self.mode)
        bore, _ = self._boresight(slice(None), mid, pointed, self.mode_tgt)
        bore = bore / np.linalg.norm(bore, axis=-1, keepdims=True)
        cos_panel = np.maximum(0.0, -np.einsum("bnj,bj->bn", bore, self._sun(mid)))
        slew_end = np.clip(self.slew_start + self.slew_dur, t0[:, None], t1[:, None])
        sun_mode = self.mode == SUN
        t_a = np.where(sun_mode, slew_end, t1[:, None])
        lit_before = _sunlit(t0[:, None], t_a, self.ecl_start, self.ecl_end)
        lit_after = _sunlit(t_a, t1[:, None], self.ecl_start, self.ecl_end)
        return sat.panel_peak_w * (lit_before * cos_panel + lit_after)

    # ------------------------------------------------------------------ observation
    def _refresh(self, envs) -> None:
        """Recompute wheel speeds and the next-K opportunity lists after time moved."""
        if isinstance(envs, slice):
            c, frac = self._attitude(self.t)
            self.attitude_dcm = c
            rate = np.where((frac < 1.0)[..., None], self.slew_rate_peak[..., None] * self.slew_axis, 0.0)
            self.wheel_speed = wheel_speeds(c, self.h_inertial, rate, self.sat.inertia, self.sat.wheel_inertia)
        else:
            c = self.slew_c0[envs]
            self.attitude_dcm[envs] = c
            self.wheel_speed[envs] = wheel_speeds(c, self.h_inertial[envs], 0.0, self.sat.inertia,
                                                  self.sat.wheel_inertia)
        self._update_upcoming()

    def _update_upcoming(self) -> None:
        """Advance each satellite's window pointer and list its next K not-yet-self-imaged targets.

        Windows are sorted by close time, so the pointer only moves forward; the list comes
        from a short look-ahead slice past it (flat gathers, no loops over envs or satellites),
        widened only for the rows where the short slice did not hold K usable windows.
        """
        b, n, width = self.w_close.shape
        close_flat = self.w_close.reshape(-1)
        row_base = (np.arange(b * n) * width).reshape(b, n)
        t = np.broadcast_to(self.t[:, None], (b, n))
        step = np.arange(_POINTER_STEP)
        while True:  # leading windows that closed: usually 0-2 per decision
            pos = self.ptr[..., None] + step
            closed = (close_flat[row_base[..., None] + np.minimum(pos, width - 1)] <= t[..., None]) & (pos < width)
            passed = np.cumprod(closed, axis=-1).sum(-1)
            self.ptr = self.ptr + passed
            if not (passed == _POINTER_STEP).any():
                break
        tgt, wflat, has = self._list_from(self.ptr, row_base, t, _LOOKAHEAD)
        short = ~has[..., -1] & (self.ptr + _LOOKAHEAD < self.w_count)
        if short.any():  # many self-imaged windows ahead: look further for those rows only
            rows = np.nonzero(short)
            tgt_w, wflat_w, has_w = self._list_from(self.ptr[rows], row_base[rows], t[rows], _LOOKAHEAD_WIDE,
                                                    rows=rows)
            wflat[rows], has[rows] = wflat_w, has_w
        self.up_tgt = np.where(has, self.w_tgt.reshape(-1)[wflat], -1)
        self.up_open = np.where(has, self.w_open.reshape(-1)[wflat], np.inf)
        self.up_close = np.where(has, close_flat[wflat], np.inf)

    def _list_from(self, ptr, row_base, t, look, rows=None):
        """First K usable windows in [ptr, ptr + look) per row: (targets, flat window index, found)."""
        width = self.w_close.shape[2]
        pos = ptr[..., None] + np.arange(look)
        flat = row_base[..., None] + np.minimum(pos, width - 1)
        tgt = self.w_tgt.reshape(-1)[flat]
        n_t = self.imaged_self.shape[2]
        if rows is None:
            sat_row = np.arange(ptr.size).reshape(ptr.shape)
            count = self.w_count
        else:
            sat_row = rows[0] * self.n + rows[1]
            count = self.w_count[rows]
        seen = self.imaged_self.reshape(-1)[(sat_row * n_t)[..., None] + np.maximum(tgt, 0)]
        usable = (pos < count[..., None]) & (tgt >= 0) & ~seen & (self.w_close.reshape(-1)[flat] > t[..., None])
        # index of the (k+1)-th usable window = number of slots whose running count is <= k
        running = np.cumsum(usable, axis=-1)
        idx = (running[..., None, :] <= np.arange(self.k)[:, None]).sum(-1)  # (..., K)
        has = idx < look
        wflat = np.take_along_axis(flat, np.minimum(idx, look - 1), -1)
        return tgt, wflat, has

    def telemetry(self) -> SatelliteTelemetry:
        """Raw telemetry of every satellite, batch shape (B, N): the flight runtime's view."""
        b, n = self.num_envs, self.n
        t = np.broadcast_to(self.t[:, None], (b, n))
        gs_o, gs_c = _next_window(self.t, self.gs_open, self.gs_close)
        ec_o, ec_c = _next_window(self.t, self.ecl_start, self.ecl_end)
        sat = self.sat
        prio = np.where(self.up_tgt >= 0,
                        np.take_along_axis(self.tgt_priority[:, None, :], np.maximum(self.up_tgt, 0), -1), 0.0)
        return SatelliteTelemetry(
            battery_charge_j=self.battery_j.copy(),
            battery_capacity_j=np.broadcast_to(sat.battery_capacity_j, (b, n)),
            storage_bits=self.storage_bits.copy(),
            storage_capacity_bits=np.broadcast_to(sat.storage_capacity_bits, (b, n)),
            wheel_speed_rad_s=self.wheel_speed.copy(),
            wheel_speed_limit_rad_s=np.broadcast_to(sat.wheel_limit_rad_s, (b, n)),
            target_id=self.up_tgt.copy(),
            target_priority=prio,
            target_open_s=self.up_open.copy(),
            target_close_s=self.up_close.copy(),
            station_open_s=gs_o,
            station_close_s=gs_c,
            eclipse_start_s=ec_o,
            eclipse_end_s=ec_c,
            mission_time_s=t,
            mission_duration_s=np.full((b, n), self._duration),
        )

    def observe(self) -> np.ndarray:
        """Observations (B, N, obs_dim) float32, via the shared interfaces encoder."""
        return encode(self.telemetry(), self.spec)

    def action_masks(self) -> np.ndarray:
        """Valid actions (B, N, K+3); a failed satellite may only charge."""
        return self._mask(self.telemetry())

    def _observe_and_mask(self) -> tuple[np.ndarray, np.ndarray]:
        tel = self.telemetry()
        return encode(tel, self.spec), self._mask(tel)

    def _mask(self, tel: SatelliteTelemetry) -> np.ndarray:
        mask = action_mask(tel)
        dead = ~self.alive
        mask[dead] = False
        mask[dead, self.k + 2] = True
        return mask

    def global_state(self, obs: np.ndarray | None = None) -> np.ndarray:
        """Centralised-critic state (B, N * obs_dim)."""
        return global_state(self.observe() if obs is None else obs)

    def info(self, mask: np.ndarray | None = None) -> dict:
        """Per-step information every API exposes: action masks, alive flags, env times [s]."""
        return {"action_mask": self.action_masks() if mask is None else mask, "alive": self.alive.copy(),
                "time_s": self.t.copy()}

    def episode_stats(self) -> dict[str, np.ndarray]:
        """Running statistics of the current episode of every env (copies)."""
        return {key: val.copy() for key, val in self._stats.items()}


_STAT_KEYS = ("return", "unique_captures", "priority_captured", "captures", "downlinked_bits", "failures",
              "steps", "invalid_actions", "sim_time_s")


def _tile_params(p, m: int):
    from sim.orbit import OrbitParams

    return OrbitParams(**{key: np.tile(np.asarray(v), m) for key, v in p.__dict__.items()})


def _overlap(t0: np.ndarray, t1: np.ndarray, w_open: np.ndarray, w_close: np.ndarray) -> np.ndarray:
    """Seconds of [t0, t1] (per env) inside the windows (N, W) of each satellite -> (B, N)."""
    lo = np.maximum(w_open[None], t0[:, None, None])
    hi = np.minimum(w_close[None], t1[:, None, None])
    return np.clip(hi - lo, 0.0, None).sum(-1)


def _sunlit(t_a: np.ndarray, t_b: np.ndarray, ecl_start: np.ndarray, ecl_end: np.ndarray) -> np.ndarray:
    """Seconds of [t_a, t_b] (B, N) outside every eclipse window (N, E)."""
    lo = np.maximum(ecl_start[None], t_a[..., None])
    hi = np.minimum(ecl_end[None], t_b[..., None])
    shadow = np.clip(hi - lo, 0.0, None).sum(-1)
    return np.maximum(t_b - t_a, 0.0) - shadow


def _next_window(t: np.ndarray, w_open: np.ndarray, w_close: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Current-or-next window (close > t) of each satellite; (+inf, +inf) if none. (B, N) each."""
    ahead = w_close[None] > t[:, None, None]  # (B, N, W), windows sorted by open
    has = ahead.any(-1)
    pos = np.argmax(ahead, axis=-1)
    o = np.where(has, np.take_along_axis(np.broadcast_to(w_open, ahead.shape), pos[..., None], -1)[..., 0], np.inf)
    c = np.where(has, np.take_along_axis(np.broadcast_to(w_close, ahead.shape), pos[..., None], -1)[..., 0], np.inf)
    return o, c
