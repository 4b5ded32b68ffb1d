"""The decision function: telemetry -> observation -> policy -> supervisor -> command.

:func:`decide` is the one implementation of a decision, used by the flight runtime and by
every in-process path (the SITL parity reference, the deployment trace recorder, the ground's
supervised evaluation). It touches no socket, file or clock of its own: the runtime injects its
clock and a ``mode_after`` hook through which the safe-mode machine sees the policy's health
before the supervisor reviews the action. :func:`decide_encoded` is the same decision for an
observation and mask already encoded from the telemetry (the simulator encodes a whole batch,
bit for bit as the encoder would), so a batched in-process path need not encode each satellite again.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from flight.supervisor import Rule, Supervisor, Verdict
from interfaces.intent import NeighbourClaims
from interfaces.observation import ObservationSpec, action_mask, encode
from interfaces.telemetry import SatelliteTelemetry


@runtime_checkable
class DecisionPolicy(Protocol):
    """What a decision needs from a policy (``flight.policy.FlightPolicy`` satisfies it).

    ``decide`` gets the float32 observation (obs_dim,) and the bool action mask (K+3,) and
    returns the chosen action (spec numbering) and the logits it came from.
    """

    spec: ObservationSpec

    def decide(self, obs: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray]: ...


class PolicyHealth(enum.Enum):
    """How the policy behaved on one decision."""

    HEALTHY = "healthy"
    FAULT = "fault"
    """It raised, or returned a non-integer / out-of-range action or NaN logits."""
    OVERRUN = "overrun"
    """It answered after ``policy_budget_s``: the answer is discarded."""


@dataclass(frozen=True)
class PolicyReport:
    """How the policy did on one decision (what the safe-mode machine is told)."""

    health: PolicyHealth
    latency_s: float
    """Time ``policy.decide`` took on the injected clock [s]."""
    problem: str | None = None
    """What was wrong with the policy's output (FAULT only)."""
    discarded: int | None = None
    """The action an overrun discarded (OVERRUN only)."""


@dataclass(frozen=True)
class Decision:
    """One decision: what was commanded and why."""

    verdict: Verdict
    """The supervised action (spec numbering), the policy's proposal and the rules that fired."""
    target_id: int
    """The id of the opportunity in the captured slot (-1 for other actions)."""
    obs: np.ndarray
    mask: np.ndarray
    policy: PolicyReport
    logits: np.ndarray | None = None
    """The logits the policy returned with its action (None when it gave no usable answer)."""


def check_output(action: Any, logits: Any, n_actions: int) -> str | None:
    """None when ``(action, logits)`` is a usable policy answer, else what is wrong with it."""
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        return f"action {action!r} is not an integer"
    if not 0 <= int(action) < n_actions:
        return f"action {int(action)} outside [0, {n_actions})"
    arr = np.asarray(logits)
    if arr.dtype.kind not in "fiu":
        return f"logits have dtype {arr.dtype}"
    if arr.dtype.kind == "f" and np.isnan(arr).any():
        return "logits contain NaN"
    return None


def decide(
    tel: SatelliteTelemetry,
    policy: DecisionPolicy,
    supervisor: Supervisor,
    *,
    policy_budget_s: float | None = None,
    mode_after: Callable[[PolicyReport], bool] | None = None,
    clock: Callable[[], float] = time.perf_counter,
    claims: NeighbourClaims | None = None,
) -> Decision:
    """Decide one action for validated one-satellite telemetry.

    Args:
        tel: validated telemetry of the deciding satellite.
        policy: the policy (:class:`DecisionPolicy`).
        supervisor: the safety rules every action passes.
        policy_budget_s: a policy answer slower than this is discarded (None: no budget; the
            in-process paths use None so that a decision never depends on timing) [s].
        mode_after: called with the policy's report; returns whether the satellite is in safe
            mode afterwards (the runtime's safe-mode machine). None: never in safe mode.
        clock: monotonic clock for the policy latency [s].
        claims: the neighbours' intent claims (:mod:`interfaces.intent`), read only by specs with
            claim features (``eomarl-v2``); None: no claim heard.

    Raises:
        EomarlError, ValueError: the telemetry cannot be encoded for the policy's spec.
    """
    obs = encode(tel, policy.spec, claims)
    return decide_encoded(
        tel,
        obs,
        action_mask(tel),
        policy,
        supervisor,
        policy_budget_s=policy_budget_s,
        mode_after=mode_after,
        clock=clock,
    )


def decide_encoded(
    tel: SatelliteTelemetry,
    obs: np.ndarray,
    mask: np.ndarray,
    policy: DecisionPolicy,
    supervisor: Supervisor,
    *,
    policy_budget_s: float | None = None,
    mode_after: Callable[[PolicyReport], bool] | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> Decision:
    """:func:`decide` for ``obs = encode(tel, policy.spec, claims)`` and ``mask = action_mask(tel)``
    computed already (the other arguments as there)."""
    spec = policy.spec
    problem: str | None = None
    action: Any = None
    logits: Any = None
    t0 = clock()
    try:
        action, logits = policy.decide(obs, mask)
        dt = clock() - t0
        problem = check_output(action, logits, spec.n_actions)
    except Exception as exc:
        dt = clock() - t0
        problem = f"raised {type(exc).__name__}: {exc}"
    proposed: int | None = None
    discarded: int | None = None
    no_proposal = Rule.POLICY_FAULT
    if problem is not None:
        health = PolicyHealth.FAULT
    elif policy_budget_s is not None and dt > policy_budget_s:
        health = PolicyHealth.OVERRUN
        no_proposal = Rule.POLICY_OVERRUN
        discarded = int(action)
    else:
        health = PolicyHealth.HEALTHY
        proposed = int(action)
    report = PolicyReport(health, dt, problem, discarded)
    safe_mode = mode_after(report) if mode_after is not None else False
    verdict = supervisor.review(tel, mask, proposed, safe_mode=safe_mode, no_proposal=no_proposal, obs=obs)
    target_id = int(tel.target_id[verdict.action]) if verdict.action < spec.k else -1
    return Decision(verdict, target_id, obs, mask, report, np.asarray(logits) if problem is None else None)


def describe_policy(policy: Any) -> dict[str, Any]:
    """What a policy is, as plain data (type and bundle manifest keys; the STARTED event records it)."""
    manifest = getattr(policy, "manifest", None)
    info: dict[str, Any] = {"type": type(policy).__name__}
    if isinstance(manifest, dict):
        for key in ("kind", "name", "algorithm", "scenario", "format_version", "spec", "source_run"):
            if key in manifest:
                info[key] = manifest[key]
    return info
