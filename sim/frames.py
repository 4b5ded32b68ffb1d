"""Geometry and pointing frames of the batched simulator: where the satellites, Sun and Earth are at the
env times, the imager boresight of each pointing mode, and each satellite's attitude (a mixin of
:class:`sim.core.VectorConstellation`; state is component-first, see :mod:`sim.vec3`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sim.ephemeris import IAU_EARTH_RATE_RAD_S
from sim.geometry import Geometry
from sim.kernels import pointing as kp
from sim.kernels.ephemeris import earth_and_sun
from sim.satellites import SatelliteArrays
from sim.vec3 import to_first


class FramesMixin:
    """Geometry at env times, target directions, boresights and attitude DCMs."""

    # state of the VectorConstellation this is mixed into (set by its constructor and steps)
    t: np.ndarray
    jd0: float
    pole_frame: np.ndarray
    theta0: float
    mode: np.ndarray
    tgt_ecef: np.ndarray
    slew_start: np.ndarray
    slew_dur: np.ndarray
    _states: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    _radius: np.ndarray
    _env_t_base: np.ndarray
    _mode_ecef: np.ndarray
    _c0: np.ndarray
    _att: np.ndarray
    _att_settled: np.ndarray
    _h: np.ndarray
    _axis: np.ndarray
    _wheel: np.ndarray
    slew_rate_peak: np.ndarray
    sat: SatelliteArrays
    _geo: Geometry

    def _geometry_at(self, t: np.ndarray) -> Geometry:
        """Satellite, Sun and Earth-rotation geometry of every satellite at env times t (B,): the orbit
        states (:mod:`sim.orbit`) and the Sun, the Earth rotation angle and the flux scale
        (:func:`sim.ephemeris.sun_position`, :func:`sim.ephemeris.earth_rotation_angle`,
        :func:`sim.ephemeris.solar_flux_scale`) in one compiled pass (:func:`sim.kernels.ephemeris.earth_and_sun`)."""
        t = np.ascontiguousarray(t, dtype=np.float64).reshape(-1)
        r_hat, v_hat = self._states(t)
        b = t.shape[0]
        sun, per_env = np.empty((3, b, 1)), np.empty((4, b, 1))
        theta, cos_t, sin_t, flux = per_env
        earth_and_sun(
            t, float(self.jd0), float(self.theta0), IAU_EARTH_RATE_RAD_S, self.pole_frame, sun.reshape(3, b),
            theta.reshape(-1), cos_t.reshape(-1), sin_t.reshape(-1), flux.reshape(-1),
        )  # fmt: skip
        return Geometry(r_hat, v_hat, sun, theta, cos_t, sin_t, flux)

    def _geometry(self) -> None:
        """Cache the geometry at the current env times (reused by the next step's new tasks)."""
        self._geo = self._geometry_at(self.t)

    def _target_ecef(self, tgt: np.ndarray) -> np.ndarray:
        """ECEF unit vectors (3, B, N) of target ids (B, N) (-1 reads target 0; callers mask it)."""
        rows = self.tgt_ecef.reshape(-1, 3)[self._env_t_base + np.maximum(tgt, 0)]  # one gather of (B, T, 3) records
        return np.ascontiguousarray(to_first(rows))

    def _boresight(self, geo: Geometry, mode: np.ndarray, tgt_ecef: np.ndarray) -> np.ndarray:
        """Imager boresight direction (not normalised), (3, B, N), for the given modes and targets.

        TARGET: toward the target (its ECEF unit vector rotated by the Earth angle, on the Earth's
        radius); NADIR: -r; SUN: away from the Sun (panel on Sun); HILL (downlink): the orbit normal
        r x v, the z axis of Basilisk's ``hillPoint`` reference [i_r, i_theta, i_h] (Schaub & Junkins,
        Sec. 14.2), which BSK-RL's body frame follows (:func:`sim.kernels.pointing.boresight`).
        """
        out = np.empty((3,) + mode.shape)
        kp.boresights(mode, tgt_ecef, *self._geo_args(geo), out)
        return out

    def _geo_args(self, geo: Geometry) -> tuple[np.ndarray, ...]:
        """The geometry as the pointing kernels take it: r_hat, v_hat (3, B, N), sun (3, B), cos and sin
        of the Earth rotation angle (B,), orbit radius (N,) [m]."""
        sun = np.ascontiguousarray(geo.sun[:, :, 0])
        return geo.r_hat, geo.v_hat, sun, geo.cos_theta.reshape(-1), geo.sin_theta.reshape(-1), self._radius

    def _frames(self, mode: np.ndarray, tgt_ecef: np.ndarray, geo: Geometry | None = None) -> np.ndarray:
        """Pointing DCMs (3, 3, B, N) for the given modes (default: at the cached current geometry).

        Body x goes toward the velocity, except in HILL mode, where it is radial (so y is along-track)
        (:func:`sim.attitude.pointing_frame` of each mode's boresight, one compiled pass).
        """
        geo = self._geo if geo is None else geo
        out = np.empty((3, 3) + mode.shape)
        kp.frames(mode, tgt_ecef, *self._geo_args(geo), out)
        return out

    def _attitude(self) -> None:
        """Update every satellite's pointing DCM now (where it is, or will be once its slew ends), its
        current DCM (following any slew in progress, :func:`sim.attitude.interpolate_attitude`) and its
        wheel speeds (:func:`sim.attitude.wheel_speeds`, with the slew's body rate while it turns)."""
        kp.attitude_and_wheels(
            self.mode, self._mode_ecef, *self._geo_args(self._geo), self._c0, self.t, self.slew_start, self.slew_dur,
            self._h, self.slew_rate_peak, self._axis, self.sat.inertia, self.sat.wheel_inertia, self._att_settled,
            self._att, self._wheel,
        )  # fmt: skip
