"""The batched, event-driven constellation simulator every API is a view of.

``VectorConstellation(config, num_envs=B)`` steps B independent episodes of an N-satellite
scenario at once; every state variable is a numpy array shaped (B, N, ...). One call of
:meth:`VectorConstellation.step` is one decision step (BSK-RL semantics,
as read from BSK-RL 1.3.8, see docs/fidelity.md):

- every satellite submits an action (see :mod:`interfaces.actions`); re-selecting the task a
  satellite is already doing continues it (a fixed-duration action then runs its full duration
  again from now, as BSK-RL resets its timed event), anything else starts a new task (and a slew);
- the step runs until the first *event* of any live satellite: an image taken, a capture
  failed because the target's window closed, or a fixed-duration action (20 s) finished,
  capped by ``max_step_duration_s`` and the episode end;
- reward (team, shared): the priority of each target imaged for the first time by any
  satellite (n satellites imaging it in the same step share it, p/n each), -100 for each
  satellite that fails (battery empty, any wheel at its speed limit). A failure terminates
  the episode (``team_terminates_on_failure``), the time limit truncates it.

Models: :mod:`sim.orbit` (J2 mean circular orbits), :mod:`sim.access` (windows), :mod:`sim.attitude`; step
phases: :mod:`sim.tasking`, :mod:`sim.isl` (intents), :mod:`sim.power`, :mod:`sim.storage`, :mod:`sim.wheels`,
:mod:`sim.reward`. Observations are built by :func:`interfaces.observation.encode` from raw telemetry (and the
intent claims), exactly as the flight runtime builds them. The class is split by job: geometry and pointing
frames in :mod:`sim.frames`, what users see (telemetry, observations, masks, info) in :mod:`sim.telemetry_view`.

Layout: vector and matrix state is stored component-first (:mod:`sim.vec3`: (3, B, N) and
(3, 3, B, N)) and short per-satellite lists slot-first ((K, B, N)), so every hot-path
operation runs over contiguous (B, N) arrays; the public attributes (``wheel_speed``,
``h_inertial``, ``slew_c0``, ``up_tgt``, ...) are (B, N, ...) views of them.
"""

from __future__ import annotations

import numpy as np

from interfaces.observation import get_spec
from interfaces.time_features import TIME_HIGH
from sim.access import eclipse_windows, pack_windows, point_windows
from sim.attitude import NADIR
from sim.config import ScenarioConfig
from sim.ephemeris import gmst_rad, iau_pole_frame, iau_prime_meridian_rad, julian_date
from sim.episode_draw import draw_episode, episode_targets, target_windows
from sim.frames import FramesMixin
from sim.isl import IntentLink
from sim.mean_elements import mean_orbits
from sim.opportunities import WindowList, update_upcoming
from sim.orbit import CommonRateStates, OrbitStates, central_angle_rad, mean_motion, rotate_orbits
from sim.power import load_power_w, solar_energy_j, update_battery
from sim.reward import STAT_KEYS, capture_reward, team_reward, update_stats
from sim.rows import row_any, row_count, row_min
from sim.satellites import SatelliteArrays, build_orbits
from sim.scenarios import get_scenario
from sim.stations import station_unit_vectors
from sim.storage import update_storage
from sim.tasking import CHARGE, start_tasks
from sim.telemetry_view import TelemetryViewsMixin
from sim.vec3 import to_first, to_last
from sim.wheels import apply_torques, over_limit, set_wheel_speeds, tracking_energy_j


def _view(attr: str, doc: str, matrix: bool = False) -> property:
    """A read-only (B, N, ...) view of component-first state ``attr`` (see :mod:`sim.vec3`)."""
    return property(lambda self: to_last(getattr(self, attr), 2 if matrix else 1), doc=doc)


class VectorConstellation(FramesMixin, TelemetryViewsMixin):
    """B independent episodes of one scenario, stepped together (the trainers' API).

    Arrays: observations (B, N, obs_dim) float32, action masks (B, N, K+3) bool, global state
    (B, N * obs_dim), rewards (B,) team reward (also broadcast per satellite in ``info``),
    terminations/truncations (B,). With ``autoreset`` a finished env is reset inside
    :meth:`step`; its last observation is in ``info["final_obs"]`` and its episode statistics
    in ``info["episode"]`` (entries valid where ``info["episode_done"]``).
    """

    def __init__(
        self, config: ScenarioConfig | str, num_envs: int = 1, seed: int | None = None, autoreset: bool = True
    ) -> None:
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
        self.isl = IntentLink(cfg, self.num_envs)  # intent broadcasts (eomarl-v2 scenarios)
        self.sat = SatelliteArrays.from_config(cfg)
        self._sat_f = self.sat.step_constants()  # what the task-start kernel reads (sim.kernels.tasking)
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
        self._mean_motion = mean_motion(self._radius)  # [rad/s] (the slew loop's target track, sim.kernels.steering)
        common = CommonRateStates.applies(self._params, cfg.episode_duration_s)
        self._states = CommonRateStates(self._params) if common else OrbitStates(self._params)
        self._lam_img = float(central_angle_rad(self._radius[0], np.deg2rad(cfg.imaging_min_elevation_deg)))
        self._cos_img = float(np.cos(self._lam_img))
        self._duration = cfg.episode_duration_s
        self._precompute_orbit_windows()
        self._rngs: list[np.random.Generator] = []
        self._alloc(width=64)
        self.reset(seed=seed)

    # ------------------------------------------------------------------ set-up
    def _precompute_orbit_windows(self) -> None:
        """Ground-station and eclipse windows depend only on the orbits: compute them once.

        They run past the episode's end by the observation's time horizon (``TIME_HIGH`` time scales),
        so the next station pass or eclipse is observed as what it is even where it comes after the
        episode ends, as a flight computer's contact plan and ephemeris give it (BSK-RL predicts
        eclipses past its time limit but not station passes: docs/fidelity.md)."""
        cfg, n = self.config, self.n
        lookahead = self._duration + TIME_HIGH * self.spec.time_scale_s
        stations = station_unit_vectors(cfg)[None]
        lam_gs = central_angle_rad(self._radius[0], np.deg2rad(cfg.station_min_elevation_deg))
        gs = point_windows(self._params, stations, np.zeros(n, dtype=np.int64), float(np.cos(lam_gs)), 0.0, lookahead)
        self.gs_open, self.gs_close, _, _ = pack_windows(gs, n, sort_by="open", merge_overlaps=True)
        ecl = eclipse_windows(self._params, self.jd0, 0.0, lookahead, frame=self.pole_frame)
        self.ecl_start, self.ecl_end, _, _ = pack_windows(ecl, n, sort_by="open")
        # both lists are disjoint and sorted, so "the current or next window" is a pointer per satellite
        self._gs = WindowList(self.gs_open, self.gs_close)
        self._ecl = WindowList(self.ecl_start, self.ecl_end)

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
        self._next_close = np.full((b, n), np.inf)  # close time of each pointer's window (sim.kernels.windows)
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
        self._up_prio = np.zeros((k, b, n))  # the listed targets' priorities (0: empty slot)
        self._wheel = np.zeros((3, b, n))
        self._stats = {key: np.zeros(b) for key in STAT_KEYS}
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
    h_inertial = _view("_h", "Total angular momentum of each satellite in ECI [N m s], (B, N, 3) (a view).")
    torque_dist = _view("_torque", "Constant disturbance torque (inertial) [N m], (B, N, 3) (a view).")
    wheel_speed = _view("_wheel", "Reaction-wheel speeds [rad/s], (B, N, 3) (a view).")
    slew_c0 = _view("_c0", "DCM body <- inertial at the start of the last slew, (B, N, 3, 3) (a view).", matrix=True)
    attitude_dcm = _view("_att", "DCM body <- inertial now, (B, N, 3, 3) (a view).", matrix=True)
    slew_axis = _view("_axis", "Eigen-axis of the last slew (body), (B, N, 3) (a view).")
    up_tgt = _view("_up_tgt", "Target id of each satellite's next K opportunities (-1: none), (B, N, K) (a view).")
    up_close = _view("_up_close", "Close time [s] of the next K opportunities, (B, N, K) (a view).")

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
        draws = [draw_episode(cfg, self._rngs[e]) for e in envs]
        pts, priority = episode_targets(cfg, draws)
        self.tgt_ecef[envs] = pts
        self.tgt_priority[envs] = priority
        w_open, w_close, w_tgt, count = target_windows(self._params, pts, self._cos_img, self._duration)
        if w_open.shape[1] > self.w_open.shape[2]:
            self._grow_windows(max(w_open.shape[1], int(self.w_open.shape[2] * 1.5)))
        used = w_open.shape[1]  # the slots past it stay empty (+inf, target -1)
        for packed, state, fill in (
            (w_open, self.w_open, np.inf),
            (w_close, self.w_close, np.inf),
            (w_tgt, self.w_tgt, -1),
        ):
            rows = np.full((m, n, state.shape[2]), fill, dtype=state.dtype)
            rows[:, :, :used] = packed.reshape(m, n, used)
            state[envs] = rows
        self.w_count[envs] = count.reshape(m, n)

        sat = self.sat
        batt_frac = (
            np.stack([d["battery"] for d in draws])
            if rnd.battery
            else np.broadcast_to([s.initial_battery_fraction for s in cfg.satellites()], (m, n))
        )
        stor_frac = (
            np.stack([d["storage"] for d in draws])
            if rnd.storage
            else np.broadcast_to([s.initial_storage_fraction for s in cfg.satellites()], (m, n))
        )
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
        for name in ("theta", "cos_theta", "sin_theta", "flux_scale"):
            getattr(self._geo, name)[envs] = getattr(geo, name)
        self._mode_ecef[:, envs] = self.tgt_ecef[envs, 0].T[:, :, None]  # mode_tgt = 0
        c0 = self._frames(self.mode[envs], self._mode_ecef[:, envs], geo)
        self._c0[:, :, envs] = c0
        self._att[:, :, envs] = c0
        self._torque[:, envs] = to_first(np.stack([d["torque"] for d in draws])) if rnd.attitude_disturbance else 0.0
        self._att_settled[:, :, envs] = c0
        omega0 = np.stack([d["wheels"] for d in draws]) if rnd.wheel_speeds else np.zeros((m, n, 3))
        set_wheel_speeds(self, envs, omega0)  # body frame [rad/s]
        for key in STAT_KEYS:
            self._stats[key][envs] = 0.0
        # every window of a fresh episode closes after t = 0: the pointers at 0 are current already
        update_upcoming(self, advance=False)
        self.isl.clear(envs, self._rngs)

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every env by one decision step. ``actions``: (B, N) ints in [0, K+3).

        Phases: tasks and slews (:mod:`sim.tasking`), intent broadcasts (:mod:`sim.isl`), the step end at the
        first event, solar input and loads (:mod:`sim.power`), storage (:mod:`sim.storage`), wheel momentum
        (:mod:`sim.wheels`), reward (:mod:`sim.reward`), then time moves; battery and wheels checked for failures.
        """
        b, n = self.num_envs, self.n
        act = np.asarray(actions, dtype=np.int64).reshape(b, n)
        if ((act < 0) | (act >= self.n_actions)).any():
            raise ValueError(f"actions must lie in [0, {self.n_actions}), got {act.min()}..{act.max()}")
        cfg = self.config
        t0 = self.t.copy()
        alive = self.alive
        started = start_tasks(self, act)
        self.isl.broadcast(self, t0)

        # the step ends at the first event of any live satellite (with intent sharing: also a winning claim's arrival)
        events = self.task_done_t
        yield_t = self.isl.yield_times()
        if yield_t is not None:
            events = np.minimum(events, self._on_tick(yield_t))
        horizon = row_min(np.where(alive, events, np.inf))
        t1 = np.maximum(np.minimum(np.minimum(horizon, t0 + cfg.max_step_duration_s), self._duration), t0)
        dt = (t1 - t0)[:, None]
        self.isl.end_step(t1)

        energy_in = solar_energy_j(self, t0, t1)  # the pointing of this step's tasks
        load = load_power_w(self)
        downlinked, finished, success = update_storage(self, alive, t0, t1)
        apply_torques(self, alive, dt)
        captures = capture_reward(self, success)
        self.task_active = self.task_active & ~finished

        # time moves: attitude, wheel speeds and lists at t1; then energy and failures
        self.t = t1
        self._refresh()
        wheel_energy = np.where(alive, started.slew_energy_j + tracking_energy_j(self, dt), 0.0)
        energy_out = load * dt + wheel_energy
        battery_fail = update_battery(self, alive, energy_in, energy_out)
        wheel_fail = over_limit(self, alive)
        failed = alive & (battery_fail | wheel_fail | started.slew_wheel_fail)
        self.alive = alive & ~failed
        n_failed = row_count(failed)
        reward = team_reward(cfg, captures, downlinked, n_failed)
        terminated = (n_failed > 0) if cfg.team_terminates_on_failure else np.logical_not(row_any(self.alive))
        truncated = ~terminated & (self.t >= self._duration - 1e-6)
        update_stats(self._stats, reward, captures, success, downlinked, n_failed, started.invalid & alive, self.t)

        info = {
            "sat_capture_reward": captures.reward,
            "sat_failed": failed,
            "battery_failed": battery_fail & failed,
            "wheel_failed": (wheel_fail | started.slew_wheel_fail) & failed,
            "captured": success,
            "captured_target": np.where(success, self.task_tgt, -1),
            "downlinked_bits": downlinked,
            "energy_in_j": energy_in,
            "energy_out_j": energy_out,
            "wheel_motor_energy_j": wheel_energy,
            "step_duration_s": dt[:, 0],
            "invalid_action": started.invalid,
        }
        done = terminated | truncated
        info["episode_done"] = done
        info["episode"] = {key: val.copy() for key, val in self._stats.items()}
        obs, mask = self._observe_and_mask()
        if self.autoreset and done.any():
            info["final_obs"] = obs.copy()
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

    # ------------------------------------------------------------------ observation
    def _refresh(self) -> None:
        """Recompute geometry, attitude, wheel speeds and the opportunity lists after time moved."""
        self._geometry()
        self._attitude()
        self._update_lists()

    def _update_lists(self) -> None:
        """Advance the window pointers (targets, stations, eclipses) to the current env times."""
        t = self.t[:, None]
        self.gs_ptr = self._gs.advance(self.gs_ptr, t)
        self.ecl_ptr = self._ecl.advance(self.ecl_ptr, t)
        update_upcoming(self)
