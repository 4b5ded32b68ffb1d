"""The batched, event-driven constellation simulator every API is a view of.

``VectorConstellation(config, num_envs=B)`` steps B independent episodes of an N-satellite
scenario at once; every state variable is a numpy array shaped (B, N, ...). One call of
:meth:`VectorConstellation.step` is one decision step (BSK-RL semantics,
as read from BSK-RL 1.3.8, see docs/fidelity.md):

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

Layout: vector and matrix state is stored component-first (:mod:`sim.vec3`: (3, B, N) and
(3, 3, B, N)) and short per-satellite lists slot-first ((K, B, N)), so every hot-path
operation runs over contiguous (B, N) arrays; the public attributes (``wheel_speed``,
``h_inertial``, ``slew_c0``, ``up_tgt``, ...) are (B, N, ...) views of them.
"""

from __future__ import annotations

import functools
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
    rotation_angle_axis,
    slew_time_s,
    wheel_speeds,
)
from sim.config import ScenarioConfig
from sim.constants import R_EARTH_M
from sim.ephemeris import (
    earth_rotation_angle,
    gmst_rad,
    iau_pole_frame,
    iau_prime_meridian_rad,
    julian_date,
    sun_direction_eci,
)
from sim.mean_elements import mean_orbits
from sim.orbit import (
    CircularOrbits,
    CommonRateStates,
    central_angle_rad,
    ecef_to_eci_components,
    eci_state_components,
    rotate_orbits,
)
from sim.scenarios import get_scenario
from sim.stations import station_unit_vectors, target_unit_vectors
from sim.vec3 import dot, matvec, norm, to_first, to_last
from sim.wheel_power import kinetic_energy_j, motor_energy_j, path_energy_j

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
    idle_power_w: np.ndarray  # bus + every wheel's base load
    kind_power_w: np.ndarray  # (N, 4): extra load per task kind
    wheel_e2m: np.ndarray  # motor efficiency, electrical -> mechanical
    wheel_m2e: np.ndarray  # braking recovery (0: none; < 0: braking costs like accelerating)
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
            idle_power_w=arr(lambda s: s.base_power_w + 3 * s.wheel_base_power_w),
            kind_power_w=np.array([[s.instrument_power_w, s.transmitter_power_w, s.desat_power_w, 0.0]
                                   for s in sats], dtype=np.float64),
            wheel_e2m=arr(lambda s: s.wheel_elec_to_mech_efficiency),
            wheel_m2e=arr(lambda s: s.wheel_mech_to_elec_efficiency),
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
        self._inertia = np.ascontiguousarray(self.sat.inertia.T)[:, None, :]  # (3, 1, N) component-first
        self.jd0 = julian_date(cfg.epoch_utc)
        # inertial axes: the IAU Earth pole frame (sim.ephemeris), in which Earth-fixed = Rz(W) inertial
        self.pole_frame = iau_pole_frame(self.jd0)
        self.theta0 = iau_prime_meridian_rad(self.jd0)
        # the scenario's elements are osculating, on J2000 axes (what Basilisk integrates from); the
        # simulator propagates the mean elements of that state on the pole frame (sim.mean_elements)
        self.orbits_j2000 = build_orbits(cfg, gmst_rad(self.jd0))
        self.orbits = mean_orbits(rotate_orbits(self.orbits_j2000, self.pole_frame, self.theta0))
        self._params = self.orbits.params()
        self._radius = self.orbits.radius_m
        common = CommonRateStates.applies(self._params, cfg.episode_duration_s)
        self._states = CommonRateStates(self._params) if common else \
            functools.partial(eci_state_components, self._params)
        self._lam_img = float(central_angle_rad(self._radius[0], np.deg2rad(cfg.imaging_min_elevation_deg)))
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
        stations = station_unit_vectors(cfg)[None]
        lam_gs = central_angle_rad(self._radius[0], np.deg2rad(cfg.station_min_elevation_deg))
        gs = point_windows(self._params, stations, np.zeros(n, dtype=np.int64), float(np.cos(lam_gs)),
                           0.0, self._duration)
        self.gs_open, self.gs_close, _, _ = pack_windows(gs, n, sort_by="open", merge_overlaps=True)
        ecl = eclipse_windows(self._params, self.jd0, 0.0, self._duration, frame=self.pole_frame)
        self.ecl_start, self.ecl_end, _, _ = pack_windows(ecl, n, sort_by="open")
        # both lists are disjoint and sorted, so "the current or next window" is a pointer per satellite
        self._gs = _WindowList(self.gs_open, self.gs_close)
        self._ecl = _WindowList(self.ecl_start, self.ecl_end)

    def _alloc(self, width: int) -> None:
        b, n, t, k = self.num_envs, self.n, self.config.num_targets, self.k
        self.w_open = np.full((b, n, width), np.inf)
        self.w_close = np.full((b, n, width), np.inf)
        self.w_tgt = np.full((b, n, width), -1, dtype=np.int64)
        self.w_count = np.zeros((b, n), dtype=np.int64)
        self.tgt_ecef = np.zeros((b, t, 3))  # target unit vectors, ECEF
        self.tgt_priority = np.zeros((b, t))
        self.imaged_any = np.zeros((b, t), dtype=bool)
        self.imaged_self = np.zeros((b, n, t), dtype=bool)
        self.t = np.zeros(b)
        self.battery_j = np.zeros((b, n))
        self.storage_bits = np.zeros((b, n))
        self._h = np.zeros((3, b, n))  # total angular momentum, inertial [N m s]
        self._torque = np.zeros((3, b, n))  # disturbance torque, inertial [N m]
        self.alive = np.ones((b, n), dtype=bool)
        self.ptr = np.zeros((b, n), dtype=np.int64)
        self.gs_ptr = np.zeros((b, n), dtype=np.int64)
        self.ecl_ptr = np.zeros((b, n), dtype=np.int64)
        self.task_active = np.zeros((b, n), dtype=bool)
        self.task_kind = np.full((b, n), CHARGE, dtype=np.int64)
        self.task_tgt = np.full((b, n), -1, dtype=np.int64)
        self.task_done_t = np.zeros((b, n))
        self.task_image_t = np.full((b, n), np.inf)
        self.task_close_t = np.full((b, n), np.inf)
        self.mode = np.full((b, n), NADIR, dtype=np.int64)
        self.mode_tgt = np.zeros((b, n), dtype=np.int64)
        self._mode_ecef = np.zeros((3, b, n))  # ECEF unit vector of each mode_tgt
        eye = np.eye(3)[:, :, None, None]
        self._c0 = np.broadcast_to(eye, (3, 3, b, n)).copy()  # DCM at the start of the last slew
        self._att = self._c0.copy()  # body <- inertial DCM at the current time
        self._att_settled = self._c0.copy()  # DCM of the pointing mode at the current time
        self._wheel_ref = np.zeros((3, b, n))  # settled wheel speeds the motor energy was last paid to
        self.slew_start = np.zeros((b, n))
        self.slew_dur = np.zeros((b, n))
        self.slew_rate_peak = np.zeros((b, n))
        self._axis = np.zeros((3, b, n))
        self._up_tgt = np.full((k, b, n), -1, dtype=np.int64)  # updated in place (rows that changed)
        self._list_dirty = np.ones((b, n), dtype=bool)
        self._up_open = np.full((k, b, n), np.inf)
        self._up_close = np.full((k, b, n), np.inf)
        self._wheel = np.zeros((3, b, n))
        self._stats = {key: np.zeros(b) for key in _STAT_KEYS}
        # flat-index bases: one integer gather instead of broadcast fancy indexing
        self._bn = np.arange(b * n).reshape(b, n)
        self._env_t_base = (np.arange(b) * t)[:, None]
        self._sat_t_base = self._bn * t
        self._kind_power = np.ascontiguousarray(self.sat.kind_power_w.T).reshape(-1)  # (4 * N,)
        self._sat_idx = np.arange(n)
        self._geometry()

    def _grow_windows(self, width: int) -> None:
        extra = width - self.w_open.shape[2]
        pad = ((0, 0), (0, 0), (0, extra))
        self.w_open = np.pad(self.w_open, pad, constant_values=np.inf)
        self.w_close = np.pad(self.w_close, pad, constant_values=np.inf)
        self.w_tgt = np.pad(self.w_tgt, pad, constant_values=-1)

    # ------------------------------------------------------------------ (B, N, ...) views
    @property
    def h_inertial(self) -> np.ndarray:
        """Total angular momentum of each satellite in ECI [N m s], (B, N, 3) (a view)."""
        return to_last(self._h)

    @property
    def torque_dist(self) -> np.ndarray:
        """Constant disturbance torque (inertial) [N m], (B, N, 3) (a view)."""
        return to_last(self._torque)

    @property
    def wheel_speed(self) -> np.ndarray:
        """Reaction-wheel speeds [rad/s], (B, N, 3) (a view)."""
        return to_last(self._wheel)

    @property
    def slew_c0(self) -> np.ndarray:
        """DCM body <- inertial at the start of the last slew, (B, N, 3, 3) (a view)."""
        return to_last(self._c0, 2)

    @property
    def attitude_dcm(self) -> np.ndarray:
        """DCM body <- inertial now, (B, N, 3, 3) (a view)."""
        return to_last(self._att, 2)

    @property
    def slew_axis(self) -> np.ndarray:
        """Eigen-axis of the last slew (body), (B, N, 3) (a view)."""
        return to_last(self._axis)

    @property
    def up_tgt(self) -> np.ndarray:
        """Target id of each satellite's next K opportunities (-1: none), (B, N, K) (a view)."""
        return to_last(self._up_tgt)

    @property
    def up_open(self) -> np.ndarray:
        """Open time [s] of the next K opportunities, (B, N, K) (a view)."""
        return to_last(self._up_open)

    @property
    def up_close(self) -> np.ndarray:
        """Close time [s] of the next K opportunities, (B, N, K) (a view)."""
        return to_last(self._up_close)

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
        priority = np.stack([d["priority"] for d in draws])
        if cfg.targets:  # the scenario's own targets, every episode (the draws above keep the streams aligned)
            fixed, fixed_priority = target_unit_vectors(cfg)
            pts = np.broadcast_to(fixed, pts.shape).copy()
            priority = np.broadcast_to(fixed_priority, priority.shape).copy()
        self.tgt_ecef[envs] = pts
        self.tgt_priority[envs] = priority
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
        self._list_dirty[envs] = True
        self.gs_ptr[envs] = 0
        self.ecl_ptr[envs] = 0
        self.task_active[envs] = False
        self.task_kind[envs] = CHARGE
        self.task_tgt[envs] = -1
        self.mode[envs] = NADIR
        self.mode_tgt[envs] = 0
        self.slew_dur[envs] = 0.0
        self.slew_start[envs] = 0.0
        self.slew_rate_peak[envs] = 0.0
        geo = self._geometry_at(self.t[envs])
        for name in ("r_hat", "v_hat", "sun"):
            getattr(self._geo, name)[:, envs] = getattr(geo, name)
        self._geo.theta[envs] = geo.theta
        self._mode_ecef[:, envs] = self.tgt_ecef[envs, 0].T[:, :, None]  # mode_tgt = 0
        c0 = self._frames(self.mode[envs], self._mode_ecef[:, envs], geo)
        self._c0[:, :, envs] = c0
        self._att[:, :, envs] = c0
        # initial wheel speeds are body-frame; store the inertial total momentum they imply (H = C^T h_body)
        omega0 = np.stack([d["wheels"] for d in draws]) if rnd.wheel_speeds else np.zeros((m, n, 3))
        h_body = to_first(omega0) * sat.wheel_inertia
        self._h[:, envs] = c0[0] * h_body[0] + c0[1] * h_body[1] + c0[2] * h_body[2]
        self._torque[:, envs] = to_first(np.stack([d["torque"] for d in draws])) if rnd.attitude_disturbance else 0.0
        self._wheel[:, envs] = wheel_speeds(c0, self._h[:, envs], 0.0, self._inertia, sat.wheel_inertia)
        self._att_settled[:, :, envs] = c0
        self._wheel_ref[:, envs] = self._wheel[:, envs]
        for key in _STAT_KEYS:
            self._stats[key][envs] = 0.0
        # every window of a fresh episode closes after t = 0: the pointers at 0 are current already
        self._update_upcoming(advance=False)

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
    def _geometry_at(self, t: np.ndarray) -> _Geometry:
        """Satellite, Sun and Earth-rotation geometry of every satellite at env times t (B,)."""
        r_hat, v_hat = self._states(t[:, None])
        sun = to_first(sun_direction_eci(self.jd0 + t / 86400.0, self.pole_frame))[:, :, None]  # (3, B, 1)
        return _Geometry(r_hat, v_hat, sun, earth_rotation_angle(self.theta0, t)[:, None])

    def _geometry(self) -> None:
        """Cache the geometry at the current env times (reused by the next step's new tasks)."""
        self._geo = self._geometry_at(self.t)

    def _target_ecef(self, tgt: np.ndarray) -> np.ndarray:
        """ECEF unit vectors (3, B, N) of target ids (B, N) (-1 reads target 0; callers mask it)."""
        rows = self.tgt_ecef.reshape(-1, 3)[self._env_t_base + np.maximum(tgt, 0)]  # (B, N, 3): one row per target
        return np.ascontiguousarray(to_first(rows))

    def _boresight(self, geo: _Geometry, mode: np.ndarray, tgt_ecef: np.ndarray) -> np.ndarray:
        """Imager boresight direction (not normalised), (3, B, N), for the given modes and targets."""
        r = geo.r_hat * self._radius
        tgt_dir = ecef_to_eci_components(tgt_ecef, geo.theta) * R_EARTH_M - r
        return np.where(mode == NADIR, -r, np.where(mode == TARGET, tgt_dir, -geo.sun))

    def _frames(self, mode: np.ndarray, tgt_ecef: np.ndarray, geo: _Geometry | None = None) -> np.ndarray:
        """Pointing DCMs (3, 3, B, N) for the given modes (default: at the cached current geometry)."""
        geo = self._geo if geo is None else geo
        return pointing_frame(self._boresight(geo, mode, tgt_ecef), geo.v_hat)

    def _attitude(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Current DCM of every satellite (following any slew in progress), its slew fraction, and the
        DCM of its pointing mode now (where it is, or will be once the slew ends)."""
        target = self._frames(self.mode, self._mode_ecef)
        settled = target
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(self.slew_dur > 0, (self.t[:, None] - self.slew_start) / self.slew_dur, 1.0)
        moving = frac < 1.0
        if moving.any():  # only satellites still slewing need the eigen-axis interpolation
            target = np.where(moving, interpolate_attitude(self._c0, target, frac), target)
        return target, frac, settled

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
        slot = self._bn + np.minimum(act, k - 1) * (b * n)  # flat index into the (K, B, N) lists
        cap_tgt = self._up_tgt.reshape(-1)[slot]
        cap_open = self._up_open.reshape(-1)[slot]
        cap_close = self._up_close.reshape(-1)[slot]
        invalid = is_cap & (cap_tgt < 0)
        kind = np.where(is_cap, CAPTURE, act - k + 1)
        kind = np.where(invalid, CHARGE, kind)
        is_capture = kind == CAPTURE
        tgt = np.where(is_capture, cap_tgt, -1)
        same = self.task_active & (kind == self.task_kind) & (tgt == self.task_tgt)
        new = alive & ~same

        # --- start new tasks: pointing mode, slew, completion time
        c_now = self._att  # computed when time last moved (same t0)
        # BSK-RL: capture points the imager at the target, downlink at nadir; charge and
        # desaturate point the solar panel at the Sun
        new_mode = np.where(is_capture, TARGET, np.where(kind == DOWNLINK, NADIR, SUN))
        new_mode_tgt = np.where(is_capture, tgt, self.mode_tgt)
        new_ecef = self._target_ecef(new_mode_tgt)
        c_new = self._frames(new_mode, new_ecef)
        theta, axis = rotation_angle_axis(c_now, c_new)
        repoint = new & ((new_mode != self.mode) | (new_mode_tgt != self.mode_tgt) | (theta > 1e-9))
        theta = np.where(repoint, theta, 0.0)
        dur = np.where(theta > 1e-9, slew_time_s(theta, sat.slew_rate, sat.slew_accel) + sat.settle_s, 0.0)
        peak = peak_slew_rate(theta, sat.slew_rate, sat.slew_accel)
        # slew start: the stored momentum seen in the old and new body frames plus the slew's I*omega
        h_rate = self._inertia * (peak * axis)
        jw = sat.wheel_inertia
        h_now, h_new = matvec(c_now, self._h), matvec(c_new, self._h)
        spin_start, spin_end = (h_now - h_rate) / jw, (h_new - h_rate) / jw
        w_start = np.abs(spin_start).max(0)
        w_end = np.abs(spin_end).max(0)
        slew_wheel_fail = repoint & (np.maximum(w_start, w_end) >= sat.wheel_limit_rad_s)
        # wheel motor energy of the slew (sim.wheel_power), charged when it starts: settled -> spun up
        # with the slew rate -> same rate at the new attitude -> settled at the new attitude
        slew_energy = np.where(repoint, path_energy_j([h_now / jw, spin_start, spin_end, h_new / jw], jw,
                                                      sat.wheel_e2m, sat.wheel_m2e), 0.0)
        self._wheel_ref = np.where(repoint, h_new / jw, self._wheel_ref)

        self._c0 = np.where(repoint, c_now, self._c0)
        self.slew_start = np.where(repoint, t0[:, None], self.slew_start)
        self.slew_dur = np.where(repoint, dur, self.slew_dur)
        self.slew_rate_peak = np.where(repoint, peak, self.slew_rate_peak)
        self._axis = np.where(repoint, axis, self._axis)
        self.mode = np.where(new, new_mode, self.mode)
        self.mode_tgt = np.where(new, new_mode_tgt, self.mode_tgt)
        self._mode_ecef = np.where(new, new_ecef, self._mode_ecef)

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
        self.task_done_t = np.where(new, np.where(is_capture, cap_done_t, fixed_done_t), self.task_done_t)
        self.task_image_t = np.where(new, np.where(is_capture, image_t, np.inf), self.task_image_t)
        self.task_close_t = np.where(new, np.where(is_capture, cap_close, np.inf), self.task_close_t)
        self.task_kind = np.where(new, kind, self.task_kind)
        self.task_tgt = np.where(new, tgt, self.task_tgt)
        self.task_active = self.task_active | new

        # --- the step ends at the first event of any live satellite
        horizon = np.where(alive, self.task_done_t, np.inf).min(axis=1)
        t1 = np.minimum(np.minimum(horizon, t0 + cfg.max_step_duration_s), self._duration)
        t1 = np.maximum(t1, t0)
        dt = (t1 - t0)[:, None]

        # --- power, part 1: solar input over [t0, t1] (the pointing of this step's tasks)
        energy_in = self._solar_energy(t0, t1)
        load = sat.idle_power_w + self._kind_power[self.task_kind * n + self._sat_idx]

        # --- storage: downlink drains inside a station window, captures add images
        downlinking = alive & (self.task_kind == DOWNLINK)
        if downlinking.any():
            in_gs = _overlap(t0, t1, self.gs_open, self.gs_close)
            downlinked = np.where(downlinking, np.minimum(self.storage_bits, sat.downlink_rate_bps * in_gs), 0.0)
            self.storage_bits = self.storage_bits - downlinked
        else:
            downlinked = np.zeros((b, n))
        finished = alive & self.task_active & (self.task_done_t <= t1[:, None] + _EPS_S)
        cap_finished = finished & (self.task_kind == CAPTURE)
        window_ok = self.task_image_t <= self.task_close_t
        room = self.storage_bits + sat.image_bits <= sat.storage_capacity_bits
        success = cap_finished & window_ok & room
        self.storage_bits = self.storage_bits + np.where(success, sat.image_bits, 0.0)

        # --- wheels: disturbance adds momentum, desaturation removes it
        self._h = self._h + self._torque * dt
        desat_time = np.where(alive & (self.task_kind == DESATURATE), dt, 0.0)
        h_norm = norm(self._h)
        scale = np.where(h_norm > 0, np.maximum(0.0, 1.0 - sat.desat_torque * desat_time / np.maximum(h_norm, 1e-300)),
                         1.0)
        self._h = self._h * scale

        # --- reward: first capture of a target by anyone; simultaneous captures share it
        tgt_flat = self._env_t_base + np.maximum(self.task_tgt, 0)
        first = success & ~self.imaged_any.reshape(-1)[tgt_flat]
        same_tgt = (self.task_tgt[:, :, None] == self.task_tgt[:, None, :]) & first[:, None, :]
        sharers = np.maximum(same_tgt.sum(-1), 1)
        prio = self.tgt_priority.reshape(-1)[tgt_flat]
        sat_capture_reward = np.where(first, prio / sharers, 0.0)
        # only successes write: a scatter of False from another satellite of the env must not undo them
        self.imaged_any.reshape(-1)[tgt_flat[success]] = True
        self.imaged_self.reshape(-1)[(self._sat_t_base + np.maximum(self.task_tgt, 0))[success]] = True
        self._list_dirty |= success
        self.task_active = self.task_active & ~finished

        # --- advance time, refresh attitude/wheels, failures
        self.t = t1
        self._refresh()

        # --- power, part 2 (Eq.: dE/dt = P_solar - P_load; panel normal is -boresight): loads, plus the
        # wheel motor energy of the slew and of the momentum that tracking, disturbance and
        # desaturation moved between the wheels (settled speeds at t0 -> at t1)
        settled = matvec(self._att_settled, self._h) / sat.wheel_inertia
        track_energy = motor_energy_j(kinetic_energy_j(self._wheel_ref, sat.wheel_inertia),
                                      kinetic_energy_j(settled, sat.wheel_inertia), sat.wheel_e2m, sat.wheel_m2e)
        self._wheel_ref = settled
        wheel_energy = np.where(alive, slew_energy + track_energy, 0.0)
        energy_out = load * dt + wheel_energy
        battery = self.battery_j + energy_in - energy_out
        battery_fail = alive & (battery <= 0.0)
        self.battery_j = np.where(alive, np.minimum(np.maximum(battery, 0.0), sat.battery_capacity_j), self.battery_j)
        wheel_fail = alive & (np.abs(self._wheel).max(0) >= sat.wheel_limit_rad_s)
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
            "wheel_motor_energy_j": wheel_energy,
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
            reset = np.nonzero(done)[0]
            self._reset_envs(reset)
            obs[reset], mask[reset] = self._observe_and_mask(reset)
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
        geo = self._geometry_at(0.5 * (t0 + t1))
        sun_mode = self.mode == SUN
        bore = self._boresight(geo, np.where(sun_mode, NADIR, self.mode), self._mode_ecef)
        cos_panel = np.maximum(0.0, -dot(bore, geo.sun) / norm(bore))
        slew_end = np.minimum(np.maximum(self.slew_start + self.slew_dur, t0[:, None]), t1[:, None])
        t_a = np.where(sun_mode, slew_end, t1[:, None])
        lit_before = _sunlit(t0[:, None], t_a, self.ecl_start, self.ecl_end)
        lit_after = _sunlit(t_a, t1[:, None], self.ecl_start, self.ecl_end)
        return sat.panel_peak_w * (lit_before * cos_panel + lit_after)

    # ------------------------------------------------------------------ observation
    def _refresh(self) -> None:
        """Recompute geometry, attitude, wheel speeds and the opportunity lists after time moved."""
        self._geometry()
        c, frac, settled = self._attitude()
        self._att, self._att_settled = c, settled
        rate = np.where(frac < 1.0, self.slew_rate_peak * self._axis, 0.0)
        self._wheel = wheel_speeds(c, self._h, rate, self._inertia, self.sat.wheel_inertia)
        self._update_lists()

    def _update_lists(self) -> None:
        """Advance the window pointers (targets, stations, eclipses) to the current env times."""
        t = self.t[:, None]
        self.gs_ptr = self._gs.advance(self.gs_ptr, t)
        self.ecl_ptr = self._ecl.advance(self.ecl_ptr, t)
        self._update_upcoming()

    def _update_upcoming(self, advance: bool = True) -> None:
        """Advance each satellite's window pointer and list its next K not-yet-self-imaged targets.

        Windows are sorted by close time, so the pointer only moves forward; the list comes
        from a short look-ahead slice past it (flat gathers, no loops over envs or satellites),
        widened only for the rows where the short slice did not hold K usable windows.
        """
        b, n, width = self.w_close.shape
        close_flat = self.w_close.reshape(-1)
        row_base = self._bn * width
        ptr_before = self.ptr
        if advance:
            t = self.t[:, None]
            step = np.arange(_POINTER_STEP)[:, None, None]
            while True:  # leading windows that closed (a prefix: sorted by close): usually 0-2 per decision
                pos = self.ptr + step
                passed = ((close_flat[row_base + np.minimum(pos, width - 1)] <= t) & (pos < width)).sum(0)
                self.ptr = self.ptr + passed
                if not (passed == _POINTER_STEP).any():
                    break
        # a list changes only where the pointer moved or the satellite imaged something (or a reset)
        dirty = np.flatnonzero((self.ptr != ptr_before) | self._list_dirty)
        self._list_dirty[:] = False
        if dirty.size == 0:
            return
        ptr, base = self.ptr.reshape(-1)[dirty], row_base.reshape(-1)[dirty]
        count = self.w_count.reshape(-1)[dirty]
        wflat, has = self._list_from(ptr, base, dirty, count, _LOOKAHEAD)
        short = np.flatnonzero(~has[-1] & (ptr + _LOOKAHEAD < count))
        if short.size:  # many self-imaged windows ahead: look further for those rows only
            wflat[:, short], has[:, short] = self._list_from(ptr[short], base[short], dirty[short], count[short],
                                                             _LOOKAHEAD_WIDE)
        k = self.k
        self._up_tgt.reshape(k, -1)[:, dirty] = np.where(has, self.w_tgt.reshape(-1)[wflat], -1)
        self._up_open.reshape(k, -1)[:, dirty] = np.where(has, self.w_open.reshape(-1)[wflat], np.inf)
        self._up_close.reshape(k, -1)[:, dirty] = np.where(has, close_flat[wflat], np.inf)

    def _list_from(self, ptr, row_base, sat_row, count, look):
        """First K usable windows in [ptr, ptr + look) per row: (flat window index, found), each (K, *S)."""
        width = self.w_close.shape[2]
        pos = ptr + np.arange(look).reshape((look,) + (1,) * ptr.ndim)  # (look, *S)
        flat = row_base + np.minimum(pos, width - 1)
        tgt = self.w_tgt.reshape(-1)[flat]
        seen = self.imaged_self.reshape(-1)[sat_row * self.imaged_self.shape[2] + np.maximum(tgt, 0)]
        # windows at or past the pointer are still open: they are sorted by close time
        usable = (pos < count) & (tgt >= 0) & ~seen
        # index of the (k+1)-th usable window = number of slots whose running count is <= k
        running = np.cumsum(usable, axis=0)
        ks = np.arange(self.k).reshape((self.k, 1) + (1,) * ptr.ndim)
        idx = (running[None] <= ks).sum(1)  # (K, *S)
        has = idx < look
        wflat = np.take_along_axis(flat, np.minimum(idx, look - 1), 0)
        return wflat, has

    def telemetry(self, envs: np.ndarray | None = None) -> SatelliteTelemetry:
        """Raw telemetry of every satellite, batch shape (B, N) (or (len(envs), N)): the flight runtime's view."""
        sel = slice(None) if envs is None else envs
        t_env = self.t[sel]
        b, n = t_env.shape[0], self.n
        gs_o, gs_c = self._gs.current(self.gs_ptr[sel])
        ec_o, ec_c = self._ecl.current(self.ecl_ptr[sel])
        sat = self.sat
        up_tgt = self._up_tgt[:, sel]
        prio = np.where(up_tgt >= 0, self.tgt_priority.reshape(-1)[self._env_t_base[sel] + np.maximum(up_tgt, 0)], 0.0)
        return SatelliteTelemetry(
            battery_charge_j=self.battery_j[sel].copy(),
            battery_capacity_j=np.broadcast_to(sat.battery_capacity_j, (b, n)),
            storage_bits=self.storage_bits[sel].copy(),
            storage_capacity_bits=np.broadcast_to(sat.storage_capacity_bits, (b, n)),
            wheel_speed_rad_s=to_last(self._wheel[:, sel]).copy(),
            wheel_speed_limit_rad_s=np.broadcast_to(sat.wheel_limit_rad_s, (b, n)),
            target_id=to_last(up_tgt).copy(),
            target_priority=to_last(prio),
            target_open_s=to_last(self._up_open[:, sel]).copy(),
            target_close_s=to_last(self._up_close[:, sel]).copy(),
            station_open_s=gs_o,
            station_close_s=gs_c,
            eclipse_start_s=ec_o,
            eclipse_end_s=ec_c,
            mission_time_s=np.broadcast_to(t_env[:, None], (b, n)),
            mission_duration_s=np.full((b, n), self._duration),
        )

    def observe(self) -> np.ndarray:
        """Observations (B, N, obs_dim) float32, via the shared interfaces encoder."""
        return encode(self.telemetry(), self.spec)

    def action_masks(self) -> np.ndarray:
        """Valid actions (B, N, K+3); a failed satellite may only charge."""
        return self._mask(self.telemetry())

    def _observe_and_mask(self, envs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        tel = self.telemetry(envs)
        return encode(tel, self.spec), self._mask(tel, envs)

    def _mask(self, tel: SatelliteTelemetry, envs: np.ndarray | None = None) -> np.ndarray:
        mask = action_mask(tel)
        dead = ~self.alive[slice(None) if envs is None else envs]
        if dead.any():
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

    def subsatellite_lat_lon_deg(self) -> np.ndarray:
        """Geodetic-sphere latitude and longitude [deg] of every satellite's nadir point now, (B, N, 2)."""
        geo = self._geo
        x, y, z = geo.r_hat
        lon = np.rad2deg(np.arctan2(y, x) - geo.theta)
        return np.stack([np.rad2deg(np.arcsin(np.clip(z, -1.0, 1.0))), (lon + 180.0) % 360.0 - 180.0], axis=-1)

    def target_lat_lon_deg(self) -> np.ndarray:
        """Latitude and longitude [deg] of every target of every env, (B, T, 2) (targets are on a sphere)."""
        u = self.tgt_ecef
        return np.stack([np.rad2deg(np.arcsin(np.clip(u[..., 2], -1.0, 1.0))),
                         np.rad2deg(np.arctan2(u[..., 1], u[..., 0]))], axis=-1)

    def episode_stats(self) -> dict[str, np.ndarray]:
        """Running statistics of the current episode of every env (copies)."""
        return {key: val.copy() for key, val in self._stats.items()}


_STAT_KEYS = ("return", "unique_captures", "priority_captured", "captures", "downlinked_bits", "failures",
              "steps", "invalid_actions", "sim_time_s")


@dataclass(frozen=True)
class _Geometry:
    """Geometry at env times t: unit position and velocity (3, B, N), Sun (3, B, 1), sidereal angle (B, 1) [rad]."""

    r_hat: np.ndarray
    v_hat: np.ndarray
    sun: np.ndarray
    theta: np.ndarray


class _WindowList:
    """Disjoint windows sorted by time, one row per satellite (N, W); +inf padding.

    A pointer per (env, satellite) marks the current-or-next window (the first with close > t):
    env times only grow within an episode, so it only moves forward.
    """

    def __init__(self, w_open: np.ndarray, w_close: np.ndarray) -> None:
        self.width = w_open.shape[1]
        self.base = np.arange(w_open.shape[0]) * self.width
        self.open = w_open.reshape(-1)
        self.close = w_close.reshape(-1)

    def advance(self, ptr: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Move the pointers (B, N) past every window closed by the env times t (B, 1)."""
        while True:
            passed = (self.close[self.base + np.minimum(ptr, self.width - 1)] <= t) & (ptr < self.width)
            if not passed.any():
                return ptr
            ptr = ptr + passed

    def current(self, ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(open, close) [s] of the current-or-next window; (+inf, +inf) when none is left."""
        idx = self.base + np.minimum(ptr, self.width - 1)
        left = ptr < self.width
        return np.where(left, self.open[idx], np.inf), np.where(left, self.close[idx], np.inf)


def _tile_params(p, m: int):
    from sim.orbit import OrbitParams

    return OrbitParams(**{key: np.tile(np.asarray(v), m) for key, v in p.__dict__.items()})


def _overlap(t0: np.ndarray, t1: np.ndarray, w_open: np.ndarray, w_close: np.ndarray) -> np.ndarray:
    """Seconds of [t0, t1] (per env) inside the windows (N, W) of each satellite -> (B, N)."""
    lo = np.maximum(w_open.T[:, None, :], t0[None, :, None])  # (W, B, N)
    hi = np.minimum(w_close.T[:, None, :], t1[None, :, None])
    return np.maximum(hi - lo, 0.0).sum(0)


def _sunlit(t_a: np.ndarray, t_b: np.ndarray, ecl_start: np.ndarray, ecl_end: np.ndarray) -> np.ndarray:
    """Seconds of [t_a, t_b] (B, N) outside every eclipse window (N, E)."""
    lo = np.maximum(ecl_start.T[:, None, :], t_a)  # (E, B, N)
    hi = np.minimum(ecl_end.T[:, None, :], t_b)
    shadow = np.maximum(hi - lo, 0.0).sum(0)
    return np.maximum(t_b - t_a, 0.0) - shadow


def _next_window(t: np.ndarray, w_open: np.ndarray, w_close: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Current-or-next window (close > t) of each satellite; (+inf, +inf) if none. (B, N) each.

    Reference form of :class:`_WindowList` (tests compare the two).
    """
    ahead = w_close[None] > t[:, None, None]  # (B, N, W), windows sorted by open
    has = ahead.any(-1)
    pos = np.argmax(ahead, axis=-1)
    o = np.where(has, np.take_along_axis(np.broadcast_to(w_open, ahead.shape), pos[..., None], -1)[..., 0], np.inf)
    c = np.where(has, np.take_along_axis(np.broadcast_to(w_close, ahead.shape), pos[..., None], -1)[..., 0], np.inf)
    return o, c
