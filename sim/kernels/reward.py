"""Reward kernel: the loop behind :func:`sim.reward.capture_reward` (see there for the model)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def capture_shares(success, task_tgt, imaged_any, imaged_self, priority, list_dirty, unique, reward):
    """Per env, of the successful captures of a target nobody had imaged (the step's first captures): those
    whose target no lower-numbered satellite captured in the same step (``unique``: one per new target), each
    one's share p / n of the priority, n the satellites that captured the same new target (``reward``);
    then the captured targets are marked imaged (by anyone, by the satellite) and the capturing
    satellites' opportunity lists dirty. ``task_tgt`` -1 reads target 0 (masked by success). Only the
    step's first captures are compared with each other (a few per env, not N x N pairs)."""
    b, n = success.shape
    firsts = np.empty(n, dtype=np.int64)
    for e in range(b):
        m = 0
        for i in range(n):
            f = success[e, i] and not imaged_any[e, max(task_tgt[e, i], 0)]
            unique[e, i], reward[e, i] = False, 0.0
            if f:
                firsts[m] = i
                m += 1
        for a in range(m):
            i = firsts[a]
            sharers, earlier = 0, False
            for c in range(m):
                if task_tgt[e, firsts[c]] == task_tgt[e, i]:
                    sharers += 1
                    earlier = earlier or c < a
            unique[e, i] = not earlier
            reward[e, i] = priority[e, max(task_tgt[e, i], 0)] / sharers
        for i in range(n):
            if success[e, i]:
                tgt = max(task_tgt[e, i], 0)
                imaged_any[e, tgt] = True
                imaged_self[e, i, tgt] = True
                list_dirty[e, i] = True
