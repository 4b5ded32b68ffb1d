"""Orbit-state kernels: unit position and velocity of circular orbits, component-first (3, B, N)
(:func:`sim.orbit.eci_state_components` and :func:`sim.orbit.state_from_angles` give the model)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def _put_state(cu, su, cn, sn, c, s, r_hat, v_hat, e, i):
    """:func:`sim.orbit.state_from_angles` for one satellite, written at [:, e, i]."""
    r_hat[0, e, i], r_hat[1, e, i], r_hat[2, e, i] = cu * cn - su * c * sn, cu * sn + su * c * cn, su * s
    v_hat[0, e, i], v_hat[1, e, i], v_hat[2, e, i] = -su * cn - cu * c * sn, -su * sn + cu * c * cn, cu * s


@njit(cache=True, error_model="numpy")
def common_rate_states(cu0, su0, cn0, sn0, ci, si, ud, raan_d, t, r_hat, v_hat):
    """Unit position and velocity (3, B, N) into ``r_hat``/``v_hat`` at env times ``t`` (B,) [s] from each
    satellite's cos/sin of u0, of the node and of the inclination (N,) and the rates u' and Omega'
    [rad/s] they share: cos/sin of u' t and Omega' t once per env, combined by the angle-addition
    formulas (:class:`sim.orbit.CommonRateStates`)."""
    b, n = r_hat.shape[1], r_hat.shape[2]
    for e in range(b):
        x, y = ud * t[e], raan_d * t[e]
        cx, sx, cy, sy = np.cos(x), np.sin(x), np.cos(y), np.sin(y)
        for i in range(n):
            cu, su = cu0[i] * cx - su0[i] * sx, su0[i] * cx + cu0[i] * sx
            cn, sn = cn0[i] * cy - sn0[i] * sy, sn0[i] * cy + cn0[i] * sy
            _put_state(cu, su, cn, sn, ci[i], si[i], r_hat, v_hat, e, i)


@njit(cache=True, error_model="numpy")
def orbit_states(u0, ud, raan0, raan_d, ci, si, t, r_hat, v_hat):
    """Unit position and velocity (3, B, N) into ``r_hat``/``v_hat`` at env times ``t`` (B,) [s] of
    satellites with argument of latitude u0 + u' t and node Omega0 + Omega' t [rad, rad/s] and the
    cos/sin of their inclination (N,) each (:func:`sim.orbit.eci_state_components`, one pass)."""
    b, n = r_hat.shape[1], r_hat.shape[2]
    for e in range(b):
        for i in range(n):
            u = u0[i] + ud[i] * t[e]
            node = raan0[i] + raan_d[i] * t[e]
            _put_state(np.cos(u), np.sin(u), np.cos(node), np.sin(node), ci[i], si[i], r_hat, v_hat, e, i)
