"""Reward kernel: the loop behind :func:`sim.reward.capture_reward` (see there for the model)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, error_model="numpy")
def capture_shares(success, task_tgt, imaged_any, imaged_self, priority, list_dirty, first, same_target, reward):
    """Per env: the successful captures of a target nobody had imaged (``first``), which satellites
    captured the same new target (``same_target`` (B, N, N)), each one's share p / n of the priority
    (``reward``); then the captured targets are marked imaged (by anyone, by the satellite) and the
    capturing satellites' opportunity lists dirty. ``task_tgt`` -1 reads target 0 (masked by success)."""
    b, n = success.shape
    for e in range(b):
        for i in range(n):
            first[e, i] = success[e, i] and not imaged_any[e, max(task_tgt[e, i], 0)]
        for i in range(n):
            sharers = 0
            for j in range(n):
                same = task_tgt[e, i] == task_tgt[e, j] and first[e, j]
                same_target[e, i, j] = same
                sharers += 1 if same else 0
            sharers = max(sharers, 1)
            reward[e, i] = priority[e, max(task_tgt[e, i], 0)] / sharers if first[e, i] else 0.0
        for i in range(n):
            if success[e, i]:
                tgt = max(task_tgt[e, i], 0)
                imaged_any[e, tgt] = True
                imaged_self[e, i, tgt] = True
                list_dirty[e, i] = True
