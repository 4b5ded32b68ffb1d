"""Time, Earth orientation and the Sun: low-precision models adequate for hours-long episodes.

- Earth orientation as Basilisk takes it from SPICE's ``IAU_EARTH`` frame: the IAU WGCCRE 2009
  model (Archinal et al. 2011, Table 1) relative to J2000, pole right ascension
  alpha0 = -0.641 T deg and declination delta0 = 90 - 0.557 T deg, prime meridian
  W = 190.147 + 360.9856235 d deg (T Julian centuries, d days of TDB since J2000; TDB = UTC +
  69.184 s, i.e. TT - UTC with the 37 leap seconds in force since 2017). Body-fixed =
  Rz(W) Rx(90 deg - delta0) Rz(90 deg + alpha0) J2000. The simulator's inertial frame is the
  *pole frame* Rx(90 deg - delta0) Rz(90 deg + alpha0) J2000 (z on the IAU pole, about which J2
  acts), so Earth-fixed = Rz(W) pole frame and the sidereal angle is W. The older GMST-on-J2000
  model (kept as :func:`gmst_rad`, Vallado (2013) Eq. 3-47) differs by about 0.39 deg in 2024.
- Sun direction: Astronomical Almanac low-precision formulae, Vallado Algorithm 29 (accuracy about
  0.01 deg), reduced from the mean ecliptic and equinox of date to J2000 by the general precession
  in longitude, 1.396971 deg per century (Meeus, Astronomical Algorithms, Ch. 25).
- Sun distance (the same algorithm) for the solar flux: Basilisk's solar panel scales the flux at 1 AU by
  (1 AU / d)^2, so a July epoch (aphelion, d = 1.017 AU) gives 3.3 % less power than 1 AU would.
- Earth shadow: cylindrical model (Vallado Sec. 5.3): for a circular orbit of radius a the
  satellite is shadowed when r_hat . s_hat < -sqrt(1 - (R/a)^2).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np

from sim.kernels.ephemeris import sun_vectors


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


TDB_MINUS_UTC_S = 69.184
"""TT - UTC = 32.184 s + 37 leap seconds (IERS, since 2017-01-01); TDB - TT < 2 ms is ignored."""
IAU_EARTH_RATE_RAD_S = math.radians(360.9856235) / 86400.0
"""Rate of the IAU prime meridian W [rad/s]."""


def _tdb_days(jd_utc: float) -> float:
    return jd_utc + TDB_MINUS_UTC_S / 86400.0 - 2451545.0


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def iau_pole_frame(jd_utc: float) -> np.ndarray:
    """DCM pole frame <- J2000 at a Julian date (UTC): Rx(90 deg - delta0) Rz(90 deg + alpha0), (3, 3)."""
    t = _tdb_days(jd_utc) / 36525.0
    alpha0, delta0 = math.radians(-0.641 * t), math.radians(90.0 - 0.557 * t)
    return _rot_x(math.pi / 2 - delta0) @ _rot_z(math.pi / 2 + alpha0)


def iau_prime_meridian_rad(jd_utc: float) -> float:
    """IAU prime-meridian angle W [rad] in [0, 2 pi) at a Julian date (UTC): the sidereal angle in the pole frame."""
    return math.radians(math.fmod(190.147 + 360.9856235 * _tdb_days(jd_utc), 360.0)) % (2.0 * math.pi)


def earth_rotation_angle(theta0_rad: float | np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Sidereal angle [rad] at mission time ``t_s`` given its value at the epoch (IAU rate)."""
    return theta0_rad + IAU_EARTH_RATE_RAD_S * np.asarray(t_s)


def sun_direction_eci(jd: float | np.ndarray, frame: np.ndarray | None = None) -> np.ndarray:
    """Unit vector Earth->Sun on J2000 axes (or on ``frame`` @ J2000 axes, e.g. the pole frame), (..., 3).

    Vallado (2013) Algorithm 29, reduced to the J2000 equinox (see the module docstring).
    """
    return sun_position(jd, frame)[0]


def sun_position(jd: float | np.ndarray, frame: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Earth->Sun unit vector (..., 3) as :func:`sun_direction_eci` and the Earth-Sun distance [AU] (...),
    Vallado (2013) Algorithm 29: r = 1.000140612 - 0.016708617 cos M - 0.000139589 cos 2M (M the Sun's
    mean anomaly; 0.983 AU in early January, 1.017 AU in early July)."""
    jd = np.asarray(jd, dtype=np.float64)
    axes = np.eye(3) if frame is None else np.ascontiguousarray(frame, dtype=np.float64)
    sun, distance_au = np.empty((jd.size, 3)), np.empty(jd.size)
    sun_vectors(np.ascontiguousarray(jd.reshape(-1)), axes, sun, distance_au)  # one compiled pass
    return sun.reshape(jd.shape + (3,)), distance_au.reshape(jd.shape)


def solar_flux_scale(distance_au: float | np.ndarray) -> np.ndarray:
    """Solar flux at ``distance_au`` from the Sun relative to its value at 1 AU, (1 AU / d)^2: what
    Basilisk's ``simpleSolarPanel`` multiplies the 1 AU flux by (its ``sunDistanceFactor``, there with the
    Sun-spacecraft distance; the spacecraft's offset from the Earth's centre, below 5e-5 AU, changes it
    by less than 1e-4 and is left out)."""
    return 1.0 / np.square(np.asarray(distance_au, dtype=np.float64))
