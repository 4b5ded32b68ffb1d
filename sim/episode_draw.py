"""What a reset draws per episode (seeded): targets, priorities, initial resources; and the
target windows those targets give.

Targets are uniform on the sphere (z ~ U(-1, 1), longitude ~ U(0, 2 pi)) with priorities
U(0, 1); with the scenario's randomisation switches on, the initial battery and storage
fractions, body-frame wheel speeds [rad/s] and a constant disturbance torque [N m] are drawn
too (always drawn, so an env's episode does not depend on which switches are on).
"""

from __future__ import annotations

import numpy as np

from sim.access import pack_windows, point_windows
from sim.config import ScenarioConfig
from sim.opportunities import tile_params
from sim.orbit import OrbitParams
from sim.stations import target_unit_vectors

RESET_CHUNK_ROWS = 128
"""Satellite rows per window computation and packing (keeps the packed arrays in cache)."""


def draw_episode(cfg: ScenarioConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One episode's random draws: z, lon, priority (T,); battery, storage (N,); wheels, torque (N, 3)."""
    n, t = cfg.num_satellites, cfg.num_targets
    rnd = cfg.randomization
    wheel_max = rnd.wheel_speed_range_rpm * 2 * np.pi / 60
    return {
        "z": rng.uniform(-1.0, 1.0, t),
        "lon": rng.uniform(0.0, 2 * np.pi, t),
        "priority": rng.uniform(0.0, 1.0, t),
        "battery": rng.uniform(*rnd.battery_range, n),
        "storage": rng.uniform(*rnd.storage_range, n),
        "wheels": rng.uniform(-wheel_max, wheel_max, (n, 3)),
        "torque": rng.normal(0.0, rnd.disturbance_torque_std_n_m, (n, 3)),
    }


def episode_targets(cfg: ScenarioConfig, draws: list[dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Target unit vectors, Earth-fixed (M, T, 3), and priorities (M, T) of M envs' draws; a scenario
    with its own targets uses them every episode (the draws still run, keeping the streams aligned)."""
    z = np.stack([d["z"] for d in draws])
    lon = np.stack([d["lon"] for d in draws])
    rho = np.sqrt(1.0 - z * z)
    pts = np.stack([rho * np.cos(lon), rho * np.sin(lon), z], axis=-1)
    priority = np.stack([d["priority"] for d in draws])
    if cfg.targets:
        fixed, fixed_priority = target_unit_vectors(cfg)
        pts = np.broadcast_to(fixed, pts.shape).copy()
        priority = np.broadcast_to(fixed_priority, priority.shape).copy()
    return pts, priority


def target_windows(
    params: OrbitParams, pts: np.ndarray, cos_lambda: float, duration_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Packed imaging windows (open, close [s], target id, count) of M envs' target sets (M, T, 3)
    for the N satellites of ``params``, rows (M * N, W) sorted by close, in cache-sized chunks."""
    n, m = np.asarray(params.a).shape[0], pts.shape[0]
    chunk = max(1, RESET_CHUNK_ROWS // n)
    parts = []
    for lo in range(0, m, chunk):
        sub = pts[lo : lo + chunk]
        rows = tile_params(params, sub.shape[0])
        wins = point_windows(rows, sub, np.repeat(np.arange(sub.shape[0]), n), cos_lambda, 0.0, duration_s)
        parts.append(pack_windows(wins, sub.shape[0] * n, sort_by="close"))
    width = max(p[0].shape[1] for p in parts)

    def cat(i, fill):
        out = np.full((m * n, width), fill, dtype=parts[0][i].dtype)
        lo = 0
        for p in parts:
            out[lo : lo + p[i].shape[0], : p[i].shape[1]] = p[i]
            lo += p[i].shape[0]
        return out

    return cat(0, np.inf), cat(1, np.inf), cat(2, -1), np.concatenate([p[3] for p in parts])
