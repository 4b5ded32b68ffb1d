"""The next-K opportunity lists: kept up to date step by step, they equal a scan from scratch."""

import numpy as np
import pytest

from interfaces.baselines import random_actions
from sim.core import VectorConstellation
from sim.kernels.windows import LOOKAHEAD, update_upcoming_lists


def _scan_from_scratch(env: VectorConstellation) -> tuple[np.ndarray, ...]:
    """The lists a fresh scan from every current pointer gives (the environment's state untouched)."""
    k, b, n = env._up_tgt.shape
    up = [np.full((k, b, n), -1, dtype=np.int64), np.full((k, b, n), np.inf), np.full((k, b, n), np.inf)]
    prio = np.zeros((k, b, n))
    update_upcoming_lists(
        env.w_open, env.w_close, env.w_tgt, env.w_count, env.imaged_self, env.tgt_priority, env.t, env.ptr.copy(),
        np.full((b, n), np.inf), np.ones((b, n), dtype=bool), *up, prio, False,
    )  # fmt: skip
    return (*up, prio)


def _by_hand(env: VectorConstellation, e: int, i: int) -> list[int]:
    """Satellite i's list in env e, read off its windows by hand."""
    p, count = env.ptr[e, i], env.w_count[e, i]
    ids = [int(t) for t in env.w_tgt[e, i, p : min(p + LOOKAHEAD, count)] if t >= 0 and not env.imaged_self[e, i, t]]
    return (ids + [-1] * env.k)[: env.k]


@pytest.mark.parametrize("scenario", ["cluster", "walker-random", "single-limited-storage"])
def test_lists_kept_step_by_step_equal_a_scan_from_scratch(scenario):
    env = VectorConstellation(scenario, num_envs=6, seed=3)
    rng = np.random.default_rng(0)
    mask = env.reset(seed=3)[1]["action_mask"]
    moved = 0
    for _ in range(120):
        ptr = env.ptr.copy()
        mask = env.step(random_actions(mask, rng))[4]["action_mask"]
        fresh = _scan_from_scratch(env)
        for have, want in zip((env._up_tgt, env._up_open, env._up_close, env._up_prio), fresh, strict=True):
            np.testing.assert_array_equal(have, want)
        moved += int((env.ptr != ptr).sum())
    assert moved > 50  # pointers moved: the lists were brought up to date, not only kept
    for e, i in [(0, 0), (5, env.n - 1)]:
        assert env.up_tgt[e, i].tolist() == _by_hand(env, e, i)
    listed = env._up_tgt >= 0
    expect = env.tgt_priority[np.arange(env.num_envs)[None, :, None], np.maximum(env._up_tgt, 0)]
    np.testing.assert_array_equal(env._up_prio, np.where(listed, expect, 0.0))
