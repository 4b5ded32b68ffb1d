"""Step phase: power. Solar input over the step, loads, and the battery (SI: J, W, s).

dE/dt = P_solar - P_load. The panel normal is the body -z axis, opposite the imager boresight
(BSK-RL's panel on the anti-boresight face), so its incidence follows the attitude of each
pointing mode; the loads are the bus and wheel base loads plus the active task's instrument,
transmitter or thruster load, plus the wheel motor energy (:mod:`sim.wheels`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sim.kernels import power as kpw

if TYPE_CHECKING:
    from sim.core import VectorConstellation


def solar_energy_j(env: VectorConstellation, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """Energy [J] the panel collects over [t0, t1] (B,) per satellite, (B, N).

    The flux is the 1 AU value scaled to the Sun's distance at the interval midpoint (Basilisk's
    ``simpleSolarPanel``, :func:`sim.ephemeris.solar_flux_scale`). Sun-pointing: full flux once the slew
    has ended. Nadir/target pointing (and sun-pointing
    before its slew ends, taken as nadir): cos(incidence) = max(0, -boresight . s_hat) with the
    pointing frame evaluated at the interval midpoint. Shadow time comes from the eclipse
    windows (exact).
    """
    geo = env._geometry_at(0.5 * (t0 + t1))
    out = np.empty_like(env.slew_dur)
    kpw.solar_energy(
        env.mode, env._mode_ecef, *env._geo_args(geo), t0, t1, env.slew_start, env.slew_dur, env.ecl_start,
        env.ecl_end, env.sat.panel_peak_w, geo.flux_scale.reshape(-1), out,
    )  # fmt: skip
    return out


def load_power_w(env: VectorConstellation) -> np.ndarray:
    """Electrical load [W] of every satellite for its current task (bus + wheel base + task), (B, N)."""
    return env.sat.idle_power_w + env._kind_power[env.task_kind * env.n + env._sat_idx]


def update_battery(
    env: VectorConstellation, alive: np.ndarray, energy_in: np.ndarray, energy_out: np.ndarray
) -> np.ndarray:
    """Charge the battery of the live satellites by energy_in - energy_out [J], clipped to
    [0, capacity]; returns where it ran empty (a failure)."""
    battery = env.battery_j + energy_in - energy_out
    empty = alive & (battery <= 0.0)
    env.battery_j = np.where(alive, np.minimum(np.maximum(battery, 0.0), env.sat.battery_capacity_j), env.battery_j)
    return empty


def sunlit_s(t_a: np.ndarray, t_b: np.ndarray, ecl_start: np.ndarray, ecl_end: np.ndarray) -> np.ndarray:
    """Seconds of [t_a, t_b] (B, N) outside every eclipse window (N, E) (:func:`sim.kernels.power.sunlit`)."""
    t_a, t_b = np.broadcast_arrays(np.asarray(t_a, dtype=np.float64), np.asarray(t_b, dtype=np.float64))
    out = np.empty(t_a.shape)
    kpw.sunlit_rows(
        np.ascontiguousarray(t_a), np.ascontiguousarray(t_b), np.ascontiguousarray(ecl_start, dtype=np.float64),
        np.ascontiguousarray(ecl_end, dtype=np.float64), out,
    )  # fmt: skip
    return out
