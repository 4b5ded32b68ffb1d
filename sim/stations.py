"""BSK-RL's default ground-station network (bsk-defaults.md), minimum elevation 10 deg.

Stations sit on the spherical Earth used for access (their altitude, at most 1.6 km, moves
the visibility cone by well under the 30 s sampling BSK-RL itself uses).
"""

from __future__ import annotations

import numpy as np

BSK_STATIONS: tuple[tuple[str, float, float, float], ...] = (
    # name, latitude [deg], longitude [deg], altitude [m]
    ("Boulder", 40.009971, -105.243895, 1624.0),
    ("Merritt", 28.3181, -80.6660, 0.9144),
    ("Singapore", 1.3521, 103.8198, 15.0),
    ("Weilheim", 47.8407, 11.1421, 563.0),
    ("Santiago", -33.4489, -70.6693, 570.0),
    ("Dongara", -29.2452, 114.9326, 34.0),
    ("Hawaii", 19.8968, -155.5828, 9.0),
)


def latlon_to_unit(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """Earth-fixed unit vectors of geocentric latitude/longitude points; (..., 3)."""
    lat, lon = np.deg2rad(lat_deg), np.deg2rad(lon_deg)
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)


def station_sites(cfg=None) -> tuple[tuple[str, float, float, float], ...]:
    """(name, latitude [deg], longitude [deg], altitude [m]) of a scenario's stations
    (``cfg.stations``: ``"bsk"`` or its own list; no scenario: the default network)."""
    stations = "bsk" if cfg is None else cfg.stations
    if isinstance(stations, str):
        return BSK_STATIONS
    return tuple((s.name, s.lat_deg, s.lon_deg, s.altitude_m) for s in stations)


def station_unit_vectors(cfg=None) -> np.ndarray:
    """(S, 3) ECEF unit vectors of a scenario's stations (no scenario: the 7 default stations)."""
    sites = station_sites(cfg)
    lat = np.array([s[1] for s in sites])
    lon = np.array([s[2] for s in sites])
    return latlon_to_unit(lat, lon)


def target_unit_vectors(cfg) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) ECEF unit vectors and (T,) priorities of a scenario's fixed targets (empty if it draws them)."""
    lat = np.array([t.lat_deg for t in cfg.targets], dtype=float)
    lon = np.array([t.lon_deg for t in cfg.targets], dtype=float)
    return latlon_to_unit(lat, lon).reshape(-1, 3), np.array([t.priority for t in cfg.targets], dtype=float)
