"""The safety supervisor: rules every action passes before it is commanded, and the safe-mode machine.

Rules (:meth:`Supervisor.review`), applied in this order to the policy's proposal; the
thresholds are the ``[supervisor]`` table of ``flight.toml`` (:class:`~flight.config.SupervisorConfig`):

=====================  ============================================================  ==================
rule                   fires when                                                    action
=====================  ============================================================  ==================
POLICY_FAULT /         the policy raised, returned NaN or an invalid action, or      charge
POLICY_OVERRUN         exceeded ``policy_budget_s`` (no usable proposal)
SAFE_MODE              the runtime is in safe mode                                   charge (sun-point)
BATTERY_LOW            ``battery_charge_j / battery_capacity_j < battery_min_fraction``  charge
WHEEL_OVERSPEED        ``max |wheel_speed_rad_s| / wheel_speed_limit_rad_s >             desaturate
                       wheel_max_fraction`` (and BATTERY_LOW did not fire)
WHEEL_MARGIN           a slew could push a wheel past ``wheel_max_fraction``:            desaturate
                       ``|wheel_speed_rad_s|_2 / limit + slew_wheel_fraction >``
                       ``wheel_max_fraction`` (and BATTERY_LOW did not fire)
ENERGY_RESERVE         the battery would not last to the end of the current or next     charge (desaturate
                       eclipse at the present load: ``battery_charge_j <``               when the wheels
                       ``load x (end - max(now, start)) +``                              draw, see below)
                       ``energy_reserve_fraction x capacity`` (and no wheel rule fired)
STORAGE_HEADROOM       a capture with less than ``storage_headroom_bits`` free          downlink in a
                                                                                         window, else charge
DOWNLINK_NO_WINDOW     downlink outside the ground-station window                    fallback
CAPTURE_NOT_LISTED     capture of a slot holding no listed opportunity               fallback
MASKED                 any other action the action mask forbids (or out of range)    fallback
=====================  ============================================================  ==================

The look-ahead rules read only telemetry. ENERGY_RESERVE: in sunlight the satellite can
still charge before the eclipse, so what must be stored is the eclipse's own energy (from its
start, or from now inside it, to its end, or to the mission end if that comes first) at the
present load, plus a reserve; in eclipse charge is the lowest-load action. The present load is
the always-on load (bus plus wheel base power, ``load_power_w``); while the wheel-speed norm is
above ``wheel_load_fraction`` of the limit it is the larger of that and the net drain measured
from the last two snapshots (battery charge drop / time between them): with fast wheels the
motors' share of the load (momentum moved between wheels as the body turns) can be tens of
times the base load, and telemetry shows it only as that drop. When the measured drain then
exceeds EXCESS_LOAD_FACTOR x ``load_power_w``, the rule desaturates instead of charging (motor
power grows with wheel speed; dumping momentum is what lowers it). Slow wheels ignore the
measurement, so a jump in the battery reading alone does not override the policy. The default
threshold, 5 % of the limit (31 rad/s), is where the attitude controller's holding limit cycle
(about 0.4 W per rad/s of summed wheel speed at the 0.2 N m torque limit and 50 % motor
efficiency) starts to cost as much as the base load: a satellite that starts an eclipse with its
wheels at 10 % of the limit pays ~35 W for holding alone, three times the base load.

WHEEL_MARGIN: a slew re-expresses the stored momentum in the new body axes, so any one wheel
can end up with the whole norm of the three wheel speeds (equal spin inertias), and the slew's
own body rate adds up to ``slew_wheel_fraction`` of the limit (max body inertia x max slew rate
/ wheel spin inertia: 121 kg m^2 x 0.0524 rad/s / 0.0796 kg m^2 = 80 rad/s, 0.13 of 628 rad/s);
the rule fires before that sum reaches the limit. STORAGE_HEADROOM: an image that does not fit
is lost (the imager waits in vain until its window closes).

The fallback is charge (``fallback = "charge"``) or the rule policy of
:func:`interfaces.baselines.greedy_actions` (``"greedy"``), which only picks valid actions.
BATTERY_LOW wins over WHEEL_OVERSPEED: desaturation fires thrusters (80 W), and an empty
battery is as fatal as a saturated wheel. The wheel rule still applies in safe mode
(sun-pointing with a wheel near its limit is not safe). Every rule can be switched off
(``battery_rule``, ``wheel_rule``, ``wheel_margin_rule``, ``energy_rule``, ``storage_rule``,
``downlink_rule``, ``capture_rule``); the safe-mode rule
and the policy-fault rules cannot.

Snapshots that cannot be decided on at all (invalid, stale or incomplete telemetry) are
answered by the runtime with charge directly, under the rules INVALID_TELEMETRY,
STALE_TELEMETRY and INCOMPLETE_SNAPSHOT.

The supervisor works on raw telemetry in SI units (one satellite, batch shape ``()``) so
it can be reused anywhere: an in-process evaluation that must match a SITL mission
decision for decision applies the same :class:`Supervisor` with the same config.

Safe mode (:class:`SafeMode`) is entered for a reason (EOMARL_SAFE_MODE_REASON) and left when
every reason that is active has recovered; see the class docstring for the rules.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from flight.config import SafeModeConfig, SupervisorConfig
from interfaces.actions import Action
from interfaces.baselines import greedy_actions
from interfaces.mavlink.dialect import SafeModeReason
from interfaces.observation import ObservationSpec
from interfaces.telemetry import SatelliteTelemetry

EXCESS_LOAD_FACTOR = 2.0
"""ENERGY_RESERVE desaturates instead of charging when the measured drain exceeds this many times
``load_power_w`` and the wheels spin (``wheel_load_fraction``): what draws is the wheels' motors."""


class Rule(enum.IntEnum):
    """Why the commanded action differs from the policy's (EOMARL_EVENT OVERRIDE ``arg``)."""

    NONE = 0
    SAFE_MODE = 1
    BATTERY_LOW = 2
    WHEEL_OVERSPEED = 3
    DOWNLINK_NO_WINDOW = 4
    CAPTURE_NOT_LISTED = 5
    MASKED = 6
    POLICY_FAULT = 7
    POLICY_OVERRUN = 8
    INVALID_TELEMETRY = 9
    STALE_TELEMETRY = 10
    INCOMPLETE_SNAPSHOT = 11
    ENERGY_RESERVE = 12
    WHEEL_MARGIN = 13
    STORAGE_HEADROOM = 14


@dataclass(frozen=True)
class Verdict:
    """The supervisor's answer for one decision."""

    action: int
    """What will be commanded (spec numbering)."""
    proposed: int | None
    """What the policy chose (None: no usable proposal)."""
    rule: Rule
    """The rule that produced :attr:`action` (NONE: the proposal stands)."""
    fired: tuple[Rule, ...] = ()
    """Every rule that changed the action, in order."""
    detail: str = ""

    @property
    def overridden(self) -> bool:
        """True when the commanded action is not the policy's."""
        return self.proposed is None or self.action != self.proposed


class Supervisor:
    """Applies the safety rules of the module docstring.

    Args:
        spec: the observation spec (K, action numbering, field positions for the greedy fallback).
        config: the ``[supervisor]`` table.
    """

    def __init__(self, spec: ObservationSpec, config: SupervisorConfig | None = None) -> None:
        self.spec = spec
        self.config = config or SupervisorConfig()
        k = spec.k
        self.k = k
        self.n_actions = spec.n_actions
        self.charge = Action.CHARGE.index(k)
        self.desaturate = Action.DESATURATE.index(k)
        self.downlink = Action.DOWNLINK.index(k)
        self._last_energy: tuple[float, float] | None = None  # (mission time s, battery charge J)
        self.measured_load_w = 0.0
        """Net battery drain [W] over the last decision interval (0 before the second snapshot)."""

    def _measure_load(self, tel: SatelliteTelemetry) -> float:
        """Update and return the net drain [W] seen since the previous snapshot (restarts when time goes back)."""
        now, charge = float(tel.mission_time_s), float(tel.battery_charge_j)
        last = self._last_energy
        if last is None or now < last[0]:
            self.measured_load_w = 0.0
        elif now > last[0]:
            self.measured_load_w = (last[1] - charge) / (now - last[0])
        self._last_energy = (now, charge)
        return self.measured_load_w

    # -- measurements (python floats: cheaper than numpy for scalars) ---------

    @staticmethod
    def battery_fraction(tel: SatelliteTelemetry) -> float:
        """Stored energy / capacity (NaN when the telemetry is broken)."""
        cap = float(tel.battery_capacity_j)
        return float(tel.battery_charge_j) / cap if cap > 0 else math.nan

    @staticmethod
    def wheel_fraction(tel: SatelliteTelemetry) -> float:
        """max |wheel speed| / wheel limit (NaN when the telemetry is broken)."""
        limit = float(tel.wheel_speed_limit_rad_s)
        speed = float(np.max(np.abs(tel.wheel_speed_rad_s)))
        return speed / limit if limit > 0 else math.nan

    @staticmethod
    def wheel_after_slew_fraction(tel: SatelliteTelemetry, slew_fraction: float) -> float:
        """Worst wheel speed after a slew / wheel limit: |speeds|_2 / limit + ``slew_fraction``."""
        limit = float(tel.wheel_speed_limit_rad_s)
        w = np.asarray(tel.wheel_speed_rad_s, dtype=np.float64)
        norm = math.sqrt(float(w @ w))
        return norm / limit + slew_fraction if limit > 0 else math.nan

    @staticmethod
    def eclipse_energy_j(tel: SatelliteTelemetry, load_w: float) -> float:
        """Energy [J] to run ``load_w`` [W] from now, or from the next eclipse start, to its end.

        The end is capped at the mission end; no eclipse (infinite times) needs nothing.
        """
        now = float(tel.mission_time_s)
        end = min(float(tel.eclipse_end_s), float(tel.mission_duration_s))
        start = max(float(tel.eclipse_start_s), now)
        if not math.isfinite(end):
            return 0.0
        return load_w * max(end - start, 0.0)

    def _fallback(self, obs: np.ndarray | None, mask: np.ndarray) -> int:
        if self.config.fallback == "greedy" and obs is not None:
            try:
                return int(greedy_actions(obs, mask, self.spec))
            except Exception:
                return self.charge
        return self.charge

    def review(
        self,
        tel: SatelliteTelemetry,
        mask: np.ndarray,
        proposed: int | None,
        *,
        safe_mode: bool = False,
        no_proposal: Rule = Rule.POLICY_FAULT,
        obs: np.ndarray | None = None,
    ) -> Verdict:
        """Check one proposed action against the rules; return what to command.

        Args:
            tel: validated one-satellite telemetry.
            mask: ``interfaces.observation.action_mask(tel)``, shape (K+3,).
            proposed: the policy's action, or None when it gave no usable one.
            safe_mode: the runtime is in safe mode.
            no_proposal: the rule to report when ``proposed`` is None.
            obs: the encoded observation (only needed for the greedy fallback).
        """
        cfg = self.config
        fired: list[Rule] = []
        details: list[str] = []
        if proposed is None:
            action = self.charge
            fired.append(no_proposal)
        else:
            action = int(proposed)
        if safe_mode and action != self.charge:
            action = self.charge
            fired.append(Rule.SAFE_MODE)
        battery_low = False
        if cfg.battery_rule:
            frac = self.battery_fraction(tel)
            if not frac >= cfg.battery_min_fraction:  # NaN counts as low
                battery_low = True
                if action != self.charge:
                    action = self.charge
                    fired.append(Rule.BATTERY_LOW)
                    details.append(f"battery {frac:.3f} < {cfg.battery_min_fraction:g}")
        wheel_fired = False
        if cfg.wheel_rule and not battery_low:
            frac = self.wheel_fraction(tel)
            if not frac <= cfg.wheel_max_fraction:
                wheel_fired = True
                if action != self.desaturate:
                    action = self.desaturate
                    fired.append(Rule.WHEEL_OVERSPEED)
                    details.append(f"wheel {frac:.3f} > {cfg.wheel_max_fraction:g}")
        if cfg.wheel_margin_rule and not battery_low and not wheel_fired:
            frac = self.wheel_after_slew_fraction(tel, cfg.slew_wheel_fraction)
            if not frac <= cfg.wheel_max_fraction:
                wheel_fired = True
                if action != self.desaturate:
                    action = self.desaturate
                    fired.append(Rule.WHEEL_MARGIN)
                    details.append(f"wheel after a slew {frac:.3f} > {cfg.wheel_max_fraction:g}")
        measured = self._measure_load(tel)
        if cfg.energy_rule and not battery_low and not wheel_fired:
            spinning = self.wheel_after_slew_fraction(tel, 0.0) >= cfg.wheel_load_fraction
            load = max(cfg.load_power_w, measured) if spinning else cfg.load_power_w
            need = self.eclipse_energy_j(tel, load) + cfg.energy_reserve_fraction * float(tel.battery_capacity_j)
            have = float(tel.battery_charge_j)
            if not have >= need:
                wheels_draw = spinning and measured > EXCESS_LOAD_FACTOR * cfg.load_power_w
                target = self.desaturate if wheels_draw else self.charge
                if action != target:
                    action = target
                    fired.append(Rule.ENERGY_RESERVE)
                    details.append(f"battery {have:.0f} J < {need:.0f} J to the eclipse end at {load:.1f} W")
        if cfg.storage_rule and 0 <= action < self.k:
            free = float(tel.storage_capacity_bits) - float(tel.storage_bits)
            if not free >= cfg.storage_headroom_bits:
                action = self.downlink if mask[self.downlink] else self.charge
                fired.append(Rule.STORAGE_HEADROOM)
                details.append(f"free storage {free:.3g} bit < {cfg.storage_headroom_bits:.3g}")
        valid = 0 <= action < self.n_actions and bool(mask[action])
        if not valid:
            if action == self.downlink:
                rule = Rule.DOWNLINK_NO_WINDOW if cfg.downlink_rule else None
            elif 0 <= action < self.k:
                rule = Rule.CAPTURE_NOT_LISTED if cfg.capture_rule else None
            else:
                rule = Rule.MASKED
            if rule is not None:
                action = self._fallback(obs, mask)
                fired.append(rule)
        final = fired[-1] if fired and (proposed is None or action != proposed) else Rule.NONE
        return Verdict(action, proposed, final, tuple(fired), "; ".join(details))

    def safe_answer(self, rule: Rule) -> Verdict:
        """The answer to a snapshot that cannot be decided on (invalid, stale, incomplete): charge."""
        return Verdict(self.charge, None, rule, (rule,))


# --------------------------------------------------------------------------- safe mode


@dataclass(frozen=True)
class Transition:
    """A safe-mode change (for events)."""

    entered: bool
    """True: safe mode was entered (or a new reason added); False: it was left."""
    reason: SafeModeReason
    """The reason added (entered) or the last one cleared (left)."""


class SafeMode:
    """Safe mode: entered for reasons, left when every active reason has recovered.

    ==================  ==============================================  ====================================
    reason              entered after                                   cleared after
    ==================  ==============================================  ====================================
    LINK_LOSS           no valid snapshot for ``link_timeout_s``, or    the next fresh, valid snapshot
                        ``invalid_snapshots_to_safe`` stale ones
    INVALID_TELEMETRY   ``invalid_snapshots_to_safe`` consecutive        ``recovery_snapshots`` valid
                        invalid or incomplete snapshots                 snapshots in a row
    POLICY_FAULT        ``policy_faults_to_safe`` consecutive errors    ``recovery_decisions`` healthy
                        / NaN outputs / invalid actions                 shadow decisions in a row
    DEADLINE_OVERRUN    ``overruns_to_safe`` consecutive overruns       ``recovery_decisions`` healthy ones
    GROUND_COMMAND      :meth:`command` (enter)                         :meth:`command` (leave; clears all)
    ==================  ==============================================  ====================================

    In safe mode the policy keeps running in shadow (its output is not commanded) so that
    its recovery can be observed. :attr:`reason` is the most recently added active reason.
    """

    _SNAPSHOT_REASONS = (SafeModeReason.LINK_LOSS, SafeModeReason.INVALID_TELEMETRY)
    _DECISION_REASONS = (SafeModeReason.POLICY_FAULT, SafeModeReason.DEADLINE_OVERRUN)

    def __init__(self, config: SafeModeConfig | None = None, *, restore: SafeModeReason | None = None) -> None:
        self.config = config or SafeModeConfig()
        self._active: dict[SafeModeReason, int] = {}
        self._order: list[SafeModeReason] = []
        self.bad_snapshots = 0
        self.policy_faults = 0
        self.overruns = 0
        self.entries = 0
        self.last_reason = SafeModeReason.NONE
        """The reason of the latest entry (kept after leaving, for HEALTH)."""
        if restore is not None and restore != SafeModeReason.NONE:
            self._add(restore)

    @property
    def active(self) -> bool:
        """True while in safe mode."""
        return bool(self._active)

    @property
    def reason(self) -> SafeModeReason:
        """The most recent active reason (NONE when nominal)."""
        return self._order[-1] if self._order else SafeModeReason.NONE

    @property
    def reasons(self) -> tuple[SafeModeReason, ...]:
        """Every active reason, oldest first."""
        return tuple(self._order)

    def _add(self, reason: SafeModeReason) -> Transition | None:
        if reason in self._active:
            self._active[reason] = 0  # recovery starts over
            return None
        self._active[reason] = 0
        self._order.append(reason)
        self.entries += 1
        self.last_reason = reason
        return Transition(True, reason)

    def _progress(self, reason: SafeModeReason, needed: int) -> Transition | None:
        if reason not in self._active:
            return None
        self._active[reason] += 1
        if self._active[reason] < needed:
            return None
        del self._active[reason]
        self._order.remove(reason)
        return Transition(False, reason)

    # -- snapshot outcomes ------------------------------------------------

    def bad_snapshot(self, reason: SafeModeReason) -> Transition | None:
        """An invalid / incomplete (INVALID_TELEMETRY) or stale (LINK_LOSS) snapshot."""
        self.bad_snapshots += 1
        if SafeModeReason.INVALID_TELEMETRY in self._active:
            self._active[SafeModeReason.INVALID_TELEMETRY] = 0
        if self.bad_snapshots >= self.config.invalid_snapshots_to_safe:
            return self._add(reason)
        return None

    def good_snapshot(self) -> list[Transition]:
        """A fresh, valid snapshot arrived (before the decision on it)."""
        self.bad_snapshots = 0
        out = [
            self._progress(SafeModeReason.LINK_LOSS, 1),
            self._progress(SafeModeReason.INVALID_TELEMETRY, self.config.recovery_snapshots),
        ]
        return [t for t in out if t is not None]

    def link_lost(self) -> Transition | None:
        """No valid snapshot for ``link_timeout_s``."""
        return self._add(SafeModeReason.LINK_LOSS)

    # -- decision outcomes ------------------------------------------------

    def policy_fault(self) -> Transition | None:
        """The policy raised or returned garbage."""
        self.policy_faults += 1
        self.overruns = 0
        if SafeModeReason.POLICY_FAULT in self._active:
            self._active[SafeModeReason.POLICY_FAULT] = 0
        if self.policy_faults >= self.config.policy_faults_to_safe:
            return self._add(SafeModeReason.POLICY_FAULT)
        return None

    def overrun(self) -> Transition | None:
        """The policy exceeded its time budget."""
        self.overruns += 1
        self.policy_faults = 0
        if SafeModeReason.DEADLINE_OVERRUN in self._active:
            self._active[SafeModeReason.DEADLINE_OVERRUN] = 0
        if self.overruns >= self.config.overruns_to_safe:
            return self._add(SafeModeReason.DEADLINE_OVERRUN)
        return None

    def healthy_decision(self) -> list[Transition]:
        """The policy answered in time with a valid action."""
        self.policy_faults = 0
        self.overruns = 0
        n = self.config.recovery_decisions
        out = [self._progress(r, n) for r in self._DECISION_REASONS]
        return [t for t in out if t is not None]

    # -- operator ----------------------------------------------------------

    def command(self, enter: bool) -> list[Transition]:
        """Ground command: enter (GROUND_COMMAND) or leave safe mode (clears every reason)."""
        if enter:
            t = self._add(SafeModeReason.GROUND_COMMAND)
            return [t] if t is not None else []
        out = [Transition(False, r) for r in self._order]
        self._active.clear()
        self._order.clear()
        self.bad_snapshots = self.policy_faults = self.overruns = 0
        return out
