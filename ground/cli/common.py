"""What every ``eomarl`` command shares: the console, the typed-error-to-exit-code wrapper, the
one-line usage errors and the validators of path and number options.

Every command validates its options with the functions below before doing any work, so a bad
value is one red line naming the option and exit status 2, never a traceback:

- :func:`output_dir` / :func:`output_file`: a place the command will write; it need not exist,
  but the nearest existing ancestor must be a writable directory (``--out /dev/null/x`` ->
  ``--out /dev/null/x: /dev/null is not a directory``) and an existing path must be of the
  right kind;
- :func:`input_dir` / :func:`input_file` / :func:`input_path`: something that must exist and be
  readable;
- :func:`number`: finite, optionally integer, within bounds (``--speed 0`` -> ``--speed must be
  > 0, got 0``).
"""

from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from ground.cli.errors import OptionError
from interfaces.errors import EomarlError

console = Console(highlight=False, width=None if sys.stdout.isatty() else 140)


def task_progress():
    """The progress bar of a command that works through counted tasks (episodes, table rows): the
    task's description, a bar, done/total and the elapsed time; it vanishes when the work ends."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )


def friendly(interrupted: str | None = None) -> Callable:
    """Decorate a command: an :class:`EomarlError` or an :class:`OSError` prints one red line and
    exits 2 (never a traceback); Ctrl-C prints ``interrupted`` (what survived) and exits 130."""

    def wrap(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except EomarlError as exc:
                fail(exc)
            except OSError as exc:
                fail(_os_message(exc))
            except KeyboardInterrupt:
                if interrupted is None:
                    raise
                console.print(f"[yellow]interrupted[/]: {escape(interrupted)}")
                raise typer.Exit(code=130) from None

        return wrapper

    return wrap


def fail(message: object) -> None:
    """Print ``error: message`` (one line) and exit with status 2."""
    console.print(f"[bold red]error:[/] {escape(str(message))}", soft_wrap=True)
    raise typer.Exit(code=2)


def _os_message(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


class OneLineErrors(TyperGroup):
    """The ``eomarl`` group: usage errors (unknown option, ``--seed abc``) print one line
    (``error: Invalid value for '--seed': ...``) and exit 2 instead of a usage panel."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except typer.TyperException as exc:  # click's usage errors (vendored by typer)
            if type(exc).__name__ == "NoArgsIsHelpError":  # a bare group: its help, as before
                ctx = getattr(exc, "ctx", None)
                typer.echo(ctx.get_help() if ctx is not None else exc.format_message())
            else:
                console.print(f"[bold red]error:[/] {escape(exc.format_message())}", soft_wrap=True)
            sys.exit(getattr(exc, "exit_code", 2))
        except typer.Abort:
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) and not isinstance(rv, bool) else 0)


# --------------------------------------------------------------------------- validators


def _existing_ancestor(path: Path) -> Path:
    p = path.absolute()
    while not os.path.lexists(p):
        if p.parent == p:
            break
        p = p.parent
    return p


def output_dir(path: Path | None, option: str) -> Path | None:
    """``path`` as a directory the command may create and write into (None passes through)."""
    if path is None:
        return None
    path = Path(path)
    if os.path.lexists(path):
        if not path.is_dir():
            raise OptionError(f"{option} {path}: exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OptionError(f"{option} {path}: directory is not writable")
        return path
    _creatable(path, option)
    return path


def output_file(path: Path | None, option: str) -> Path | None:
    """``path`` as a file the command may (over)write (None passes through)."""
    if path is None:
        return None
    path = Path(path)
    if os.path.lexists(path):
        if path.is_dir():
            raise OptionError(f"{option} {path}: is a directory, expected a file")
        if not os.access(path, os.W_OK):
            raise OptionError(f"{option} {path}: file is not writable")
        return path
    _creatable(path, option)
    return path


def _creatable(path: Path, option: str) -> None:
    base = _existing_ancestor(path)
    if not base.is_dir():
        raise OptionError(f"{option} {path}: {base} is not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        raise OptionError(f"{option} {path}: cannot create it, {base} is not writable")


def input_dir(path: Path | None, option: str) -> Path | None:
    """``path`` as an existing, readable directory (None passes through)."""
    if path is None:
        return None
    path = Path(path)
    if not path.exists():
        raise OptionError(f"{option} {path}: no such directory")
    if not path.is_dir():
        raise OptionError(f"{option} {path}: not a directory")
    if not os.access(path, os.R_OK | os.X_OK):
        raise OptionError(f"{option} {path}: directory is not readable")
    return path


def input_file(path: Path | None, option: str) -> Path | None:
    """``path`` as an existing, readable regular file (None passes through)."""
    if path is None:
        return None
    path = Path(path)
    if not path.exists():
        raise OptionError(f"{option} {path}: no such file")
    if not path.is_file():
        raise OptionError(f"{option} {path}: not a regular file")
    if not os.access(path, os.R_OK):
        raise OptionError(f"{option} {path}: file is not readable")
    return path


def input_path(path: Path | None, option: str) -> Path | None:
    """``path`` as an existing, readable file or directory (None passes through)."""
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        return input_dir(path, option)
    if not path.exists():
        raise OptionError(f"{option} {path}: no such file or directory")
    return input_file(path, option)


def number(
    value,
    option: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    integer: bool = False,
):
    """``value`` checked: a finite number (a whole one if ``integer``) with ``> gt``, ``>= ge``,
    ``<= le``; None passes through."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OptionError(f"{option} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise OptionError(f"{option} must be a finite number, got {value}")
    if integer and value != int(value):
        raise OptionError(f"{option} must be a whole number, got {value:g}")
    if gt is not None and not value > gt:
        raise OptionError(f"{option} must be > {gt:g}, got {value:g}")
    if ge is not None and not value >= ge:
        raise OptionError(f"{option} must be >= {ge:g}, got {value:g}")
    if le is not None and not value <= le:
        raise OptionError(f"{option} must be <= {le:g}, got {value:g}")
    return value
