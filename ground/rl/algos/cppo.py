"""Centralised PPO (CTCE): one policy on the joint observation, one action head per satellite.

The constellation is treated as a single agent whose action is the tuple of N satellite
actions, factorised as pi(a | o) = prod_i pi_i(a_i | o): the PPO ratio is of the *joint*
probability (log-probabilities summed over heads), the entropy is the sum of the heads'
entropies, and one critic values the joint observation. Paper-code defect 3: every head is
a registered submodule (:class:`ground.rl.nets.JointActor`) and so is trained.
"""

from __future__ import annotations

import torch

from ground.rl.algos.base import EnvDims, OnPolicyAlgorithm
from ground.rl.config import TrainConfig
from ground.rl.nets import Critic, JointActor


class CentralisedPPO(OnPolicyAlgorithm):
    name = "cppo"
    centralised = True
    joint_ratio = True

    def __init__(self, dims: EnvDims, cfg: TrainConfig) -> None:
        super().__init__(dims, cfg, value_heads=1)
        self.actor = JointActor(dims.obs_dim, dims.n, dims.n_actions, **self.net_kwargs)
        self.critic = Critic(dims.state_dim, **self.net_kwargs)
        self._actor_learner = self.make_learner(self.actor, cfg.actor_lr)
        self._critic_learner = self.make_learner(self.critic, cfg.critic_lr)

    def logits(self, obs: torch.Tensor, state: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.actor(state, mask)

    def values(self, obs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return self.critic(state)

    def actor_learners(self):
        return [self._actor_learner]

    def critic_learners(self):
        return [self._critic_learner]

    def policy_modules(self):
        return [self.actor]
