"""Access-window kernel: the loop behind :func:`sim.access.point_windows` (see there for the model).

One pass per satellite row over its point set: the latitude-crossing terms of each point (computed
once per point set and inclination, reused by every row that shares them), the float32 longitude
prefilter over the revolutions of the interval, and for each surviving candidate the great-circle
model, its quadratic window edges and the Newton refinement on the exact track. No candidate array
is ever formed, so a reset's cost is the arithmetic of the passes, not the memory traffic of a
(row, point, branch, revolution) grid. IEEE arithmetic (no ``fastmath``), one core.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TWO_PI = 2 * np.pi
_TWO_PI_32 = np.float32(2 * np.pi)
_INV_TWO_PI_32 = np.float32(1 / (2 * np.pi))
SHARED_INCLINATION = 1e-7
"""Largest difference of sin i and cos i between rows that reuse one set of crossing terms: a shift
of the crossing by ~1e-7 rad moves a candidate's seed time by < 0.1 ms, which the closest-approach
step and the Newton refinement remove, and the prefilter's margin (> 1e-2 rad) does not notice."""
NEWTON_STEPS = 2  # the model's edges are ~50 ms off (median; 0.13 s p99.9): 2 steps reach ~1e-9 s


@njit(cache=True, error_model="numpy")
def track_terms(u0, ud, l0, ld, ci, si, qx, qy, qz, t):  # fmt: skip
    """The sub-satellite track p(t) (ECEF, unit) against the ground point q in closed form: p . q,
    dp/dt . q [1/s], |dp/dt|^2 [1/s^2] and q . (p x dp/dt) [1/s] at time t [s].

    With u = u0 + u' t and node longitude n = l0 + l' t: p . q = cos u A + sin u C where
    A = cos n qx + sin n qy, B = cos n qy - sin n qx, C = cos i B + sin i qz. With
    dp/du . q = -sin u A + cos u C, dp/dn . q = cos u B - sin u cos i A (dp/dn = z x p), |dp/du| = 1,
    dp/du . dp/dn = cos i and |dp/dn|^2 = 1 - (sin u sin i)^2, so no vector is formed."""
    u = u0 + ud * t
    n = l0 + ld * t
    cu, su, cn, sn = np.cos(u), np.sin(u), np.cos(n), np.sin(n)
    a_ = cn * qx + sn * qy
    b_ = cn * qy - sn * qx
    c_ = ci * b_ + si * qz
    pq = cu * a_ + su * c_
    dpq = ud * (cu * c_ - su * a_) + ld * (cu * b_ - su * ci * a_)
    pz = su * si
    w2 = ud**2 + 2 * ud * ld * ci + ld**2 * (1.0 - pz * pz)
    triple = ud * (ci * qz - si * b_) + ld * (qz - pz * pq)
    return pq, dpq, w2, triple


@njit(cache=True, error_model="numpy")
def _newton_edge(u0, ud, l0, ld, ci, si, qx, qy, qz, cos_lambda, t):  # fmt: skip
    """Newton on p(t) . q - cos(lambda) from t [s], each step clipped to +-120 s."""
    for _ in range(NEWTON_STEPS):
        pq, dpq, _, _ = track_terms(u0, ud, l0, ld, ci, si, qx, qy, qz, t)
        f = pq - cos_lambda
        step = f / dpq if abs(dpq) > 1e-12 else 0.0
        t = t - min(max(step, -120.0), 120.0)
    return t


@njit(cache=True, error_model="numpy")
def _crossings(q, si, ci, lam, lon, branch, along, limit):  # fmt: skip
    """Where a track of inclination (sin i, cos i) crosses the latitude of each point of ``q`` (P, 3):
    the point's longitude (P,), the argument of latitude on both branches (P, 2), the crossing point's
    longitude east of the node (P, 2) and the prefilter's longitude limit (P, 2) float32, -1 where a
    branch never comes close (or duplicates the other at the apex)."""
    max_lat = np.arcsin(min(max(si, 0.0), 1.0))
    arc_limit = 1.3 * lam + 0.01
    for p in range(q.shape[0]):
        lon[p] = np.arctan2(q[p, 1], q[p, 0])
        sin_lat = min(max(q[p, 2], -1.0), 1.0)  # q is a unit vector: its z is the sine of the latitude
        cos_lat = np.sqrt(1.0 - sin_lat * sin_lat)
        reachable = abs(np.arcsin(sin_lat)) <= max_lat + lam
        x = sin_lat / max(si, 1e-12)
        apex = abs(x) >= 1.0
        ua = np.sign(x) * np.pi / 2 if apex else np.arcsin(min(max(x, -1.0), 1.0))
        branch[p, 0], branch[p, 1] = ua, np.pi - ua
        # (sin u, cos u) = (x, +-sqrt(1 - x^2)) on the two branches; only the prefilter uses this angle
        sin_u = min(max(x, -1.0), 1.0)
        cos_u = np.sqrt(1.0 - sin_u * sin_u)
        along_0 = np.arctan2(ci * sin_u, cos_u)
        along[p, 0] = along_0
        along[p, 1] = (np.pi if sin_u >= 0 else -np.pi) - along_0
        cos_heading = min(max(abs(ci) / max(cos_lat, 1e-9), 0.0), 1.0)
        sin_gamma = np.sqrt(1.0 - cos_heading**2)
        slope = cos_lat * max(0.8 * sin_gamma - 0.05, 0.0)
        lim = (arc_limit / slope if slope > 0 else np.inf) + 1e-4  # + float32 rounding slack
        limit[p, 0] = np.float32(lim) if reachable else np.float32(-1.0)
        limit[p, 1] = np.float32(lim) if reachable and not apex else np.float32(-1.0)


@njit(cache=True, error_model="numpy")
def scan_windows(
    u0, ud, l0, ld, ci, si, points, row_group, cos_lambda, t_start, t_end, out_row, out_point, out_open, out_close,
):  # fmt: skip
    """Every visibility window of every point for every satellite row (orbit constants (R,) each, point
    sets ``points`` (G, P, 3), row r sees set ``row_group[r]``) overlapping [t_start, t_end] [s], written
    to the ``out_*`` arrays sorted by (row, point, open); returns how many there are (past the arrays'
    capacity only counted: call again with room for them). A pass found from both branches (near the
    apex) is kept once: of a point's windows sorted by open time, one that opens before the previous one
    closes (+1 us) is that pass again."""
    lam = np.arccos(cos_lambda)
    n_pts = points.shape[1]
    lon = np.empty(n_pts)
    branch = np.empty((n_pts, 2))
    along = np.empty((n_pts, 2))
    limit = np.empty((n_pts, 2), dtype=np.float32)
    pad = 2.0 * lam / ud.min() + 60.0
    near_sin = np.sin(lam * 1.15 + np.deg2rad(0.3))
    c2 = cos_lambda**2
    # one point's windows before they are sorted: at most one per branch and revolution of the interval
    slots = 2 * (int(ud.max() * (t_end - t_start + 2.0 * pad) / TWO_PI) + 3)
    p_open, p_close = np.empty(slots), np.empty(slots)
    capacity = out_row.shape[0]
    count = 0
    last_group, last_si, last_ci = -1, np.nan, np.nan
    for r in range(u0.shape[0]):
        g = row_group[r]
        # the crossings of a new point set or inclination; rows whose inclinations differ by less than
        # SHARED_INCLINATION (a formation's satellites) share them: they only seed the candidates
        if g != last_group or not (
            abs(si[r] - last_si) <= SHARED_INCLINATION and abs(ci[r] - last_ci) <= SHARED_INCLINATION
        ):
            _crossings(points[g], si[r], ci[r], lam, lon, branch, along, limit)
            last_group, last_si, last_ci = g, si[r], ci[r]
        u0r, udr, l0r, ldr, cir, sir = u0[r], ud[r], l0[r], ld[r], ci[r], si[r]
        lon_step = np.float32(ldr * 2 * np.pi / udr)  # crossing longitude shift per revolution
        for p in range(n_pts):
            qx, qy, qz = points[g, p, 0], points[g, p, 1], points[g, p, 2]
            found = 0
            for side in range(2):
                lim = limit[p, side]
                if lim < 0:
                    continue
                bra = branch[p, side]
                k_lo = np.ceil((udr * (t_start - pad) + u0r - bra) / TWO_PI - 1e-6)
                k_hi = np.floor((udr * (t_end + pad) + u0r - bra) / TWO_PI + 1e-6)
                lon_0 = np.float32(l0r + ldr * (bra - u0r) / udr + along[p, side] - lon[p])
                for k in range(int(k_lo), int(k_hi) + 1):
                    # distance along the parallel x sin(gamma) ~ distance to the track: |dlon| <= limit
                    rel = lon_0 + lon_step * np.float32(k)
                    rel -= _TWO_PI_32 * np.rint(rel * _INV_TWO_PI_32)
                    if not abs(rel) <= lim:
                        continue
                    t_c = (bra - u0r + TWO_PI * k) / udr
                    if t_c < t_start - pad or t_c > t_end + pad:
                        continue
                    # great-circle model at the crossing: the distance of q from it, |q . (p0 x v)| / w
                    a, b, w2, triple = track_terms(u0r, udr, l0r, ldr, cir, sir, qx, qy, qz, t_c)
                    if not abs(triple) / np.sqrt(w2) <= near_sin:
                        continue
                    # move the expansion point to the closest approach (max of cos psi at tau* = b / (a w^2))
                    for _ in range(2):
                        t_c = t_c + np.arctan(b / max(a * np.sqrt(w2), 1e-12)) / np.sqrt(w2)
                        a, b, w2, _ = track_terms(u0r, udr, l0r, ldr, cir, sir, qx, qy, qz, t_c)
                    # window edges: cos psi(tau) = (a + b tau) / sqrt(1 + w^2 tau^2) = cos(lambda)
                    qa = b * b - c2 * w2
                    qb = 2 * a * b
                    qc = a * a - c2
                    disc = qb * qb - 4 * qa * qc
                    if not (disc > 0 and qa < 0):
                        continue
                    sq = np.sqrt(disc)
                    tau1, tau2 = (-qb + sq) / (2 * qa), (-qb - sq) / (2 * qa)
                    w = np.sqrt(w2)
                    dt1, dt2 = np.arctan(w * tau1) / w, np.arctan(w * tau2) / w
                    t_open = _newton_edge(u0r, udr, l0r, ldr, cir, sir, qx, qy, qz, cos_lambda, t_c + min(dt1, dt2))
                    t_close = _newton_edge(u0r, udr, l0r, ldr, cir, sir, qx, qy, qz, cos_lambda, t_c + max(dt1, dt2))
                    if not (np.isfinite(t_open) and np.isfinite(t_close) and t_close > t_open):
                        continue
                    if not (t_close > t_start and t_open < t_end):
                        continue
                    # a grazing pass the model misses entirely still has no window worth imaging: drop it
                    mid, _, _, _ = track_terms(u0r, udr, l0r, ldr, cir, sir, qx, qy, qz, 0.5 * (t_open + t_close))
                    if not mid > cos_lambda:
                        continue
                    p_open[found], p_close[found] = t_open, t_close
                    found += 1
            # sort by open time (insertion: a handful, stable), drop the second finding of a pass, write
            for j in range(1, found):
                o, c = p_open[j], p_close[j]
                m = j
                while m > 0 and p_open[m - 1] > o:
                    p_open[m], p_close[m] = p_open[m - 1], p_close[m - 1]
                    m -= 1
                p_open[m], p_close[m] = o, c
            for j in range(found):
                if j > 0 and p_open[j] < p_close[j - 1] + 1e-6:
                    continue
                if count < capacity:
                    out_row[count], out_point[count] = r, p
                    out_open[count], out_close[count] = p_open[j], p_close[j]
                count += 1
    return count
