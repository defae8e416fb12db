"""Ground-station elevation: against the spherical-Earth formula and the ellipsoid's vertical."""

from __future__ import annotations

import numpy as np

from sim.core.constants import EarthModel
from sim.core.time import gmst_rad
from sim.kernels.frames import ecef_to_eci
from sim.kernels.stations import elevation_rad, over_stations, station_ecef_m

EPOCH = np.datetime64("2026-03-01T06:00:00", "ns")


def test_elevation_matches_the_spherical_formula():
    """Station on the equator at longitude 30 deg, satellite 550 km up at central angle g along the equator:
    el = atan2(cos g - Re / r, sin g)."""
    earth = EarthModel(flattening=0.0)
    r = earth.re_m + 550e3
    lon0 = np.deg2rad(30.0)
    g = np.deg2rad(np.array([0.5, 5.0, 15.0, 22.0, 30.0]))
    t = np.linspace(0.0, 5000.0, g.size)
    ecef = r * np.stack([np.cos(lon0 + g), np.sin(lon0 + g), np.zeros_like(g)], axis=-1)
    eci = ecef_to_eci(ecef, gmst_rad(EPOCH, t))
    el = elevation_rad(eci, EPOCH, t, np.array([[0.0, lon0, 0.0]]), earth)[:, 0]
    np.testing.assert_allclose(el, np.arctan2(np.cos(g) - earth.re_m / r, np.sin(g)), atol=1e-12)
    mask = np.array([[0.0, lon0, np.deg2rad(10.0)]])
    assert over_stations(eci, EPOCH, t, mask, earth).tolist() == list(np.rad2deg(el) >= 10.0)


def test_station_on_the_ellipsoid_and_its_vertical():
    earth = EarthModel()
    lat = np.deg2rad(np.array([0.0, 45.0, 90.0]))
    pos, up = station_ecef_m(lat, np.zeros(3), earth.re_m, earth.flattening)
    b = earth.re_m * (1.0 - earth.flattening)
    assert abs(pos[0, 0] - earth.re_m) < 1e-6 and abs(pos[2, 2] - b) < 1e-6
    # on the ellipsoid (x/a)^2 + (z/b)^2 = 1, and the vertical is the surface normal there
    np.testing.assert_allclose((pos[:, 0] / earth.re_m) ** 2 + (pos[:, 2] / b) ** 2, 1.0, atol=1e-12)
    normal = np.stack([pos[:, 0] / earth.re_m**2, pos[:, 1], pos[:, 2] / b**2], axis=-1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    np.testing.assert_allclose(up, normal, atol=1e-12)
    # a point straight up the vertical is at 90 deg elevation
    t = np.array([1234.0])
    above = ecef_to_eci(pos[1] + 600e3 * up[1], gmst_rad(EPOCH, t[0]))
    el = elevation_rad(above[None], EPOCH, t, np.array([[lat[1], 0.0, 0.0]]), earth)
    assert abs(np.rad2deg(el[0, 0]) - 90.0) < 1e-6
