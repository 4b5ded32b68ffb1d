"""Live cross-checks against Basilisk / BSK-RL: skipped unless ``bsk`` and ``bsk-rl`` are installed
(``make crosscheck`` runs them in .venv-bsk). Short: one satellite, few targets (~30 s)."""

from __future__ import annotations

import numpy as np
import pytest

from ground.crosscheck.offline import bsk_available

pytestmark = pytest.mark.skipif(not bsk_available(), reason="Basilisk / BSK-RL not installed (make crosscheck)")


@pytest.fixture(scope="module", autouse=True)
def _offline():
    from ground.crosscheck.offline import activate

    activate()  # before anything imports bsk_rl


def test_offline_cache_serves_every_support_file():
    from Basilisk.utilities.supportDataTools.dataFetcher import DataFile, get_path

    for f in (
        DataFile.EphemerisData.de430,
        DataFile.EphemerisData.naif0012,
        DataFile.EphemerisData.pck00010,
        DataFile.EphemerisData.de_403_masses,
        DataFile.LocalGravData.GGM03S,
    ):
        assert get_path(f).exists()


def test_adapter_observation_matches_ours_at_reset():
    from ground.crosscheck.adapter import satellite_telemetry, stack_telemetry
    from ground.crosscheck.bsk_env import EpisodeDraw, build_env
    from interfaces.observation import encode
    from sim.core import VectorConstellation
    from sim.scenarios import get_scenario

    cfg = get_scenario("cluster").model_copy(update={"num_targets": 300})
    ours = VectorConstellation(cfg, num_envs=1, seed=2, autoreset=False)
    bsk = build_env(cfg, ours.orbits_j2000)
    bsk.reset(EpisodeDraw.from_sim(ours, 0, seed=2))
    tel = stack_telemetry([satellite_telemetry(s, bsk.env, cfg.k) for s in bsk.satellites])
    mine = ours.telemetry()
    # identical initial state and orbit
    assert np.allclose(tel.battery_charge_j, mine.battery_charge_j[0])
    assert np.allclose(tel.storage_bits, mine.storage_bits[0])
    r0 = np.array([s.dynamics.r_BN_N for s in bsk.satellites])
    from sim.orbit import eci_state

    # BSK-RL starts on the scenario's osculating circle (on J2000 axes) ...
    osc = ours.orbits_j2000
    r_hat = eci_state(osc.params(), np.zeros(1))[0]
    r_osc = r_hat / np.linalg.norm(r_hat, axis=-1, keepdims=True) * osc.a_m[:, None]
    assert np.abs(r0 - r_osc).max() < 1.0  # metres
    # ... which our mean orbit (pole frame -> J2000) follows within the short-period terms
    r_mean = eci_state(ours._params, np.zeros(1))[0] @ ours.pole_frame
    assert 0.1 < np.linalg.norm(r0 - r_mean, axis=-1).max() / 1e3 < 10.0  # km
    # the same upcoming targets (ids; a window straddling t = 0 may shift the list by one, BSK-RL
    # starts its windows at 0) and, per id, window closes within tens of seconds
    found, close_err = [], []
    for i in range(4):
        ours_ids = list(mine.target_id[0, i])
        for j, tid in enumerate(tel.target_id[i, :3]):
            found.append(tid in ours_ids)
            if tid in ours_ids:
                close_err.append(abs(tel.target_close_s[i, j] - mine.target_close_s[0, i, ours_ids.index(tid)]))
    assert np.mean(found) >= 0.75
    assert np.median(close_err) < 15.0
    obs = encode(tel, ours.spec)
    assert obs.shape == (4, ours.obs_dim) and np.isfinite(obs).all()


def test_short_physics_run_is_within_tolerance():
    from ground.crosscheck.physics import run_physics

    res = run_physics("single", seed=1, num_targets=300)
    s = res["summary"]
    assert not s["violations"], s["violations"]
    assert s["target_windows"]["matched"] > 20


def test_short_transfer_greedy_single():
    from ground.crosscheck.transfer import run_transfer

    rows = run_transfer("single", ["greedy"], episodes=1, seed=3)
    r = rows[0]
    ours, bsk = r["ours"]["return"][0], r["bsk"]["return"][0]
    assert bsk > 0 and abs(ours - bsk) <= 0.25 * bsk
    assert r["measured_utc"].endswith("Z") and r["row_in_process"] >= 1


def test_short_period_terms_match_basilisk_clmeanoscmap():
    # Basilisk's orbitalMotion.clMeanOscMap is Schaub & Junkins App. F, the source of sim.mean_elements
    import math

    from Basilisk.utilities import orbitalMotion as om

    from sim.constants import J2_EARTH, R_EARTH_M
    from sim.mean_elements import osculating_to_mean

    for inc in (20.0, 50.0, 63.0, 97.4):
        for u in (0.0, 30.0, 77.0, 225.0):
            oe, mean = om.ClassicElements(), om.ClassicElements()
            oe.a, oe.e, oe.i, oe.Omega, oe.omega, oe.f = (
                R_EARTH_M + 500e3,
                1e-12,
                math.radians(inc),
                0.3,
                0.0,
                math.radians(u),
            )
            om.clMeanOscMap(R_EARTH_M, J2_EARTH, oe, mean, -1)
            a, i, node, arg = osculating_to_mean(oe.a, oe.i, oe.Omega, oe.f)
            u_bsk = mean.omega + om.E2M(om.f2E(mean.f, mean.e), mean.e)
            assert abs(a - mean.a) < 1e-3 and abs(i - mean.i) < 1e-6
            assert abs(math.remainder(node - mean.Omega, 2 * math.pi)) < 1e-6
            assert abs(math.remainder(arg - u_bsk, 2 * math.pi)) < 1e-6


def test_basilisk_closed_loop_slews_match_our_steering_loop():
    """Slews run in Basilisk now (resting and fast wheels, frame and boresight guidance) against
    sim.kernels.steering."""
    from ground.crosscheck.slew import first_inside_s, our_ready_s, run_basilisk_slew, slew_cases
    from sim.config import SatelliteConfig

    tol = SatelliteConfig().imaging_pointing_tolerance_rad
    cases = slew_cases()
    half = len(cases) // 2
    for case in (cases[0], cases[2], cases[half + 2]):  # 62 deg from rest; from (3000, -3000, 3000) rpm, twice
        bsk = first_inside_s(np.asarray(run_basilisk_slew(case, horizon_s=400.0)["error_rad"]), tol)
        ours = our_ready_s(case)["closed_loop_s"]
        assert abs(ours - bsk) <= max(5.0, 0.15 * bsk), (case, ours, bsk)
