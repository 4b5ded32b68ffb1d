"""Sun kernel: the loop behind :func:`sim.ephemeris.sun_position` (see there for the model): the
Earth-to-Sun unit vector and distance at each Julian date, rotated onto the simulator's axes, in one
pass instead of a dozen numpy calls per geometry evaluation."""

from __future__ import annotations

import numpy as np
from numba import njit

_DEG = np.pi / 180.0


@njit(cache=True, error_model="numpy")
def sun_vectors(jd, frame, direction, distance):
    """For each Julian date ``jd`` (M,): the unit vector Earth -> Sun on the axes ``frame`` @ J2000
    (``frame`` (3, 3)) into ``direction`` (M, 3) and the Earth-Sun distance [AU] into ``distance`` (M,)
    (Vallado (2013) Algorithm 29, reduced to the J2000 equinox)."""
    obliquity = 23.439291 * _DEG  # mean obliquity of J2000
    c_obl, s_obl = np.cos(obliquity), np.sin(obliquity)
    for j in range(jd.shape[0]):
        t = (jd[j] - 2451545.0) / 36525.0
        mean_long = (280.460 + 36000.771 * t) * _DEG
        mean_anom = (357.5291092 + 35999.05034 * t) * _DEG
        ecl_long = (
            mean_long + (1.914666471 * np.sin(mean_anom) + 0.019994643 * np.sin(2 * mean_anom) - 1.396971 * t) * _DEG
        )
        sin_long = np.sin(ecl_long)
        x, y, z = np.cos(ecl_long), c_obl * sin_long, s_obl * sin_long
        for r in range(3):
            direction[j, r] = frame[r, 0] * x + frame[r, 1] * y + frame[r, 2] * z
        distance[j] = 1.000140612 - 0.016708617 * np.cos(mean_anom) - 0.000139589 * np.cos(2 * mean_anom)
