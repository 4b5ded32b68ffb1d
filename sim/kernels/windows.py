"""Window bookkeeping kernels: pointers into sorted window lists and the next K opportunities.

The loops behind :mod:`sim.opportunities` (see there for the model): the window pointers only move
forward (env times only grow within an episode), and a satellite's list of its next K not-yet-self-
imaged targets is re-read only where its pointer moved or it imaged something.
"""

from __future__ import annotations

import numpy as np
from numba import njit

LOOKAHEAD = 64
"""Windows scanned past the pointer when listing the next K opportunities: slots past it stay empty."""


@njit(cache=True, error_model="numpy")
def advance_pointers(close: np.ndarray, ptr: np.ndarray, t: np.ndarray) -> np.ndarray:
    """New pointers (B, N): each moved past the windows of ``close`` (N, W) closed by the env times t (B,)."""
    b, n = ptr.shape
    width = close.shape[1]
    out = np.empty_like(ptr)
    for e in range(b):
        for i in range(n):
            p = ptr[e, i]
            while p < width and close[i, p] <= t[e]:
                p += 1
            out[e, i] = p
    return out


@njit(cache=True, error_model="numpy")
def update_upcoming_lists(
    w_open: np.ndarray,
    w_close: np.ndarray,
    w_tgt: np.ndarray,
    w_count: np.ndarray,
    imaged_self: np.ndarray,
    tgt_priority: np.ndarray,
    t: np.ndarray,
    ptr: np.ndarray,
    next_close: np.ndarray,
    dirty: np.ndarray,
    up_tgt: np.ndarray,
    up_open: np.ndarray,
    up_close: np.ndarray,
    up_prio: np.ndarray,
    advance: bool,
) -> None:
    """Advance the target-window pointers (B, N) past the windows closed by the env times t (B,) (with
    ``advance``) and rewrite the next-K lists (K, B, N) of the rows whose pointer moved or that are
    ``dirty`` (cleared here). Windows (B, N, W) are sorted by close time, so the ones left are open.
    Each listed target's priority (``tgt_priority`` (B, T)) is copied into ``up_prio`` (0 on an empty
    slot), so the observation reads it with the list instead of from the episode's target table.
    ``next_close`` (B, N) keeps the close time [s] of each pointer's window (+inf past the last), written
    for every row rewritten: a row whose window is still open and that is not dirty is skipped without
    reading its windows (most rows, most steps: a row's windows are a cache miss away)."""
    b, n, width = w_close.shape
    k = up_tgt.shape[0]
    for e in range(b):
        for i in range(n):
            moves = advance and next_close[e, i] <= t[e]
            if not (moves or dirty[e, i]):
                continue
            p = ptr[e, i]
            if moves:
                while p < width and w_close[e, i, p] <= t[e]:
                    p += 1
            ptr[e, i] = p
            next_close[e, i] = w_close[e, i, p] if p < width else np.inf
            dirty[e, i] = False
            slot = 0
            end = min(p + LOOKAHEAD, w_count[e, i])
            for pos in range(p, end):
                if slot == k:
                    break
                tgt = w_tgt[e, i, pos]
                if tgt < 0 or imaged_self[e, i, tgt]:
                    continue
                up_tgt[slot, e, i] = tgt
                up_open[slot, e, i] = w_open[e, i, pos]
                up_close[slot, e, i] = w_close[e, i, pos]
                up_prio[slot, e, i] = tgt_priority[e, tgt]
                slot += 1
            for s in range(slot, k):
                up_tgt[s, e, i] = -1
                up_open[s, e, i] = np.inf
                up_close[s, e, i] = np.inf
                up_prio[s, e, i] = 0.0


@njit(cache=True, error_model="numpy")
def window_overlap(t0: np.ndarray, t1: np.ndarray, w_open: np.ndarray, w_close: np.ndarray, out: np.ndarray) -> None:
    """Seconds of [t0, t1] (B,) inside the windows (N, W) of each satellite into ``out`` (B, N): the sum
    over the windows, in their order, of max(min(close, t1) - max(open, t0), 0) (:func:`sim.storage.overlap_s`)."""
    b, n = out.shape
    width = w_open.shape[1]
    for e in range(b):
        for i in range(n):
            total = 0.0
            for w in range(width):
                lo = w_open[i, w] if w_open[i, w] >= t0[e] else t0[e]
                hi = w_close[i, w] if w_close[i, w] <= t1[e] else t1[e]
                d = hi - lo
                total += d if d > 0.0 else 0.0
            out[e, i] = total
