"""Step phase: reaction wheels. Disturbance and desaturation move the stored momentum; the
momentum the wheels exchange costs motor energy (:mod:`sim.wheel_power`, Basilisk's
ReactionWheelPower as BSK-RL configures it).

The total angular momentum H (inertial) gains the constant disturbance torque and, while
desaturating, loses ``desat_torque`` along -H. The settled wheel speeds (H in the pointing
frame over the spin inertia) are followed from where they were last paid to, which prices the
momentum that tracking, disturbance and desaturation move between the wheels.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sim.attitude import wheel_speeds
from sim.kernels import power as kpw
from sim.vec3 import to_first

if TYPE_CHECKING:
    from sim.core import VectorConstellation


def apply_torques(env: VectorConstellation, alive: np.ndarray, dt: np.ndarray) -> None:
    """Add the disturbance torque over dt (B, 1) [s] and remove the desaturation impulse."""
    kpw.apply_torques(env._h, env._torque, dt.reshape(-1), alive, env.task_kind, env.sat.desat_torque)


def tracking_energy_j(env: VectorConstellation, dt: np.ndarray) -> np.ndarray:
    """Motor energy [J] of moving the settled wheel speeds from where they were paid to, to now, under
    the controller's limit cycle over the step dt (B, 1) [s] (slewing or holding: a slew's wheels are
    torque-saturated too; the slew's own net change is paid when it starts, :mod:`sim.tasking`)."""
    sat = env.sat
    energy = np.empty_like(env.slew_dur)
    kpw.tracking_energy(
        env._att_settled, env._h, env._wheel_ref, dt.reshape(-1), sat.wheel_inertia, sat.hold_torque,
        sat.hold_amplitude, sat.hold_fraction_low, sat.hold_band_rad_s, sat.wheel_e2m, sat.wheel_m2e, energy,
    )  # fmt: skip
    return energy


def over_limit(env: VectorConstellation, alive: np.ndarray) -> np.ndarray:
    """Live satellites with any wheel at or past its speed limit (a failure), (B, N)."""
    return alive & (np.abs(env._wheel).max(0) >= env.sat.wheel_limit_rad_s)


def set_wheel_speeds(env: VectorConstellation, envs: np.ndarray, omega_body: np.ndarray) -> None:
    """Start the satellites of ``envs`` at rest in their current attitude with body-frame wheel
    speeds ``omega_body`` [rad/s], (M, N, 3): store the inertial total momentum they imply
    (H = C^T J_s Omega) and take the motor energy as paid up to them."""
    c0 = env._att[:, :, envs]
    h_body = to_first(omega_body) * env.sat.wheel_inertia
    env._h[:, envs] = c0[0] * h_body[0] + c0[1] * h_body[1] + c0[2] * h_body[2]
    env._wheel[:, envs] = wheel_speeds(c0, env._h[:, envs], 0.0, env._inertia, env.sat.wheel_inertia)
    env._wheel_ref[:, envs] = env._wheel[:, envs]
