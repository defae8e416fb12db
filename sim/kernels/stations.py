"""Ground stations and their elevation masks, for burn windows ("no burns during a contact").

A station is a point on the reference ellipsoid at geodetic latitude and longitude, with a minimum
elevation. The Earth turns by the Greenwich mean sidereal angle (:func:`sim.core.time.gmst_rad`, the angle
the drag model's local time uses); a satellite is *over* a station when its elevation above the
station's horizon plane (normal to the ellipsoid) is at least the mask.
"""

from __future__ import annotations

import numpy as np

from sim.core.time import gmst_rad
from sim.kernels.frames import eci_to_ecef


def station_ecef_m(lat_rad, lon_rad, re_m: float, flattening: float) -> tuple[np.ndarray, np.ndarray]:
    """Earth-fixed positions (s, 3) of stations on the ellipsoid and their local vertical unit vectors (s, 3)."""
    lat, lon = np.atleast_1d(np.asarray(lat_rad, dtype=float)), np.atleast_1d(np.asarray(lon_rad, dtype=float))
    e2 = flattening * (2.0 - flattening)
    n = re_m / np.sqrt(1.0 - e2 * np.sin(lat) ** 2)
    up = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)
    pos = np.stack([n * up[:, 0], n * up[:, 1], n * (1.0 - e2) * up[:, 2]], axis=-1)
    return pos, up


def elevation_rad(r_eci_m: np.ndarray, epoch: np.datetime64, t_s, stations_rad: np.ndarray, earth) -> np.ndarray:
    """Elevation (k, s) of inertial positions ``r_eci_m`` (k, 3) at times ``t_s`` (k,) seen from stations
    ``stations_rad`` (s, 2 or 3) given as geodetic (latitude, longitude[, mask]) in radians."""
    st = np.atleast_2d(np.asarray(stations_rad, dtype=float))
    pos, up = station_ecef_m(st[:, 0], st[:, 1], earth.re_m, earth.flattening)
    r = eci_to_ecef(np.atleast_2d(r_eci_m), gmst_rad(epoch, np.atleast_1d(t_s)))  # (k, 3)
    los = r[:, None, :] - pos[None, :, :]
    dist = np.linalg.norm(los, axis=-1)
    return np.arcsin(np.clip(np.einsum("ksi,si->ks", los, up) / dist, -1.0, 1.0))


def over_stations(r_eci_m: np.ndarray, epoch: np.datetime64, t_s, stations_rad: np.ndarray, earth) -> np.ndarray:
    """Whether each position (k,) is at or above the elevation mask of at least one station (s, 3)."""
    st = np.atleast_2d(np.asarray(stations_rad, dtype=float))
    return np.any(elevation_rad(r_eci_m, epoch, t_s, st, earth) >= st[None, :, 2], axis=1)
