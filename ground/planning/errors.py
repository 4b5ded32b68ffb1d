"""Errors of the offline planner and bound."""

from __future__ import annotations

from interfaces.errors import EomarlError


class PlanningError(EomarlError, ValueError):
    """A planning request or input is invalid (bad episode count, time limit, scenario, bound file)."""
