"""Step phase: storage. Downlink drains it inside ground-station windows, captures fill it [bit]."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sim.kernels.windows import window_overlap
from sim.tasking import CAPTURE, DOWNLINK

if TYPE_CHECKING:
    from sim.core import VectorConstellation

EVENT_EPS_S = 1e-9
"""A task whose completion time is within this of the step end finished in the step [s]."""


def update_storage(
    env: VectorConstellation, alive: np.ndarray, t0: np.ndarray, t1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Downlink over [t0, t1] then add this step's images: (downlinked bits, finished tasks,
    successful captures), (B, N) each. A capture succeeds when its image fired before its window
    closed and the image fits in storage."""
    sat = env.sat
    downlinking = alive & (env.task_kind == DOWNLINK)
    if downlinking.any():
        in_gs = overlap_s(t0, t1, env.gs_open, env.gs_close)
        downlinked = np.where(downlinking, np.minimum(env.storage_bits, sat.downlink_rate_bps * in_gs), 0.0)
        env.storage_bits = env.storage_bits - downlinked
    else:
        downlinked = np.zeros((env.num_envs, env.n))
    finished = alive & env.task_active & (env.task_done_t <= t1[:, None] + EVENT_EPS_S)
    cap_finished = finished & (env.task_kind == CAPTURE)
    window_ok = np.isfinite(env.task_image_t)  # the image fired inside its window (sim.tasking)
    room = env.storage_bits + sat.image_bits <= sat.storage_capacity_bits
    success = cap_finished & window_ok & room
    env.storage_bits = env.storage_bits + np.where(success, sat.image_bits, 0.0)
    return downlinked, finished, success


def overlap_s(t0: np.ndarray, t1: np.ndarray, w_open: np.ndarray, w_close: np.ndarray) -> np.ndarray:
    """Seconds of [t0, t1] (per env) inside the windows (N, W) of each satellite -> (B, N) (one compiled
    pass, :func:`sim.kernels.windows.window_overlap`)."""
    t0, t1 = (np.ascontiguousarray(t, dtype=np.float64).reshape(-1) for t in (t0, t1))
    out = np.empty((t0.size, np.shape(w_open)[0]))
    window_overlap(
        t0, t1, np.ascontiguousarray(w_open, dtype=np.float64), np.ascontiguousarray(w_close, dtype=np.float64), out
    )
    return out
