"""Attitude: pointing frames, eigen-axis slews and reaction-wheel momentum, vectorised.

Body frame: +z is the imager boresight, the solar panel normal is -z (BSK-RL's default
panel sits opposite the instrument). C denotes the direction-cosine matrix body <- inertial
(rows are the body axes in ECI).

Slew: rest-to-rest eigen-axis manoeuvre through angle theta = acos((tr(C2 C1^T) - 1) / 2)
with a bang-coast-bang rate profile (max rate w, max acceleration alpha): t = 2 sqrt(theta /
alpha) when theta <= w^2 / alpha, else theta / w + w / alpha (Wie, Space Vehicle Dynamics
and Control, Sec. 7.3).

Wheels (../shared/design/sim-notes.md): with no external torque the total angular momentum
H (inertial) is constant; the wheels hold H_body = C H - I omega_body. Re-pointing moves the
same stored momentum between wheels, a slew adds -I omega, disturbance torque adds to H and
thrusters (desaturation) remove it. Wheel speed Omega = H_wheel / J_s per axis.
"""

from __future__ import annotations

import numpy as np

NADIR, TARGET, SUN = 0, 1, 2
"""Pointing modes: boresight to nadir, to a ground target, or away from the Sun (panel on Sun)."""


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def pointing_frame(boresight: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """DCM body <- inertial with +z along ``boresight`` and +x toward ``reference`` (..., 3, 3).

    Falls back to a fixed inertial axis when the two are (nearly) parallel.
    """
    z = _normalize(boresight)
    ref = reference - np.sum(reference * z, axis=-1, keepdims=True) * z
    small = np.linalg.norm(ref, axis=-1, keepdims=True) < 1e-6
    alt = np.where(np.abs(z[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    alt = alt - np.sum(alt * z, axis=-1, keepdims=True) * z
    x = _normalize(np.where(small, alt, ref))
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-2)


def rotation_angle(c_from: np.ndarray, c_to: np.ndarray) -> np.ndarray:
    """Principal rotation angle [rad] between two DCMs (..., 3, 3)."""
    trace = np.einsum("...ij,...ij->...", c_to, c_from)  # tr(C2 C1^T)
    return np.arccos(np.clip(0.5 * (trace - 1.0), -1.0, 1.0))


def interpolate_attitude(c_from: np.ndarray, c_to: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Attitude a ``fraction`` of the way along the eigen-axis rotation from c_from to c_to."""
    theta = rotation_angle(c_from, c_to)
    axis = rotation_axis(c_from, c_to)
    phi = (np.clip(fraction, 0.0, 1.0) * theta)[..., None, None]
    k = np.zeros(axis.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = axis[..., 2], -axis[..., 1]
    k[..., 1, 0], k[..., 1, 2] = -axis[..., 2], axis[..., 0]
    k[..., 2, 0], k[..., 2, 1] = axis[..., 1], -axis[..., 0]
    # DCM for a rotation phi about axis: I - sin(phi) [a x] + (1 - cos(phi)) [a x]^2 (Schaub & Junkins Eq. 3.60)
    eye = np.eye(3)
    step = eye + np.sin(phi) * k + (1 - np.cos(phi)) * (k @ k)
    done = (fraction >= 1.0)[..., None, None] | (theta < 1e-9)[..., None, None]
    return np.where(done, np.where((fraction >= 1.0)[..., None, None], c_to, c_from), step @ c_from)


def slew_time_s(theta: np.ndarray, max_rate: float | np.ndarray, max_accel: float | np.ndarray) -> np.ndarray:
    """Rest-to-rest slew time [s] for angle ``theta`` [rad], bang-coast-bang profile."""
    theta = np.maximum(theta, 0.0)
    triangular = theta <= max_rate**2 / max_accel
    return np.where(triangular, 2.0 * np.sqrt(theta / max_accel), theta / max_rate + max_rate / max_accel)


def peak_slew_rate(theta: np.ndarray, max_rate: float | np.ndarray, max_accel: float | np.ndarray) -> np.ndarray:
    """Peak body rate [rad/s] reached in the slew."""
    return np.minimum(max_rate, np.sqrt(np.maximum(theta, 0.0) * max_accel))


def wheel_speeds(c_body: np.ndarray, h_inertial: np.ndarray, body_rate: np.ndarray,
                 inertia: np.ndarray, wheel_inertia: np.ndarray | float) -> np.ndarray:
    """Wheel speeds [rad/s] (..., 3): (C H - I omega) / J_s, wheels along the body axes."""
    h_body = np.einsum("...ij,...j->...i", c_body, h_inertial)
    return (h_body - inertia * body_rate) / np.asarray(wheel_inertia)[..., None]


def rotation_axis(c_from: np.ndarray, c_to: np.ndarray) -> np.ndarray:
    """Unit eigen-axis (body components, the same in both frames) of the rotation c_from -> c_to."""
    rel = c_to @ np.swapaxes(c_from, -1, -2)
    axis = np.stack([rel[..., 1, 2] - rel[..., 2, 1], rel[..., 2, 0] - rel[..., 0, 2],
                     rel[..., 0, 1] - rel[..., 1, 0]], axis=-1)
    return _normalize(axis)
