"""Typed errors of the flight runtime. All derive from :class:`interfaces.errors.EomarlError`.

Errors are part of the API: each one says what was expected and what was found. The
command-line entry point maps them to exit codes (see :mod:`flight.__main__`).
"""

from __future__ import annotations

from interfaces.errors import EomarlError


class FlightError(EomarlError):
    """Base class of every error :mod:`flight` raises on purpose."""


class ConfigError(FlightError, ValueError):
    """``flight.toml`` or a command-line option is invalid; the message names the key."""


class StateError(FlightError):
    """The runtime state file cannot be used (another satellite's, unwritable)."""


class StartupError(FlightError):
    """The runtime cannot start (bundle refused, socket cannot be bound, key refused)."""
