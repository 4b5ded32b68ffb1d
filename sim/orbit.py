"""Circular orbits with J2 secular drift, vectorised over satellites.

Secular J2 rates for a circular orbit (Vallado 2013, Eqs. 9-41 .. 9-43, e = 0, p = a):
    RAAN_dot = -3/2 n J2 (R/a)^2 cos i
    omega_dot = 3/4 n J2 (R/a)^2 (5 cos^2 i - 1)
    M_dot = n [1 + 3/4 J2 (R/a)^2 (3 cos^2 i - 1)]
and the argument of latitude advances at u_dot = omega_dot + M_dot.

Position from (u, RAAN, i) (Vallado Eq. 2-98 with e = 0). The Earth-fixed (ECEF) direction
uses L = RAAN - GMST in place of RAAN: a rotation about z by the sidereal angle.

The elements are *mean* elements (:mod:`sim.mean_elements` converts a scenario's osculating
ones): the rates above come from the mean semi-major axis, the position lies on the mean
orbital radius, a [1 - 3/4 J2 (R/a)^2 (3 cos^2 i - 1)], the orbit average of the first-order
J2 radius (Schaub & Junkins 2018, App. F, at e = 0), which differs from a by up to 5 km.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.constants import J2_EARTH, MU_EARTH_M3_S2, OMEGA_EARTH_RAD_S, R_EARTH_M
from sim.kernels.orbit import common_rate_states, orbit_states
from sim.vec3 import stack3


def mean_motion(a_m: np.ndarray | float) -> np.ndarray:
    """Keplerian mean motion n = sqrt(mu / a^3) [rad/s]."""
    return np.sqrt(MU_EARTH_M3_S2 / np.asarray(a_m, dtype=np.float64) ** 3)


def j2_rates(a_m: np.ndarray, inc_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Secular (RAAN_dot, u_dot) [rad/s] of circular orbits under J2."""
    n = mean_motion(a_m)
    k = J2_EARTH * (R_EARTH_M / np.asarray(a_m)) ** 2
    c = np.cos(inc_rad)
    raan_dot = -1.5 * n * k * c
    omega_dot = 0.75 * n * k * (5 * c * c - 1)
    m_dot = n * (1 + 0.75 * k * (3 * c * c - 1))
    return raan_dot, omega_dot + m_dot


@dataclass(frozen=True)
class CircularOrbits:
    """Orbit parameters of R satellites (arrays of shape (R,)), angles in rad, times in s.

    ``a_m`` is the (mean) semi-major axis: it sets the rates; positions use :attr:`radius_m`.
    """

    a_m: np.ndarray
    inc_rad: np.ndarray
    raan0_rad: np.ndarray
    u0_rad: np.ndarray
    theta0_rad: float  # sidereal angle at the epoch

    @property
    def raan_dot(self) -> np.ndarray:
        return j2_rates(self.a_m, self.inc_rad)[0]

    @property
    def u_dot(self) -> np.ndarray:
        return j2_rates(self.a_m, self.inc_rad)[1]

    @property
    def radius_m(self) -> np.ndarray:
        """Mean orbital radius a [1 - 3/4 J2 (R/a)^2 (3 cos^2 i - 1)] [m] of the mean circular orbit."""
        k = J2_EARTH * (R_EARTH_M / np.asarray(self.a_m)) ** 2
        return self.a_m * (1.0 - 0.75 * k * (3.0 * np.cos(self.inc_rad) ** 2 - 1.0))

    @property
    def period_s(self) -> np.ndarray:
        """Keplerian period 2 pi sqrt(a^3 / mu) [s]."""
        return 2 * np.pi / mean_motion(self.a_m)

    def take(self, rows: np.ndarray) -> CircularOrbits:
        return CircularOrbits(
            self.a_m[rows], self.inc_rad[rows], self.raan0_rad[rows], self.u0_rad[rows], self.theta0_rad
        )

    def params(self) -> OrbitParams:
        raan_dot, u_dot = j2_rates(self.a_m, self.inc_rad)
        return OrbitParams(
            a=self.radius_m,
            ci=np.cos(self.inc_rad),
            si=np.sin(self.inc_rad),
            u0=self.u0_rad,
            ud=u_dot,
            raan0=self.raan0_rad,
            raan_d=raan_dot,
            l0=self.raan0_rad - self.theta0_rad,
            ld=raan_dot - OMEGA_EARTH_RAD_S,
        )


@dataclass(frozen=True)
class OrbitParams:
    """Precomputed per-satellite constants; arrays broadcast against the time arrays given."""

    a: np.ndarray  # orbital radius [m] (CircularOrbits.radius_m)
    ci: np.ndarray
    si: np.ndarray
    u0: np.ndarray
    ud: np.ndarray
    raan0: np.ndarray
    raan_d: np.ndarray
    l0: np.ndarray  # RAAN - GMST at epoch (Earth-fixed node longitude)
    ld: np.ndarray

    def expand(self, ndim: int) -> OrbitParams:
        """View with ``ndim`` trailing singleton axes so parameters broadcast over time grids."""
        shape = (...,) + (None,) * ndim
        return OrbitParams(**{k: np.asarray(v)[shape] for k, v in self.__dict__.items()})


def _unit_from_angles(u, node, ci, si):
    cu, su = np.cos(u), np.sin(u)
    cn, sn = np.cos(node), np.sin(node)
    return np.stack([cu * cn - su * ci * sn, cu * sn + su * ci * cn, su * si], axis=-1), (cu, su, cn, sn)


def eci_unit(p: OrbitParams, t: np.ndarray) -> np.ndarray:
    """Unit position vectors in ECI at times ``t`` (params broadcast against t); (..., 3)."""
    return _unit_from_angles(p.u0 + p.ud * t, p.raan0 + p.raan_d * t, p.ci, p.si)[0]


def eci_state(p: OrbitParams, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and velocity direction (unit) in ECI at times ``t``."""
    u = p.u0 + p.ud * t
    node = p.raan0 + p.raan_d * t
    r_hat, (cu, su, cn, sn) = _unit_from_angles(u, node, p.ci, p.si)
    v_hat = np.stack([-su * cn - cu * p.ci * sn, -su * sn + cu * p.ci * cn, cu * p.si], axis=-1)
    return r_hat * np.asarray(p.a)[..., None], v_hat


def eci_state_components(p: OrbitParams, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit position and unit velocity in ECI, component-first (3, *broadcast(p, t)) (see sim.vec3).

    The same circular-orbit model as :func:`eci_state`: the position is the radial unit vector
    at argument of latitude u and node angle Omega (Vallado Eq. 2-100 with e = 0).
    """
    u = p.u0 + p.ud * t
    node = p.raan0 + p.raan_d * t
    return state_from_angles(np.cos(u), np.sin(u), np.cos(node), np.sin(node), p.ci, p.si)


def state_from_angles(cu, su, cn, sn, ci, si) -> tuple[np.ndarray, np.ndarray]:
    """Unit position and velocity (3, ...) from cos/sin of u and of the node angle, and of the inclination."""
    r_hat = stack3(cu * cn - su * ci * sn, cu * sn + su * ci * cn, su * si)
    v_hat = stack3(-su * cn - cu * ci * sn, -su * sn + cu * ci * cn, cu * si)
    return r_hat, v_hat


class OrbitStates:
    """:func:`eci_state_components` of every satellite at env times, (3, B, N) each, in one compiled pass
    (:func:`sim.kernels.orbit.orbit_states`; equal to the array form to ~1e-16)."""

    def __init__(self, p: OrbitParams) -> None:
        self.p = p
        flat = (p.u0, p.ud, p.raan0, p.raan_d, p.ci, p.si)
        n = max(np.size(v) for v in flat)
        self._args = tuple(np.ascontiguousarray(np.broadcast_to(v, (n,)), dtype=np.float64) for v in flat)

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States at times t (B, 1) for every satellite: (3, B, N) each."""
        t = np.ascontiguousarray(t, dtype=np.float64).reshape(-1)
        shape = (3, t.size, self._args[0].size)
        r_hat, v_hat = np.empty(shape), np.empty(shape)
        orbit_states(*self._args, t, r_hat, v_hat)
        return r_hat, v_hat


class CommonRateStates:
    """:func:`eci_state_components` for satellites sharing u' and Omega' (same altitude and inclination).

    cos/sin of u0 + u' t come from the angle-addition formulas, so the trigonometry runs once per
    env time instead of once per (env, satellite) (equal to the direct form within ~1e-16).
    """

    def __init__(self, p: OrbitParams) -> None:
        self.p = p
        self.ud, self.raan_d = float(p.ud[0]), float(p.raan_d[0])
        self.cu0, self.su0 = np.cos(p.u0), np.sin(p.u0)
        self.cn0, self.sn0 = np.cos(p.raan0), np.sin(p.raan0)
        self.ci, self.si = (
            np.ascontiguousarray(np.broadcast_to(v, self.cu0.shape), dtype=np.float64) for v in (p.ci, p.si)
        )

    @staticmethod
    def applies(p: OrbitParams, duration_s: float = 0.0, tolerance_rad: float = 1e-6) -> bool:
        """True when the rates differ by so little that over ``duration_s`` the angles drift apart
        by at most ``tolerance_rad`` (1e-6 rad: 7 m at 500 km, three orders below the model's
        error against Basilisk); the first satellite's rates are then used for all. A cluster train
        started on one osculating circle has mean semi-major axes a few centimetres apart."""
        spread = max(float(np.ptp(p.ud)), float(np.ptp(p.raan_d))) * max(duration_s, 0.0)
        exact = np.ptp(p.ud) == 0 and np.ptp(p.raan_d) == 0
        return bool(exact or spread <= tolerance_rad)

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States at times t (B, 1) for every satellite: (3, B, N) each (the angle addition and
        :func:`state_from_angles` in one compiled pass, :mod:`sim.kernels.orbit`)."""
        t = np.ascontiguousarray(t, dtype=np.float64).reshape(-1)
        shape = (3, t.size, self.cu0.size)
        r_hat, v_hat = np.empty(shape), np.empty(shape)
        common_rate_states(
            self.cu0, self.su0, self.cn0, self.sn0, self.ci, self.si, self.ud, self.raan_d, t, r_hat, v_hat
        )
        return r_hat, v_hat


def ecef_unit_and_rate(p: OrbitParams, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sub-satellite unit vector in ECEF and its time derivative [1/s] at times ``t``."""
    u = p.u0 + p.ud * t
    node = p.l0 + p.ld * t
    r, (cu, su, cn, sn) = _unit_from_angles(u, node, p.ci, p.si)
    du = np.stack([-su * cn - cu * p.ci * sn, -su * sn + cu * p.ci * cn, cu * p.si], axis=-1)
    dn = np.stack([-r[..., 1], r[..., 0], np.zeros_like(u)], axis=-1)
    return r, du * np.asarray(p.ud)[..., None] + dn * np.asarray(p.ld)[..., None]


def ecef_to_eci(vec_ecef: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    """Rotate Earth-fixed vectors to ECI by the sidereal angle theta (R3(-theta))."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    x, y, z = vec_ecef[..., 0], vec_ecef[..., 1], vec_ecef[..., 2]
    return np.stack([c * x - s * y, s * x + c * y, np.broadcast_to(z, np.broadcast(c, z).shape)], axis=-1)


def ecef_to_eci_components(vec_ecef: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    """:func:`ecef_to_eci` for component-first vectors (3, *S)."""
    return rotate_z_components(vec_ecef, np.cos(theta_rad), np.sin(theta_rad))


def rotate_z_components(vec: np.ndarray, cos_theta: np.ndarray, sin_theta: np.ndarray) -> np.ndarray:
    """R3(-theta) applied to component-first vectors (3, *S), from the angle's cosine and sine."""
    c, s = cos_theta, sin_theta
    x, y, z = vec
    return stack3(c * x - s * y, s * x + c * y, z)


def central_angle_rad(a_m: float | np.ndarray, min_elevation_rad: float) -> np.ndarray:
    """Earth central angle of the visibility cone for a minimum elevation (Vallado Eq. 11-7).

    nadir angle eta = asin(R cos(el) / a); lambda = pi/2 - el - eta.
    """
    eta = np.arcsin(R_EARTH_M * np.cos(min_elevation_rad) / np.asarray(a_m))
    return np.pi / 2 - min_elevation_rad - eta


def rotate_orbits(orbits: CircularOrbits, frame: np.ndarray, theta0_rad: float) -> CircularOrbits:
    """The same circular orbits with elements on the axes ``frame`` @ (their axes), (3, 3) DCM.

    Position and orbit normal at the epoch are rotated and the elements read back: inclination
    from the normal, RAAN from its node, argument of latitude from the node to the position.
    ``theta0_rad``: sidereal angle at the epoch in the new frame.
    """
    i, node, u = orbits.inc_rad, orbits.raan0_rad, orbits.u0_rad
    cn, sn, ci, si, cu, su = np.cos(node), np.sin(node), np.cos(i), np.sin(i), np.cos(u), np.sin(u)
    r = np.stack([cn * cu - sn * su * ci, sn * cu + cn * su * ci, su * si])  # (3, R)
    h = np.stack([sn * si, -cn * si, ci])
    r, h = frame @ r, frame @ h
    inc = np.arccos(np.clip(h[2], -1.0, 1.0))
    raan = np.arctan2(h[0], -h[1])
    n_hat = np.stack([np.cos(raan), np.sin(raan), np.zeros_like(raan)])
    m_hat = np.cross(h, n_hat, axis=0)
    u_new = np.arctan2((r * m_hat).sum(0), (r * n_hat).sum(0))
    return CircularOrbits(orbits.a_m, inc, raan % (2 * np.pi), u_new % (2 * np.pi), theta0_rad)
