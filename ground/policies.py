"""The one policy factory: every ground path that plays episodes builds its policy here.

A policy is named by a string:

====================  ======================================================================
name                  policy
====================  ======================================================================
``random``            uniform over the valid actions (:mod:`interfaces.baselines`)
``greedy``            the greedy rule
``spread``            the spread rule (satellite k takes the k-th best target of its list)
``resource-greedy``   the resource-aware greedy rule
``bundle:PATH``       a policy bundle (``eomarl export``), one onboard actor per satellite,
                      run with onnxruntime exactly as on board
``checkpoint:RUN``    a training run directory or ``.pt`` file (torch, ``which`` = last|best)
====================  ======================================================================

:func:`policy_factory` turns a name into ``(label, factory)``, ``factory(env) -> PolicyFn`` as
:func:`sim.rollout.run_episodes` wants. With ``supervisor`` set, every proposed action passes
the flight :class:`flight.supervisor.Supervisor` first, through the decision step the flight
runtime uses (raw telemetry -> ``encode`` / ``action_mask`` -> policy -> ``Supervisor.review``),
one satellite at a time, so an in-process evaluation commands what the satellites would.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flight.config import SupervisorConfig
from ground.supervised import supervised
from interfaces.baselines import ALL_RULE_NAMES, INTENT_RULE_NAMES, RULE_CHOICES, rule_policy
from interfaces.observation import ObservationSpec
from sim.config import ConfigError
from sim.core import VectorConstellation
from sim.rollout import PolicyFactory, PolicyFn

POLICY_HELP = f"{RULE_CHOICES} | {' | '.join(INTENT_RULE_NAMES)} (eomarl-v2) | bundle:PATH | checkpoint:RUN"
"""What a ``--policy`` option accepts (the rules of :data:`interfaces.baselines.ALL_RULE_NAMES`, bundles, runs)."""


def parse_policy(name: str) -> tuple[str, str]:
    """``(kind, value)`` of a policy name: ("rule", rule) | ("bundle", path) | ("checkpoint", run)."""
    text = str(name).strip()
    if text in ALL_RULE_NAMES:
        return "rule", text
    kind, sep, value = text.partition(":")
    if sep and kind in ("bundle", "checkpoint") and value:
        return kind, value
    raise ConfigError(f"unknown policy {name!r}; use {POLICY_HELP}")


def bundle_policy(path: Path, spec: ObservationSpec, n: int) -> PolicyFn:
    """The onboard actors of bundle ``path`` for satellites 0..n-1 as one ``(obs, mask) -> actions``.

    Observations (..., n, obs_dim); each satellite's actor decides alone, as on board.
    """
    from flight.policy import load_bundle
    from ground.bundle_signing import ground_trust

    trust = ground_trust()
    actors = [load_bundle(path, sat_id=i, trust=trust) for i in range(n)]
    if actors[0].spec.hash != spec.hash:
        raise ConfigError(
            f"bundle {path} was trained on observation spec {actors[0].spec.name!r}, the scenario uses {spec.name!r}"
        )

    def act(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        obs32, mask_b = np.asarray(obs, np.float32), np.asarray(mask, bool)
        out = np.empty(obs32.shape[:-1], dtype=np.int64)
        for index in np.ndindex(*out.shape):
            out[index] = int(actors[index[-1]].decide(obs32[index], mask_b[index])[0])
        return out

    return act


def _checkpoint_factory(policy, seed: int, deterministic: bool) -> PolicyFactory:
    import torch

    def build(env: VectorConstellation) -> PolicyFn:
        policy.check_compatible(env.spec.hash, env.n)
        gen = torch.Generator().manual_seed(seed)
        return lambda obs, mask: policy.act(obs, mask, deterministic, gen)

    return build


def _named_factory(name, seed: int, deterministic: bool, which: str) -> tuple[str, PolicyFactory]:
    """``(label, factory)`` of a policy name (:func:`parse_policy`)."""
    kind, value = parse_policy(name)
    if kind == "rule":
        return value, lambda env: rule_policy(value, env.spec, seed=seed)
    if kind == "bundle":
        path = Path(value)
        return f"bundle:{path.name}", lambda env: bundle_policy(path, env.spec, env.n)
    from ground.rl.checkpoint import load_policy

    loaded = load_policy(value, which)
    return f"{loaded.algo}:{loaded.path}", _checkpoint_factory(loaded, seed, deterministic)


def policy_factory(
    policy,
    *,
    seed: int = 0,
    deterministic: bool = True,
    which: str = "last",
    supervisor: SupervisorConfig | None = None,
) -> tuple[str, PolicyFactory]:
    """``(label, factory)`` for a policy name (module docstring), a LoadedPolicy or a function.

    Args:
        policy: a name, a :class:`ground.rl.checkpoint.LoadedPolicy`, or ``(obs, mask) -> actions``.
        seed: seeds ``random`` and the sampling of a stochastic checkpoint.
        deterministic: a checkpoint takes its argmax action (else samples).
        which: the checkpoint of a run directory (last | best).
        supervisor: apply the flight supervisor with this config (None: no supervisor).
    """
    if isinstance(policy, str):
        label, factory = _named_factory(policy, seed, deterministic, which)
    else:  # torch is imported here and for checkpoint names only (the cross-check's venv has none)
        from ground.rl.checkpoint import LoadedPolicy

        if isinstance(policy, LoadedPolicy):
            label, factory = f"{policy.algo}:{policy.path}", _checkpoint_factory(policy, seed, deterministic)
        elif callable(policy):
            fn = policy
            label, factory = getattr(policy, "__name__", "callable"), (lambda env: fn)
        else:
            label, factory = _named_factory(policy, seed, deterministic, which)
    if supervisor is None:
        return label, factory
    return f"{label}+supervisor", supervised(factory, supervisor)
