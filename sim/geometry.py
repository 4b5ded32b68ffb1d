"""The geometry snapshot the step's phases share: where the satellites, the Sun and the Earth are."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Geometry:
    """Geometry at env times t, on the inertial (J2000-aligned) axes of :mod:`sim.orbit`.

    Attributes:
        r_hat: unit position of every satellite, (3, B, N).
        v_hat: unit velocity of every satellite, (3, B, N).
        sun: unit Earth-to-Sun direction, (3, B, 1).
        theta: Earth rotation angle of each env, (B, 1) [rad].
        cos_theta, sin_theta: its cosine and sine (every boresight at this geometry rotates by it).
        flux_scale: solar flux at the Sun's distance relative to 1 AU, (B, 1)
            (:func:`sim.ephemeris.solar_flux_scale`).
    """

    r_hat: np.ndarray
    v_hat: np.ndarray
    sun: np.ndarray
    theta: np.ndarray
    cos_theta: np.ndarray
    sin_theta: np.ndarray
    flux_scale: np.ndarray
