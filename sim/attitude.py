"""Attitude: pointing frames, eigen-axis slews and reaction-wheel momentum, vectorised.

Body frame: +z is the imager boresight, the solar panel normal is -z (BSK-RL's default
panel sits opposite the instrument). C denotes the direction-cosine matrix body <- inertial
(rows are the body axes in ECI).

Slew: rest-to-rest eigen-axis manoeuvre through angle theta = acos((tr(C2 C1^T) - 1) / 2)
with a bang-coast-bang rate profile (max rate w, max acceleration alpha): t = 2 sqrt(theta /
alpha) when theta <= w^2 / alpha, else theta / w + w / alpha (Wie, Space Vehicle Dynamics
and Control, Sec. 7.3).

Wheels: with no external torque the total angular momentum
H (inertial) is constant; the wheels hold H_body = C H - I omega_body. Re-pointing moves the
same stored momentum between wheels, a slew adds -I omega, disturbance torque adds to H and
thrusters (desaturation) remove it. Wheel speed Omega = H_wheel / J_s per axis.
"""

from __future__ import annotations

import numpy as np

from sim.kernels import pointing as kp
from sim.kernels import slew
from sim.vec3 import cross, dot, matvec, norm

NADIR, TARGET, SUN, HILL = kp.NADIR, kp.TARGET, kp.SUN, kp.HILL
"""Pointing modes (defined once, in the compiled pointing kernels): boresight to nadir (the initial
attitude), to a ground target, away from the Sun (panel on Sun), or the Hill frame (body x radial,
y along-track, z = imager along the orbit normal): BSK-RL's downlink attitude
(``fsw.BasicFSWModel.NadirPointTask``, Basilisk's ``hillPoint``)."""

# Layout: component-first (sim.vec3): vectors (3, *S), DCMs (3, 3, *S) with C[i] = body axis i.


def pointing_frame(boresight: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """DCM body <- inertial with +z along ``boresight`` and +x toward ``reference``, (3, 3, *S).

    Falls back to a fixed inertial axis when the two are (nearly) parallel (:func:`sim.kernels.pointing.frame`
    per column, the two broadcast against each other).
    """
    batch = np.broadcast_shapes(np.shape(boresight)[1:], np.shape(reference)[1:])
    out = np.empty((3, 3, *batch))
    kp.frame_columns(_flat(boresight, (3,), batch), _flat(reference, (3,), batch), out.reshape(3, 3, -1))
    return out


def rotation_angle_axis(c_from: np.ndarray, c_to: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal rotation angle [rad] and unit eigen-axis (body components) from c_from to c_to.

    theta = atan2(|v|, tr R - 1) with |v| = 2 sin(theta) and tr R - 1 = 2 cos(theta) (Schaub &
    Junkins Eq. 3.33): accurate near 0, where acos((tr R - 1) / 2) has ~1e-8 rad of rounding noise
    (which would make a satellite already on its pointing "slew" by noise).
    Trace and axial vector (R23 - R32, R31 - R13, R12 - R21) of R = C2 C1^T from
    :func:`sim.kernels.pointing.relative_rotation` per column; the kernels' atan2 (:func:`sim.kernels.pointing.atan2`).
    """
    batch = np.broadcast_shapes(np.shape(c_from)[2:], np.shape(c_to)[2:])
    trace_m1, v = np.empty(batch), np.empty((3, *batch))
    kp.rotation_columns(
        _flat(c_from, (3, 3), batch), _flat(c_to, (3, 3), batch), trace_m1.reshape(-1), v.reshape(3, -1)
    )
    length = norm(v)
    return kp.atan2(length, trace_m1), v / np.maximum(length, 1e-300)


def _flat(a: np.ndarray, components: tuple[int, ...], batch: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to (*components, *batch) as a contiguous float64 array (*components, prod(batch))."""
    full = np.broadcast_to(np.asarray(a, dtype=np.float64), (*components, *batch))
    return np.ascontiguousarray(full.reshape(*components, -1))


def interpolate_attitude(c_from: np.ndarray, c_to: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Attitude a ``fraction`` of the way along the eigen-axis rotation from c_from to c_to.

    The partial rotation through phi about the unit axis a is
    R(phi) = cos(phi) I + (1 - cos(phi)) a a^T - sin(phi) [a x] (Schaub & Junkins Eq. 3.60);
    the result is R(phi) C_from (:func:`sim.kernels.pointing.partial_rotation` per column), c_to from
    fraction 1 on and c_from for a rotation below 1e-9 rad.
    """
    theta, a = rotation_angle_axis(c_from, c_to)
    batch = np.broadcast_shapes(theta.shape, np.shape(fraction))
    out = np.empty((3, 3, *batch))
    kp.interpolate_columns(
        _flat(c_from, (3, 3), batch),
        _flat(c_to, (3, 3), batch),
        _flat(fraction, (), batch),
        _flat(theta, (), batch),
        _flat(a, (3,), batch),
        out.reshape(3, 3, -1),
    )
    return out


def slew_time_s(theta: np.ndarray, max_rate: float | np.ndarray, max_accel: float | np.ndarray) -> np.ndarray:
    """Rest-to-rest slew time [s] for angle ``theta`` [rad], bang-coast-bang profile
    (:func:`sim.kernels.slew.slew_time` elementwise)."""
    return slew.slew_time_ufunc(theta, max_rate, max_accel)


def momentum_transfer_time_s(
    h_from: np.ndarray, axis: np.ndarray, theta: np.ndarray, torque_limit: np.ndarray | float
) -> np.ndarray:
    """Least time [s] the wheels need to re-point stored momentum through an eigen-axis slew, (*S).

    While the body turns by phi about the unit body axis e, the total momentum stays fixed in
    inertial space, so its body components follow h(phi) = h_par + cos(phi) h_perp - sin(phi) (e x h)
    from ``h_from`` [N m s] (3, *S) (Euler's equation with wheels, I w' + w x (I w + h) = -h'; Wie,
    Space Vehicle Dynamics and Control, Sec. 7.3), and each wheel, at most at ``torque_limit`` [N m],
    must follow its component's whole excursion over [0, theta] (theta <= pi: at most one turning
    point inside): the time is the largest total variation over u_max. With resting wheels this is 0;
    from (3000, -3000, 3000) rpm Basilisk's torque-saturated first sun slew takes ~100 s where the
    bang-coast-bang alone says ~35 s. A lower bound: where it binds, the simulator integrates the
    saturated steering loop instead (:mod:`sim.kernels.steering`, often 2-4 x longer).
    """
    par = dot(axis, h_from) * axis
    perp = h_from - par
    side = -cross(axis, h_from)
    # each component's excursion, through its turning point where one lies inside (sim.kernels.slew.excursion)
    variation = slew.excursion_ufunc(perp, side, theta, np.cos(theta), np.sin(theta))
    return variation.max(0) / np.asarray(torque_limit)


def momentum_transfer_time_reference_s(
    h_from: np.ndarray, axis: np.ndarray, theta: np.ndarray, torque_limit: np.ndarray | float
) -> np.ndarray:
    """:func:`momentum_transfer_time_s` evaluated at every turning point (the reference form tests compare to)."""
    par = dot(axis, h_from) * axis
    perp = h_from - par
    side = -cross(axis, h_from)

    def at(phi):
        return np.cos(phi) * perp + np.sin(phi) * side

    start, end = perp, at(theta)
    peak = np.arctan2(side, perp) % (2.0 * np.pi)
    variation = np.abs(end - start)
    for turn in (peak, (peak + np.pi) % (2.0 * np.pi)):
        mid = at(turn)
        inside = (turn > 0.0) & (turn < theta)
        variation = np.where(inside, np.abs(mid - start) + np.abs(end - mid), variation)
    return variation.max(0) / np.asarray(torque_limit)


def time_along_slew_s(
    distance: np.ndarray,
    theta: np.ndarray,
    max_rate: float | np.ndarray,
    max_accel: float | np.ndarray,
    peak_rate: np.ndarray | None = None,
    total_s: np.ndarray | None = None,
) -> np.ndarray:
    """Time [s] at which a rest-to-rest bang-coast-bang slew through ``theta`` [rad] has turned ``distance``.

    Accelerating for t_a = w_p / alpha over d_a = w_p^2 / (2 alpha), coasting at the peak rate w_p,
    braking over the last d_a: t = sqrt(2 s / alpha), t_a + (s - d_a) / w_p, or T - sqrt(2 (theta - s) / alpha).
    ``peak_rate`` / ``total_s``: :func:`peak_slew_rate` and :func:`slew_time_s` of theta where the caller has them.
    """
    peak = peak_slew_rate(theta, max_rate, max_accel) if peak_rate is None else peak_rate
    total = slew_time_s(theta, max_rate, max_accel) if total_s is None else total_s
    return slew.time_along_ufunc(distance, theta, max_rate, max_accel, peak, total)


def image_ready_s(
    theta: np.ndarray,
    tolerance: np.ndarray | float,
    max_rate: np.ndarray | float,
    max_accel: np.ndarray | float,
    transfer_s: np.ndarray | float = 0.0,
    peak_rate: np.ndarray | None = None,
    total_s: np.ndarray | None = None,
) -> np.ndarray:
    """Time [s] after a slew through ``theta`` [rad] starts at which the pointing error is inside ``tolerance``.

    BSK-RL's instrument controller fires on the first tick with the error inside the tolerance (its rate
    gate, 0.1 rad/s, never binds), so the image comes while the slew toward the target still turns, with
    no settling: the bang-coast-bang time to cover theta - tolerance of theta, or, for a slew set by
    re-pointing stored momentum (``transfer_s``, :func:`momentum_transfer_time_s`), that fraction of it.
    0 when theta is already inside the tolerance. ``peak_rate`` / ``total_s``: the bang-coast-bang peak rate
    and time of theta >= 0 where the caller has them (:func:`time_along_slew_s`).
    """
    peak = peak_slew_rate(theta, max_rate, max_accel) if peak_rate is None else peak_rate
    total = slew_time_s(theta, max_rate, max_accel) if total_s is None else total_s
    return slew.image_ready_ufunc(theta, tolerance, max_rate, max_accel, transfer_s, peak, total)


def peak_slew_rate(theta: np.ndarray, max_rate: float | np.ndarray, max_accel: float | np.ndarray) -> np.ndarray:
    """Peak body rate [rad/s] reached in the slew, min(w, sqrt(theta alpha))
    (:func:`sim.kernels.slew.peak_rate` elementwise)."""
    return slew.peak_rate_ufunc(theta, max_rate, max_accel)


def wheel_speeds(
    c_body: np.ndarray,
    h_inertial: np.ndarray,
    body_rate: np.ndarray | float,
    inertia: np.ndarray,
    wheel_inertia: np.ndarray | float,
) -> np.ndarray:
    """Wheel speeds [rad/s] (3, *S): (C H - I omega) / J_s, wheels along the body axes.

    ``inertia``: principal inertia [kg m^2] (3, ...) broadcasting against the batch.
    """
    return (matvec(c_body, h_inertial) - inertia * body_rate) / np.asarray(wheel_inertia)
