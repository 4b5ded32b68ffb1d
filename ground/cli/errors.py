"""Errors of the command line itself."""

from __future__ import annotations

from interfaces.errors import EomarlError


class OptionError(EomarlError, ValueError):
    """A command-line option's value is unusable (bad number, path that cannot be read or written).

    The message names the option and the value, e.g. ``--out /dev/null/x: /dev/null is not a
    directory``.
    """
