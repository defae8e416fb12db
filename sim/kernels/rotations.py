"""Rotations between the celestial frames keepsim meets: EME2000 (J2000, GCRF, ICRF), true of date (TOD), TEME.

keepsim's inertial frame is TEME of the run's epoch (see :mod:`sim.io.tle` for why); ephemerides and files in
EME2000 are rotated into it by :func:`eme2000_to_teme_matrix` (IAU-76 precession, IAU-80 nutation truncated to
its four largest terms, then the equation of the equinoxes), and TEME differs from true of date by the
equation of the equinoxes alone (:func:`teme_to_tod_matrix`). Theory and numbers: Vallado, *Fundamentals of
Astrodynamics and Applications*, 4th ed., sec. 3.7. The truncated nutation leaves ~0.05 arcsec (~2 m at LEO
radius).
"""

from __future__ import annotations

import math

import numpy as np

from sim.core.time import as_epoch, julian_date_utc

__all__ = ["eme2000_to_teme_matrix", "equation_of_equinoxes_rad", "teme_to_tod_matrix"]

_ARCSEC = math.pi / (180.0 * 3600.0)


def _r1(a: float) -> np.ndarray:
    """Passive rotation by ``a`` (rad) about x."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def _r2(a: float) -> np.ndarray:
    """Passive rotation by ``a`` (rad) about y."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def _r3(a: float) -> np.ndarray:
    """Passive rotation by ``a`` (rad) about z."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def equation_of_equinoxes_rad(epoch, t_s=0.0) -> np.ndarray:
    """Equation of the equinoxes ``dpsi cos(eps)`` (IAU-1980 nutation, 4 largest terms), rad.

    ``dpsi = -17.1996" sin(Om) - 1.3187" sin(2F - 2D + 2Om) - 0.2274" sin(2F + 2Om) + 0.2062" sin(2 Om)``
    with the lunar node ``Om``, argument of latitude ``F`` and elongation ``D`` (Vallado, 4th ed.,
    sec. 3.7, IAU-1980 theory truncated; residual ~0.05 arcsec, i.e. ~2 m at LEO radius).
    The small ``0.00264" sin Om`` correction of IAU 1994 is omitted (< 0.1 m).
    """
    t = (julian_date_utc(as_epoch(epoch)) - 2451545.0 + np.asarray(t_s, dtype=float) / 86400.0) / 36525.0
    deg = np.pi / 180.0
    om = (125.04452 - 1934.136261 * t) * deg
    f = (93.27191 + 483202.017538 * t) * deg
    d = (297.85036 + 445267.111480 * t) * deg
    arcsec = deg / 3600.0
    dpsi = (-17.1996 * np.sin(om) - 1.3187 * np.sin(2 * f - 2 * d + 2 * om)
            - 0.2274 * np.sin(2 * f + 2 * om) + 0.2062 * np.sin(2 * om)) * arcsec
    eps = (23.439291 - 0.0130042 * t) * deg
    return dpsi * np.cos(eps)


def teme_to_tod_matrix(epoch, t_s=0.0) -> np.ndarray:
    """Rotation ``r_tod = M @ r_teme`` from TEME to true-equator true-equinox of date, (3, 3) or (n, 3, 3).

    Both frames share the true pole; their x-axes differ by the equation of the equinoxes
    ``Eq = GAST - GMST``. From ``r_pef = R3(GMST) r_teme = R3(GAST) r_tod`` (passive rotations):
    ``r_tod = R3(-Eq) r_teme``, i.e. an active rotation by ``+Eq`` about z.
    """
    eq = equation_of_equinoxes_rad(epoch, t_s)
    c, s = np.cos(eq), np.sin(eq)
    z, o = np.zeros_like(eq), np.ones_like(eq)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def eme2000_to_teme_matrix(epoch) -> np.ndarray:
    """Rotation ``r_teme = M @ r_eme2000`` at ``epoch`` (datetime64, UTC), (3, 3).

    Passive rotations ``R1, R2, R3`` (Vallado, *Fundamentals of Astrodynamics*, 4th ed., sec. 3.7):
    precession IAU-76 ``P = R3(-z) R2(theta) R3(-zeta)`` (Lieske 1977; Vallado eq. 3-88, 3-89), nutation
    IAU-80 truncated to its four largest terms ``N = R1(-eps) R3(-dpsi) R1(eps_bar)`` (eq. 3-86), then TEME
    from true of date by the equation of the equinoxes (:func:`teme_to_tod_matrix`, transposed):
    ``M = (TEME<-TOD) N P``. Time argument: Julian centuries of UTC from J2000 (TT - UTC ~ 69 s moves the
    axes by < 1e-4 arcsec). The truncated nutation leaves ~0.05 arcsec (~2 m at LEO radius).
    """

    t = (julian_date_utc(np.datetime64(epoch, "ns")) - 2451545.0) / 36525.0
    zeta = (2306.2181 * t + 0.30188 * t**2 + 0.017998 * t**3) * _ARCSEC
    theta = (2004.3109 * t - 0.42665 * t**2 - 0.041833 * t**3) * _ARCSEC
    z = (2306.2181 * t + 1.09468 * t**2 + 0.018203 * t**3) * _ARCSEC
    prec = _r3(-z) @ _r2(theta) @ _r3(-zeta)
    deg = math.pi / 180.0
    om = (125.04452 - 1934.136261 * t) * deg
    f = (93.27191 + 483202.017538 * t) * deg
    d = (297.85036 + 445267.111480 * t) * deg
    dpsi = (-17.1996 * math.sin(om) - 1.3187 * math.sin(2 * f - 2 * d + 2 * om) - 0.2274 * math.sin(2 * f + 2 * om)
            + 0.2062 * math.sin(2 * om)) * _ARCSEC
    deps = (9.2025 * math.cos(om) + 0.5736 * math.cos(2 * f - 2 * d + 2 * om) + 0.0977 * math.cos(2 * f + 2 * om)
            - 0.0895 * math.cos(2 * om)) * _ARCSEC
    eps_bar = (23.439291 - 0.0130042 * t) * deg
    nut = _r1(-(eps_bar + deps)) @ _r3(-dpsi) @ _r1(eps_bar)
    return np.asarray(teme_to_tod_matrix(np.datetime64(epoch, "ns"))).T @ nut @ prec
