"""Constellation set-up: per-satellite constants (SI arrays) and the scenario's orbit elements."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.attitude_control import (
    limit_cycle_amplitude_rad_s,
    limit_cycle_period_s,
    limit_cycle_torque_n_m,
    servo_loop_gain,
)
from sim.config import ScenarioConfig
from sim.constants import R_EARTH_M
from sim.orbit import CircularOrbits

SAT_FIELDS = (
    "slew_rate",
    "slew_accel",
    "wheel_torque_limit",
    "settle_s",
    "tolerance_rad",
    "wheel_inertia",
    "wheel_limit_rad_s",
    "wheel_e2m",
    "wheel_m2e",
    "image_bits",
    "storage_capacity_bits",
    "steering_k1",
    "steering_k3",
    "servo_p",
    "servo_ki",
    "control_step_s",
)
"""Per-satellite constants of :meth:`SatelliteArrays.step_constants`, in its row order."""


@dataclass(frozen=True)
class SatelliteArrays:
    """Per-satellite constants, shaped (N,) (or (N, 3)), SI units."""

    battery_capacity_j: np.ndarray
    storage_capacity_bits: np.ndarray
    image_bits: np.ndarray
    downlink_rate_bps: np.ndarray
    wheel_limit_rad_s: np.ndarray
    wheel_inertia: np.ndarray
    inertia: np.ndarray  # (N, 3)
    panel_peak_w: np.ndarray
    idle_power_w: np.ndarray  # bus + every wheel's base load
    kind_power_w: np.ndarray  # (N, 4): extra load per task kind
    wheel_e2m: np.ndarray  # motor efficiency, electrical -> mechanical
    wheel_m2e: np.ndarray  # braking recovery (0: none; < 0: braking costs like accelerating)
    slew_rate: np.ndarray
    slew_accel: np.ndarray
    settle_s: np.ndarray
    tolerance_rad: np.ndarray
    desat_torque: np.ndarray
    wheel_torque_limit: np.ndarray  # slew acceleration x largest inertia [N m] (BSK-RL u_max as we map it)
    hold_torque: np.ndarray  # (N, 3): mean |wheel torque| of the holding limit cycle [N m]
    hold_amplitude: np.ndarray  # (N, 3): the cycle's wheel-speed swing [rad/s]
    hold_fraction_low: np.ndarray  # (N, 3): the cycle's mean |u| / hold_torque with little stored momentum
    hold_band_rad_s: np.ndarray  # (N, 2): wheel-speed norms over which it rises to 1 [rad/s]
    steering_k1: np.ndarray  # MRP steering gains (sim.kernels.steering) [rad/s]
    steering_k3: np.ndarray
    servo_p: np.ndarray  # rate-servo gains: P [N m s], Ki [N m]
    servo_ki: np.ndarray
    control_step_s: np.ndarray  # flight-software step [s]

    def step_constants(self) -> np.ndarray:
        """The constants the task-start kernel reads, (len(SAT_FIELDS), N) float64 (:mod:`sim.kernels.tasking`)."""
        return np.stack([np.asarray(getattr(self, f), dtype=np.float64) for f in SAT_FIELDS])

    def hold_cycle(self) -> tuple[np.ndarray, np.ndarray]:
        """The holding limit cycle's torque [N m] and swing [rad/s] per axis, component-first (3, 1, N)."""
        return self.hold_torque.T[:, None, :], self.hold_amplitude.T[:, None, :]

    @classmethod
    def from_config(cls, cfg: ScenarioConfig) -> SatelliteArrays:
        sats = cfg.satellites()

        def arr(f):
            return np.array([f(s) for s in sats], dtype=np.float64)

        inertia = np.array([s.inertia_kg_m2 for s in sats], dtype=np.float64)
        u_max = arr(lambda s: s.slew_accel_rad_s2) * inertia.max(1)
        step = arr(lambda s: s.control_step_s)
        gain = servo_loop_gain(inertia, arr(lambda s: s.rate_servo_gain_n_m_s), step)
        hold = limit_cycle_torque_n_m(gain, u_max)
        swing = limit_cycle_amplitude_rad_s(
            hold, limit_cycle_period_s(gain, step), arr(lambda s: s.wheel_spin_inertia_kg_m2)
        )
        return cls(
            battery_capacity_j=arr(lambda s: s.battery_capacity_j),
            storage_capacity_bits=arr(lambda s: s.storage_capacity_bits),
            image_bits=arr(lambda s: s.image_bits),
            downlink_rate_bps=arr(lambda s: s.downlink_rate_bps),
            wheel_limit_rad_s=arr(lambda s: s.wheel_limit_rad_s),
            wheel_inertia=arr(lambda s: s.wheel_spin_inertia_kg_m2),
            inertia=inertia,
            panel_peak_w=arr(lambda s: s.panel_peak_power_w),
            idle_power_w=arr(lambda s: s.base_power_w + 3 * s.wheel_base_power_w),
            kind_power_w=np.array(
                [[s.instrument_power_w, s.transmitter_power_w, s.desat_power_w, 0.0] for s in sats], dtype=np.float64
            ),
            wheel_e2m=arr(lambda s: s.wheel_elec_to_mech_efficiency),
            wheel_m2e=arr(lambda s: s.wheel_mech_to_elec_efficiency),
            slew_rate=arr(lambda s: s.slew_rate_rad_s),
            slew_accel=arr(lambda s: s.slew_accel_rad_s2),
            settle_s=arr(lambda s: s.settle_time_s),
            tolerance_rad=arr(lambda s: s.imaging_pointing_tolerance_rad),
            desat_torque=arr(lambda s: s.desat_torque_n_m),
            wheel_torque_limit=u_max,
            hold_torque=hold,
            hold_amplitude=swing,
            hold_fraction_low=np.array([s.hold_torque_fraction_low for s in sats], dtype=np.float64).reshape(-1, 3),
            hold_band_rad_s=np.array([s.hold_saturation_rpm for s in sats], dtype=np.float64).reshape(-1, 2)
            * (2 * np.pi / 60),
            steering_k1=arr(lambda s: s.steering_gain_k1),
            steering_k3=arr(lambda s: s.steering_gain_k3),
            servo_p=arr(lambda s: s.rate_servo_gain_n_m_s),
            servo_ki=arr(lambda s: s.rate_servo_integral_gain),
            control_step_s=step,
        )


def build_orbits(cfg: ScenarioConfig, theta0: float) -> CircularOrbits:
    """Orbit elements of every satellite of the constellation (paper supplement Table 2)."""
    c = cfg.constellation
    n = c.num_satellites
    a = np.full(n, R_EARTH_M + c.altitude_m)
    inc = np.full(n, np.deg2rad(c.inclination_deg))
    k = np.arange(n)
    if c.kind in ("single", "cluster"):
        raan = np.full(n, np.deg2rad(c.raan_deg))
        u = np.deg2rad(c.arg_latitude_deg - k * c.cluster_spacing_deg)  # satellite k trails the leader
    elif c.kind == "walker":  # i: t/p/f (Walker 1984)
        per_plane = n // c.walker_planes
        plane = k // per_plane
        slot = k % per_plane
        raan = np.deg2rad(c.raan_deg + plane * 360.0 / c.walker_planes)
        u = np.deg2rad(c.arg_latitude_deg + slot * 360.0 / per_plane + plane * c.walker_phasing * 360.0 / n)
    else:
        a = np.array([R_EARTH_M + e.altitude_m for e in c.elements])
        inc = np.deg2rad([e.inclination_deg for e in c.elements])
        raan = np.deg2rad([e.raan_deg for e in c.elements])
        u = np.deg2rad([e.arg_latitude_deg for e in c.elements])
    return CircularOrbits(a, inc, np.asarray(raan, float), np.asarray(u, float), theta0)
