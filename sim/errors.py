"""The simulator's exceptions (:class:`sim.config.ConfigError` is the base of every input error)."""

from __future__ import annotations

from sim.config import ConfigError


class ScenarioFileError(ConfigError):
    """A targets or stations file referenced by a scenario is missing or has a bad row;
    the message names the file, the row (line or feature number) and the problem."""


__all__ = ["ConfigError", "ScenarioFileError"]
