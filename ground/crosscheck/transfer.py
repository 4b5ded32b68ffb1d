"""Policy transfer: run a policy in our simulator and in BSK-RL on the *same* episodes.

Episode ``e`` uses seed ``seed + e``: our :class:`sim.core.VectorConstellation` draws the
targets and initial state, and the BSK-RL env built by :mod:`ground.crosscheck.bsk_env` is
reset into that very episode. In BSK-RL every satellite's observation is built by the
:mod:`ground.crosscheck.adapter` (BSK-RL state -> our telemetry -> ``interfaces`` encoder),
so a policy sees the same kind of input in both simulators; its action index is passed to
BSK-RL unchanged (``act.Image(K)``, ``Downlink``, ``Desat``, ``Charge`` in our order).

Policies: the rules of :mod:`interfaces.baselines` and policy bundles
(``flight.policy.load_bundle``, one per-satellite actor each), built by the one policy factory
(:func:`ground.policies.policy_factory`); our side plays its episode through the one episode
runner (:func:`sim.rollout.run_episodes`), as eval and the baselines do. Statistics per episode:
return (team reward, failure penalties included), unique captures, failed satellites and
decisions. Both episodes end at the first failure (``team_terminates_on_failure``) or the
time limit. With a supervisor config every proposed action passes the flight supervisor through
the flight decision function (:func:`flight.decision.decide_encoded`), one supervisor per
satellite, in both simulators: ours through :func:`ground.supervised.supervised`, BSK-RL's on the
telemetry the adapter built.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from interfaces.observation import action_mask, encode, get_spec
from sim.config import ConfigError, ScenarioConfig
from sim.rollout import PolicyFactory
from sim.scenarios import get_scenario

if TYPE_CHECKING:
    from flight.config import SupervisorConfig

PolicyFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(obs (N, obs_dim), mask (N, A)) -> actions (N,)."""

STAT_KEYS = ("return", "unique_captures", "failures", "steps")


def make_factory(name: str, seed: int = 0, bundle: Path | None = None) -> PolicyFactory:
    """The factory (:func:`ground.policies.policy_factory`, seeded with ``seed``) of a rule
    (:data:`interfaces.baselines.RULE_NAMES`), ``bundle:PATH``, or ``bundle``
    (needs ``bundle``: a policy-bundle directory). Its policy takes observations with or without
    the env axis, so the same factory plays our episode and, built for that env, BSK-RL's."""
    from ground.policies import parse_policy, policy_factory

    if name == "bundle":
        if bundle is None:
            raise ConfigError("policy 'bundle' needs --bundle DIR")
        name = f"bundle:{bundle}"
    if parse_policy(name)[0] == "checkpoint":
        raise ConfigError(f"policy {name!r}: the cross-check plays rules and bundles (export a checkpoint first)")
    return policy_factory(name, seed=seed)[1]


def run_ours(cfg: ScenarioConfig | str, factory: PolicyFactory, seed: int) -> dict[str, float]:
    """One episode of ``cfg`` in our simulator, the env seeded with ``seed``, played by the one
    episode runner (:func:`sim.rollout.run_episodes`)."""
    from sim.rollout import run_episodes

    result = run_episodes(cfg, factory, 1, seed=seed, num_envs=1)
    return {key: float(result[key][0]) for key in STAT_KEYS}


def run_bsk(bsk, policy: PolicyFn, k: int, spec, supervisor: SupervisorConfig | None = None) -> dict[str, float]:
    """One episode of the (already reset) BSK-RL env, observations through our adapter; with
    ``supervisor``, each satellite's proposal passes its own flight supervisor."""
    from ground.crosscheck.adapter import satellite_telemetry, stack_telemetry

    env = bsk.env
    sats = bsk.satellites
    review = _reviewer(spec, len(sats), supervisor)
    total, steps = 0.0, 0
    while True:
        per_sat = [satellite_telemetry(s, env, k) for s in sats]
        tel = stack_telemetry(per_sat)
        obs, mask = encode(tel, spec), action_mask(tel)
        actions = policy(obs, mask)
        if review is not None:
            actions = review(per_sat, obs, mask, actions)
        live = set(env.agents)
        _, reward, term, trunc, _ = env.step({s.name: int(actions[i]) for i, s in enumerate(sats) if s.name in live})
        total += float(sum(reward.values()))
        steps += 1
        if any(term.values()) or any(trunc.values()) or not env.agents:
            break
    return {
        "return": total,
        "unique_captures": float(len(env.rewarder.data.imaged)),
        "failures": float(sum(not s.is_alive() for s in sats)),
        "steps": float(steps),
    }


def _reviewer(spec, n: int, config: SupervisorConfig | None):
    """``(telemetry per satellite, obs, mask, proposed) -> actions`` through one flight supervisor
    per satellite (None without a config)."""
    if config is None:
        return None
    from flight.decision import decide_encoded
    from flight.supervisor import Supervisor
    from ground.supervised import Proposal

    supervisors = [Supervisor(spec, config) for _ in range(n)]
    proposal = Proposal(spec)

    def review(per_sat, obs: np.ndarray, mask: np.ndarray, proposed: np.ndarray) -> np.ndarray:
        out = np.asarray(proposed, dtype=np.int64).copy()
        for i, tel in enumerate(per_sat):
            proposal.action = int(out[i])
            out[i] = decide_encoded(tel, obs[i], mask[i], proposal, supervisors[i]).verdict.action
        return out

    return review


_ROWS_OF_PROCESS = itertools.count(1)
"""Numbers the rows this process finishes: 1, 2, ..."""


def run_transfer(
    scenario: str,
    policies: list[str],
    episodes: int,
    seed: int = 0,
    bundle: Path | None = None,
    progress: Callable[[str], None] | None = None,
    on_row: Callable[[dict], None] | None = None,
    supervisor: SupervisorConfig | None = None,
) -> list[dict]:
    """Rows {scenario, policy, episodes, seed, ours: {stat: [per episode]}, bsk: {...}, wall_s,
    measured_utc, row_in_process} (``measured_utc``: when the row was finished, ISO 8601;
    ``row_in_process``: 1 for the first row this process measured, 2 for the next, ...: a row measured
    late in one long Basilisk process is told apart from one measured afresh).

    ``supervisor``: pass every action of every policy through the flight supervisor (the row's
    policy label gets ``+supervisor``).

    ``on_row`` is called with each row as soon as it is complete (to save it before the next).
    """
    from ground.crosscheck.bsk_env import EpisodeDraw, build_env
    from sim.core import VectorConstellation

    cfg = get_scenario(scenario)
    spec = get_spec(cfg.observation, cfg.k)
    probe = VectorConstellation(cfg, num_envs=1, seed=seed, autoreset=False)
    bsk = build_env(cfg, probe.orbits_j2000)
    rows = []
    for name in policies:
        row = {
            "scenario": cfg.name,
            "policy": (name if name != "bundle" else f"bundle:{Path(bundle).name}")
            + ("+supervisor" if supervisor is not None else ""),
            "episodes": episodes,
            "seed": seed,
            "ours": {k: [] for k in STAT_KEYS},
            "bsk": {k: [] for k in STAT_KEYS},
            "wall_s": {"ours": 0.0, "bsk": 0.0},
        }
        for e in range(episodes):
            ep_seed = seed + e
            t0 = time.time()
            env = VectorConstellation(cfg, num_envs=1, seed=ep_seed, autoreset=False)
            draw = EpisodeDraw.from_sim(env, 0, seed=ep_seed)
            ours = make_factory(name, seed=ep_seed, bundle=bundle)
            if supervisor is not None:
                from ground.supervised import supervised

                ours = supervised(ours, supervisor)
            res_o = run_ours(cfg, ours, ep_seed)
            t1 = time.time()
            bsk.reset(draw)
            res_b = run_bsk(bsk, make_factory(name, seed=ep_seed, bundle=bundle)(env), cfg.k, spec, supervisor)
            t2 = time.time()
            row["wall_s"]["ours"] += t1 - t0
            row["wall_s"]["bsk"] += t2 - t1
            for key in STAT_KEYS:
                row["ours"][key].append(res_o[key])
                row["bsk"][key].append(res_b[key])
            if progress is not None:
                progress(
                    f"{cfg.name} {row['policy']} episode {e + 1}/{episodes}: return ours {res_o['return']:.1f}"
                    f" / BSK {res_b['return']:.1f} ({t2 - t1:.0f} s in BSK-RL)"
                )
        row["measured_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        row["row_in_process"] = next(_ROWS_OF_PROCESS)
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows
