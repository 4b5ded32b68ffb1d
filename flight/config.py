"""``flight.toml``: the runtime's parameter table (parsed with :mod:`tomllib`, typed, validated).

Every key is optional; a missing file means all defaults. Unknown sections or keys, wrong
types and out-of-range values raise :class:`~flight.errors.ConfigError` naming the key, so
a typo never silently falls back to a default. Times are seconds, fractions are of the
capacity / limit. Example with every default::

    [link]
    system_id = 0                 # our MAVLink system id; 0: sat_id + 1
    component_id = 191            # MAV_COMP_ID_ONBOARD_COMPUTER
    link_id = -1                  # signing link id of our stream; -1: sat_id
    peer_timeout_s = 10.0         # housekeeping stops to a peer silent for this long
    max_peers = 8                 # housekeeping destinations kept (most recent first)
    max_clock_ahead_s = 60.0      # peer signing timestamps further ahead of our clock: refused
    allow_any_address = false     # udpin:0.0.0.0 / udpin:[::] refused unless true
    source_rate_hz = 5000.0       # datagrams/s admitted per source address (token bucket) ...
    source_burst = 1000           # ... with this burst; the rest dropped before any parsing
    total_rate_hz = 2000.0        # datagrams/s admitted from all sources that are not peers yet
    max_sources = 256             # sources with a bucket of their own (least recent forgotten)

    [decision]
    policy_budget_s = 0.020       # policy.decide() slower than this: answer discarded (safe action);
                                  # ~1000x the ONNX actor's p99, so scheduler noise never trips it
    decision_budget_s = 0.005     # datagram received -> command sent; slower: counted overrun only
    telemetry_max_age_s = 2.0     # snapshot older than this (its signing timestamp): stale
    link_timeout_s = 10.0         # no valid snapshot for this long: safe mode (LINK_LOSS)
    assembly_timeout_s = 0.5      # SAT_STATE whose snapshot stays incomplete this long: safe answer
    ack_timeout_s = 0.25          # TASK_COMMAND not acknowledged after this: re-send
    command_retries = 2           # re-sends before the command is given up (ACK_TIMEOUT event)
    max_seq_jump = 65536          # decision_seq more than this ahead of the last answered: refused

    [supervisor]
    battery_rule = true
    battery_min_fraction = 0.10   # stored energy below this fraction of capacity: charge
    wheel_rule = true
    wheel_max_fraction = 0.85     # any |wheel speed| above this fraction of the limit: desaturate
    downlink_rule = true          # downlink only inside a ground-station window
    capture_rule = true           # capture only a slot holding a listed opportunity
    fallback = "charge"           # replacement for a refused capture/downlink: "charge" | "greedy"
    energy_rule = true            # charge unless the battery lasts to the end of the current/next eclipse:
    load_power_w = 11.2           #   always-on load [W] (bus 10 W + three wheels' base 0.4 W each)
    energy_reserve_fraction = 0.05  # kept on top of that energy, fraction of capacity
    wheel_load_fraction = 0.05    #   with |wheel speeds|_2 above this fraction of the limit the measured drain
                                  #   counts too, and above 2 x load_power_w it desaturates (the wheels draw)
    wheel_margin_rule = true      # desaturate unless a slew leaves every wheel below wheel_max_fraction:
    slew_wheel_fraction = 0.13    #   wheel-speed change a slew can add, fraction of the limit
    storage_rule = true           # no capture with less free storage than one image:
    storage_headroom_bits = 2.0e9 #   bits one image needs (the large image of the presets)

    [safe_mode]
    invalid_snapshots_to_safe = 1 # consecutive invalid/incomplete/stale snapshots that enter safe mode
    policy_faults_to_safe = 1     # consecutive policy errors / NaN outputs that enter safe mode
    overruns_to_safe = 3          # consecutive policy-budget overruns that enter safe mode
    recovery_snapshots = 3        # valid snapshots in a row that leave INVALID_TELEMETRY safe mode
    recovery_decisions = 3        # healthy shadow decisions in a row that leave POLICY_FAULT /
                                  # DEADLINE_OVERRUN safe mode (LINK_LOSS leaves on the first
                                  # fresh valid snapshot; GROUND_COMMAND only on ground command)

    [housekeeping]
    heartbeat_period_s = 1.0      # HEARTBEAT + EOMARL_HEALTH rate (1 Hz)
    latency_window = 1000         # decisions the p50/p99 latencies are computed over
    gc_freeze = true              # gc.freeze() after start-up: fewer collector pauses in the loop

    [events]
    log_max_bytes = 1000000       # rotate the JSON-lines log at this size
    log_backups = 3               # rotated files kept (events.jsonl.1 .. .N)
    ring_size = 256               # recent events kept in memory
    burst = 5                     # events of one id sent/logged back to back before throttling
    per_id_rate_hz = 1.0          # then at most this many per second per id (the rest counted)
    bus_min_severity = "INFO"     # less severe events go to the log only, not on the bus

    [bundle]
    trusted_keys = []             # Ed25519 public keys "ed25519:<64 hex>" a policy bundle may be
                                  # signed with (several at once for rotation); none: every bundle
                                  # is refused (see flight.bundle_trust, docs/deploy.md)
    revoked_keys = []             # key ids (16 hex) or full keys refused even if listed above

    [intent]
    enabled = false               # share intents with neighbours over the inter-satellite link
    bind = "127.0.0.1:0"          # our inter-satellite socket HOST:PORT
    neighbours = []               # neighbours' inter-satellite sockets "HOST:PORT" (or the relay's)
    key_file = ""                 # the constellation's inter-satellite signing key (required when enabled)
    claim_grace_s = 150.0         # a neighbour's claim expires this long after its expected capture
    max_senders = 256             # senders whose claims are kept at most

    [files]
    state_file = ""               # "" : no state file (overridden by --state-file)
    event_log = ""                # "" : no JSON-lines log (overridden by --event-log)
    fsync = false                 # fsync the state file on every write (power-loss safety)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flight.errors import ConfigError
from interfaces.mavlink.dialect import Severity


def _range(low: float | None = None, high: float | None = None, *, low_open: bool = False) -> dict:
    return {"low": low, "high": high, "low_open": low_open}


def _choices(*values: str) -> dict:
    return {"choices": values}


@dataclass(frozen=True)
class LinkConfig:
    """MAVLink identity and peer handling."""

    system_id: int = field(default=0, metadata=_range(0, 255))
    """Our MAVLink system id (1..255); 0 means ``sat_id + 1``."""
    component_id: int = field(default=191, metadata=_range(0, 255))
    """Our MAVLink component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)."""
    link_id: int = field(default=-1, metadata=_range(-1, 255))
    """Signing link id of our outgoing stream; -1 means ``sat_id``."""
    peer_timeout_s: float = field(default=10.0, metadata=_range(0.0, low_open=True))
    """A peer silent for this long gets no more HEARTBEAT/HEALTH/EVENT [s]."""
    max_peers: int = field(default=8, metadata=_range(1, 64))
    """At most this many housekeeping destinations (the most recently heard)."""
    max_clock_ahead_s: float = field(default=60.0, metadata=_range(0.0, 86_400.0, low_open=True))
    """A peer signing timestamp further ahead of our wall clock is refused [s] (60 s mirrors
    MAVLink's one-minute window behind it; clocks of genuine peers agree far better)."""
    allow_any_address: bool = False
    """Allow ``udpin`` on a wildcard address (0.0.0.0, ::); off: bind the link's own address."""
    source_rate_hz: float = field(default=5000.0, metadata=_range(0.0, 1e7, low_open=True))
    """Datagrams per second admitted from one source address (10x a lockstep SITL's peak) [1/s]."""
    source_burst: int = field(default=1000, metadata=_range(1, 1_000_000))
    """Token-bucket depth per source [datagrams]."""
    total_rate_hz: float = field(default=2000.0, metadata=_range(0.0, 1e7, low_open=True))
    """Datagrams per second admitted from all sources that have not sent an authenticated frame
    yet, together (floods from many or spoofed addresses; peers are exempt) [1/s]."""
    max_sources: int = field(default=256, metadata=_range(1, 65536))
    """Sources with a bucket of their own; the least recently heard is forgotten first."""

    def identity(self, sat_id: int) -> tuple[int, int, int]:
        """``(system_id, component_id, link_id)`` of satellite ``sat_id`` on the bus.

        Raises:
            ConfigError: ``sat_id`` outside [0, 255], or no system id fits (``sat_id + 1 > 255``).
        """
        if isinstance(sat_id, bool) or not isinstance(sat_id, int) or not 0 <= sat_id <= 255:
            raise ConfigError(f"sat_id must be an integer in [0, 255], got {sat_id!r}")
        system_id = self.system_id or sat_id + 1
        if not 1 <= system_id <= 255:
            raise ConfigError(f"satellite {sat_id} needs an explicit [link] system_id (sat_id + 1 > 255)")
        return system_id, self.component_id, self.link_id if self.link_id >= 0 else sat_id


@dataclass(frozen=True)
class DecisionConfig:
    """Time budgets and timeouts of the decision loop [s]."""

    policy_budget_s: float = field(default=0.020, metadata=_range(0.0, low_open=True))
    decision_budget_s: float = field(default=0.005, metadata=_range(0.0, low_open=True))
    telemetry_max_age_s: float = field(default=2.0, metadata=_range(0.0, low_open=True))
    link_timeout_s: float = field(default=10.0, metadata=_range(0.0, low_open=True))
    assembly_timeout_s: float = field(default=0.5, metadata=_range(0.0, low_open=True))
    ack_timeout_s: float = field(default=0.25, metadata=_range(0.0, low_open=True))
    command_retries: int = field(default=2, metadata=_range(0, 10))
    max_seq_jump: int = field(default=65536, metadata=_range(1, (1 << 31) - 1))
    """A decision_seq further than this ahead of the last answered is refused (``too_far_ahead``):
    one forged or corrupt request cannot push the floor out of reach of the genuine sequence."""


@dataclass(frozen=True)
class SupervisorConfig:
    """Safety rules applied to every action before it is commanded (see :mod:`flight.supervisor`)."""

    battery_rule: bool = True
    battery_min_fraction: float = field(default=0.10, metadata=_range(0.0, 1.0))
    wheel_rule: bool = True
    wheel_max_fraction: float = field(default=0.85, metadata=_range(0.0, 1.0, low_open=True))
    downlink_rule: bool = True
    capture_rule: bool = True
    fallback: str = field(default="charge", metadata=_choices("charge", "greedy"))
    energy_rule: bool = True
    load_power_w: float = field(default=11.2, metadata=_range(0.0))
    energy_reserve_fraction: float = field(default=0.05, metadata=_range(0.0, 1.0))
    wheel_load_fraction: float = field(default=0.05, metadata=_range(0.0, 1.0))
    wheel_margin_rule: bool = True
    slew_wheel_fraction: float = field(default=0.13, metadata=_range(0.0, 1.0))
    storage_rule: bool = True
    storage_headroom_bits: float = field(default=2.0e9, metadata=_range(0.0))


@dataclass(frozen=True)
class SafeModeConfig:
    """When safe mode is entered and left (see :class:`flight.supervisor.SafeMode`)."""

    invalid_snapshots_to_safe: int = field(default=1, metadata=_range(1, 1000))
    policy_faults_to_safe: int = field(default=1, metadata=_range(1, 1000))
    overruns_to_safe: int = field(default=3, metadata=_range(1, 1000))
    recovery_snapshots: int = field(default=3, metadata=_range(1, 1000))
    recovery_decisions: int = field(default=3, metadata=_range(1, 1000))


@dataclass(frozen=True)
class HousekeepingConfig:
    """HEARTBEAT / EOMARL_HEALTH rate and the latency statistics window."""

    heartbeat_period_s: float = field(default=1.0, metadata=_range(0.01, 60.0))
    latency_window: int = field(default=1000, metadata=_range(10, 1_000_000))
    gc_freeze: bool = True


@dataclass(frozen=True)
class EventsConfig:
    """The event log (JSON lines, rotating) and EOMARL_EVENT throttling."""

    log_max_bytes: int = field(default=1_000_000, metadata=_range(4096, 1 << 34))
    log_backups: int = field(default=3, metadata=_range(0, 100))
    ring_size: int = field(default=256, metadata=_range(1, 100_000))
    burst: int = field(default=5, metadata=_range(1, 10_000))
    per_id_rate_hz: float = field(default=1.0, metadata=_range(0.0, 1000.0, low_open=True))
    bus_min_severity: str = field(default="INFO", metadata=_choices(*(s.name for s in Severity)))


@dataclass(frozen=True)
class FilesConfig:
    """Where the state file and event log live ("" = none); the command line overrides them."""

    state_file: str = ""
    event_log: str = ""
    fsync: bool = False


@dataclass(frozen=True)
class BundleConfig:
    """Which keys a policy bundle may be signed with (see :mod:`flight.bundle_trust`)."""

    trusted_keys: tuple[str, ...] = ()
    """Public keys ``ed25519:<64 hex>``; empty: every bundle is refused."""
    revoked_keys: tuple[str, ...] = ()
    """Key ids (16 hex digits) or full public keys refused even if trusted."""

    def trust_store(self):
        """The :class:`flight.bundle_trust.TrustStore` of these keys."""
        from flight.bundle_trust import TrustStore

        return TrustStore.from_strings(self.trusted_keys, self.revoked_keys, where="bundle.trusted_keys")


@dataclass(frozen=True)
class IntentConfig:
    """Intent sharing with neighbours over the inter-satellite link (see :mod:`flight.intent_link`)."""

    enabled: bool = False
    """Send an EOMARL_INTENT after each capture decision and keep the neighbours' claims."""
    bind: str = "127.0.0.1:0"
    """HOST:PORT of our inter-satellite socket (port 0: any free port)."""
    neighbours: tuple[str, ...] = ()
    """HOST:PORT of each neighbour's inter-satellite socket (or of the link relay)."""
    key_file: str = ""
    """The constellation's 32-byte inter-satellite signing key (``eomarl keys``' format, mode 0600)."""
    claim_grace_s: float = field(default=150.0, metadata=_range(0.0, 86_400.0))
    """A claim expires this long after its expected capture time [s]."""
    max_senders: int = field(default=256, metadata=_range(1, 256))
    """Claims kept at most (one per sender); intents of further senders are refused as stale."""


@dataclass(frozen=True)
class FlightConfig:
    """The whole parameter table; ``FlightConfig()`` is the default."""

    link: LinkConfig = field(default_factory=LinkConfig)
    decision: DecisionConfig = field(default_factory=DecisionConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    safe_mode: SafeModeConfig = field(default_factory=SafeModeConfig)
    housekeeping: HousekeepingConfig = field(default_factory=HousekeepingConfig)
    events: EventsConfig = field(default_factory=EventsConfig)
    files: FilesConfig = field(default_factory=FilesConfig)
    bundle: BundleConfig = field(default_factory=BundleConfig)
    intent: IntentConfig = field(default_factory=IntentConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The table as plain data (what the STARTED event records)."""
        return dataclasses.asdict(self)


_SECTION_TYPES = {
    "link": LinkConfig,
    "decision": DecisionConfig,
    "supervisor": SupervisorConfig,
    "safe_mode": SafeModeConfig,
    "housekeeping": HousekeepingConfig,
    "events": EventsConfig,
    "files": FilesConfig,
    "bundle": BundleConfig,
    "intent": IntentConfig,
}


def _check_value(where: str, f: dataclasses.Field, value: Any) -> Any:
    kind: type = type(f.default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where} must be finite, got {value!r}")
    elif kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
    elif kind is tuple:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{where} must be a list of strings, got {value!r}")
        value = tuple(value)
    meta = f.metadata
    if "choices" in meta and value not in meta["choices"]:
        raise ConfigError(f"{where} must be one of {list(meta['choices'])}, got {value!r}")
    low, high = meta.get("low"), meta.get("high")
    if low is not None and (value < low or (meta.get("low_open") and value == low)):
        op = ">" if meta.get("low_open") else ">="
        raise ConfigError(f"{where} must be {op} {low}, got {value!r}")
    if high is not None and value > high:
        raise ConfigError(f"{where} must be <= {high}, got {value!r}")
    return value


def _section(name: str, data: Any, source: str) -> Any:
    cls = _SECTION_TYPES[name]
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: [{name}] must be a table, got {type(data).__name__}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {unknown} in [{name}]; known: {sorted(known)}")
    values = {k: _check_value(f"{source}: {name}.{k}", known[k], v) for k, v in data.items()}
    section = cls(**values)
    if isinstance(section, IntentConfig) and section.enabled and not section.key_file:
        raise ConfigError(f"{source}: [intent] enabled needs key_file (the inter-satellite signing key)")
    if isinstance(section, BundleConfig):
        try:
            section.trust_store()  # every key parses
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    return section


def config_from_dict(data: dict[str, Any], *, source: str = "flight config") -> FlightConfig:
    """Build a validated :class:`FlightConfig` from parsed TOML (``{section: {key: value}}``).

    Raises:
        ConfigError: an unknown section or key, a wrong type or an out-of-range value.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a table of sections, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_SECTION_TYPES))
    if unknown:
        raise ConfigError(f"{source}: unknown section(s) {unknown}; known: {sorted(_SECTION_TYPES)}")
    return FlightConfig(**{name: _section(name, value, source) for name, value in data.items()})


def load_config(path: Path | str | None) -> FlightConfig:
    """Read ``flight.toml`` (None: the defaults).

    Raises:
        ConfigError: the file is missing, unreadable, not TOML, or fails validation.
    """
    if path is None:
        return FlightConfig()
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {path}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None
    return config_from_dict(data, source=str(path))


def replace(config: FlightConfig, **sections: dict[str, Any]) -> FlightConfig:
    """A copy of ``config`` with some keys changed, validated like the file: ``replace(c, decision={...})``.

    Raises:
        ConfigError: as :func:`config_from_dict`.
    """
    merged = config.to_dict()
    for name, values in sections.items():
        if name not in merged:
            raise ConfigError(f"unknown section {name!r}; known: {sorted(merged)}")
        merged[name] = {**merged[name], **values}
    return config_from_dict(merged, source="config override")
