"""Per-satellite episode statistics during training (TensorBoard ``satellite/<i>/<stat>``).

The simulator reports per-satellite step results (``info["sat_capture_reward"]``,
``info["captured"]``, ``info["sat_failed"]``); :class:`SatelliteStats` sums them over each env's
current episode and, when episodes end, keeps their totals until the next metrics row.
"""

from __future__ import annotations

import numpy as np

SAT_STATS = ("return", "captures", "failures")
"""``return``: capture reward credited to the satellite plus the failure penalty of its own failures;
``captures``: successful captures (shared or repeated ones included); ``failures``: 0 or 1."""


class SatelliteStats:
    """Running per-satellite sums of B envs' current episodes, vectorised over (stat, env, satellite)."""

    def __init__(self, num_envs: int, num_satellites: int, failure_penalty: float) -> None:
        self.running = np.zeros((len(SAT_STATS), num_envs, num_satellites))
        self.failure_penalty = float(failure_penalty)
        self._finished: list[np.ndarray] = []  # (len(SAT_STATS), N) per episode ended since the last row

    def step(self, info: dict) -> None:
        """Add one simulator step; move the sums of the episodes that ended in it out."""
        failed = info["sat_failed"]
        acc = self.running
        acc[0] += info["sat_capture_reward"] + self.failure_penalty * failed
        acc[1] += info["captured"]
        acc[2] += failed
        done = np.nonzero(info["episode_done"])[0]
        if done.size:
            self._finished.extend(np.moveaxis(acc[:, done], 1, 0))
            acc[:, done] = 0.0

    def row(self) -> dict[str, float]:
        """Means over the episodes ended since the last call, as ``satellite/<i>/<stat>`` (empty if none)."""
        if not self._finished:
            return {}
        mean = np.mean(self._finished, axis=0)
        self._finished = []
        n = mean.shape[1]
        return {f"satellite/{i}/{name}": float(mean[s, i]) for s, name in enumerate(SAT_STATS) for i in range(n)}

    def restore(self, running: np.ndarray) -> None:
        """Continue from checkpointed running sums (same shape as :attr:`running`)."""
        self.running = np.asarray(running, dtype=float).reshape(self.running.shape).copy()
