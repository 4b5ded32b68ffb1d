"""``python -m ground.cli``: the ``eomarl`` command line."""

from ground.cli.app import main

main()
