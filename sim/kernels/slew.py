"""Scalar cores of the eigen-axis slew model of :mod:`sim.attitude` (see there for the model and its
references) and of the wheel energies of :mod:`sim.wheel_power`: the one implementation of each formula.

The compiled step kernels call the scalar cores; the array functions of :mod:`sim.attitude` and
:mod:`sim.wheel_power` call their ufuncs (``numba.vectorize`` of the same core: numpy broadcasting, one
compiled pass, no temporaries).
"""

from __future__ import annotations

import numpy as np
from numba import njit, vectorize

_F3 = ["float64(float64, float64, float64)"]
_F4 = ["float64(float64, float64, float64, float64)"]
_F5 = ["float64(float64, float64, float64, float64, float64)"]
_F6 = ["float64(float64, float64, float64, float64, float64, float64)"]
_F7 = ["float64(float64, float64, float64, float64, float64, float64, float64)"]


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
def excursion(perp, side, theta, cos_theta, sin_theta):
    """Total variation of one body component q cos(phi) + r sin(phi) (q = ``perp``, r = ``side``) over
    phi in [0, theta], 0 <= theta <= pi (with its cosine and sine) (:func:`sim.attitude.momentum_transfer_time_s`).

    The component is A cos(phi - phi*) with A = |(q, r)| and phi* = atan2(r, q): its turning points are
    phi* (value +A) and phi* + pi (value -A), and one lies inside (0, theta) where its direction (q, r)
    or (-q, -r) is: sine > 0 (inside (0, pi)) and cosine > cos(theta) (before theta). So no angle and no
    trigonometric function is evaluated."""
    end = cos_theta * perp + sin_theta * side
    amplitude = np.sqrt(perp * perp + side * side)
    bound = amplitude * cos_theta
    if side > 0.0 and perp > bound:
        return np.abs(amplitude - perp) + np.abs(end - amplitude)
    if side < 0.0 and -perp > bound:
        return np.abs(-amplitude - perp) + np.abs(end + amplitude)
    return np.abs(end - perp)


@njit(cache=True, error_model="numpy")
def kinetic(omega, spin_inertia):
    """Kinetic energy [J] J_s Omega^2 / 2 of a wheel (:func:`sim.wheel_power.kinetic_energy_j`)."""
    return 0.5 * spin_inertia * omega * omega


@njit(cache=True, error_model="numpy")
def dither(omega, torque, amplitude, duration):
    """Kinetic energy [J] the holding limit cycle (mean torque ``torque`` [N m], speed swing ``amplitude``
    [rad/s]) moves both ways in one wheel of mean speed ``omega`` [rad/s] over ``duration`` [s]
    (:func:`sim.wheel_power.dither_activity_j`)."""
    w = np.abs(omega)
    slow = (amplitude * amplitude + w * w) / np.maximum(2.0 * amplitude, 1e-300)
    return torque * duration * (w if w >= amplitude else slow)


@njit(cache=True, error_model="numpy")
def hold_fraction(low, speed_norm, band_lo, band_hi):
    """The holding limit cycle's mean |u| as a fraction of its torque limit: ``low`` while the wheel-speed
    vector's norm ``speed_norm`` [rad/s] is below ``band_lo``, 1 from ``band_hi`` on, linear between
    (:func:`sim.attitude_control.limit_cycle_torque_fraction`)."""
    rise = (speed_norm - band_lo) / np.maximum(band_hi - band_lo, 1e-300)
    return low + (1.0 - low) * np.minimum(np.maximum(rise, 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def activity(d, dither_j):
    """Kinetic energy [J] a wheel moves both ways in a stretch of net change ``d`` [J] under a limit cycle
    of activity ``dither_j`` [J]: max(dither, |dKE|) (:func:`sim.wheel_power.wheel_energy_j`)."""
    return np.maximum(dither_j, np.abs(d))


@njit(cache=True, error_model="numpy")
def electrical(moved, d, e2m, m2e):
    """Electrical energy [J] of moving ``moved`` [J] of kinetic energy both ways with net change ``d`` [J]:
    gains (moved + d) / 2 cost 1 / e2m per joule, losses (moved - d) / 2 return m2e (m2e >= 0) or cost
    1 / e2m (m2e < 0) (:func:`sim.wheel_power.wheel_energy_j`)."""
    per_gain = 1.0 / e2m
    per_loss = per_gain if m2e < 0.0 else -m2e
    return 0.5 * (moved * (per_gain + per_loss) + d * (per_gain - per_loss))


@njit(cache=True, error_model="numpy")
def stretch_energy(ke_from, ke_to, e2m, m2e, dither_j):
    """Electrical energy [J] of one wheel's stretch between two kinetic energies under a limit cycle of
    activity ``dither_j`` [J] (:func:`sim.wheel_power.wheel_energy_j`)."""
    d = ke_to - ke_from
    return electrical(activity(d, dither_j), d, e2m, m2e)


@njit(cache=True, error_model="numpy")
def duty_shift(ke_from, ke_to, e2m, m2e):
    """Energy [J] of a net kinetic-energy change made inside the limit cycle
    (:func:`sim.wheel_power.duty_shift_energy_j`)."""
    return (ke_to - ke_from) * (0.0 if m2e < 0.0 else 0.5 * (1.0 / e2m + m2e))


# The ufuncs of the cores for the array functions (a wrapper each: a cache entry of its own).


@vectorize(_F3, cache=True)
def slew_time_ufunc(theta, max_rate, max_accel):
    """:func:`slew_time` elementwise (:func:`sim.attitude.slew_time_s`)."""
    return slew_time(theta, max_rate, max_accel)


@vectorize(_F3, cache=True)
def peak_rate_ufunc(theta, max_rate, max_accel):
    """:func:`peak_rate` elementwise (:func:`sim.attitude.peak_slew_rate`)."""
    return peak_rate(theta, max_rate, max_accel)


@vectorize(_F6, cache=True)
def time_along_ufunc(distance, theta, max_rate, max_accel, peak, total):
    """:func:`time_along` elementwise (:func:`sim.attitude.time_along_slew_s`)."""
    return time_along(distance, theta, max_rate, max_accel, peak, total)


@vectorize(_F7, cache=True)
def image_ready_ufunc(theta, tolerance, max_rate, max_accel, transfer, peak, total):
    """:func:`image_ready` elementwise (:func:`sim.attitude.image_ready_s`)."""
    return image_ready(theta, tolerance, max_rate, max_accel, transfer, peak, total)


@vectorize(_F5, cache=True)
def excursion_ufunc(perp, side, theta, cos_theta, sin_theta):
    """:func:`excursion` elementwise (:func:`sim.attitude.momentum_transfer_time_s`)."""
    return excursion(perp, side, theta, cos_theta, sin_theta)


@vectorize(["float64(float64, float64)"], cache=True)
def kinetic_ufunc(omega, spin_inertia):
    """:func:`kinetic` elementwise (:func:`sim.wheel_power.kinetic_energy_j`)."""
    return kinetic(omega, spin_inertia)


@vectorize(_F4, cache=True)
def dither_ufunc(omega, torque, amplitude, duration):
    """:func:`dither` elementwise (:func:`sim.wheel_power.dither_activity_j`)."""
    return dither(omega, torque, amplitude, duration)


@vectorize(_F4, cache=True)
def hold_fraction_ufunc(low, speed_norm, band_lo, band_hi):
    """:func:`hold_fraction` elementwise (:func:`sim.attitude_control.limit_cycle_torque_fraction`)."""
    return hold_fraction(low, speed_norm, band_lo, band_hi)


@vectorize(["float64(float64, float64)"], cache=True)
def activity_ufunc(d, dither_j):
    """:func:`activity` elementwise (:func:`sim.wheel_power.motor_energy_j`)."""
    return activity(d, dither_j)


@vectorize(_F4, cache=True)
def electrical_ufunc(moved, d, e2m, m2e):
    """:func:`electrical` elementwise (:func:`sim.wheel_power.motor_energy_j`)."""
    return electrical(moved, d, e2m, m2e)


@vectorize(_F5, cache=True)
def stretch_energy_ufunc(ke_from, ke_to, e2m, m2e, dither_j):
    """:func:`stretch_energy` elementwise (:func:`sim.wheel_power.wheel_energy_j`)."""
    return stretch_energy(ke_from, ke_to, e2m, m2e, dither_j)


@vectorize(_F4, cache=True)
def duty_shift_ufunc(ke_from, ke_to, e2m, m2e):
    """:func:`duty_shift` elementwise (:func:`sim.wheel_power.duty_shift_energy_j`)."""
    return duty_shift(ke_from, ke_to, e2m, m2e)
