"""The simulator's fast paths give exactly what their reference forms give (bit for bit)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sim import VectorConstellation
from sim.access import point_windows
from sim.attitude import NADIR, SUN, TARGET, momentum_transfer_time_reference_s, momentum_transfer_time_s
from sim.constants import R_EARTH_M
from sim.orbit import CircularOrbits, ecef_to_eci_components
from sim.rows import row_any, row_count, row_min
from sim.vec3 import select


def _bench():
    path = Path(__file__).resolve().parents[1] / "bench" / "sim_bench.py"
    spec = importlib.util.spec_from_file_location("sim_bench_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_target_directions_are_each_envs_target_records():
    env = VectorConstellation("cluster", num_envs=3, seed=5)
    rng = np.random.default_rng(0)
    tgt = rng.integers(-1, env.config.num_targets, (3, env.n))
    got = env._target_ecef(tgt)
    assert got.shape == (3, 3, env.n) and got.flags.c_contiguous
    for e in range(3):
        for i in range(env.n):  # target -1 reads target 0 (callers mask it)
            assert np.array_equal(got[:, e, i], env.tgt_ecef[e, max(tgt[e, i], 0)])


def test_boresights_match_the_three_mode_formula():
    env = VectorConstellation("walker16", num_envs=2, seed=1)
    rng = np.random.default_rng(1)
    mode = rng.choice([NADIR, TARGET, SUN], (2, env.n))
    tgt_ecef = env._target_ecef(rng.integers(0, env.config.num_targets, (2, env.n)))
    geo = env._geo
    r = geo.r_hat * env._radius
    tgt_dir = ecef_to_eci_components(tgt_ecef, geo.theta) * R_EARTH_M - r
    reference = np.where(mode == NADIR, -r, np.where(mode == TARGET, tgt_dir, -geo.sun))
    assert np.array_equal(env._boresight(geo, mode, tgt_ecef), reference)


def test_windows_of_mixed_inclinations_equal_each_inclination_alone():
    # one inclination takes the per-point-set crossing path, mixed ones the per-row path: same windows
    a = np.full(4, R_EARTH_M + 500e3)
    inc = np.deg2rad([50.0, 50.0, 97.4, 97.4])
    orb = CircularOrbits(a, inc, np.deg2rad([0.0, 40.0, 10.0, 200.0]), np.deg2rad([225.0, 10.0, 0.0, 90.0]), 0.3)
    rng = np.random.default_rng(4)
    z, lon = rng.uniform(-1, 1, (2, 500)), rng.uniform(0, 2 * np.pi, (2, 500))
    pts = np.stack([np.sqrt(1 - z * z) * np.cos(lon), np.sqrt(1 - z * z) * np.sin(lon), z], -1)
    group = np.array([0, 1, 0, 1])
    cos_l = float(np.cos(np.deg2rad(5.0)))
    mixed = point_windows(orb.params(), pts, group, cos_l, 0.0, 11400.0)
    for rows in (np.array([0, 1]), np.array([2, 3])):
        alone = point_windows(orb.take(rows).params(), pts, group[rows], cos_l, 0.0, 11400.0)
        sel = np.isin(mixed.row, rows)
        assert np.array_equal(rows[alone.row], mixed.row[sel]) and np.array_equal(alone.point, mixed.point[sel])
        assert np.array_equal(alone.open_s, mixed.open_s[sel]) and np.array_equal(alone.close_s, mixed.close_s[sel])
    assert mixed.row.size > 100


def test_a_formation_shares_crossings_and_each_member_keeps_its_own_windows():
    # four satellites 12 m apart: inclinations differ by ~1e-9, so the window scan seeds them all from one
    # set of crossing terms (sim.kernels.access.SHARED_INCLINATION); each must still get the windows it
    # gets alone (seeded from its own crossings), to the Newton refinement's float floor
    env = VectorConstellation("cluster", num_envs=1, seed=0)
    p = env._params
    assert 0 < np.ptp(p.si) < 1e-7  # the case this pins: not equal, but shared
    rng = np.random.default_rng(6)
    z, lon = rng.uniform(-1, 1, 800), rng.uniform(0, 2 * np.pi, 800)
    pts = np.stack([np.sqrt(1 - z * z) * np.cos(lon), np.sqrt(1 - z * z) * np.sin(lon), z], -1)[None]
    together = point_windows(p, pts, np.zeros(env.n, dtype=np.int64), env._cos_img, 0.0, 11400.0)
    for r in range(env.n):
        one = type(p)(**{k: np.asarray(v)[r : r + 1] for k, v in p.__dict__.items()})
        alone = point_windows(one, pts, np.zeros(1, dtype=np.int64), env._cos_img, 0.0, 11400.0)
        sel = together.row == r
        assert np.array_equal(alone.point, together.point[sel])
        np.testing.assert_allclose(alone.open_s, together.open_s[sel], rtol=0, atol=1e-8)
        np.testing.assert_allclose(alone.close_s, together.close_s[sel], rtol=0, atol=1e-8)
    assert together.row.size > 100 * env.n
    # consecutive rows of one point set with different inclinations must not share them
    orb = CircularOrbits(np.full(2, R_EARTH_M + 500e3), np.deg2rad([50.0, 97.4]), np.zeros(2), np.zeros(2), 0.3)
    both = point_windows(orb.params(), pts, np.zeros(2, dtype=np.int64), env._cos_img, 0.0, 11400.0)
    for r in range(2):
        alone = point_windows(
            orb.take(np.array([r])).params(), pts, np.zeros(1, dtype=np.int64), env._cos_img, 0.0, 11400.0
        )
        assert np.array_equal(alone.point, both.point[both.row == r])
        assert np.array_equal(alone.open_s, both.open_s[both.row == r])


@pytest.mark.slow
def test_trajectory_digest_is_reproducible_and_sees_a_changed_seed():
    bench = _bench()
    first = bench.trajectory_digest("cluster", num_envs=2, steps=40, seed=3)
    assert first == bench.trajectory_digest("cluster", num_envs=2, steps=40, seed=3)
    assert first != bench.trajectory_digest("cluster", num_envs=2, steps=40, seed=4)


def test_momentum_transfer_time_matches_the_every_turning_point_form():
    rng = np.random.default_rng(2)
    h = rng.normal(0.0, 20.0, (3, 64, 16))
    axis = rng.normal(size=(3, 64, 16))
    axis /= np.sqrt((axis * axis).sum(0))
    theta = rng.uniform(0.0, np.pi, (64, 16))
    theta[:4] = 0.0
    theta[4:8] = np.pi
    fast = momentum_transfer_time_s(h, axis, theta, 0.2)
    # the turning point's value is +-|(q, r)| in closed form, the reference's is cos/sin at atan2(r, q)
    np.testing.assert_allclose(fast, momentum_transfer_time_reference_s(h, axis, theta, 0.2), rtol=1e-13, atol=1e-13)
    assert (fast > 0).mean() > 0.5


def test_row_reductions_equal_numpys():
    rng = np.random.default_rng(3)
    for shape in ((7, 4), (5, 16), (3, 2, 64), (6, 1)):
        x = rng.normal(size=shape)
        x[0, ...] = np.inf
        b = x > 0.3
        assert np.array_equal(row_min(x), x.min(-1))
        got = row_count(b)
        assert got.dtype == np.int64 and np.array_equal(got, b.sum(-1))
        assert np.array_equal(row_any(b), b.any(-1))


def test_select_equals_np_where():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(3, 3, 6, 4)), rng.normal(size=(3, 3, 6, 4))
    for p in (0.0, 0.1, 0.5, 0.9, 1.0):
        mask = rng.random((6, 4)) < p
        assert np.array_equal(select(mask, a, b), np.where(mask, a, b))
        assert np.array_equal(select(mask, a[0], b[0]), np.where(mask, a[0], b[0]))
    column = rng.random((6, 1)) < 0.5
    assert np.array_equal(select(column, a, b), np.where(column, a, b))
    assert np.array_equal(select(mask, a, 0.0), np.where(mask, a, 0.0))


def test_windows_past_the_first_guess_of_their_count_are_all_returned():
    # 60 points over 10 days: ~2,700 windows, past point_windows' first allocation (1024), so the scan
    # counts past the arrays' end and runs again with room; every window must come back, as it does when
    # each half of the points is scanned alone
    orb = CircularOrbits(np.full(1, R_EARTH_M + 500e3), np.deg2rad([50.0]), np.zeros(1), np.zeros(1), 0.3)
    rng = np.random.default_rng(9)
    z, lon = rng.uniform(-0.7, 0.7, 60), rng.uniform(0, 2 * np.pi, 60)
    pts = np.stack([np.sqrt(1 - z * z) * np.cos(lon), np.sqrt(1 - z * z) * np.sin(lon), z], -1)[None]
    cos_l = float(np.cos(np.deg2rad(15.0)))
    group = np.zeros(1, dtype=np.int64)
    whole = point_windows(orb.params(), pts, group, cos_l, 0.0, 864000.0)
    assert whole.row.size > 1024
    halves = [
        point_windows(orb.params(), pts[:, sl], group, cos_l, 0.0, 864000.0) for sl in (slice(0, 30), slice(30, 60))
    ]
    assert whole.row.size == sum(h.row.size for h in halves)
    first = whole.point < 30
    np.testing.assert_array_equal(whole.open_s[first], halves[0].open_s)
    np.testing.assert_array_equal(whole.close_s[~first], halves[1].close_s)
    np.testing.assert_array_equal(whole.point[~first] - 30, halves[1].point)
