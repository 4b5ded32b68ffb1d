"""Orbit-state kernel: unit position and velocity of circular orbits that share their rates
(:class:`sim.orbit.CommonRateStates`, see there and :func:`sim.orbit.state_from_angles` for the model)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, error_model="numpy")
def common_rate_states(cu0, su0, cn0, sn0, ci, si, cx, sx, cy, sy, r_hat, v_hat):
    """Unit position and velocity (3, B, N) into ``r_hat``/``v_hat`` from each satellite's cos/sin of u0,
    of the node and of the inclination (N,) and each time's cos/sin of the angles u' t and Omega' t (B,),
    combined by the angle-addition formulas."""
    b, n = r_hat.shape[1], r_hat.shape[2]
    for e in range(b):
        for i in range(n):
            cu, su = cu0[i] * cx[e] - su0[i] * sx[e], su0[i] * cx[e] + cu0[i] * sx[e]
            cn, sn = cn0[i] * cy[e] - sn0[i] * sy[e], sn0[i] * cy[e] + cn0[i] * sy[e]
            c, s = ci[i], si[i]
            r_hat[0, e, i], r_hat[1, e, i], r_hat[2, e, i] = cu * cn - su * c * sn, cu * sn + su * c * cn, su * s
            v_hat[0, e, i], v_hat[1, e, i], v_hat[2, e, i] = -su * cn - cu * c * sn, -su * sn + cu * c * cn, cu * s
