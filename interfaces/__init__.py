"""The contract between the simulator, the ground trainers and the flight runtime.

Everything a policy sees or does is defined here once: the action enum
(:mod:`interfaces.actions`), the versioned observation spec and its encoder
(:mod:`interfaces.observation`), the raw telemetry record both sides fill
(:mod:`interfaces.telemetry`), and the MAVLink dialect (:mod:`interfaces.mavlink`).
Only numpy is required.
"""

from interfaces.actions import DEFAULT_K, Action, action_count, action_names
from interfaces.errors import EomarlError, SpecError
from interfaces.observation import (
    DEFAULT_SPEC,
    PAPER18_SPEC,
    ObservationSpec,
    action_mask,
    encode,
    get_spec,
    global_state,
)
from interfaces.telemetry import SatelliteTelemetry

__all__ = [
    "DEFAULT_K",
    "DEFAULT_SPEC",
    "PAPER18_SPEC",
    "Action",
    "EomarlError",
    "ObservationSpec",
    "SatelliteTelemetry",
    "SpecError",
    "action_count",
    "action_mask",
    "action_names",
    "encode",
    "get_spec",
    "global_state",
]
