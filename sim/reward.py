"""Step phase: reward and episode statistics.

Team reward (shared), the scenario's mission objective (:class:`sim.config.RewardConfig`):
``capture_weight`` x the priority of each target imaged for the first time by any satellite
of the env (n satellites imaging it in the same step share it, p/n each), plus
``downlink_weight_per_gb`` x the data the satellites delivered to ground stations in the step
[GB = 8e9 bit], plus ``failure_penalty`` for each satellite that fails. The defaults (weight 1,
no downlink term) are the paper's reward, computed with exactly the paper's arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim.config import GB_TO_BITS
from sim.kernels.reward import capture_shares
from sim.rows import row_count

if TYPE_CHECKING:
    from sim.config import ScenarioConfig
    from sim.core import VectorConstellation

STAT_KEYS = (
    "return",
    "unique_captures",
    "priority_captured",
    "captures",
    "downlinked_bits",
    "failures",
    "steps",
    "invalid_actions",
    "sim_time_s",
)
"""Per-episode statistics every API reports (``info["episode"]``)."""


@dataclass(frozen=True)
class CaptureReward:
    """This step's captures, (B, N) each."""

    unique: np.ndarray  # a capture of a target nobody had imaged that no lower-numbered satellite shared
    reward: np.ndarray  # each satellite's share of the priorities
    total: np.ndarray  # (B,): the env's sum of the shares


def capture_reward(env: VectorConstellation, success: np.ndarray) -> CaptureReward:
    """Reward the successful captures and mark their targets imaged (by anyone, by the satellite).

    Satellite i's share is p / n with n the satellites j of its env whose new capture is the same
    target (one compiled pass per env, :mod:`sim.kernels.reward`)."""
    b, n = success.shape
    unique, reward = np.empty((b, n), dtype=np.bool_), np.empty((b, n))
    capture_shares(
        success,
        env.task_tgt,
        env.imaged_any,
        env.imaged_self,
        env.tgt_priority,
        env._list_dirty,
        unique,
        reward,
    )
    return CaptureReward(unique=unique, reward=reward, total=reward.sum(1))


def team_reward(
    cfg: ScenarioConfig, captures: CaptureReward, downlinked_bits: np.ndarray, n_failed: np.ndarray
) -> np.ndarray:
    """The step's team reward (B,) from its captures, the bits downlinked (B, N) and the failures (B,).

    A term whose weight is the default is not computed at all, so the paper's reward stays
    bit-for-bit the sum of the capture shares plus the failure penalty.
    """
    terms = cfg.reward
    reward = captures.total
    if terms.capture_weight != 1.0:
        reward = terms.capture_weight * reward
    if terms.downlink_weight_per_gb != 0.0:
        reward = reward + terms.downlink_weight_per_gb * (downlinked_bits.sum(1) / GB_TO_BITS)
    return reward + cfg.failure_penalty * n_failed


def update_stats(
    stats: dict[str, np.ndarray],
    reward: np.ndarray,
    captures: CaptureReward,
    success: np.ndarray,
    downlinked: np.ndarray,
    n_failed: np.ndarray,
    invalid: np.ndarray,
    t: np.ndarray,
) -> None:
    """Accumulate one step into the running episode statistics (B,) each."""
    stats["return"] += reward
    stats["unique_captures"] += row_count(captures.unique)  # a target shared in one step counts once
    stats["priority_captured"] += captures.total
    stats["captures"] += row_count(success)
    stats["downlinked_bits"] += downlinked.sum(1)
    stats["failures"] += n_failed
    stats["steps"] += 1
    stats["invalid_actions"] += row_count(invalid)
    stats["sim_time_s"] = t.copy()
