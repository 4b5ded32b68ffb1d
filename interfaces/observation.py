"""The versioned observation spec and the one encoder the simulator and the flight runtime share.

Default layout ``eomarl-v1`` (K = 4 gives 22 float32 features per satellite):

======================  ==========================================================  ========
field                   meaning                                                     range
======================  ==========================================================  ========
battery_fraction        stored energy / capacity                                    [0, 1]
storage_fraction        data on board / capacity                                    [0, 1]
wheel_speed_fraction_i  Omega_i / Omega_max for wheels x, y, z                      [-1, 1]
target_k_priority       priority of the k-th upcoming opportunity (0: empty slot)   [0, 1]
target_k_open           (window open - t) / time_scale (empty slot: 2)              [-1, 2]
target_k_close          (window close - t) / time_scale (empty slot: 2)             [-1, 2]
station_open            (next ground-station window open - t) / time_scale          [-1, 2]
station_close           (its close - t) / time_scale                                [-1, 2]
eclipse_start           (next/current eclipse start - t) / time_scale               [-1, 2]
eclipse_end             (its end - t) / time_scale                                  [-1, 2]
time_fraction           t / mission duration                                        [0, 1]
======================  ==========================================================  ========

``eomarl-v2`` (K = 4: 30 features) is eomarl-v1 with two more features per listed target, from
the inter-satellite intent claims (:mod:`interfaces.intent`): ``target_k_claimed`` (1: a
neighbour announced it will image this target, [0, 1]) and ``target_k_claim_capture`` ((the
neighbour's expected capture - t) / time_scale, [-1, 2], 2 where unclaimed).

``paper18`` reproduces the 18-feature layout of the paper's code (storage first, no window
close times for targets, time_scale 5700 s): the paper, Sec. II, and its supplement (docs/paper.md).
The global state for centralised critics is the concatenation of the N local observations.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from interfaces.actions import DEFAULT_K, Action, action_count
from interfaces.errors import SpecError
from interfaces.intent import NeighbourClaims, claim_features
from interfaces.telemetry import SatelliteTelemetry
from interfaces.time_features import TIME_HIGH, TIME_LOW, time_feature


@dataclass(frozen=True)
class ObservationSpec:
    """A named, versioned list of observation features with a stable content hash."""

    name: str
    version: int
    k: int
    time_scale_s: float
    fields: tuple[str, ...]
    description: str = ""
    _index: dict[str, int] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.k < 1:
            raise SpecError(f"observation spec {self.name!r}: K must be >= 1, got {self.k}")
        if self.time_scale_s <= 0:
            raise SpecError(f"observation spec {self.name!r}: time_scale_s must be > 0")
        unknown = [f for f in self.fields if _base_name(f, self.k) is None]
        if unknown:
            raise SpecError(f"observation spec {self.name!r}: unknown fields {unknown}")
        object.__setattr__(self, "_index", {f: i for i, f in enumerate(self.fields)})

    @property
    def obs_dim(self) -> int:
        """Length of one satellite's observation vector."""
        return len(self.fields)

    @property
    def n_actions(self) -> int:
        """Size of the discrete action space (K + 3)."""
        return action_count(self.k)

    def index(self, name: str) -> int:
        """Position of feature ``name`` in the vector; SpecError if the spec lacks it."""
        try:
            return self._index[name]
        except KeyError:
            raise SpecError(f"observation spec {self.name!r} has no field {name!r}") from None

    def to_dict(self) -> dict:
        """Canonical, JSON-serialisable content (what the hash covers)."""
        return {
            "name": self.name,
            "version": self.version,
            "k": self.k,
            "time_scale_s": self.time_scale_s,
            "fields": list(self.fields),
        }

    @property
    def hash(self) -> str:
        """sha256 of the canonical JSON: changes whenever the layout or normalisation does."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()


def _target_fields(k: int, parts: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"target_{i}_{p}" for i in range(k) for p in parts)


_WHEELS = ("wheel_speed_fraction_x", "wheel_speed_fraction_y", "wheel_speed_fraction_z")
_OWN_STATE = ("battery_fraction", "storage_fraction", *_WHEELS)
"""The satellite's own state, before the target slots in the eomarl layouts."""
_WINDOWS_AND_TIME = ("station_open", "station_close", "eclipse_start", "eclipse_end", "time_fraction")
"""Station and eclipse windows and the episode's time, after the target slots in the eomarl layouts."""
_SCALAR_FIELDS = {*_OWN_STATE, *_WINDOWS_AND_TIME}


def _base_name(name: str, k: int) -> str | None:
    if name in _SCALAR_FIELDS:
        return name
    parts = name.split("_", 2)
    if len(parts) == 3 and parts[0] == "target" and parts[1].isdigit() and int(parts[1]) < k:
        if parts[2] in _TARGET_PARTS:
            return name
    return None


_TARGET_PARTS = ("priority", "open", "close", "claimed", "claim_capture")
CLAIM_PARTS = ("claimed", "claim_capture")
"""Per-target features that come from neighbours' intent claims (eomarl-v2)."""


def uses_claims(spec: ObservationSpec) -> bool:
    """The spec has intent-claim features (the simulator then models the inter-satellite link)."""
    return any(f.endswith(("_claimed", "_claim_capture")) for f in spec.fields)


def _slot_spec(k: int, version: int, target_parts: tuple[str, ...], description: str) -> ObservationSpec:
    """The eomarl-v<version> layout for ``k`` opportunity slots with ``target_parts`` per slot."""
    return ObservationSpec(
        name=f"eomarl-v{version}" if k == DEFAULT_K else f"eomarl-v{version}-k{k}",
        version=version,
        k=k,
        time_scale_s=5700.0,
        fields=(*_OWN_STATE, *_target_fields(k, target_parts), *_WINDOWS_AND_TIME),
        description=description,
    )


def default_spec(k: int = DEFAULT_K) -> ObservationSpec:
    """The eomarl-v1 layout for ``k`` opportunity slots (paper Sec. II plus window close times)."""
    return _slot_spec(
        k, 1, ("priority", "open", "close"), "Paper Sec. II observation with target window close times added."
    )


def intent_spec(k: int = DEFAULT_K) -> ObservationSpec:
    """The eomarl-v2 layout: eomarl-v1 plus, per listed target, a neighbour's claim and its capture time."""
    return _slot_spec(
        k,
        2,
        ("priority", "open", "close", *CLAIM_PARTS),
        "eomarl-v1 plus neighbours' intent claims per listed target (inter-satellite link).",
    )


PAPER18_SPEC = ObservationSpec(
    name="paper18",
    version=1,
    k=DEFAULT_K,
    time_scale_s=5700.0,
    fields=(
        "storage_fraction",
        "battery_fraction",
        *_WHEELS,
        "eclipse_start",
        "eclipse_end",
        *_target_fields(DEFAULT_K, ("priority", "open")),
        "station_open",
        "station_close",
        "time_fraction",
    ),
    description="Exact 18-feature layout of the paper's training code.",
)
DEFAULT_SPEC = default_spec(DEFAULT_K)


def get_spec(name: str, k: int = DEFAULT_K) -> ObservationSpec:
    """Look up a spec by name: ``eomarl-v1`` (alias ``default``), ``eomarl-v2`` or ``paper18``."""
    if name in ("default", "eomarl-v1") or name.startswith("eomarl-v1-k"):
        return default_spec(k)
    if name == "eomarl-v2" or name.startswith("eomarl-v2-k"):
        return intent_spec(k)
    if name == "paper18":
        if k != DEFAULT_K:
            raise SpecError(f"the paper18 layout has K=4 target slots, not {k}")
        return PAPER18_SPEC
    raise SpecError(f"unknown observation spec {name!r}; known: eomarl-v1, eomarl-v2, paper18")


def field_bounds(spec: ObservationSpec) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bound of every feature (float32 arrays): :func:`encode` clips to them.

    Fractions lie in [0, 1]; wheel-speed fractions in [-1.5, 1.5] (|x| >= 1 is a failure, so
    values beyond 1 appear only on the failing step); times in [TIME_LOW, TIME_HIGH].
    """
    low, high = [], []
    for f in spec.fields:
        if f.startswith("wheel_speed_fraction"):
            lo, hi = -1.5, 1.5
        elif f.endswith(("_open", "_close", "_start", "_end", "_capture")):
            lo, hi = TIME_LOW, TIME_HIGH
        else:
            lo, hi = 0.0, 1.0
        low.append(lo)
        high.append(hi)
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


@functools.lru_cache(maxsize=32)
def _bounds(spec: ObservationSpec) -> tuple[np.ndarray, np.ndarray]:
    low, high = field_bounds(spec)
    low.setflags(write=False)
    high.setflags(write=False)
    return low, high


def encode(
    tel: SatelliteTelemetry, spec: ObservationSpec = DEFAULT_SPEC, claims: NeighbourClaims | None = None
) -> np.ndarray:
    """Turn raw telemetry (batch shape S) into normalised float32 observations of shape S+(obs_dim,).

    This is the one definition of the observation: the flight runtime calls it; the batched simulator
    writes the same features from its state in a compiled pass that a test holds to this function bit
    for bit (:mod:`sim.kernels.observe`; layouts with claim features call it directly).
    ``claims``: the neighbours' intent claims the receivers hold (batch shape S, see
    :mod:`interfaces.intent`), read only by specs with claim features; ``None`` is "no claim heard"
    (with every intent lost, eomarl-v2 encodes exactly the no-sharing situation).
    """
    if tel.k != spec.k:
        raise SpecError(f"telemetry carries {tel.k} opportunity slots, spec {spec.name!r} expects {spec.k}")
    now = np.asarray(tel.mission_time_s, dtype=np.float64)
    scale = spec.time_scale_s
    valid = tel.target_valid
    wheel = np.asarray(tel.wheel_speed_rad_s) / np.asarray(tel.wheel_speed_limit_rad_s)[..., None]
    columns: dict[str, np.ndarray] = {
        "battery_fraction": np.asarray(tel.battery_charge_j) / np.asarray(tel.battery_capacity_j),
        "storage_fraction": np.asarray(tel.storage_bits) / np.asarray(tel.storage_capacity_bits),
        "wheel_speed_fraction_x": wheel[..., 0],
        "wheel_speed_fraction_y": wheel[..., 1],
        "wheel_speed_fraction_z": wheel[..., 2],
        "station_open": time_feature(tel.station_open_s, now, scale),
        "station_close": time_feature(tel.station_close_s, now, scale),
        "eclipse_start": time_feature(tel.eclipse_start_s, now, scale),
        "eclipse_end": time_feature(tel.eclipse_end_s, now, scale),
        "time_fraction": now / np.asarray(tel.mission_duration_s),
    }
    prio = np.where(valid, tel.target_priority, 0.0)
    t_open = np.where(valid, time_feature(tel.target_open_s, now[..., None], scale), TIME_HIGH)
    t_close = np.where(valid, time_feature(tel.target_close_s, now[..., None], scale), TIME_HIGH)
    for i in range(spec.k):
        columns[f"target_{i}_priority"] = prio[..., i]
        columns[f"target_{i}_open"] = t_open[..., i]
        columns[f"target_{i}_close"] = t_close[..., i]
    if uses_claims(spec):
        claimed, claim_t = claim_features(tel.target_id, now, claims, scale)
        for i in range(spec.k):
            columns[f"target_{i}_claimed"] = claimed[..., i]
            columns[f"target_{i}_claim_capture"] = claim_t[..., i]
    # feature-major buffer: contiguous row writes and clips, one transpose at the end
    buf = np.empty((spec.obs_dim,) + now.shape, dtype=np.float32)
    for j, f in enumerate(spec.fields):
        buf[j] = columns[f]  # float64 -> float32 rounding, as astype
    low, high = _bounds(spec)
    per_field = (spec.obs_dim,) + (1,) * now.ndim
    np.minimum(np.maximum(buf, low.reshape(per_field), out=buf), high.reshape(per_field), out=buf)
    return np.ascontiguousarray(np.moveaxis(buf, 0, -1))


def action_mask(tel: SatelliteTelemetry) -> np.ndarray:
    """Valid actions, S+(K+3,) bool: capture only a listed opportunity, downlink only in access.

    Desaturate and charge are always allowed.
    """
    now = np.asarray(tel.mission_time_s)
    in_access = (np.asarray(tel.station_open_s) <= now) & (now < np.asarray(tel.station_close_s))
    always = np.ones_like(in_access, dtype=bool)
    allowed = {Action.DOWNLINK: in_access, Action.DESATURATE: always, Action.CHARGE: always}
    extra = np.stack([allowed[a] for a in sorted(Action)], axis=-1)
    return np.concatenate([tel.target_valid, extra], axis=-1)


def global_state(obs: np.ndarray) -> np.ndarray:
    """Centralised-critic state from local observations (..., N, obs_dim) -> (..., N * obs_dim).

    The one definition of the joint state (the satellites' observations concatenated in order);
    anything with ``reshape`` and ``shape`` (numpy arrays, torch tensors) keeps its type.
    """
    if not hasattr(obs, "reshape"):
        obs = np.asarray(obs)
    return obs.reshape(*obs.shape[:-2], obs.shape[-2] * obs.shape[-1])
