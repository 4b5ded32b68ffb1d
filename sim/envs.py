"""Gymnasium and PettingZoo views of :class:`sim.core.VectorConstellation` (no physics here).

- :class:`SatelliteEnv` (``sim.make_env``): one satellite, Gymnasium ``Env``; the action mask
  is ``info["action_mask"]``.
- :class:`ConstellationParallelEnv` (``sim.make_parallel_env``): N satellites, PettingZoo
  ``ParallelEnv`` with agents ``sat-0`` .. ``sat-{N-1}``; every agent receives the team
  reward, per-satellite components are in its info.

Observation layout and action enum: :mod:`interfaces.observation`, :mod:`interfaces.actions`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from interfaces.actions import action_names
from interfaces.observation import field_bounds
from sim.config import ConfigError, ScenarioConfig
from sim.core import VectorConstellation
from sim.scenarios import get_scenario


def _obs_space(core: VectorConstellation) -> gym.spaces.Box:
    low, high = field_bounds(core.spec)
    return gym.spaces.Box(low=low, high=high, dtype=np.float32)


class SatelliteEnv(gym.Env):
    """Single-satellite EO tasking (POMDP, paper Sec. II). See the module docstring."""

    metadata = {"render_modes": []}

    def __init__(self, config: ScenarioConfig | str = "single") -> None:
        cfg = get_scenario(config)
        if cfg.num_satellites != 1:
            raise ConfigError(f"SatelliteEnv needs a 1-satellite scenario; {cfg.name!r} has {cfg.num_satellites}")
        self.core = VectorConstellation(cfg, num_envs=1, autoreset=False)
        self.observation_space = _obs_space(self.core)
        self.action_space = gym.spaces.Discrete(self.core.n_actions)
        self.action_names = action_names(self.core.k)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        obs, info = self.core.reset(seed=seed)
        return obs[0, 0], self._info(info)

    def step(self, action):
        obs, reward, term, trunc, info = self.core.step(np.array([[int(action)]]))
        out = self._info(info)
        out["episode"] = {k: float(v[0]) for k, v in info["episode"].items()}
        out["captured"] = bool(info["captured"][0, 0])
        return obs[0, 0], float(reward[0]), bool(term[0]), bool(trunc[0]), out

    @staticmethod
    def _info(info: dict) -> dict:
        return {"action_mask": info["action_mask"][0, 0].copy(), "time_s": float(info["time_s"][0])}


class ConstellationParallelEnv(ParallelEnv):
    """Multi-satellite EO tasking (Dec-POMDP, paper Sec. II). See the module docstring."""

    metadata = {"name": "eomarl_constellation_v1", "render_modes": []}

    def __init__(self, config: ScenarioConfig | str = "cluster") -> None:
        self.core = VectorConstellation(get_scenario(config), num_envs=1, autoreset=False)
        self.possible_agents = [f"sat-{i}" for i in range(self.core.n)]
        self.agents: list[str] = []
        self._obs_space = _obs_space(self.core)
        self._act_space = gym.spaces.Discrete(self.core.n_actions)

    def observation_space(self, agent: str) -> gym.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gym.spaces.Discrete:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (2**31))
        obs, info = self.core.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._per_agent(obs), self._infos(info)

    def step(self, actions: dict):
        act = np.array([[int(actions.get(a, self.core.k + 2)) for a in self.possible_agents]])
        obs, reward, term, trunc, info = self.core.step(act)
        team = float(reward[0])
        observations = self._per_agent(obs)
        rewards = {a: team for a in self.agents}
        terminations = {a: bool(term[0]) for a in self.agents}
        truncations = {a: bool(trunc[0]) for a in self.agents}
        infos = self._infos(info)
        for i, a in enumerate(self.possible_agents):
            if a in infos:
                infos[a]["capture_reward"] = float(info["sat_capture_reward"][0, i])
                infos[a]["failed"] = bool(info["sat_failed"][0, i])
        observations = {a: observations[a] for a in self.agents}
        if term[0] or trunc[0]:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return self.core.global_state()[0]

    def _per_agent(self, obs: np.ndarray) -> dict:
        return {a: obs[0, i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, info: dict) -> dict:
        return {a: {"action_mask": info["action_mask"][0, i].copy()} for i, a in enumerate(self.possible_agents)
                if a in self.agents}


def make_env(name_or_config: ScenarioConfig | str = "single") -> SatelliteEnv:
    """A Gymnasium env of a single-satellite scenario (name, .toml path or config)."""
    return SatelliteEnv(name_or_config)


def make_parallel_env(name_or_config: ScenarioConfig | str = "cluster") -> ConstellationParallelEnv:
    """A PettingZoo ParallelEnv of any scenario (name, .toml path or config)."""
    return ConstellationParallelEnv(name_or_config)
