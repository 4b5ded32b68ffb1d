"""The step's phase modules: action decoding, storage/power interval maths, the core's size budget."""

import numpy as np

from interfaces.actions import Action, capture_slot, non_capture_action
from sim.core import VectorConstellation
from sim.power import sunlit_s
from sim.storage import overlap_s
from sim.tasking import CAPTURE, CHARGE, DESATURATE, DOWNLINK, decode_actions


def test_action_helpers_split_the_layout():
    k = 4
    acts = np.arange(k + 3)
    np.testing.assert_array_equal(capture_slot(acts, k), [0, 1, 2, 3, -1, -1, -1])
    np.testing.assert_array_equal(
        non_capture_action(acts, k), [-1, -1, -1, -1, Action.DOWNLINK, Action.DESATURATE, Action.CHARGE]
    )


def test_decode_actions_maps_every_action_to_its_task():
    env = VectorConstellation("single", num_envs=7, seed=0, autoreset=False)
    k = env.k
    act = np.arange(k + 3)[:, None]  # env e takes action e
    kind, tgt, _, close, invalid = decode_actions(env, act)
    np.testing.assert_array_equal(kind[:, 0], [CAPTURE] * k + [DOWNLINK, DESATURATE, CHARGE])
    np.testing.assert_array_equal(tgt[:k, 0], env.up_tgt[np.arange(k), 0, np.arange(k)])
    assert (tgt[k:] == -1).all() and not invalid.any() and np.isfinite(close[:k]).all()
    # a capture of an empty slot charges and is flagged
    env._up_tgt[2] = -1
    kind, tgt, _, _, invalid = decode_actions(env, np.full((7, 1), 2))
    assert (kind == CHARGE).all() and (tgt == -1).all() and invalid.all()


def test_interval_maths_hand_values():
    # one env, one satellite: windows [10, 20] and [30, 35]; step [15, 32] -> 5 + 2 s inside
    w_open, w_close = np.array([[10.0, 30.0]]), np.array([[20.0, 35.0]])
    assert overlap_s(np.array([15.0]), np.array([32.0]), w_open, w_close)[0, 0] == 7.0
    # the same windows as eclipses: sunlit 17 - 7 = 10 s
    assert sunlit_s(np.array([[15.0]]), np.array([[32.0]]), w_open, w_close)[0, 0] == 10.0


def test_window_overlap_equals_the_interval_sums():
    rng = np.random.default_rng(4)
    w_open = np.sort(rng.uniform(0.0, 1e4, (5, 12)), axis=1)
    w_close = w_open + rng.uniform(0.0, 500.0, (5, 12))
    w_open[:, -2:] = w_close[:, -2:] = np.inf  # padding
    t0 = rng.uniform(0.0, 1e4, 7)
    t1 = t0 + rng.uniform(0.0, 2000.0, 7)
    lo = np.maximum(w_open.T[:, None, :], t0[None, :, None])  # (W, B, N)
    hi = np.minimum(w_close.T[:, None, :], t1[None, :, None])
    expected = np.maximum(hi - lo, 0.0).sum(0)
    assert expected.max() > 0 and (expected == 0).any()
    np.testing.assert_array_equal(overlap_s(t0, t1, w_open, w_close), expected)


def test_set_wheel_speeds_starts_the_wheels_at_the_given_body_speeds():
    from sim.wheels import set_wheel_speeds

    env = VectorConstellation("cluster", num_envs=2, seed=1, autoreset=False)
    omega = np.random.default_rng(0).uniform(-300.0, 300.0, (1, env.n, 3))
    set_wheel_speeds(env, np.array([1]), omega)
    np.testing.assert_allclose(env.wheel_speed[1], omega[0], rtol=1e-12, atol=1e-9)
    assert np.abs(env.wheel_speed[0]).max() == 0.0  # the other env untouched
    # |H| is what the speeds imply, whatever the attitude
    np.testing.assert_allclose(
        np.linalg.norm(env.h_inertial[1], axis=-1),
        np.linalg.norm(omega[0], axis=-1) * env.sat.wheel_inertia,
        rtol=1e-12,
    )
