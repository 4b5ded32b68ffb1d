"""Access windows (targets, ground stations) and eclipse windows, computed at reset in closed form.

Visibility is a cone test on unit vectors: a ground point q (ECEF, unit) is visible when the
sub-satellite direction p(t) satisfies p(t) . q >= cos(lambda), lambda the Earth central
angle of the minimum elevation (Vallado Eq. 11-7).

Targets/stations: instead of sampling the orbit (BSK-RL samples every 30 s and root-finds),
candidate passes come from the exact times the satellite crosses the point's latitude
(sin u = sin(lat) / sin i, both branches, every revolution; a point beyond the track's
maximum latitude uses the apex). Around each crossing the ground track is modelled as a
great circle traversed at a uniform rate; in the gnomonic parametrisation
p(tau) = normalise(p0 + v tau), cos(psi) = (a + b tau) / sqrt(1 + w^2 tau^2) and the window
edges solve a quadratic. Two Newton steps on the exact p(t) . q - cos(lambda) then remove the
model error (Earth rotation curves the track). One compiled loop (:mod:`sim.kernels.access`) walks
the (satellite-row, point, branch, revolution) candidates one by one, so no candidate array is formed.

Eclipses: the cylindrical-shadow function of a circular orbit is sampled on a 60 s grid and
its sign changes bisected (a 35 min eclipse cannot hide between samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.ephemeris import sun_direction_eci
from sim.kernels.access import scan_windows
from sim.orbit import OrbitParams, eci_unit


@dataclass(frozen=True)
class Windows:
    """Flat list of access windows: satellite row, point index, open and close times [s]."""

    row: np.ndarray
    point: np.ndarray
    open_s: np.ndarray
    close_s: np.ndarray


def point_windows(
    params: OrbitParams,
    points_ecef: np.ndarray,
    row_group: np.ndarray,
    cos_lambda: float,
    t_start_s: float,
    t_end_s: float,
) -> Windows:
    """Every visibility window of every point for every satellite row within [t_start, t_end].

    params: orbits of R rows (arrays shaped (R,)). points_ecef: (G, P, 3) unit vectors, point
    set ``row_group[r]`` belongs to row r. Windows overlapping the interval are returned whole
    (open may be < t_start), sorted by (row, point, open). The passes are found and refined by one
    compiled loop (:func:`sim.kernels.access.scan_windows`).
    """
    f64 = [
        np.ascontiguousarray(np.asarray(getattr(params, k), dtype=np.float64))
        for k in ("u0", "ud", "l0", "ld", "ci", "si")
    ]
    f64 = [np.broadcast_to(v, row_group.shape).copy() if v.shape != row_group.shape else v for v in f64]
    pts = np.ascontiguousarray(points_ecef, dtype=np.float64)
    groups = np.ascontiguousarray(row_group, dtype=np.int64)
    capacity = max(1024, groups.size * pts.shape[1] // 4)
    while True:
        out = (np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty(capacity), np.empty(capacity))
        count = scan_windows(*f64, pts, groups, float(cos_lambda), float(t_start_s), float(t_end_s), *out)
        if count <= capacity:
            break
        capacity = count  # counted past the arrays' end: once more with room for every window
    return Windows(*(v[:count] for v in out))  # sorted, each pass once (the kernel)


def _take(p: OrbitParams, rows: np.ndarray) -> OrbitParams:
    return OrbitParams(**{k: np.asarray(v)[rows] for k, v in p.__dict__.items()})


def shadow_function(params: OrbitParams, t: np.ndarray, jd0: float, frame: np.ndarray | None = None) -> np.ndarray:
    """Positive inside the Earth's cylindrical shadow: -r_hat . s_hat - sqrt(1 - (R/a)^2).

    ``frame``: DCM of the orbits' inertial frame relative to J2000 (None: J2000).
    """
    from sim.constants import R_EARTH_M

    r_hat = eci_unit(params, t)
    sun = sun_direction_eci(jd0 + t / 86400.0, frame)
    return -np.sum(r_hat * sun, axis=-1) - np.sqrt(1.0 - (R_EARTH_M / params.a) ** 2)


def eclipse_windows(
    params: OrbitParams,
    jd0: float,
    t_start_s: float,
    t_end_s: float,
    grid_s: float = 60.0,
    frame: np.ndarray | None = None,
) -> Windows:
    """Eclipse intervals of R circular orbits overlapping [t_start, t_end] (cylindrical shadow).

    ``frame``: DCM of the orbits' inertial frame relative to J2000 (None: J2000).
    """
    grid = np.arange(t_start_s - 3000.0, t_end_s + 3000.0 + grid_s, grid_s)
    ex = params.expand(1)
    g = shadow_function(ex, grid[None, :], jd0, frame)  # (R, M)
    rows, cols = np.nonzero(np.diff(np.sign(g), axis=1) != 0)
    lo, hi = grid[cols], grid[cols + 1]
    sub = _take(params, rows)
    g_lo = shadow_function(sub, lo, jd0, frame)
    for _ in range(30):  # 60 s / 2^30: sub-microsecond edges
        mid = 0.5 * (lo + hi)
        g_mid = shadow_function(sub, mid, jd0, frame)
        same = np.sign(g_mid) == np.sign(g_lo)
        lo, g_lo = np.where(same, mid, lo), np.where(same, g_mid, g_lo)
        hi = np.where(same, hi, mid)
    edge = 0.5 * (lo + hi)
    entering = g[rows, cols] < 0
    # pair each entry with the next exit of the same row
    order = np.lexsort((edge, rows))
    rows, edge, entering = rows[order], edge[order], entering[order]
    start_idx = np.nonzero(entering[:-1] & ~entering[1:] & (rows[:-1] == rows[1:]))[0]
    w_rows, w_start, w_end = rows[start_idx], edge[start_idx], edge[start_idx + 1]
    keep = (w_end > t_start_s) & (w_start < t_end_s)
    return Windows(w_rows[keep], np.zeros(keep.sum(), dtype=np.int64), w_start[keep], w_end[keep])


def pack_windows(
    w: Windows, n_rows: int, sort_by: str = "close", capacity: int | None = None, merge_overlaps: bool = False
):
    """Pad a flat window list into per-row arrays sorted by ``sort_by`` time.

    Returns (open (R, W), close (R, W), point (R, W) int64 with -1 padding, count (R,)).
    Padding slots have open = close = +inf. ``merge_overlaps`` unions overlapping windows
    of the same row (used for ground stations: access is access, whichever station).
    """
    row, point, t_open, t_close = w.row, w.point, w.open_s, w.close_s
    if merge_overlaps and row.size:
        order = np.lexsort((t_open, row))
        row, point, t_open, t_close = row[order], point[order], t_open[order], t_close[order]
        # running max of close within each row: offset rows so one accumulate never mixes rows
        offset = row * 1e12
        run_close = np.maximum.accumulate(np.minimum(t_close, 1e11) + offset) - offset
        prev_close = np.concatenate([[-np.inf], run_close[:-1]])
        same_row = np.concatenate([[False], row[1:] == row[:-1]])
        new_group = ~(same_row & (t_open <= prev_close))
        gid = np.cumsum(new_group) - 1
        g_close = np.full(gid[-1] + 1, -np.inf)
        np.maximum.at(g_close, gid, run_close)
        first = np.nonzero(new_group)[0]
        row, point, t_open, t_close = row[first], point[first], t_open[first], g_close
    key = t_close if sort_by == "close" else t_open
    order = np.lexsort((key, row))
    row, point, t_open, t_close = row[order], point[order], t_open[order], t_close[order]
    count = np.bincount(row, minlength=n_rows)
    width = max(int(count.max()) if count.size else 0, 1)
    if capacity is not None:
        width = max(width, capacity)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    slot = np.arange(row.size) - start[row]
    out_open = np.full((n_rows, width), np.inf)
    out_close = np.full((n_rows, width), np.inf)
    out_point = np.full((n_rows, width), -1, dtype=np.int64)
    out_open[row, slot], out_close[row, slot], out_point[row, slot] = t_open, t_close, point
    return out_open, out_close, out_point, count
