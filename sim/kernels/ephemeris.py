"""Sun and Earth-rotation kernels: the loop behind :func:`sim.ephemeris.sun_position` (see there for the
model): the Earth-to-Sun unit vector and distance at each Julian date, rotated onto the simulator's axes,
in one pass instead of a dozen numpy calls per geometry evaluation; and :func:`earth_and_sun`, the
per-env part of a geometry evaluation (:meth:`sim.frames.FramesMixin._geometry_at`) in one pass."""

from __future__ import annotations

import numpy as np
from numba import njit

_DEG = np.pi / 180.0


@njit(cache=True, error_model="numpy", inline="always")
def _sun_at(jd, frame, c_obl, s_obl):
    """Earth -> Sun unit vector on the axes ``frame`` @ J2000 and the distance [AU] at one Julian date
    (Vallado (2013) Algorithm 29, reduced to the J2000 equinox; ``c_obl``, ``s_obl``: the obliquity's
    cosine and sine)."""
    t = (jd - 2451545.0) / 36525.0
    mean_long = (280.460 + 36000.771 * t) * _DEG
    mean_anom = (357.5291092 + 35999.05034 * t) * _DEG
    ecl_long = mean_long + (1.914666471 * np.sin(mean_anom) + 0.019994643 * np.sin(2 * mean_anom) - 1.396971 * t) * _DEG
    sin_long = np.sin(ecl_long)
    x, y, z = np.cos(ecl_long), c_obl * sin_long, s_obl * sin_long
    d0 = frame[0, 0] * x + frame[0, 1] * y + frame[0, 2] * z
    d1 = frame[1, 0] * x + frame[1, 1] * y + frame[1, 2] * z
    d2 = frame[2, 0] * x + frame[2, 1] * y + frame[2, 2] * z
    distance = 1.000140612 - 0.016708617 * np.cos(mean_anom) - 0.000139589 * np.cos(2 * mean_anom)
    return d0, d1, d2, distance


OBLIQUITY_J2000_RAD = 23.439291 * _DEG
"""Mean obliquity of the ecliptic at J2000 [rad] (Vallado (2013) Algorithm 29)."""


@njit(cache=True, error_model="numpy")
def sun_vectors(jd, frame, direction, distance):
    """For each Julian date ``jd`` (M,): the unit vector Earth -> Sun on the axes ``frame`` @ J2000
    (``frame`` (3, 3)) into ``direction`` (M, 3) and the Earth-Sun distance [AU] into ``distance`` (M,)."""
    c_obl, s_obl = np.cos(OBLIQUITY_J2000_RAD), np.sin(OBLIQUITY_J2000_RAD)
    for j in range(jd.shape[0]):
        direction[j, 0], direction[j, 1], direction[j, 2], distance[j] = _sun_at(jd[j], frame, c_obl, s_obl)


@njit(cache=True, error_model="numpy")
def earth_and_sun(t, jd0, theta0, rate, frame, sun, theta, cos_t, sin_t, flux):
    """The per-env geometry at env times ``t`` (B,) [s] from the epoch's Julian date ``jd0`` and sidereal
    angle ``theta0`` [rad]: the Earth -> Sun unit vector (3, B) on ``frame`` @ J2000 axes into ``sun``,
    the Earth rotation angle theta0 + ``rate`` t [rad] (:func:`sim.ephemeris.earth_rotation_angle`) and
    its cosine and sine, and the flux scale (1 AU / d)^2 (:func:`sim.ephemeris.solar_flux_scale`) (B,)."""
    c_obl, s_obl = np.cos(OBLIQUITY_J2000_RAD), np.sin(OBLIQUITY_J2000_RAD)
    for e in range(t.shape[0]):
        sun[0, e], sun[1, e], sun[2, e], distance = _sun_at(jd0 + t[e] / 86400.0, frame, c_obl, s_obl)
        angle = theta0 + rate * t[e]
        theta[e], cos_t[e], sin_t[e] = angle, np.cos(angle), np.sin(angle)
        flux[e] = 1.0 / (distance * distance)
