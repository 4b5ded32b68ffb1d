"""Behaviour of the batched simulator: conservation laws, reward, failures, determinism, masks."""

import numpy as np
import pytest

from interfaces.actions import Action
from interfaces.baselines import random_actions
from sim import VectorConstellation, get_scenario
from sim.access import shadow_function
from sim.opportunities import next_window as _next_window

K = 4
DOWNLINK, DESAT, CHARGE = (a.index(K) for a in Action)


def small(name="cluster", **update):
    return get_scenario(name).model_copy(update={"num_targets": 400, "episode_duration_s": 3000.0, **update})


def play(env, steps, seed=0, policy=None):
    rng = np.random.default_rng(seed)
    mask = env.action_masks()
    obs = env.observe()
    for _ in range(steps):
        act = random_actions(mask, rng) if policy is None else policy(obs, mask)
        obs, reward, term, trunc, info = env.step(act)
        mask = info["action_mask"]
        yield act, obs, reward, term, trunc, info


def test_energy_balance_matches_integral_of_power():
    env = VectorConstellation(small("single"), num_envs=1, seed=1, autoreset=False)
    cap = env.sat.battery_capacity_j[0]
    env.battery_j[:] = 0.5 * cap  # never clipped below
    sat = env.sat
    env.reset(seed=2)
    env.battery_j[:] = 0.5 * cap
    total_in = 0.0
    checked = 0
    before = env.battery_j.copy()
    rng = np.random.default_rng(4)
    counter = iter(range(10**6))

    def mostly_charge(obs, mask):  # long charge blocks so some steps are entirely sun-pointed
        return np.full((1, 1), CHARGE) if next(counter) % 8 < 5 else random_actions(mask, rng)

    for act, obs, reward, term, trunc, info in play(env, 150, policy=mostly_charge):
        t1 = env.t[0]
        dt = info["step_duration_s"][0]
        # the battery moved by exactly the energy in minus the energy out
        np.testing.assert_allclose(
            env.battery_j - before, info["energy_in_j"] - info["energy_out_j"], rtol=1e-9, atol=1e-6
        )
        before = env.battery_j.copy()
        total_in += info["energy_in_j"][0, 0]
        if act[0, 0] == CHARGE and env.slew_start[0, 0] + env.slew_dur[0, 0] <= t1 - dt:
            # already sun-pointing for the whole step: collected energy = P_peak * (sunlit seconds),
            # sunlit seconds from a 0.1 s scan of the shadow function itself
            grid = np.arange(t1 - dt, t1, 0.1) + 0.05
            lit = shadow_function(env._params, grid, env.jd0, env.pole_frame) <= 0
            # the 2024-07-01 epoch: the Sun 1.0167 AU away (aphelion 1.01673 AU on 07-05), flux x 1/1.0167^2
            np.testing.assert_allclose(
                info["energy_in_j"][0, 0], sat.panel_peak_w[0] / 1.0167**2 * lit.sum() * 0.1, rtol=2e-3, atol=30.0
            )
            checked += 1
        if term[0] or trunc[0]:
            break
    assert total_in > 0 and checked >= 3


def test_storage_conservation():
    env = VectorConstellation(small("cluster-limited-storage"), num_envs=3, seed=5, autoreset=False)
    start = env.storage_bits.copy()
    captured = np.zeros_like(start)
    downlinked = np.zeros_like(start)
    for act, obs, reward, term, trunc, info in play(env, 150, seed=1):
        captured += np.where(info["captured"], env.sat.image_bits, 0.0)
        downlinked += info["downlinked_bits"]
        if (term | trunc).any():
            break
    np.testing.assert_allclose(env.storage_bits - start, captured - downlinked, rtol=1e-12, atol=1e-3)
    assert captured.sum() > 0 and downlinked.sum() > 0
    assert (env.storage_bits <= env.sat.storage_capacity_bits + 1e-6).all()


def test_simultaneous_capture_rewarded_once_and_shared():
    # co-located satellites (zero spacing) image the same target at the same instant
    cfg = small("cluster")
    cfg = cfg.model_copy(update={"constellation": cfg.constellation.model_copy(update={"cluster_spacing_deg": 0.0})})
    env = VectorConstellation(cfg, num_envs=1, seed=3, autoreset=False)
    first = env.up_tgt[0, :, 0].copy()
    assert (first == first[0]).all()  # a tight cluster lists the same first opportunity
    # everyone captures slot 0 until that target is imaged
    for _ in range(50):
        obs, reward, term, trunc, info = env.step(np.zeros((1, 4), dtype=np.int64))
        if info["captured"].any():
            break
    caught = info["captured"][0]
    p = env.tgt_priority[0, first[0]]
    assert caught.sum() == 4
    assert reward[0] == pytest.approx(p)
    np.testing.assert_allclose(info["sat_capture_reward"][0][caught], p / 4)
    assert env.imaged_any[0, first[0]]


def test_duplicate_capture_later_earns_nothing():
    env = VectorConstellation(small("cluster"), num_envs=1, seed=3, autoreset=False)
    target = env.up_tgt[0, 0, 0]
    # only the leader captures; the others charge
    for _ in range(50):
        _, reward, *_, info = env.step(np.array([[0, CHARGE, CHARGE, CHARGE]]))
        if info["captured"][0, 0]:
            break
    assert reward[0] == pytest.approx(env.tgt_priority[0, target])
    # satellite 1 still lists the target (it does not know) and images it: no reward
    slot = int(np.nonzero(env.up_tgt[0, 1] == target)[0][0])
    for _ in range(50):
        _, reward, *_, info = env.step(np.array([[CHARGE, slot, CHARGE, CHARGE]]))
        if info["captured"][0, 1]:
            break
    assert info["captured"][0, 1] and info["captured_target"][0, 1] == target
    assert info["sat_capture_reward"][0, 1] == 0.0


def test_battery_failure_penalty_and_termination():
    cfg = small(
        "single",
        satellite=get_scenario("single").satellite.model_copy(
            update={"battery_capacity_wh": 0.2, "initial_battery_fraction": 1.0}
        ),
    )
    env = VectorConstellation(cfg, num_envs=1, seed=0, autoreset=False)
    for _ in range(200):
        obs, reward, term, trunc, info = env.step(np.array([[DESAT]]))
        if term[0]:
            break
    assert term[0] and not trunc[0]
    assert info["battery_failed"][0, 0]
    assert reward[0] == pytest.approx(-100.0)


def test_wheel_failure_penalty_and_termination():
    sat = get_scenario("cluster").satellite.model_copy(update={"wheel_limit_rpm": 800.0})
    rnd = get_scenario("cluster-random-wheels").randomization.model_copy(update={"wheel_speed_range_rpm": 700.0})
    env = VectorConstellation(small("cluster", satellite=sat, randomization=rnd), num_envs=1, seed=0, autoreset=False)
    failed = False
    for act, obs, reward, term, trunc, info in play(env, 300, seed=2):
        if term[0]:
            failed = True
            break
    assert failed and info["wheel_failed"][0].any()
    n_failed = info["sat_failed"][0].sum()
    assert reward[0] == pytest.approx(info["sat_capture_reward"][0].sum() - 100.0 * n_failed)


def test_desaturation_reduces_wheel_speeds():
    env = VectorConstellation(small("single-random-wheels"), num_envs=1, seed=4, autoreset=False)
    h0 = np.linalg.norm(env.h_inertial)
    for _ in range(3):
        env.step(np.array([[DESAT]]))
    assert np.linalg.norm(env.h_inertial) < h0 - 3 * 20 * 0.4 * 0.99


@pytest.mark.slow
def test_same_seed_bit_identical_and_batch_equals_single():
    def trajectory(num_envs, seed):
        env = VectorConstellation(small("cluster-random"), num_envs=num_envs, seed=seed)
        out = []
        for act, obs, reward, term, trunc, info in play(env, 80, seed=9, policy=None):
            out.append((obs[0].copy(), reward[0], act[0].copy()))
        return out

    a, b = trajectory(1, 11), trajectory(1, 11)
    for (oa, ra, aa), (ob, rb, ab) in zip(a, b, strict=True):
        assert np.array_equal(oa, ob) and ra == rb and np.array_equal(aa, ab)
    c = trajectory(1, 12)
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=True))
    # env 0 of a batch evolves exactly like a single env with the same seed and actions
    single = VectorConstellation(small("cluster-random"), num_envs=1, seed=11)
    batch = VectorConstellation(small("cluster-random"), num_envs=3, seed=11)
    rng = np.random.default_rng(0)
    for _ in range(60):
        act = random_actions(batch.action_masks(), rng)
        o1, r1, *_ = single.step(act[:1])
        o3, r3, *_ = batch.step(act)
        assert np.array_equal(o1[0], o3[0]) and r1[0] == r3[0]


def test_cluster_leader_sees_targets_first():
    env = VectorConstellation(get_scenario("cluster"), num_envs=1, seed=0)
    for follower in (1, 2, 3):
        common = 0
        for slot in range(env.w_count[0, 0]):
            tgt = env.w_tgt[0, 0, slot]
            match = np.nonzero(env.w_tgt[0, follower] == tgt)[0]
            if match.size == 0:
                continue
            j = match[np.argmin(np.abs(env.w_open[0, follower, match] - env.w_open[0, 0, slot]))]
            if env.w_open[0, 0, slot] <= 0:  # already open at the start: no order to see
                continue
            assert env.w_open[0, 0, slot] < env.w_open[0, follower, j]
            common += 1
        assert common > 100


@pytest.mark.slow
def test_downlink_mask_only_in_access():
    env = VectorConstellation(small("cluster", episode_duration_s=11400.0), num_envs=2, seed=1)
    seen_access = seen_no_access = 0
    for act, obs, reward, term, trunc, info in play(env, 400, seed=3):
        mask = info["action_mask"][..., DOWNLINK]
        o, c = _next_window(env.t, env.gs_open, env.gs_close)
        in_access = (o <= env.t[:, None]) & (env.t[:, None] < c)
        assert np.array_equal(mask, in_access)
        seen_access += in_access.sum()
        seen_no_access += (~in_access).sum()
    assert seen_access > 0 and seen_no_access > 0


@pytest.mark.slow
def test_masked_capture_slots_hold_targets_and_listed_targets_not_self_imaged():
    env = VectorConstellation(small("cluster"), num_envs=2, seed=2)
    for act, obs, reward, term, trunc, info in play(env, 200, seed=5):
        mask = info["action_mask"]
        assert np.array_equal(mask[..., :K], env.up_tgt >= 0)
        env_idx = np.arange(2)[:, None, None]
        sat_idx = np.arange(4)[None, :, None]
        listed = env.up_tgt >= 0
        assert not env.imaged_self[env_idx, sat_idx, np.maximum(env.up_tgt, 0)][listed].any()
        assert (env.up_close[listed] > np.repeat(env.t[:, None, None], 4, 1).repeat(K, 2)[listed]).all()


def test_autoreset_reports_episode_and_final_obs():
    env = VectorConstellation(small("single", episode_duration_s=600.0), num_envs=2, seed=0)
    for act, obs, reward, term, trunc, info in play(env, 200):
        if info["episode_done"].any():
            e = int(np.nonzero(info["episode_done"])[0][0])
            assert info["episode"]["sim_time_s"][e] == pytest.approx(600.0)
            assert trunc[e] and "final_obs" in info
            assert env.t[e] == 0.0  # already reset
            assert env.episode_stats()["steps"][e] == 0
            return
    pytest.fail("no episode finished")


def test_capture_with_full_storage_lasts_until_the_window_closes():
    # regression: a capture that cannot store its image used to finish instantly (zero-time steps forever)
    env = VectorConstellation(small("single"), num_envs=1, seed=2, autoreset=False)
    env.storage_bits[:] = env.sat.storage_capacity_bits  # full
    close = env.up_close[0, 0, 0]
    t0 = env.t[0]
    obs, reward, term, trunc, info = env.step(np.zeros((1, 1), dtype=np.int64))
    assert not info["captured"][0, 0] and reward[0] == 0.0
    assert env.t[0] > t0
    assert env.t[0] == pytest.approx(min(np.ceil(close), t0 + env.config.max_step_duration_s)) or env.t[0] >= close


@pytest.mark.slow
def test_every_capture_takes_at_least_one_tick():
    env = VectorConstellation(small("cluster"), num_envs=2, seed=4, autoreset=False)
    for act, obs, reward, term, trunc, info in play(env, 150, seed=8):
        done = info["captured"].any(1)
        assert (info["step_duration_s"][done] >= env.config.event_time_step_s - 1e-9).all()


@pytest.mark.slow
def test_no_target_pays_twice_in_an_episode():
    # regression: imaged flags were set by a scatter in which a teammate's unfinished capture of the
    # same target (False) could overwrite the finishing satellite's True, so the target paid again later
    env = VectorConstellation(small("cluster"), num_envs=4, seed=0)
    imaged = [set() for _ in range(4)]
    repeats = 0
    for act, obs, reward, term, trunc, info in play(env, 400, seed=1):
        for e, s in zip(*np.nonzero(info["captured"]), strict=True):
            tgt = int(info["captured_target"][e, s])
            if tgt in imaged[e]:
                repeats += 1
                assert info["sat_capture_reward"][e, s] == 0.0, f"target {tgt} of env {e} paid twice"
        for e, s in zip(*np.nonzero(info["captured"]), strict=True):
            imaged[e].add(int(info["captured_target"][e, s]))
        for e in np.nonzero(info["episode_done"])[0]:
            imaged[e] = set()
    assert repeats > 0  # the case is exercised: teammates do re-image targets


@pytest.mark.slow
def test_window_pointers_match_a_scan_of_all_windows():
    env = VectorConstellation(small("walker", episode_duration_s=11400.0), num_envs=3, seed=4)
    for act, obs, reward, term, trunc, info in play(env, 300, seed=2):
        tel = env.telemetry()
        for (w_open, w_close), got in (
            ((env.gs_open, env.gs_close), (tel.station_open_s, tel.station_close_s)),
            ((env.ecl_start, env.ecl_end), (tel.eclipse_start_s, tel.eclipse_end_s)),
        ):
            want = _next_window(env.t, w_open, w_close)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])


def test_the_next_eclipse_and_station_pass_after_the_episode_end_are_observed():
    """Windows run past the episode by the observation horizon (2 time scales), so near the end the next
    eclipse or pass is what it is, not 'none' (BSK-RL and the flight runtime predict past any episode)."""
    from interfaces.time_features import TIME_HIGH
    from sim.access import eclipse_windows

    env = VectorConstellation(small("single", episode_duration_s=3000.0), num_envs=1, seed=0)
    horizon = env._duration + TIME_HIGH * env.spec.time_scale_s
    ecl = eclipse_windows(env._params, env.jd0, 0.0, horizon, frame=env.pole_frame)
    assert (ecl.open_s > env._duration).any()  # a 500 km orbit has eclipses every ~95 min
    starts = env.ecl_start[0][np.isfinite(env.ecl_start[0])]
    np.testing.assert_array_equal(np.sort(starts), np.sort(ecl.open_s))
    assert np.nanmax(np.where(np.isfinite(env.gs_open), env.gs_open, np.nan)) > env._duration
    # at the last decision the observed next eclipse is the first one after now, wherever it falls
    for _ in play(env, 60, seed=0):
        if env.t[0] >= 2400.0:
            break
    tel = env.telemetry()
    current_or_next = ecl.open_s[ecl.close_s > env.t[0]].min()
    assert tel.eclipse_start_s[0, 0] == current_or_next
    assert np.isfinite(tel.station_open_s[0, 0])
