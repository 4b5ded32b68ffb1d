"""The simulator's compiled observation and mask equal the interfaces encoder's of its telemetry, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from interfaces.baselines import random_actions
from interfaces.observation import action_mask, encode
from sim import VectorConstellation, get_scenario
from sim.telemetry_view import feature_codes


def _reference(env: VectorConstellation, envs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """encode(telemetry()) and the action mask with the failed satellites' override, as arrays."""
    tel = env.telemetry(envs)
    mask = action_mask(tel)
    dead = ~env.alive[slice(None) if envs is None else envs]
    mask[dead] = False
    mask[dead, env.n_actions - 1] = True
    return encode(tel, env.spec), mask


def _assert_same(env: VectorConstellation, envs: np.ndarray | None = None) -> None:
    obs, mask = env._observe_and_mask(envs)
    ref_obs, ref_mask = _reference(env, envs)
    assert obs.dtype == np.float32 and obs.shape == ref_obs.shape
    assert obs.tobytes() == ref_obs.tobytes(), np.argwhere(obs.view(np.uint32) != ref_obs.view(np.uint32))[:5]
    np.testing.assert_array_equal(mask, ref_mask)


def _scenario(name: str, **update):
    return get_scenario(name).model_copy(update={"num_targets": 300, **update})


@pytest.mark.parametrize(
    "config",
    [
        _scenario("cluster-random"),
        _scenario("cluster-limited-battery"),
        _scenario("single", observation="paper18"),
        _scenario("walker", k=6),
        _scenario("cluster", k=2),
    ],
    ids=["cluster-random", "cluster-limited-battery", "single-paper18", "walker-k6", "cluster-k2"],
)
def test_kernel_equals_the_encoder_along_random_episodes(config):
    env = VectorConstellation(config, num_envs=6, seed=5)
    rng = np.random.default_rng(0)
    mask = env.action_masks()
    for _ in range(120):
        _, _, _, _, info = env.step(random_actions(mask, rng))
        mask = info["action_mask"]
        _assert_same(env)
    _assert_same(env, np.array([4, 1]))
    _assert_same(env, np.array([False, True, False, False, True, True]))
    _assert_same(env, np.array([-1]))


def test_kernel_serves_failed_satellites_and_exhausted_window_lists():
    env = VectorConstellation(_scenario("cluster"), num_envs=4, seed=1)
    env.step(np.full((4, env.n), env.k + 2))
    env.alive[1, 2] = env.alive[3, 0] = False
    env.gs_ptr[0] = env._gs.width  # no station window left
    env.ecl_ptr[2, 1] = env._ecl.width  # no eclipse left
    env._up_tgt[:, 3, 1] = -1  # an empty list
    _assert_same(env)
    obs, mask = env._observe_and_mask()
    assert mask[1, 2].tolist() == [False] * (env.k + 2) + [True]
    assert not mask[3, 1, : env.k].any()
    station_open = env.spec.fields.index("station_open")
    assert np.all(obs[0, :, station_open] == 2.0)


def test_time_features_clip_and_extremes_match_the_encoder():
    env = VectorConstellation(_scenario("single"), num_envs=3, seed=2)
    env._up_open[0, 0, 0] = np.inf
    env._up_open[1, 0, 0] = -np.inf
    env._up_close[0, 1, 0] = np.nan
    env._up_open[2, 2, 0] = env.t[2] - 1e9  # long past: clipped low
    env.battery_j[1, 0] = -0.0
    _assert_same(env)


def test_layouts_with_intent_claims_go_through_the_encoder():
    env = VectorConstellation(_scenario("cluster", observation="eomarl-v2"), num_envs=2, seed=0)
    assert feature_codes(env.spec) is None
    assert env._observe_and_mask()[0].shape == (2, env.n, env.spec.obs_dim)
