"""Raw satellite telemetry: the one record both the simulator and the flight runtime fill.

Every field is a numpy array with the same leading batch shape ``S`` (``()`` for one
satellite on board, ``(B, N)`` in the simulator). Times are absolute mission times in s
since the episode/mission epoch; a window that does not exist is ``+inf``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from interfaces.errors import TelemetryError


@dataclass(frozen=True)
class SatelliteTelemetry:
    """What a satellite knows about itself at a decision time (SI units).

    Shapes: ``S`` is the batch shape, ``K`` the number of opportunity slots.
    """

    battery_charge_j: np.ndarray  # S, stored energy [J]
    battery_capacity_j: np.ndarray  # S, capacity [J] (> 0)
    storage_bits: np.ndarray  # S, data on board [bit]
    storage_capacity_bits: np.ndarray  # S, capacity [bit] (> 0)
    wheel_speed_rad_s: np.ndarray  # S+(3,), reaction-wheel speeds [rad/s]
    wheel_speed_limit_rad_s: np.ndarray  # S, failure speed [rad/s] (> 0)
    target_id: np.ndarray  # S+(K,), int64 target ids, -1 for an empty slot
    target_priority: np.ndarray  # S+(K,), priority in [0, 1]
    target_open_s: np.ndarray  # S+(K,), access window open time [s]
    target_close_s: np.ndarray  # S+(K,), access window close time [s]
    station_open_s: np.ndarray  # S, current/next ground-station window open [s] (inf: none)
    station_close_s: np.ndarray  # S, its close [s]
    eclipse_start_s: np.ndarray  # S, current/next eclipse start [s] (inf: none)
    eclipse_end_s: np.ndarray  # S, its end [s]
    mission_time_s: np.ndarray  # S, now [s]
    mission_duration_s: np.ndarray  # S, episode/mission length [s] (> 0)

    @property
    def k(self) -> int:
        """Number of opportunity slots."""
        return int(np.shape(self.target_id)[-1])

    @property
    def target_valid(self) -> np.ndarray:
        """S+(K,) bool: the slot holds a real opportunity."""
        return np.asarray(self.target_id) >= 0

    def validate(self) -> None:
        """Raise :class:`TelemetryError` naming the first field that is malformed or impossible.

        Checks: no NaN anywhere, capacities and limits strictly positive, charge/storage
        non-negative, priorities in [0, 1], opportunity windows not already closed and
        ordered (open <= close), consistent shapes.
        """
        batch = np.shape(self.battery_charge_j)
        for f in fields(self):
            value = np.asarray(getattr(self, f.name))
            if value.dtype.kind == "f" and np.isnan(value).any():
                raise TelemetryError(f"telemetry field {f.name!r} contains NaN")
            if value.shape[: len(batch)] != batch:
                raise TelemetryError(f"telemetry field {f.name!r} has shape {value.shape}, batch is {batch}")
        for name in ("battery_capacity_j", "storage_capacity_bits", "wheel_speed_limit_rad_s", "mission_duration_s"):
            v = np.asarray(getattr(self, name))
            if not (np.isfinite(v).all() and (v > 0).all()):
                raise TelemetryError(f"telemetry field {name!r} must be finite and > 0, got {v.min()!r}")
        for name in ("battery_charge_j", "storage_bits", "mission_time_s"):
            v = np.asarray(getattr(self, name))
            if not (np.isfinite(v).all() and (v >= 0).all()):
                raise TelemetryError(f"telemetry field {name!r} must be finite and >= 0, got {v.min()!r}")
        if np.shape(self.wheel_speed_rad_s)[-1:] != (3,) or not np.isfinite(self.wheel_speed_rad_s).all():
            raise TelemetryError("telemetry field 'wheel_speed_rad_s' must be 3 finite speeds per satellite")
        valid = self.target_valid
        prio = np.asarray(self.target_priority)
        if ((prio < 0) | (prio > 1))[valid].any():
            raise TelemetryError("telemetry field 'target_priority' must lie in [0, 1]")
        open_s, close_s = np.asarray(self.target_open_s), np.asarray(self.target_close_s)
        if (close_s < open_s)[valid].any():
            raise TelemetryError("a target opportunity closes before it opens")
        now = np.asarray(self.mission_time_s)[..., None]
        if (close_s < now)[valid].any():
            raise TelemetryError("a target opportunity in the list has already closed (time in the past)")
        if (np.asarray(self.station_close_s) < np.asarray(self.station_open_s)).any():
            raise TelemetryError("the ground-station window closes before it opens")
        if (np.asarray(self.eclipse_end_s) < np.asarray(self.eclipse_start_s)).any():
            raise TelemetryError("the eclipse window ends before it starts")
