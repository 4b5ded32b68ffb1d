"""Scalar cores of the eigen-axis slew model of :mod:`sim.attitude` (see there for the model and its
references) and of the wheel energies of :mod:`sim.wheel_power`, for the compiled step kernels."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def slew_time(theta, max_rate, max_accel):
    """Rest-to-rest bang-coast-bang slew time [s] through ``theta`` [rad] (:func:`sim.attitude.slew_time_s`)."""
    theta = np.maximum(theta, 0.0)
    if theta <= max_rate * max_rate / max_accel:
        return 2.0 * np.sqrt(theta / max_accel)
    return theta / max_rate + max_rate / max_accel


@njit(cache=True, error_model="numpy")
def peak_rate(theta, max_rate, max_accel):
    """Peak body rate [rad/s] of that slew (:func:`sim.attitude.peak_slew_rate`)."""
    return np.minimum(max_rate, np.sqrt(np.maximum(theta, 0.0) * max_accel))


@njit(cache=True, error_model="numpy")
def time_along(distance, theta, max_rate, max_accel, peak, total):
    """Time [s] at which the slew through ``theta`` with peak rate ``peak`` and duration ``total`` has
    turned ``distance`` [rad] (:func:`sim.attitude.time_along_slew_s`)."""
    theta = np.maximum(theta, 0.0)
    s = np.minimum(np.maximum(distance, 0.0), theta)
    t_acc = peak / max_accel
    d_acc = 0.5 * peak * t_acc
    if s <= d_acc:
        return np.sqrt(2.0 * s / max_accel)
    if s <= theta - d_acc:
        return t_acc + (s - d_acc) / np.maximum(peak, 1e-300)
    return total - np.sqrt(2.0 * np.maximum(theta - s, 0.0) / max_accel)


@njit(cache=True, error_model="numpy")
def image_ready(theta, tolerance, max_rate, max_accel, transfer, peak, total):
    """Time [s] after the slew starts at which the pointing error is inside ``tolerance`` [rad]
    (:func:`sim.attitude.image_ready_s`)."""
    beyond = theta - tolerance
    if not beyond > 0:
        return 0.0
    return np.maximum(
        time_along(beyond, theta, max_rate, max_accel, peak, total), transfer * beyond / np.maximum(theta, 1e-300)
    )


@njit(cache=True, error_model="numpy")
def excursion(perp, side, theta, cos_theta, sin_theta, turn):
    """Total variation of one body component q cos(phi) + r sin(phi) (q = ``perp``, r = ``side``) over
    phi in [0, theta] (and its cosine and sine), given its turning point ``turn`` = atan2(r, q)
    (:func:`sim.attitude.momentum_transfer_time_s`)."""
    two_pi = 2.0 * np.pi
    end = cos_theta * perp + sin_theta * side
    variation = np.abs(end - perp)
    peak = turn + two_pi if turn < 0.0 else turn + 0.0
    opposite = peak + np.pi
    if opposite >= two_pi:
        opposite = opposite - two_pi
    for phi in (peak, opposite):
        if phi > 0.0 and phi < theta:
            mid = np.cos(phi) * perp + np.sin(phi) * side
            variation = np.abs(mid - perp) + np.abs(end - mid)
    return variation


@njit(cache=True, error_model="numpy")
def kinetic(omega, spin_inertia):
    """Kinetic energy [J] J_s Omega^2 / 2 of a wheel (:func:`sim.wheel_power.kinetic_energy_j`)."""
    return 0.5 * spin_inertia * omega * omega


@njit(cache=True, error_model="numpy")
def stretch_energy(ke_from, ke_to, e2m, m2e, dither):
    """Electrical energy [J] of one wheel's stretch between two kinetic energies under a limit cycle of
    activity ``dither`` [J] (:func:`sim.wheel_power.wheel_energy_j`)."""
    per_gain = 1.0 / e2m
    per_loss = per_gain if m2e < 0.0 else -m2e
    d = ke_to - ke_from
    activity = np.maximum(dither, np.abs(d))
    return 0.5 * (activity * (per_gain + per_loss) + d * (per_gain - per_loss))


@njit(cache=True, error_model="numpy")
def duty_shift(ke_from, ke_to, e2m, m2e):
    """Energy [J] of a net kinetic-energy change made inside the limit cycle
    (:func:`sim.wheel_power.duty_shift_energy_j`)."""
    return (ke_to - ke_from) * (0.0 if m2e < 0.0 else 0.5 * (1.0 / e2m + m2e))
