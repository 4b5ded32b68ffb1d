"""Time, Earth orientation and the Sun: low-precision models adequate for hours-long episodes.

- GMST: IAU-82 expression, Vallado (2013) Eq. 3-47 (UT1 taken equal to UTC).
- Sun direction: Astronomical Almanac low-precision formulae, Vallado Algorithm 29
  (accuracy about 0.01 deg, far below what eclipse edges need).
- Earth shadow: cylindrical model (Vallado Sec. 5.3): for a circular orbit of radius a the
  satellite is shadowed when r_hat . s_hat < -sqrt(1 - (R/a)^2).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np

from sim.constants import OMEGA_EARTH_RAD_S


def julian_date(epoch_utc: str) -> float:
    """Julian date of an ISO-8601 UTC time string (e.g. ``2024-07-01T00:00:00``)."""
    dt = datetime.fromisoformat(epoch_utc)
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    j2000 = datetime(2000, 1, 1, 12, tzinfo=UTC)
    return 2451545.0 + (dt - j2000).total_seconds() / 86400.0


def gmst_rad(jd_ut1: float) -> float:
    """Greenwich mean sidereal angle [rad] at a Julian date (Vallado Eq. 3-47)."""
    t = (jd_ut1 - 2451545.0) / 36525.0
    seconds = 67310.54841 + (876600.0 * 3600.0 + 8640184.812866) * t + 0.093104 * t * t - 6.2e-6 * t**3
    return math.fmod(seconds * (2.0 * math.pi / 86400.0), 2.0 * math.pi) % (2.0 * math.pi)


def earth_rotation_angle(theta0_rad: float | np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Sidereal angle [rad] at mission time ``t_s`` given its value at the epoch."""
    return theta0_rad + OMEGA_EARTH_RAD_S * np.asarray(t_s)


def sun_direction_eci(jd: float | np.ndarray) -> np.ndarray:
    """Unit vector Earth->Sun in the ECI (mean equator/equinox of date) frame; shape (..., 3).

    Vallado (2013) Algorithm 29.
    """
    t = (np.asarray(jd, dtype=np.float64) - 2451545.0) / 36525.0
    mean_long = np.deg2rad(280.460 + 36000.771 * t)
    mean_anom = np.deg2rad(357.5291092 + 35999.05034 * t)
    ecl_long = mean_long + np.deg2rad(1.914666471 * np.sin(mean_anom) + 0.019994643 * np.sin(2 * mean_anom))
    obliquity = np.deg2rad(23.439291 - 0.0130042 * t)
    return np.stack([np.cos(ecl_long), np.cos(obliquity) * np.sin(ecl_long),
                     np.sin(obliquity) * np.sin(ecl_long)], axis=-1)
