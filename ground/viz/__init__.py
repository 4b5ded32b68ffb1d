"""Figures people look at: learning curves, mission world maps and timelines (matplotlib, Agg).

Every function here writes a PNG atomically (:func:`ground.viz.figures.save_png`) and needs no
screen and no network: the coastline is a committed Natural Earth file (:mod:`ground.viz.coastline`).
"""
