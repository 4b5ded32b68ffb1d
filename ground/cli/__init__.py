"""The ``eomarl`` command line: one Typer app (:mod:`ground.cli.app`) with one module per command group.

``eomarl`` is ``ground.cli:app``; ``python -m ground.cli`` runs the same app.
"""

from ground.cli.app import app, main

__all__ = ["app", "main"]
