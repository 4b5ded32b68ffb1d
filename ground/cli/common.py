"""What every ``eomarl`` command shares: the console and the typed-error-to-exit-code wrapper."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

import typer
from rich.console import Console

from interfaces.errors import EomarlError

console = Console(highlight=False, width=None if sys.stdout.isatty() else 140)


def friendly(interrupted: str | None = None) -> Callable:
    """Decorate a command: an :class:`EomarlError` prints one red line and exits 2 (never a
    traceback); Ctrl-C prints ``interrupted`` (what survived) and exits 130."""

    def wrap(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except EomarlError as exc:
                console.print(f"[bold red]error:[/] {exc}")
                raise typer.Exit(code=2) from None
            except KeyboardInterrupt:
                if interrupted is None:
                    raise
                console.print(f"[yellow]interrupted[/]: {interrupted}")
                raise typer.Exit(code=130) from None

        return wrapper

    return wrap
