"""Sun direction (low precision) and the Earth's cylindrical shadow, for burn windows.

Sun: the Astronomical Almanac's low-precision formulae (mean longitude, mean anomaly, ecliptic
longitude, obliquity), good to about 0.01 deg from 1950 to 2050 — far below what a burn window needs.
Shadow: a cylinder of the Earth's equatorial radius along the anti-Sun direction (no penumbra).
"""

from __future__ import annotations

import numpy as np

from sim.core.time import julian_date_utc
from sim.kernels.elements import mean_circular_position_eci


def sun_direction_eci(epoch: np.datetime64, t_s) -> np.ndarray:
    """Unit vectors (..., 3) from the Earth to the Sun in the mean equator-and-equinox inertial frame."""
    jd = julian_date_utc(epoch) + np.asarray(t_s, dtype=float) / 86400.0
    n = jd - 2451545.0
    mean_long = np.deg2rad(280.460 + 0.9856474 * n)
    mean_anom = np.deg2rad(357.528 + 0.9856003 * n)
    lam = mean_long + np.deg2rad(1.915) * np.sin(mean_anom) + np.deg2rad(0.020) * np.sin(2 * mean_anom)
    eps = np.deg2rad(23.439 - 4e-7 * n)
    return np.stack([np.cos(lam), np.cos(eps) * np.sin(lam), np.sin(eps) * np.sin(lam)], axis=-1)


def in_earth_shadow(epoch: np.datetime64, t_s, mean_nonsingular: np.ndarray, earth, alpha_rad) -> np.ndarray:
    """Whether a satellite with mean elements ``mean_nonsingular`` (6,) is in the cylindrical shadow at times ``t_s``
    (k,) when its mean argument of latitude is ``alpha_rad`` (k,) (position on the mean circular orbit)."""
    r = mean_circular_position_eci(mean_nonsingular, alpha_rad)
    s = sun_direction_eci(epoch, t_s)
    along = np.einsum("...i,...i->...", r, s)
    perp = np.linalg.norm(r - along[..., None] * s, axis=-1)
    return (along < 0) & (perp < earth.re_m)
