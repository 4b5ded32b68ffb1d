"""The installed version of eomarl (the ground distribution or the flight-only wheel)."""

from __future__ import annotations

from importlib import metadata

DISTRIBUTIONS = ("eomarl", "eomarl-flight")


def package_version() -> str:
    """Version of the first installed distribution of :data:`DISTRIBUTIONS`; ``"unknown"`` when run from sources."""
    for name in DISTRIBUTIONS:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return "unknown"
