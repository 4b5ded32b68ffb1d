"""Fast, vectorised Earth-observation constellation simulator.

Entry points: :class:`VectorConstellation` (batched core), :func:`make_env` (Gymnasium),
:func:`make_parallel_env` (PettingZoo), :func:`get_scenario` (presets / TOML).
"""

from sim.config import ConfigError, ScenarioConfig, load_config_file, validate_config
from sim.core import VectorConstellation
from sim.envs import ConstellationParallelEnv, SatelliteEnv, make_env, make_parallel_env
from sim.scenarios import get_scenario, scenario_names

__all__ = [
    "ConfigError",
    "ConstellationParallelEnv",
    "SatelliteEnv",
    "ScenarioConfig",
    "VectorConstellation",
    "get_scenario",
    "load_config_file",
    "make_env",
    "make_parallel_env",
    "scenario_names",
    "validate_config",
]
