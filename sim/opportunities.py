"""Window bookkeeping: pointers into sorted window lists and each satellite's next K opportunities.

Target windows are packed per (env, satellite) and sorted by close time; ground-station and
eclipse windows per satellite, disjoint and sorted. Env times only grow within an episode, so
"the current or next window" is a pointer that only moves forward, and the list of the next K
not-yet-self-imaged targets comes from a look-ahead past it (compiled loops, :mod:`sim.kernels.windows`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sim.kernels.windows import advance_pointers, update_upcoming_lists
from sim.orbit import OrbitParams

if TYPE_CHECKING:
    from sim.core import VectorConstellation


def update_upcoming(env: VectorConstellation, advance: bool = True) -> None:
    """Advance each satellite's window pointer and list its next K not-yet-self-imaged targets.

    Windows are sorted by close time, so the pointer only moves forward; a list changes only where
    the pointer moved or the satellite imaged something (or a reset), and comes from the first
    :data:`sim.kernels.windows.LOOKAHEAD` windows past the pointer (one compiled pass over the rows).
    """
    update_upcoming_lists(
        env.w_open,
        env.w_close,
        env.w_tgt,
        env.w_count,
        env.imaged_self,
        env.tgt_priority,
        env.t,
        env.ptr,
        env._next_close,
        env._list_dirty,
        env._up_tgt,
        env._up_open,
        env._up_close,
        env._up_prio,
        advance,
    )


class WindowList:
    """Disjoint windows sorted by time, one row per satellite (N, W); +inf padding.

    A pointer per (env, satellite) marks the current-or-next window (the first with close > t):
    env times only grow within an episode, so it only moves forward.
    """

    def __init__(self, w_open: np.ndarray, w_close: np.ndarray) -> None:
        self.width = w_open.shape[1]
        self.base = np.arange(w_open.shape[0]) * self.width
        self.open = w_open.reshape(-1)
        self.close = w_close.reshape(-1)
        self.close2d = np.ascontiguousarray(w_close)

    def advance(self, ptr: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Move the pointers (B, N) past every window closed by the env times t (B, 1)."""
        return advance_pointers(self.close2d, ptr, t.reshape(-1))

    def current(self, ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(open, close) [s] of the current-or-next window; (+inf, +inf) when none is left."""
        idx = self.base + np.minimum(ptr, self.width - 1)
        left = ptr < self.width
        return np.where(left, self.open[idx], np.inf), np.where(left, self.close[idx], np.inf)


def tile_params(p: OrbitParams, m: int) -> OrbitParams:
    """The orbit parameters of N satellites repeated for m envs, (m * N,) each."""
    return OrbitParams(**{key: np.tile(np.asarray(v), m) for key, v in p.__dict__.items()})


def next_window(t: np.ndarray, w_open: np.ndarray, w_close: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Current-or-next window (close > t) of each satellite; (+inf, +inf) if none. (B, N) each.

    Reference form of :class:`WindowList` (tests compare the two).
    """
    ahead = w_close[None] > t[:, None, None]  # (B, N, W), windows sorted by open
    has = ahead.any(-1)
    pos = np.argmax(ahead, axis=-1)
    o = np.where(has, np.take_along_axis(np.broadcast_to(w_open, ahead.shape), pos[..., None], -1)[..., 0], np.inf)
    c = np.where(has, np.take_along_axis(np.broadcast_to(w_close, ahead.shape), pos[..., None], -1)[..., 0], np.inf)
    return o, c
