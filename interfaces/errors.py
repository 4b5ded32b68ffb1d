"""The error hierarchy every package raises from. Messages say what was expected and what was found."""


class EomarlError(Exception):
    """Base class of every error eomarl raises on purpose."""


class SpecError(EomarlError, ValueError):
    """An observation/action spec, or data claimed to follow one, does not match it."""


class TelemetryError(EomarlError, ValueError):
    """Raw telemetry is malformed or physically impossible (NaN, negative capacity, ...)."""
