"""Validated scenario configuration: a scenario is data, not code.

All quantities are SI (s, m, rad, J, W, bit) unless a field name says otherwise
(``_deg``, ``_rpm``, ``_wh``, ``_gb``: kept where the paper quotes them so presets read like
its tables; conversion properties give SI values). Values follow the paper's settings (the
paper and its supplement, docs/paper.md) and BSK-RL 1.3.8 / Basilisk 2.12.1 defaults (their
source, docs/fidelity.md).
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from sim.errors import ConfigError

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
WH_TO_J = 3600.0
GB_TO_BITS = 8e9


class _Strict(BaseModel):
    # allow_inf_nan=False: NaN and +-inf are refused in every float field ("Input should be a
    # finite number"), also where TOML spells them ``nan`` / ``inf``
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
PositiveFloat = Annotated[float, Field(gt=0.0)]


def _check_range(value: tuple[float, float], name: str) -> tuple[float, float]:
    lo, hi = value
    if lo > hi:
        raise ValueError(f"{name} must be (low, high) with low <= high, got {value}")
    return value


class SatelliteConfig(_Strict):
    """Spacecraft and subsystem parameters (supplement Table 1, BSK-RL defaults)."""

    battery_capacity_wh: float = Field(400.0, gt=0, description="battery capacity [Wh]")
    initial_battery_fraction: float = Field(1.0, ge=0, le=1)
    panel_area_m2: float = Field(1.0, gt=0)
    panel_efficiency: float = Field(0.2, gt=0, le=1)
    base_power_w: float = Field(10.0, ge=0, description="always-on bus load [W]")
    wheel_base_power_w: float = Field(0.4, ge=0, description="per wheel, always on (Basilisk basePowerNeed) [W]")
    wheel_elec_to_mech_efficiency: float = Field(
        0.5, gt=0, le=1, description="motor efficiency: accelerating a wheel costs (Omega u) / this [-]"
    )
    wheel_mech_to_elec_efficiency: float = Field(
        0.0,
        ge=-1,
        le=1,
        description="braking recovers (Omega u) x this (BSK-RL: 0, nothing); negative: braking costs like accelerating",
    )
    instrument_power_w: float = Field(30.0, ge=0, description="imager on, while capturing [W]")
    transmitter_power_w: float = Field(25.0, ge=0, description="while downlinking [W]")
    desat_power_w: float = Field(80.0, ge=0, description="thrusters while desaturating [W]")
    storage_capacity_gb: float = Field(500.0, gt=0, description="on-board storage [GB = 8e9 bit]")
    initial_storage_fraction: float = Field(0.0, ge=0, le=1)
    image_size: Literal["small", "large"] = "small"
    image_small_bits: float = Field(5e8, gt=0, description="500 Mbit/s instrument x 1 s exposure [bit]")
    image_large_factor: float = Field(4.0, gt=0, description="a large image is this many small ones")
    downlink_rate_bps: float = Field(4.3e6, gt=0, description="transmitter baud rate [bit/s]")
    wheel_limit_rpm: float = Field(6000.0, gt=0, description="failure speed of any wheel [rpm]")
    wheel_spin_inertia_kg_m2: float = Field(0.0796, gt=0, description="HR16 wheel spin inertia")
    inertia_kg_m2: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = Field(
        (82.1, 98.4, 121.0), description="principal moments of inertia [kg m^2]"
    )
    slew_rate_rad_s: float = Field(0.0524, gt=0, description="max body rate while slewing [rad/s]")
    slew_accel_rad_s2: float = Field(1.65e-3, gt=0, description="wheel torque 0.2 N m / 121 kg m^2 [rad/s^2]")
    settle_time_s: float = Field(
        5.0, ge=0, description="settling after a slew before a pointing counts as held (the imager does not wait) [s]"
    )
    imaging_pointing_tolerance_rad: float = Field(
        4.0 * math.atan(0.1),
        ge=0,
        lt=math.pi,
        description="image fires when the pointing error is below this (paper: MRP 0.1 = 22.8 deg)",
    )
    desat_torque_n_m: float = Field(0.4, gt=0, description="thruster momentum-dumping torque [N m]")
    rate_servo_gain_n_m_s: float = Field(
        150.0, ge=0, description="attitude rate-servo gain P (BSK-RL servo_P; 0: no holding limit cycle) [N m s]"
    )
    control_step_s: float = Field(1.0, gt=0, description="attitude flight-software step (BSK-RL sim_rate) [s]")
    rate_servo_integral_gain: float = Field(
        5.0, ge=0, description="rate-servo integral gain Ki (BSK-RL servo_Ki; integral limit 0.2 / Ki) [N m]"
    )
    steering_gain_k1: float = Field(0.25, gt=0, description="MRP steering gain K1 (BSK-RL) [rad/s]")
    steering_gain_k3: float = Field(3.0, ge=0, description="MRP steering gain K3 (BSK-RL) [rad/s]")
    hold_torque_fraction_low: tuple[Fraction, Fraction, Fraction] = Field(
        (0.89, 0.885, 0.755),
        description="mean |u| of the holding limit cycle per body axis, as a fraction of u_max, while the wheels "
        "store little momentum (Basilisk, BSK-RL's spacecraft; docs/fidelity.md) [-]",
    )
    hold_saturation_rpm: tuple[PositiveFloat, PositiveFloat] = Field(
        (3300.0, 3800.0),
        description="wheel-speed-vector norm over which the holding cycle's mean |u| rises to u_max [rpm]",
    )

    @field_validator("hold_saturation_rpm")
    @classmethod
    def _hold_band(cls, value: tuple[float, float]) -> tuple[float, float]:
        return _check_range(value, "hold_saturation_rpm")

    @property
    def battery_capacity_j(self) -> float:
        return self.battery_capacity_wh * WH_TO_J

    @property
    def storage_capacity_bits(self) -> float:
        return self.storage_capacity_gb * GB_TO_BITS

    @property
    def image_bits(self) -> float:
        factor = self.image_large_factor if self.image_size == "large" else 1.0
        return self.image_small_bits * factor

    @property
    def wheel_limit_rad_s(self) -> float:
        return self.wheel_limit_rpm * RPM_TO_RAD_S

    @property
    def panel_peak_power_w(self) -> float:
        """Panel output [W] facing the Sun at 1 AU (the simulator scales it to the Sun's distance)."""
        return self.panel_area_m2 * self.panel_efficiency * SOLAR_FLUX_W_M2


SOLAR_FLUX_W_M2 = 1361.0  # total solar irradiance at 1 AU (Kopp & Lean 2011)


class OrbitElements(_Strict):
    """Circular orbit elements of one satellite at the epoch."""

    altitude_m: float = Field(500e3, gt=100e3, lt=50000e3)
    inclination_deg: float = Field(50.0, ge=0, le=180)
    raan_deg: float = 0.0
    arg_latitude_deg: float = Field(225.0, description="argument of latitude u = omega + true anomaly")


class ConstellationConfig(_Strict):
    """How satellites are placed: a cluster train, a Walker-delta pattern, or explicit elements."""

    kind: Literal["single", "cluster", "walker", "explicit"] = "single"
    num_satellites: int = Field(1, ge=1, le=64)
    altitude_m: float = Field(500e3, gt=100e3)
    inclination_deg: float = Field(50.0, ge=0, le=180)
    raan_deg: float = 0.0
    arg_latitude_deg: float = 225.0
    cluster_spacing_deg: float = Field(1e-4, ge=0, description="along-track gap, satellite k trails by k x this")
    walker_planes: int = Field(1, ge=1)
    walker_phasing: int = Field(0, ge=0)
    elements: tuple[OrbitElements, ...] = ()

    @model_validator(mode="after")
    def _check(self) -> ConstellationConfig:
        if self.kind == "single" and self.num_satellites != 1:
            raise ValueError("kind 'single' needs num_satellites = 1")
        if self.kind == "walker" and self.num_satellites % self.walker_planes:
            raise ValueError("walker: num_satellites must be a multiple of walker_planes")
        if self.kind == "explicit" and len(self.elements) != self.num_satellites:
            raise ValueError("explicit: give one OrbitElements per satellite")
        if self.kind == "walker" and self.walker_phasing >= self.walker_planes:
            raise ValueError(
                f"walker: walker_phasing must be in 0 .. walker_planes - 1 = {self.walker_planes - 1} "
                f"(Walker i: t/p/f), got {self.walker_phasing}"
            )
        return self


class RandomizationConfig(_Strict):
    """Per-episode randomisation switches (paper Sec. IV 'randomness')."""

    attitude_disturbance: bool = False
    disturbance_torque_std_n_m: float = Field(1e-4, ge=0)
    wheel_speeds: bool = False
    wheel_speed_range_rpm: float = Field(3000.0, ge=0)
    battery: bool = False
    battery_range: tuple[Fraction, Fraction] = Field((0.4, 0.8), description="initial charge, fraction of capacity")
    storage: bool = False
    storage_range: tuple[Fraction, Fraction] = Field((0.2, 0.8), description="initial fill, fraction of capacity")

    @field_validator("battery_range", "storage_range")
    @classmethod
    def _ordered(cls, value: tuple[float, float], info) -> tuple[float, float]:
        return _check_range(value, info.field_name)


class TargetSite(_Strict):
    """One fixed imaging target on the simulator's spherical Earth."""

    lat_deg: float = Field(ge=-90, le=90, allow_inf_nan=False, description="latitude [deg]")
    lon_deg: float = Field(ge=-180, le=180, allow_inf_nan=False, description="longitude [deg], east positive")
    priority: float = Field(1.0, ge=0, le=1, allow_inf_nan=False, description="reward of its first capture")


class GroundStation(_Strict):
    """One downlink ground station (visible above ``station_min_elevation_deg``)."""

    name: str = Field(min_length=1)
    lat_deg: float = Field(ge=-90, le=90, allow_inf_nan=False, description="latitude [deg]")
    lon_deg: float = Field(ge=-180, le=180, allow_inf_nan=False, description="longitude [deg], east positive")
    altitude_m: float = Field(0.0, allow_inf_nan=False, description="[m]; informational (access uses the sphere)")


class IslConfig(_Strict):
    """Inter-satellite link carrying intent broadcasts (used when ``observation = "eomarl-v2"``).

    A message reaches a neighbour in line of sight (the straight path stays above
    ``min_grazing_altitude_m``) within ``range_m``, ``latency_s`` after it was sent, unless it is
    lost (independently per receiver, ``loss_probability``). With ``yield_on_conflict`` a claim
    that beats the receiver's own capture of the same target is a decision event: the receiver
    decides again on the event tick after it arrives. Defaults: docs/intent.md.
    """

    range_m: float = Field(5000e3, gt=0, description="longest link [m] (optical/RF crosslinks: 1000s of km)")
    latency_s: float = Field(0.1, ge=0, le=60, description="send to delivery: light time + processing [s]")
    loss_probability: float = Field(0.0, ge=0, le=1, description="each message to each receiver lost with this")
    min_grazing_altitude_m: float = Field(100e3, ge=0, description="the path stays this far above the surface [m]")
    claim_grace_s: float = Field(150.0, ge=0, description="a claim expires this long after its expected capture [s]")
    yield_on_conflict: bool = Field(
        True,
        description="a satellite whose capture target a winning neighbour claims decides again when the claim arrives",
    )


class RewardConfig(_Strict):
    """The mission objective: what one decision step pays the team (shared by the satellites of an env).

    ``capture_weight`` x the priority of each target imaged for the first time, plus
    ``downlink_weight_per_gb`` x the data delivered to ground stations [per GB = 8e9 bit], plus the
    scenario's ``failure_penalty`` per failed satellite. The defaults (1, 0) are the paper's reward.
    """

    capture_weight: float = Field(1.0, ge=0, description="reward per unit of captured priority [-]")
    downlink_weight_per_gb: float = Field(
        0.0, ge=0, description="reward per GB (8e9 bit) downlinked inside a ground-station window [1/GB]"
    )


class ScenarioConfig(_Strict):
    """A complete scenario: constellation, satellites, targets, stations, episode and reward."""

    name: str = "custom"
    constellation: ConstellationConfig = ConstellationConfig()
    satellite: SatelliteConfig = SatelliteConfig()
    satellite_overrides: tuple[dict, ...] = Field(
        (), description="optional per-satellite field overrides (heterogeneous resources)"
    )
    randomization: RandomizationConfig = RandomizationConfig()
    num_targets: int = Field(2000, ge=1, le=100000)
    k: int = Field(4, ge=1, le=16, description="upcoming-target slots per satellite")
    observation: Literal["eomarl-v1", "eomarl-v2", "paper18"] = "eomarl-v1"
    isl: IslConfig = Field(IslConfig(), description="intent link (eomarl-v2 observations only)")
    imaging_min_elevation_deg: float = Field(45.0, ge=0, lt=90)
    station_min_elevation_deg: float = Field(10.0, ge=0, lt=90)
    stations: Literal["bsk"] | tuple[GroundStation, ...] = Field(
        "bsk", description="'bsk': BSK-RL's 7-station network (sim.stations); or the stations themselves"
    )
    targets: tuple[TargetSite, ...] = Field(
        (),
        description="fixed targets, the same every episode (num_targets = their count); "
        "empty: num_targets drawn uniformly on the sphere each episode",
    )
    episode_duration_s: float = Field(11400.0, gt=0, description="2 x 5700 s (paper's code)")
    fixed_action_duration_s: float = Field(20.0, gt=0, description="downlink/desat/charge duration")
    max_step_duration_s: float = Field(600.0, gt=0)
    event_time_step_s: float = Field(
        1.0, ge=0, description="events happen on this tick, like Basilisk's 1 s integration step (0: continuous)"
    )
    failure_penalty: float = Field(-100.0, le=0, description="reward when a satellite fails (a penalty: <= 0)")
    reward: RewardConfig = Field(RewardConfig(), description="the mission objective's other terms (sim.reward)")
    team_terminates_on_failure: bool = True
    epoch_utc: str = "2024-07-01T00:00:00"

    @field_validator("epoch_utc")
    @classmethod
    def _iso_epoch(cls, value: str) -> str:
        try:
            datetime.fromisoformat(value)
        except ValueError:
            raise ValueError(
                f"epoch_utc must be an ISO-8601 UTC time such as 2024-07-01T00:00:00, got {value!r}"
            ) from None
        return value

    @model_validator(mode="after")
    def _check(self) -> ScenarioConfig:
        n = self.constellation.num_satellites
        if self.satellite_overrides and len(self.satellite_overrides) != n:
            raise ValueError(f"satellite_overrides must have {n} entries (one per satellite)")
        for i, ov in enumerate(self.satellite_overrides):
            try:
                SatelliteConfig.model_validate({**self.satellite.model_dump(), **ov})
            except ValidationError as exc:
                first = exc.errors()[0]
                field = ".".join(str(p) for p in first["loc"])
                raise ValueError(f"satellite_overrides[{i}].{field}: {first['msg']}") from None
        if self.observation == "paper18" and self.k != 4:
            raise ValueError("observation 'paper18' needs k = 4")
        if self.targets and self.num_targets != len(self.targets):
            raise ValueError(
                f"num_targets is {self.num_targets} but {len(self.targets)} targets are given "
                "(leave num_targets out to use the file's count)"
            )
        if not isinstance(self.stations, str) and not self.stations:
            raise ValueError("stations: give at least one ground station, or 'bsk' for the default network")
        rnd = self.randomization
        limit = min(s.wheel_limit_rpm for s in self.satellites())
        if rnd.wheel_speeds and rnd.wheel_speed_range_rpm >= limit:
            raise ValueError(
                f"randomization.wheel_speed_range_rpm ({rnd.wheel_speed_range_rpm:g} rpm) must be below "
                f"satellite.wheel_limit_rpm ({limit:g} rpm): every episode would start failed"
            )
        if self.fixed_action_duration_s > self.max_step_duration_s:
            raise ValueError(
                f"fixed_action_duration_s ({self.fixed_action_duration_s:g} s) must not exceed "
                f"max_step_duration_s ({self.max_step_duration_s:g} s)"
            )
        return self

    @model_validator(mode="before")
    @classmethod
    def _count_targets(cls, data):
        if isinstance(data, dict) and data.get("targets") and "num_targets" not in data:
            data = {**data, "num_targets": len(data["targets"])}
        return data

    @property
    def num_satellites(self) -> int:
        return self.constellation.num_satellites

    def satellites(self) -> list[SatelliteConfig]:
        """Per-satellite configs after applying overrides."""
        if not self.satellite_overrides:
            return [self.satellite] * self.num_satellites
        base = self.satellite.model_dump()
        return [SatelliteConfig.model_validate({**base, **ov}) for ov in self.satellite_overrides]


def validate_config(data: dict) -> ScenarioConfig:
    """Build a :class:`ScenarioConfig` from plain data, turning pydantic errors into ConfigError."""
    try:
        return ScenarioConfig.model_validate(data)
    except ValidationError as exc:
        problems = [f"{'.'.join(str(p) for p in e['loc']) or 'scenario'}: {e['msg']}" for e in exc.errors()]
        raise ConfigError("invalid scenario config: " + "; ".join(problems)) from None
