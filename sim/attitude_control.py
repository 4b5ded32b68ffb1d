"""The attitude controller's limit cycle while holding a pointing, as BSK-RL's flight software runs it.

BSK-RL steers every pointing mode with Basilisk's MRP steering law and ``rateServoFullNonlinear``
(rate gain P = 150 N m s, integral gain Ki = 5) at its 1 s flight-software step; the servo acts on
the navigation message of the previous dynamics step, so the rate loop of body axis i is, to first
order, e[k+1] = e[k] - g_i e[k-1] with the loop gain g_i = P dt / I_i. Its characteristic equation
z^2 - z + g = 0 has roots of modulus sqrt(g): for g > 1 (any axis with I_i < P dt = 150 kg m^2) the
loop is unstable and the oscillation grows until the wheel torque limit u_max holds it, a relay
limit cycle. Measured in Basilisk 2.12.1 / BSK-RL 1.3.8 (sun, target and nadir pointing, 600 s
holds from 44 sets of wheel speeds): the mean applied |u| is a fraction of the 0.2 N m limit that
depends on the momentum the wheels store as a whole: ~0.89 / 0.89 / 0.76 of it on the three body
axes while the wheel-speed vector's norm |Omega| is below ~3300 rpm (the cycle then spends part of
each period off the limit), the full limit from ~3800 rpm (:func:`limit_cycle_torque_fraction`,
linear between).

The cycle alternates ±u_max with the period of the linear loop's oscillation,
T = 2 pi dt / acos(1 / (2 sqrt g)) (the angle of the complex roots), so each wheel's speed swings
by ±A, A = u_max T / (4 J_s), about its mean. :func:`sim.wheel_power.dither_activity_j` prices it.
"""

from __future__ import annotations

import numpy as np

from sim.kernels import slew


def servo_loop_gain(inertia: np.ndarray, servo_gain_n_m_s: np.ndarray, control_step_s: np.ndarray) -> np.ndarray:
    """Per-axis discrete rate-loop gain g = P dt / I [-]; ``inertia`` [kg m^2] (..., 3), the rest (...)."""
    return np.asarray(servo_gain_n_m_s)[..., None] * np.asarray(control_step_s)[..., None] / np.asarray(inertia)


def limit_cycle_torque_n_m(gain: np.ndarray, torque_limit_n_m: np.ndarray) -> np.ndarray:
    """Mean |wheel torque| [N m] of the holding limit cycle per axis: u_max where g > 1, else 0."""
    return np.where(np.asarray(gain) > 1.0, np.asarray(torque_limit_n_m)[..., None], 0.0)


def limit_cycle_period_s(gain: np.ndarray, control_step_s: np.ndarray) -> np.ndarray:
    """Period [s] of the loop's oscillation, 2 pi dt / acos(1 / (2 sqrt g)); inf where g <= 1/4 (no oscillation)."""
    g = np.asarray(gain, dtype=np.float64)
    cos_angle = 0.5 / np.sqrt(np.maximum(g, 1e-300))
    with np.errstate(divide="ignore"):
        return np.where(
            cos_angle < 1.0,
            2.0 * np.pi * np.asarray(control_step_s)[..., None] / np.arccos(np.minimum(cos_angle, 1.0)),
            np.inf,
        )


def limit_cycle_amplitude_rad_s(torque_n_m: np.ndarray, period_s: np.ndarray, spin_inertia: np.ndarray) -> np.ndarray:
    """Wheel-speed swing A = u T / (4 J_s) [rad/s] of the limit cycle per axis (0 where there is none)."""
    u = np.asarray(torque_n_m)
    return np.where(
        u > 0, u * np.where(np.isfinite(period_s), period_s, 0.0) / (4.0 * np.asarray(spin_inertia)[..., None]), 0.0
    )


def limit_cycle_torque_fraction(low: np.ndarray, speed_norm_rad_s: np.ndarray, band_rad_s: np.ndarray) -> np.ndarray:
    """Mean |u| of the holding cycle as a fraction of its torque limit [-], broadcasting.

    ``low``: the fraction while the wheel-speed vector's norm ``speed_norm_rad_s`` [rad/s] is below
    ``band_rad_s[..., 0]``; 1 from ``band_rad_s[..., 1]`` on; linear in between. Fitted to Basilisk's
    holds (docs/fidelity.md; ``SatelliteConfig.hold_torque_fraction_low``, ``hold_saturation_rpm``).
    """
    band = np.asarray(band_rad_s, dtype=np.float64)
    return slew.hold_fraction_ufunc(low, speed_norm_rad_s, band[..., 0], band[..., 1])
