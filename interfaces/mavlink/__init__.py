"""eomarl MAVLink 2 dialect, signing and codec (docstring expanded below)."""
