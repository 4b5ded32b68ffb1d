"""Orbit, eclipse and access geometry against analytic results and brute-force scans."""

import math

import numpy as np
import pytest

from sim.access import eclipse_windows, point_windows
from sim.constants import J2_EARTH, MU_EARTH_M3_S2, R_EARTH_M
from sim.ephemeris import gmst_rad, julian_date, solar_flux_scale, sun_direction_eci, sun_position
from sim.orbit import CircularOrbits, central_angle_rad, ecef_unit_and_rate, eci_state

A = R_EARTH_M + 500e3


def _orbits(n=1, inc=50.0, raan=0.0, u0=225.0, epoch="2024-07-01T00:00:00"):
    jd = julian_date(epoch)
    return CircularOrbits(
        np.full(n, A),
        np.full(n, np.deg2rad(inc)),
        np.full(n, np.deg2rad(raan)),
        np.full(n, np.deg2rad(u0)),
        gmst_rad(jd),
    ), jd


def test_period_matches_kepler():
    orb, _ = _orbits()
    assert orb.period_s[0] == pytest.approx(2 * math.pi * math.sqrt(A**3 / MU_EARTH_M3_S2), rel=1e-12)
    assert orb.period_s[0] == pytest.approx(5677, abs=2)  # sim-notes: 500 km -> ~5677 s
    # the propagated satellite returns to (almost) its start after one period; J2 shifts it slightly
    p = orb.params()
    r0, _ = eci_state(p, np.array([0.0]))
    r1, _ = eci_state(p, np.array([2 * math.pi / p.ud[0]]))
    # on the mean orbital radius a (1 - 3/4 J2 (R/a)^2 (3 cos^2 i - 1)): 1150 m below a at 50 deg
    radius = A * (1 - 0.75 * J2_EARTH * (R_EARTH_M / A) ** 2 * (3 * math.cos(math.radians(50)) ** 2 - 1))
    assert np.linalg.norm(r0) == pytest.approx(radius, abs=1e-6)
    assert A - radius == pytest.approx(1150.3, abs=0.1)
    moved = math.acos(np.clip(np.dot(r0[0], r1[0]) / radius**2, -1, 1))
    # only the node has drifted over the nodal period (J2): at most |RAAN_dot| * T
    assert moved <= abs(p.raan_d[0]) * 2 * math.pi / p.ud[0] * 1.001


def test_j2_raan_rate_matches_analytic():
    orb, _ = _orbits()
    n = math.sqrt(MU_EARTH_M3_S2 / A**3)
    analytic = -1.5 * n * J2_EARTH * (R_EARTH_M / A) ** 2 * math.cos(np.deg2rad(50))
    assert orb.raan_dot[0] == pytest.approx(analytic, rel=1e-12)
    assert np.rad2deg(analytic) * 86400 == pytest.approx(-4.92, abs=0.03)  # deg/day, 500 km / 50 deg
    # measured from the propagated orbit normal over one day
    p = orb.params()
    t = np.array([0.0, 86400.0])
    r, v = eci_state(p, t)
    h = np.cross(r, v)
    node = np.arctan2(h[:, 0], -h[:, 1])
    assert (node[1] - node[0]) / 86400 == pytest.approx(analytic, rel=1e-6)


def test_eclipse_fraction_beta_zero():
    # equinox and an equatorial orbit: the Sun lies in the orbit plane (beta ~ 0)
    orb, jd = _orbits(inc=0.0, u0=0.0, epoch="2024-03-20T03:06:00")
    sun = sun_direction_eci(jd)
    # on J2000 axes the equinox of date lies 1.397 deg/century of precession east of J2000's:
    # the Sun at the 2024 equinox is at ecliptic longitude -0.338 deg, declination -0.134 deg (beta ~ 0)
    t = (jd - 2451545.0) / 36525.0
    assert math.degrees(math.atan2(sun[1], sun[0])) == pytest.approx(
        -1.396971 * t * math.cos(math.radians(23.44)), abs=0.02
    )
    assert sun[2] == pytest.approx(math.sin(math.radians(23.439291)) * math.sin(math.radians(-1.396971 * t)), abs=2e-4)
    w = eclipse_windows(orb.params(), jd, 0.0, 3 * 5677.0)
    durations = w.close_s - w.open_s
    keplerian = math.asin(R_EARTH_M / A) / math.pi * orb.period_s[0]  # cylindrical shadow
    assert keplerian == pytest.approx(2145, abs=5)  # sim-notes
    # the satellite sweeps the shadow's 2 asin(R/r) at its J2 rate u_dot, minus the Sun's motion, on
    # its mean orbital radius r (9.6 km below the mean semi-major axis for an equatorial orbit)
    sun_rate = 2 * math.pi / (365.25 * 86400)
    assert A - orb.radius_m[0] == pytest.approx(1.5 * J2_EARTH * R_EARTH_M**2 / A, rel=1e-9)
    expected = 2 * math.asin(R_EARTH_M / orb.radius_m[0]) / (orb.params().ud[0] - sun_rate)
    full = durations[(w.open_s > 0) & (w.close_s < 3 * 5677.0)]
    assert full.size >= 2
    np.testing.assert_allclose(full, expected, rtol=2e-3)


def test_imaging_central_angle():
    lam = central_angle_rad(A, np.deg2rad(45.0))
    assert np.rad2deg(lam) == pytest.approx(4.03, abs=0.01)  # sim-notes
    assert np.rad2deg(central_angle_rad(A, np.deg2rad(10.0))) == pytest.approx(14.0, abs=0.1)


@pytest.mark.slow
def test_windows_match_brute_force_scan():
    orb, _ = _orbits(n=2, raan=0.0)
    orb = CircularOrbits(orb.a_m, orb.inc_rad, np.deg2rad([0.0, 90.0]), orb.u0_rad, orb.theta0_rad)
    rng = np.random.default_rng(3)
    z, lon = rng.uniform(-1, 1, 300), rng.uniform(0, 2 * np.pi, 300)
    pts = np.stack([np.sqrt(1 - z * z) * np.cos(lon), np.sqrt(1 - z * z) * np.sin(lon), z], -1)[None]
    cos_l = float(np.cos(central_angle_rad(A, np.deg2rad(45.0))))
    p = orb.params()
    w = point_windows(p, pts, np.zeros(2, dtype=np.int64), cos_l, 0.0, 11400.0)
    ts = np.arange(0.0, 11400.0, 0.25)
    u, _ = ecef_unit_and_rate(p.expand(1), ts[None, :])
    matched = 0
    for r in range(2):
        vis = (u[r] @ pts[0].T) >= cos_l
        edges = np.diff(vis.astype(np.int8), axis=0)
        for m, j in np.argwhere(edges == 1):
            closes = np.nonzero(edges[m:, j] == -1)[0]
            if closes.size == 0 or closes[0] * 0.25 < 10.0:  # grazing passes under 10 s may be skipped
                continue
            sel = (w.row == r) & (w.point == j)
            assert sel.any(), f"missed a {closes[0] * 0.25:.0f} s window of point {j}"
            err = np.min(np.abs(w.open_s[sel] - (ts[m] + 0.125)))
            assert err <= 0.25
            matched += 1
    assert matched > 50
    # every window reported is real: the midpoint is visible
    mid = 0.5 * (w.open_s + w.close_s)
    rr, _ = ecef_unit_and_rate(type(p)(**{k: np.asarray(v)[w.row] for k, v in p.__dict__.items()}), mid)
    assert (np.einsum("ij,ij->i", rr, pts[0][w.point]) >= cos_l).all()


def test_common_rate_states_match_the_direct_form():
    from sim.orbit import CommonRateStates, eci_state_components

    orbits = CircularOrbits(
        np.full(4, 6.878e6), np.full(4, np.deg2rad(97.4)), np.full(4, 0.3), np.deg2rad([0.0, -0.1, 90.0, 200.0]), 0.7
    )
    p = orbits.params()
    assert CommonRateStates.applies(p)
    t = np.linspace(0.0, 2e4, 37)[:, None]
    for fast, direct in zip(CommonRateStates(p)(t), eci_state_components(p, t), strict=True):
        np.testing.assert_allclose(fast, direct, atol=1e-12)


def test_compiled_orbit_states_match_the_direct_form():
    from sim.orbit import OrbitStates, eci_state_components

    orbits = CircularOrbits(
        np.array([6.878e6, 7.0e6, 7.2e6]), np.deg2rad([97.4, 53.0, 0.0]), np.array([0.3, 2.0, 5.0]),
        np.array([0.1, 4.0, 6.2]), 0.7,
    )  # fmt: skip
    p = orbits.params()
    assert np.ptp(p.ud) > 0  # different rates: the common-rate shortcut does not apply
    t = np.linspace(0.0, 8.6e5, 41)[:, None]
    states = OrbitStates(p)(t)
    for fast, direct in zip(states, eci_state_components(p, t), strict=True):
        assert fast.shape == (3, 41, 3)
        np.testing.assert_allclose(fast, direct, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(np.einsum("cbn,cbn->bn", *states), 0.0, atol=1e-15)  # velocity across the radius


def test_closed_form_track_terms_match_the_vector_model():
    from sim.kernels.access import track_terms

    orbits = CircularOrbits(
        np.array([6.878e6, 7.2e6]), np.deg2rad([97.4, 53.0]), np.array([0.3, 2.0]), np.array([0.1, 4.0]), 0.7
    )
    p = orbits.params()
    rng = np.random.default_rng(3)
    rows = rng.integers(0, 2, 50)
    q = rng.normal(size=(50, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.uniform(0.0, 12000.0, 50)
    consts = [np.asarray(getattr(p, k))[rows] for k in ("u0", "ud", "l0", "ld", "ci", "si")]
    terms = [track_terms(*(c[j] for c in consts), *q[j], t[j]) for j in range(t.size)]
    pq, dpq, w2, triple = (np.array(v) for v in zip(*terms, strict=True))
    sub = type(p)(**{k: np.asarray(v)[rows] for k, v in p.__dict__.items()})
    r, dr = ecef_unit_and_rate(sub, t)
    np.testing.assert_allclose(pq, np.sum(r * q, axis=1), atol=1e-12)
    np.testing.assert_allclose(dpq, np.sum(dr * q, axis=1), atol=1e-15)
    np.testing.assert_allclose(w2, np.sum(dr * dr, axis=1), rtol=1e-10)
    np.testing.assert_allclose(triple, np.sum(np.cross(r, dr) * q, axis=1), atol=1e-15)


def test_iau_earth_orientation_against_hand_values():
    from sim.ephemeris import iau_pole_frame, iau_prime_meridian_rad

    jd = julian_date("2024-07-01T00:00:00")
    t = (jd + 69.184 / 86400.0 - 2451545.0) / 36525.0
    pole = iau_pole_frame(jd)
    # the IAU pole sits 0.557 T deg from J2000's z, toward right ascension alpha0 + 180 deg
    assert math.degrees(math.acos(pole[2, 2])) == pytest.approx(0.557 * t, rel=1e-6)
    np.testing.assert_allclose(pole @ pole.T, np.eye(3), atol=1e-15)
    w = iau_prime_meridian_rad(jd)
    d = jd + 69.184 / 86400.0 - 2451545.0
    assert math.degrees(w) == pytest.approx((190.147 + 360.9856235 * d) % 360.0, abs=1e-9)
    # Greenwich in J2000: IAU_EARTH vs the older GMST-on-J2000 model differ by ~0.39 deg in 2024
    c, s_ = math.cos(w), math.sin(w)
    greenwich_iau = pole.T @ np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]]).T @ np.array([1.0, 0.0, 0.0])
    g = gmst_rad(jd)
    greenwich_gmst = np.array([math.cos(g), math.sin(g), 0.0])
    assert math.degrees(math.acos(greenwich_iau @ greenwich_gmst)) == pytest.approx(0.39, abs=0.02)


def test_rotating_orbit_elements_keeps_the_physical_orbit():
    from sim.ephemeris import iau_pole_frame
    from sim.orbit import eci_state, rotate_orbits

    orb, jd = _orbits(n=3, inc=50.0, raan=30.0, u0=225.0)
    frame = iau_pole_frame(jd)
    new = rotate_orbits(orb, frame, 1.0)
    r0, v0 = eci_state(orb.params(), np.zeros((3, 1)))
    r1, v1 = eci_state(new.params(), np.zeros((3, 1)))
    unit = lambda r: r / np.linalg.norm(r, axis=-1, keepdims=True)  # noqa: E731
    np.testing.assert_allclose(unit(r1[:, 0]), unit(r0[:, 0]) @ frame.T, atol=1e-12)  # (radius: from i)
    np.testing.assert_allclose(v1[:, 0], v0[:, 0] @ frame.T, atol=1e-9)
    np.testing.assert_array_equal(new.a_m, orb.a_m)
    assert abs(math.degrees(new.inc_rad[0]) - 50.0) < 0.14  # tilted by at most the pole offset


@pytest.mark.parametrize(
    ("epoch", "distance_au"),
    # 2024 perihelion and aphelion (US Naval Observatory, Earth's seasons and apsides 2024)
    [("2024-01-03T00:39:00", 0.983307), ("2024-07-05T05:06:00", 1.016725)],
)
def test_sun_distance_at_the_apsides(epoch, distance_au):
    _, distance = sun_position(julian_date(epoch))
    assert float(distance) == pytest.approx(distance_au, abs=5e-5)


def test_panel_flux_scales_with_the_sun_distance_as_basilisk():
    # Basilisk 2.12 simpleSolarPanel, 1 m^2 at 20 %, facing a Sun 1.0167 AU from the Earth's centre,
    # spacecraft 7000 km from it toward the Sun: 263.3555 W (272.2 W at 1 AU)
    from sim.config import SatelliteConfig

    peak = SatelliteConfig(panel_area_m2=1.0, panel_efficiency=0.2).panel_peak_power_w
    assert peak == pytest.approx(272.2)
    sun_spacecraft_au = 1.0167 - 7000e3 / 149597870.693e3
    assert peak * solar_flux_scale(sun_spacecraft_au) == pytest.approx(263.3555, rel=1e-5)
    assert solar_flux_scale(1.0) == 1.0
