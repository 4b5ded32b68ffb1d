"""What the batched simulator shows its users: raw telemetry (the flight runtime's view), observations,
action masks, the critic's global state and per-step info (a mixin of :class:`sim.core.VectorConstellation`)."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, cast

import numpy as np

from interfaces.actions import Action
from interfaces.observation import ObservationSpec, action_mask, encode, field_bounds, global_state, uses_claims
from interfaces.telemetry import SatelliteTelemetry
from interfaces.time_features import TIME_HIGH, TIME_LOW
from sim.geometry import Geometry
from sim.isl import IntentLink
from sim.kernels import observe as kernel
from sim.opportunities import WindowList
from sim.satellites import SatelliteArrays
from sim.vec3 import to_last

if TYPE_CHECKING:  # the class these views are mixed into (its module imports this one)
    from sim.core import VectorConstellation


_SCALAR_CODES = {
    "battery_fraction": kernel.BATTERY,
    "storage_fraction": kernel.STORAGE,
    "wheel_speed_fraction_x": kernel.WHEEL_X,
    "wheel_speed_fraction_y": kernel.WHEEL_Y,
    "wheel_speed_fraction_z": kernel.WHEEL_Z,
    "station_open": kernel.STATION_OPEN,
    "station_close": kernel.STATION_CLOSE,
    "eclipse_start": kernel.ECLIPSE_START,
    "eclipse_end": kernel.ECLIPSE_END,
    "time_fraction": kernel.TIME_FRACTION,
}
_TARGET_CODES = {"priority": kernel.TARGET_PRIORITY, "open": kernel.TARGET_OPEN, "close": kernel.TARGET_CLOSE}


@functools.lru_cache(maxsize=32)
def feature_codes(spec: ObservationSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The compiled observation kernel's layout of ``spec``: (feature codes, target slots, low, high bounds),
    or None for a layout it does not serve (intent-claim features, or any field it does not know: those go
    through the encoder)."""
    if uses_claims(spec):
        return None
    codes, slots = [], []
    for name in spec.fields:
        if name in _SCALAR_CODES:
            codes.append(_SCALAR_CODES[name])
            slots.append(0)
            continue
        kind, _, rest = name.partition("_")
        slot, _, part = rest.partition("_")
        if kind != "target" or not slot.isdigit() or int(slot) >= spec.k or part not in _TARGET_CODES:
            return None
        codes.append(_TARGET_CODES[part])
        slots.append(int(slot))
    low, high = field_bounds(spec)
    arrays = (np.array(codes, dtype=np.int64), np.array(slots, dtype=np.int64), low, high)
    for a in arrays:
        a.setflags(write=False)
    return arrays


class TelemetryViewsMixin:
    """Telemetry, observations, masks and info of every env and satellite."""

    # state of the VectorConstellation this is mixed into (set by its constructor and steps)
    n: int
    k: int
    spec: ObservationSpec
    sat: SatelliteArrays
    isl: IntentLink
    t: np.ndarray
    alive: np.ndarray
    battery_j: np.ndarray
    storage_bits: np.ndarray
    gs_ptr: np.ndarray
    ecl_ptr: np.ndarray
    tgt_ecef: np.ndarray
    tgt_priority: np.ndarray
    _duration: float
    _gs: WindowList
    _ecl: WindowList
    _up_tgt: np.ndarray
    _up_open: np.ndarray
    _up_close: np.ndarray
    _up_prio: np.ndarray
    _wheel: np.ndarray
    _stats: dict[str, np.ndarray]
    _geo: Geometry

    def telemetry(self, envs: np.ndarray | None = None) -> SatelliteTelemetry:
        """Raw telemetry of every satellite, batch shape (B, N) (or (len(envs), N)): the flight runtime's view."""
        sel = slice(None) if envs is None else envs
        t_env = self.t[sel]
        b, n = t_env.shape[0], self.n
        gs_o, gs_c = self._gs.current(self.gs_ptr[sel])
        ec_o, ec_c = self._ecl.current(self.ecl_ptr[sel])
        sat = self.sat
        up_tgt = self._up_tgt[:, sel]
        prio = np.where(up_tgt >= 0, self._up_prio[:, sel], 0.0)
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

    def _constellation(self) -> VectorConstellation:
        """This object as the constellation it is part of (the mixin is only ever a VectorConstellation)."""
        return cast("VectorConstellation", self)

    def observe(self) -> np.ndarray:
        """Observations (B, N, obs_dim) float32: the shared interfaces encoder's, of :meth:`telemetry`."""
        return self._observe_and_mask()[0]

    def action_masks(self) -> np.ndarray:
        """Valid actions (B, N, K+3); a failed satellite may only charge."""
        if feature_codes(self.spec) is None:  # the encoder's layouts: the mask alone (no claims delivered)
            return self._mask(self.telemetry())
        return self._observe_and_mask()[1]

    def _observe_and_mask(self, envs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Observations and masks of ``envs`` (all when None): ``encode(telemetry(envs))`` and its mask, from the
        compiled kernel (:mod:`sim.kernels.observe`, equal bit for bit) where it serves the layout."""
        layout = feature_codes(self.spec)
        if layout is None:
            tel = self.telemetry(envs)
            return encode(tel, self.spec, self.isl.claims(self._constellation(), envs)), self._mask(tel, envs)
        codes, slots, low, high = layout
        if envs is None:
            rows = np.arange(self.t.shape[0])
        else:  # the env indices, as the array views would select them (a boolean mask, negative indices)
            rows = np.arange(self.t.shape[0])[np.asarray(envs)].reshape(-1)
        obs = np.empty((rows.shape[0], self.n, codes.shape[0]), dtype=np.float32)
        mask = np.empty((rows.shape[0], self.n, self.k + len(Action)), dtype=bool)
        sat, gs, ecl = self.sat, self._gs, self._ecl
        kernel.observe_and_mask(
            rows, codes, slots, low, high, TIME_LOW, TIME_HIGH, self.spec.time_scale_s, self.t, float(self._duration),
            self.battery_j, sat.battery_capacity_j, self.storage_bits, sat.storage_capacity_bits, self._wheel,
            sat.wheel_limit_rad_s, self._up_tgt, self._up_open, self._up_close, self._up_prio, gs.open, gs.close,
            gs.width, self.gs_ptr, ecl.open, ecl.close, ecl.width, self.ecl_ptr, self.alive,
            Action.CHARGE.index(self.k), obs, mask,
        )  # fmt: skip
        return obs, mask

    def _mask(self, tel: SatelliteTelemetry, envs: np.ndarray | None = None) -> np.ndarray:
        mask = action_mask(tel)
        dead = ~self.alive[slice(None) if envs is None else envs]
        if dead.any():
            mask[dead] = False
            mask[dead, Action.CHARGE.index(self.k)] = True
        return mask

    def global_state(self, obs: np.ndarray | None = None) -> np.ndarray:
        """Centralised-critic state (B, N * obs_dim)."""
        return global_state(self.observe() if obs is None else obs)

    def info(self, mask: np.ndarray | None = None) -> dict:
        """Per-step information every API exposes: action masks, alive flags, env times [s]."""
        return {
            "action_mask": self.action_masks() if mask is None else mask,
            "alive": self.alive.copy(),
            "time_s": self.t.copy(),
        }

    def subsatellite_lat_lon_deg(self) -> np.ndarray:
        """Geodetic-sphere latitude and longitude [deg] of every satellite's nadir point now, (B, N, 2)."""
        geo = self._geo
        x, y, z = geo.r_hat
        lon = np.rad2deg(np.arctan2(y, x) - geo.theta)
        return np.stack([np.rad2deg(np.arcsin(np.clip(z, -1.0, 1.0))), (lon + 180.0) % 360.0 - 180.0], axis=-1)

    def target_lat_lon_deg(self) -> np.ndarray:
        """Latitude and longitude [deg] of every target of every env, (B, T, 2) (targets are on a sphere)."""
        u = self.tgt_ecef
        return np.stack(
            [np.rad2deg(np.arcsin(np.clip(u[..., 2], -1.0, 1.0))), np.rad2deg(np.arctan2(u[..., 1], u[..., 0]))],
            axis=-1,
        )

    def episode_stats(self) -> dict[str, np.ndarray]:
        """Running statistics of the current episode of every env (copies)."""
        return {key: val.copy() for key, val in self._stats.items()}
