"""Reaction-wheel electrical energy, as Basilisk's ``ReactionWheelPower`` computes it, per step.

Basilisk (``simulation/power/ReactionWheelPower``) draws, per wheel and per tick,
``P = P_base + |Omega u| / eta_e2m`` when the motor accelerates the wheel (``Omega u > 0``) or when
``eta_m2e < 0``, and ``P = P_base + eta_m2e * Omega u`` when it brakes (``Omega u <= 0``); BSK-RL sets
``P_base = 0.4 W``, ``eta_e2m = 0.5``, ``eta_m2e = 0`` (braking is free, nothing is recovered).

With the motor torque ``u = J_s dOmega/dt`` (the gyroscopic ``J_s g.omega_dot`` term is below 1e-4
of it here), the mechanical power is ``Omega u = d/dt (J_s Omega^2 / 2)``: over a stretch of a wheel's
motion the electrical energy follows from the kinetic energy it gains (G) and loses (L),
``G / eta_e2m - eta_m2e L`` (``(G + L) / eta_e2m`` when ``eta_m2e < 0``). Without controller activity a
stretch in which the speed changes monotonically has ``G - L = dKE`` and one of them zero.

BSK-RL's attitude controller, though, never rests: it holds every pointing in a relay limit cycle at
the wheel torque limit (:mod:`sim.attitude_control`), so each wheel is driven back and forth at
±u_max all the time, and the kinetic energy it moves both ways (the *activity* G + L) is at least
the limit cycle's, ``D = u_max T f(|Omega|)`` over a time T, where f(|Omega|) = |Omega| once the
wheel's mean speed exceeds the cycle's swing A (and (A^2 + Omega^2) / (2 A) below it, where the
speed crosses zero). A net change dKE over the stretch only shifts the cycle's duty:
``G = (max(D, |dKE|) + dKE) / 2``, ``L = (max(D, |dKE|) - dKE) / 2``. So a wheel that must speed up
pays half its gain on top of the cycle and a wheel that slows down saves half its loss: moving
momentum between equally fast wheels costs nothing beyond holding, while holding with fast wheels
costs u_max |Omega| / (2 eta_e2m) per wheel (≈ 180 W at 3000-4000 rpm: what empties BSK-RL's
batteries with random wheel speeds). With D = 0 the expressions reduce to the monotone case.
"""

from __future__ import annotations

import numpy as np

from sim.kernels import slew


def kinetic_energy_j(omega: np.ndarray, spin_inertia: np.ndarray | float) -> np.ndarray:
    """Kinetic energy [J] J_s Omega^2 / 2 of each wheel; ``omega`` [rad/s] is (3, *S)."""
    return slew.kinetic_ufunc(omega, spin_inertia)


def dither_activity_j(
    omega: np.ndarray, torque_n_m: np.ndarray | float, amplitude_rad_s: np.ndarray | float, duration_s: np.ndarray
) -> np.ndarray:
    """Kinetic energy [J] the holding limit cycle moves both ways per wheel, (3, *S): u T f(|Omega|).

    ``omega`` [rad/s] (3, *S): the wheels' mean speed; ``torque_n_m`` / ``amplitude_rad_s``: the cycle's
    mean |u| and speed swing A per axis (broadcasting, :mod:`sim.attitude_control`); ``duration_s`` (*S).
    f = |Omega| for |Omega| >= A, (A^2 + Omega^2) / (2 A) below (the speed then crosses zero).
    """
    return slew.dither_ufunc(omega, torque_n_m, amplitude_rad_s, duration_s)


def wheel_energy_j(
    ke_from: np.ndarray,
    ke_to: np.ndarray,
    e2m: np.ndarray | float,
    m2e: np.ndarray | float,
    dither_j: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Electrical energy [J] per wheel, (3, *S), of one stretch from one kinetic energy to another.

    ``dither_j`` (3, *S): the limit cycle's activity over the stretch (:func:`dither_activity_j`; 0: a
    monotone stretch). Gains G = (activity + dKE) / 2 cost G / e2m; losses L = (activity - dKE) / 2
    return m2e L (m2e >= 0, 0 for BSK-RL) or cost L / e2m (m2e < 0); activity = max(dither, |dKE|).
    """
    return slew.stretch_energy_ufunc(ke_from, ke_to, e2m, m2e, dither_j)


def motor_energy_j(
    ke_from: np.ndarray,
    ke_to: np.ndarray,
    e2m: np.ndarray | float,
    m2e: np.ndarray | float,
    dither_j: np.ndarray | float = 0.0,
) -> np.ndarray:
    """:func:`wheel_energy_j` summed over the three wheels, (*S) [J] (the coefficients are per satellite)."""
    d = ke_to - ke_from
    return slew.electrical_ufunc(slew.activity_ufunc(d, dither_j).sum(0), d.sum(0), e2m, m2e)


def duty_shift_energy_j(
    ke_from: np.ndarray, ke_to: np.ndarray, e2m: np.ndarray | float, m2e: np.ndarray | float
) -> np.ndarray:
    """Energy [J] per wheel, (3, *S), of a net kinetic-energy change made inside the limit cycle.

    The part of :func:`wheel_energy_j` beyond the cycle's own activity: dKE (1 / e2m + m2e) / 2
    (negative for a wheel that slows down); 0 when braking costs like accelerating (m2e < 0).
    """
    return slew.duty_shift_ufunc(ke_from, ke_to, e2m, m2e)


def path_energy_j(
    knots: list[np.ndarray],
    spin_inertia: np.ndarray | float,
    e2m: np.ndarray | float,
    m2e: np.ndarray | float,
    per_wheel: bool = False,
) -> np.ndarray:
    """Electrical energy [J], (*S) (or (3, *S) ``per_wheel``), along wheel-speed knots [rad/s] (each
    (3, *S)), monotone between knots and outside any limit cycle."""
    ke = [kinetic_energy_j(k, spin_inertia) for k in knots]
    total = wheel_energy_j(ke[0], ke[1], e2m, m2e)
    for a, b in zip(ke[1:-1], ke[2:], strict=True):
        total = total + wheel_energy_j(a, b, e2m, m2e)
    return total if per_wheel else total.sum(0)
