"""The mean Sun and the local time of the ascending node; which orbits are sun-synchronous.

Local time of the ascending node (LTAN) is the hour angle of the node from the Sun, 12 h + (raan -
alpha_sun), in seconds of day (:func:`local_time_of_ascending_node_s`) or hours
(:func:`local_time_of_ascending_node_h`). The Sun's right ascension comes from the low-precision
formula of the *Astronomical Almanac* (section C, "low-precision formulas for the Sun") with its time
argument in TT (from the UTC epoch by :func:`sim.core.time.j2000_tt_s`): accurate to 0.01 deg in right
ascension (2.4 s of time) between 1950 and 2050. ``sun="mean"`` (the default) uses the mean Sun
(right ascension = mean longitude L, moving uniformly at 0.9856474 deg/day, the
:data:`sim.core.constants.SUN_MEAN_MOTION_RADPS` of the tropical year to 4e-8), which is what a
sun-synchronous node follows and what keepsim's LTAN means everywhere (the absolute policy's LTAN
window, the ``ltan_s`` column of the samples); ``sun="apparent"`` the true Sun, which differs from the
mean one by the equation of time (up to ~16 min).

Frame. The Almanac's right ascension is of date (it advances at the tropical rate against the moving
equinox), while keepsim's inertial frame is TEME of the run's epoch held fixed (no precession), in which
the ephemeris Sun of :mod:`sim.forces.third_body` advances at the sidereal rate. The Sun is therefore
referred to the frame before it is compared with a node: its right ascension less the precession along the
equator since the epoch (:data:`sim.core.constants.PRECESSION_RA_RADPS`, 46 arcsec a year), and the
sun-synchronous node rate in the frame is :data:`sim.core.constants.SUN_SYNCHRONOUS_RATE_RADPS` (0.9856123
deg/day). Without this a node held on the mean Sun of date would gain 3.1 s of local time a year on the
Sun that lights the orbit.

The sun-synchronous orbit *design* (inclination, repeat ground track, frozen eccentricity) is in
:mod:`constellations.sso`; this module holds what the engine and the policies evaluate along a run.
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import DAY_S, PRECESSION_RA_RADPS, SUN_SYNCHRONOUS_RATE_RADPS, EarthModel
from sim.core.time import as_epoch, j2000_tt_s
from sim.kernels.secular import secular_rates

__all__ = [
    "SSO_REL_TOL",
    "is_sun_synchronous",
    "local_time_of_ascending_node_h",
    "local_time_of_ascending_node_s",
    "ltan_deviation_s",
    "raan_for_ltan_rad",
    "sun_right_ascension_in_frame_rad",
    "sun_right_ascension_rad",
]

#: A nominal orbit is sun-synchronous when its mean node rate is the Sun's mean motion to this fraction
#: (1 %: 3.6 deg/yr of LTAN drift, about 0.08 deg of inclination at 600 km).
SSO_REL_TOL = 0.01
#: Seconds of (mean solar) time per radian of hour angle.
_S_PER_RAD = DAY_S / (2.0 * np.pi)


def is_sun_synchronous(mean_nonsingular: np.ndarray, earth: EarthModel, rel_tol: float = SSO_REL_TOL) -> np.ndarray:
    """Which orbits are sun-synchronous: mean node rate (:func:`sim.kernels.secular.secular_rates`, the run's
    zonal theory) equal to :data:`SUN_SYNCHRONOUS_RATE_RADPS` within ``rel_tol`` of it.

    Parameters
    ----------
    mean_nonsingular : (n, 6) or (6,) mean elements ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``; NaN rows are False.

    Returns
    -------
    Boolean array (n,) (or a scalar bool for one orbit).
    """

    m = np.atleast_2d(np.asarray(mean_nonsingular, dtype=float))
    ok = np.all(np.isfinite(m), axis=1) & (m[:, 0] > earth.re_m)
    out = np.zeros(len(m), dtype=bool)
    if np.any(ok):
        rate = secular_rates(m[ok], earth)[:, 4]
        out[ok] = np.abs(rate - SUN_SYNCHRONOUS_RATE_RADPS) <= rel_tol * SUN_SYNCHRONOUS_RATE_RADPS
    return out if np.ndim(mean_nonsingular) == 2 else bool(out[0])


def sun_right_ascension_rad(epoch, t_s=0.0, sun: str = "mean") -> np.ndarray:
    """Right ascension of the Sun (geocentric, equator and equinox of date), rad in [0, 2 pi).

    Astronomical Almanac low-precision formula, with ``n`` the days of TT from J2000.0 (JD 2451545.0 TT)::

        L = 280.460 + 0.9856474 n  (mean longitude, deg)     g = 357.528 + 0.9856003 n  (mean anomaly)
        lambda = L + 1.915 sin g + 0.020 sin 2g              eps = 23.439 - 0.0000004 n
        alpha = atan2(cos eps sin lambda, cos lambda)

    ``sun="apparent"`` returns ``alpha`` (0.01 deg, 1950-2050); ``sun="mean"`` returns ``L``, the
    right ascension of the fictitious mean Sun. ``n`` comes from the UTC epoch through the project's time
    scale (:func:`sim.core.time.j2000_tt_s`: TT - UTC = 32.184 s + the leap seconds).

    Parameters
    ----------
    epoch : ``datetime64`` or ISO-8601 UTC string. t_s : seconds after ``epoch`` (scalar or array).
    sun : ``"mean"`` or ``"apparent"``.
    """
    if sun not in ("mean", "apparent"):
        raise ValueError(f"sun: must be 'mean' or 'apparent', got {sun!r}")
    n = (j2000_tt_s(as_epoch(epoch)) + np.asarray(t_s, dtype=float)) / DAY_S
    lon_mean = np.deg2rad(280.460 + 0.9856474 * n)
    if sun == "mean":
        return np.mod(lon_mean, 2.0 * np.pi)
    g = np.deg2rad(357.528 + 0.9856003 * n)
    lam = lon_mean + np.deg2rad(1.915 * np.sin(g) + 0.020 * np.sin(2.0 * g))
    eps = np.deg2rad(23.439 - 0.0000004 * n)
    return np.mod(np.arctan2(np.cos(eps) * np.sin(lam), np.cos(lam)), 2.0 * np.pi)


def sun_right_ascension_in_frame_rad(epoch, t_s=0.0, sun: str = "mean") -> np.ndarray:
    """The Sun's right ascension in keepsim's inertial frame of ``epoch`` (equinox of the epoch held fixed) at
    ``t_s`` after it, rad: :func:`sun_right_ascension_rad` (of date) less the precession along the equator
    since the epoch (:data:`sim.core.constants.PRECESSION_RA_RADPS`; 46 arcsec, 3.1 s of local time, a year). Not
    wrapped. The local-time functions and the absolute policy's mean-Sun reference use it."""
    return sun_right_ascension_rad(epoch, t_s, sun) - PRECESSION_RA_RADPS * np.asarray(t_s, dtype=float)


def local_time_of_ascending_node_s(raan_rad, epoch, t_s=0.0, sun: str = "mean") -> np.ndarray:
    """Local (mean, by default, or apparent) solar time of the ascending node, seconds of day in [0, 86400).

    ``LTAN = 43200 s + (raan - alpha_sun) * 86400 s / (2 pi)`` (mod 86400 s): the hour angle of the node
    from the Sun, noon when the node points at the Sun; seconds of mean solar day for the mean Sun
    (Vallado, 4th ed., ch. 3, local solar time; ch. 11, sun-synchronous orbits). ``raan`` must be in the
    frame of the Sun's right ascension: keepsim's inertial frame (see the module docstring).

    Parameters
    ----------
    raan_rad : right ascension of the ascending node, rad (scalar or array, broadcast with ``t_s``).
    epoch : ``datetime64`` or ISO-8601 UTC string. t_s : seconds after ``epoch``.
    sun : ``"mean"`` (default: mean local time, :func:`sun_right_ascension_rad`) or ``"apparent"``.

    Examples
    --------
    >>> ep = "2026-03-01T00:00:00Z"
    >>> round(float(local_time_of_ascending_node_s(raan_for_ltan_rad(10.5, ep, 3600.0), ep, 3600.0)), 6)
    37800.0
    """
    alpha = sun_right_ascension_in_frame_rad(epoch, t_s, sun)
    out = np.mod(43200.0 + (np.asarray(raan_rad, dtype=float) - alpha) * _S_PER_RAD, DAY_S)
    return np.where(out >= DAY_S, out - DAY_S, out)  # np.mod of a tiny negative number rounds to 86400


def local_time_of_ascending_node_h(raan_rad, epoch, t_s=0.0, sun: str = "mean") -> np.ndarray:
    """Local (mean or apparent) solar time of the ascending node, hours in [0, 24):
    :func:`local_time_of_ascending_node_s` / 3600.

    Examples
    --------
    >>> h = local_time_of_ascending_node_h(raan_for_ltan_rad(18.0, "2026-01-01T00:00:00Z"),
    ...                                    "2026-01-01T00:00:00Z")
    >>> round(float(h), 9)
    18.0
    """
    return local_time_of_ascending_node_s(raan_rad, epoch, t_s, sun) / 3600.0


def ltan_deviation_s(raan_rad, ltan_ref_s, epoch, t_s=0.0) -> np.ndarray:
    """Mean-solar LTAN of ``raan_rad`` at ``t_s`` minus ``ltan_ref_s``, seconds wrapped to [-43200, 43200).

    Broadcasts ``raan_rad``, ``ltan_ref_s`` (s of day) and ``t_s``; the measure of the absolute policy's
    LTAN window (the nominal slot's LTAN at the epoch as ``ltan_ref_s``).
    """
    lt = local_time_of_ascending_node_s(raan_rad, epoch, t_s)
    return np.mod(lt - np.asarray(ltan_ref_s, dtype=float) + 43200.0, DAY_S) - 43200.0


def raan_for_ltan_rad(ltan_h, epoch, t_s=0.0, sun: str = "mean") -> np.ndarray:
    """RAAN (rad in [0, 2 pi)) putting the ascending node at local time ``ltan_h`` hours (inverse of
    :func:`local_time_of_ascending_node_h`). ``ltan_h`` must be in [0, 24]."""
    lt = np.asarray(ltan_h, dtype=float)
    if np.any(~np.isfinite(lt)) or np.any((lt < 0.0) | (lt > 24.0)):
        raise ValueError(f"ltan_h: must be in [0, 24] hours, got {ltan_h}")
    alpha = sun_right_ascension_in_frame_rad(epoch, t_s, sun)
    return np.mod(alpha + (lt - 12.0) * np.pi / 12.0, 2.0 * np.pi)
