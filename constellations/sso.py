"""Sun-synchronous, repeat-ground-track and frozen-eccentricity orbit design; the third bodies' year-mean rates.

The closed-form design functions use MEAN elements under first-order J2 secular theory
(:func:`sim.kernels.secular.j2_secular_rates_radps`): ``raan' = -3/2 n J2 (Re/p)^2 cos i`` and the perigee and
mean-anomaly rates of Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., ch. 9.
:func:`sun_synchronous_inclination_secular_rad` solves the sun-synchronous condition with the run's own
secular theory instead: J2, J2^2 and the zonals of :func:`sim.kernels.secular.secular_rates`, plus the
long-term mean node rate of the Sun and the Moon when they are switched on
(:func:`sim.propagation.averaged_third_body.third_body_rates`, averaged over a year with the node held
at its local time). That is the inclination whose mean node follows the mean Sun in a run: at 600 km
the first-order formula leaves a mean-solar LTAN drift of -71 s/yr under J2 + J2^2 and -265 s/yr
under J2..J4.

The mean Sun, the local time of the ascending node (LTAN) and the test of which orbits are sun-synchronous are
kernels of a run (the engine's ``ltan_s`` column, the absolute policy's LTAN window): they are in
:mod:`sim.kernels.sun`, whose :func:`~sim.kernels.sun.raan_for_ltan_rad` places the node here.

Examples
--------
>>> import numpy as np
>>> a, i = sun_synchronous_repeat_ground_track(167, 11)
>>> round(a / 1e3, 1), round(float(np.rad2deg(i)), 2)
(6883.5, 97.42)

These are mean elements; the osculating semi-major axis at the ascending node is higher by the
short-period term ``3/2 J2 Re^2 / a sin^2 i`` (9.4 km): 6892.9 km, the "514.8 km over the equator"
of the TerraSAR-X mission descriptions (checked by numerical integration in the tests).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from sim.core.constants import DEFAULT_EARTH, EARTH_J3, SUN_MEAN_MOTION_RADPS, SUN_SYNCHRONOUS_RATE_RADPS, EarthModel
from sim.core.time import as_epoch
from sim.forces.third_body import check_bodies, position_m
from sim.kernels.mean_elements import MAX_ECCENTRICITY
from sim.kernels.secular import j2_secular_rates_radps, secular_rates
from sim.kernels.sun import raan_for_ltan_rad
from sim.propagation.averaged_third_body import third_body_rates

__all__ = [
    "frozen_eccentricity",
    "repeat_ground_track_a_m",
    "sun_synchronous_inclination_rad",
    "sun_synchronous_inclination_secular_rad",
    "sun_synchronous_repeat_ground_track",
    "third_body_mean_rates",
]

def _check_a_e(a_m: float, e: float) -> None:
    if not np.isfinite(a_m) or a_m <= 0:
        raise ValueError(f"a_m: must be a positive finite semi-major axis in m, got {a_m}")
    if not 0.0 <= e < 1.0:
        raise ValueError(f"e: must be in [0, 1), got {e}")


def sun_synchronous_inclination_rad(a_m, e: float = 0.0, earth: EarthModel = DEFAULT_EARTH):
    """Inclination whose mean J2 nodal rate equals the Sun's mean motion (closed form, first order in J2).

    Solves ``-3/2 n J2 (Re/p)^2 cos i = n_sun`` with ``n = sqrt(mu/a^3)``, ``p = a (1 - e^2)`` and
    ``n_sun = SUN_SYNCHRONOUS_RATE_RADPS`` (0.9856 deg/day in keepsim's fixed frame), i.e.
    ``i = arccos(-2 n_sun p^2 / (3 n J2 Re^2))`` (Vallado, 4th ed., ch. 11, sun-synchronous orbits).

    Parameters
    ----------
    a_m : mean semi-major axis, m (scalar or array). e : mean eccentricity.

    Returns
    -------
    Inclination in rad (> 90 deg), same shape as ``a_m``. Raises ``ValueError`` above the highest
    sun-synchronous orbit (cos i would be < -1; about 12,350 km semi-major axis for e = 0).
    """
    a = np.asarray(a_m, dtype=float)
    if np.any(~np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"a_m: must be positive finite m, got {a_m}")
    if not 0.0 <= e < 1.0:
        raise ValueError(f"e: must be in [0, 1), got {e}")
    n = np.sqrt(earth.mu_m3ps2 / a**3)
    p = a * (1.0 - e * e)
    cos_i = -SUN_SYNCHRONOUS_RATE_RADPS / (1.5 * n * earth.j2 * (earth.re_m / p) ** 2)
    if np.any(cos_i < -1.0):
        raise ValueError(f"a_m: no sun-synchronous inclination exists for a = {np.max(a)} m "
                         "(nodal rate too small even at i = 180 deg)")
    return np.arccos(cos_i)


RatesFn = Callable[[np.ndarray, EarthModel], np.ndarray]


def _node_and_latitude_rates(a_m, e, i_rad, earth: EarthModel, rates: RatesFn | None) -> tuple[float, float]:
    """``(raan', alpha')`` in rad/s: first-order J2, or ``rates(mean_elements, earth)[[4, 5]]``."""
    if rates is None:
        draan, dargp, dm = j2_secular_rates_radps(a_m, e, i_rad, earth)
        return float(draan), float(dargp + dm)
    r = np.asarray(rates(np.array([a_m, 0.0, e, i_rad, 0.0, 0.0]), earth), dtype=float)
    return float(r[4]), float(r[5])


def _rgt_residual(a_m: float, revs: int, days: int, i_rad: float, e: float, earth: EarthModel,
                  rates: RatesFn | None = None) -> float:
    """``revs * nodal-day rate - days * nodal rate`` (rad/s), zero on the repeat ground track."""
    draan, dalpha = _node_and_latitude_rates(a_m, e, i_rad, earth, rates)
    return revs * (earth.rotation_radps - draan) - days * dalpha


def _sso_inclination(a_m: float, e: float, earth: EarthModel, rates: RatesFn | None) -> float:
    i0 = float(sun_synchronous_inclination_rad(a_m, e, earth))
    if rates is None:
        return i0

    def f(i):
        return _node_and_latitude_rates(a_m, e, i, earth, rates)[0] - SUN_SYNCHRONOUS_RATE_RADPS

    return float(brentq(f, max(np.pi / 2 + 1e-6, i0 - 0.05), min(np.pi, i0 + 0.05), xtol=1e-15))


#: Samples of the year over which the third bodies' node rate is averaged (every 6 h: the Moon's month
#: in 109 steps; the average changes by < 1e-4 of itself against 3-hourly samples).
THIRD_BODY_SAMPLES = 1461


def third_body_mean_rates(a_m: float, e: float, i_rad: float, earth: EarthModel, third_body, epoch,
                          ltan_h: float) -> np.ndarray:
    """Year-mean rates (6,) the Sun and/or the Moon give the mean elements of an orbit held at ``ltan_h``.

    The orbit-averaged rates of :func:`sim.propagation.averaged_third_body.third_body_rates` (quadrupole +
    octupole tide, Milankovitch form) averaged over one tropical year after ``epoch``
    (:data:`THIRD_BODY_SAMPLES` instants), with the bodies where :func:`sim.forces.third_body.position_m`
    puts them and the node at :func:`sim.kernels.sun.raan_for_ltan_rad` ``(ltan_h, epoch, t)`` (an orbit whose local
    time is held: the Sun's part depends on the node's angle from the Sun, the Moon's on the node's angle from the
    Moon's orbit, which the node sweeps once a year). Mean eccentricity vector ``(0, e)`` (argp = 90 deg).

    Returns
    -------
    (6,) ``(0, dex/dt, dey/dt, di/dt, draan/dt, dalpha/dt)`` (1/s, rad/s), zeros when ``third_body`` is empty.
    At 600 km, 10:30, epoch 2026-03-01: ``draan/dt`` 5.8e-12 rad/s (2.5 s of LTAN a year, 93 % of it the
    Moon's), ``di/dt`` -1.8e-11 rad/s (-0.033 deg/yr, 97 % of it the Sun's: through the J2 node rate a
    local-time drift growing as t^2, -180 s in the first year, which inclination trims hold).
    """
    return _third_body_mean_rates(a_m, earth, third_body, epoch, ltan_h)(e, i_rad)


def _year_samples_s() -> np.ndarray:
    """Mid-points of :data:`THIRD_BODY_SAMPLES` equal steps of one tropical year, s after the epoch."""
    year_s = 2.0 * np.pi / SUN_MEAN_MOTION_RADPS
    return (np.arange(THIRD_BODY_SAMPLES) + 0.5) * year_s / THIRD_BODY_SAMPLES


@functools.lru_cache(maxsize=8)
def _year_positions_m(body: str, epoch_ns: int) -> np.ndarray:
    """Positions (k, 3) of ``body`` at :func:`_year_samples_s` after the epoch (read-only, cached per epoch)."""

    out = position_m(body, np.datetime64(epoch_ns, "ns"), _year_samples_s())
    out.flags.writeable = False
    return out


def _third_body_mean_rates(a_m: float, earth: EarthModel, third_body, epoch, ltan_h):
    """``rates(e, i_rad)`` of :func:`third_body_mean_rates`, with the year's body positions computed once."""

    bodies = check_bodies(tuple(third_body))
    if not bodies:
        return lambda e, i_rad: np.zeros(6)
    t = _year_samples_s()
    mean = np.zeros((t.size, 6))
    mean[:, 0] = a_m
    mean[:, 4] = raan_for_ltan_rad(ltan_h, epoch, t)
    ep_ns = int(as_epoch(epoch).astype(np.int64))
    positions = {b: _year_positions_m(b, ep_ns) for b in bodies}

    def rates(e: float, i_rad: float) -> np.ndarray:
        mean[:, 2], mean[:, 3] = e, i_rad
        return np.mean(third_body_rates(mean, positions, earth), axis=0)

    return rates


def sun_synchronous_inclination_secular_rad(a_m: float, e: float | None = None, earth: EarthModel = DEFAULT_EARTH,
                                            *, third_body=(), epoch=None, ltan_h: float | None = None) -> float:
    """Mean inclination (rad) whose long-term mean node rate, in the run's own theory, is the Sun's mean motion.

    Solves (Brent's method about the first-order closed form of :func:`sun_synchronous_inclination_rad`)::

        raan'_zonal(a, e, i) + <raan'_third_body(a, e, i)> = n_sun

    with ``raan'_zonal = sim.kernels.secular.secular_rates(...)[4]`` (Brouwer's J2 and J2^2 terms, the
    Eckstein–Hechler J3..J6 terms of ``earth.zonals``), the third bodies' year-mean node rate of
    :func:`third_body_mean_rates` (none by default) and ``n_sun =`` :data:`SUN_SYNCHRONOUS_RATE_RADPS` (the
    mean Sun's motion in keepsim's fixed frame).
    With that inclination the mean RAAN of an undisturbed orbit follows the mean Sun, so its mean-solar
    LTAN holds: checked by numerical integration (J2, J2..J4) to 0.3 s/yr; the first-order inclination
    drifts by -71 s/yr (J2, through its J2^2 terms) and -265 s/yr (J2..J4) at 600 km.

    Parameters
    ----------
    a_m : mean semi-major axis, m (scalar).
    e : mean eccentricity; ``None`` (default): the frozen eccentricity of :func:`frozen_eccentricity` when
        ``earth`` carries J3 (as keepsim builds sun-synchronous shells), else 0. It enters through
        ``eta = sqrt(1 - e^2)`` only (0.2 s/yr of LTAN for the 1.1e-3 of a 600 km frozen orbit).
    earth : Earth constants (J2 and ``zonals``).
    third_body : bodies switched on (any of :data:`sim.forces.third_body.BODIES`); needs ``epoch`` and
        ``ltan_h``.
    epoch : UTC epoch (``datetime64`` or ISO-8601 string) of the year over which the bodies are averaged.
    ltan_h : local time of the ascending node the orbit is held at, hours in [0, 24].

    Returns
    -------
    Inclination, rad (> 90 deg). ``ValueError`` (naming the argument and its unit) for a bad input or an
    orbit too high to be sun-synchronous.

    Examples
    --------
    >>> from sim.core.constants import DEFAULT_EARTH
    >>> a = DEFAULT_EARTH.re_m + 600e3
    >>> i = sun_synchronous_inclination_secular_rad(a, earth=DEFAULT_EARTH.with_zonals(4))
    >>> round(float(np.rad2deg(i)), 4), round(float(np.rad2deg(sun_synchronous_inclination_rad(a))), 4)
    (97.8115, 97.7874)
    """

    a = float(a_m)
    if not np.isfinite(a) or a <= earth.re_m:
        raise ValueError(f"a_m: must be a finite semi-major axis above Re = {earth.re_m} m, got {a_m}")
    if e is not None and not 0.0 <= e < MAX_ECCENTRICITY:
        raise ValueError(f"e: must be in [0, {MAX_ECCENTRICITY}) (keepsim's near-circular theory), got {e}")

    bodies = check_bodies(tuple(third_body))
    if bodies:
        if epoch is None:
            raise ValueError("epoch: the third bodies' node rate needs the UTC epoch of the run")
        if ltan_h is None or not 0.0 <= float(ltan_h) <= 24.0:
            raise ValueError(f"ltan_h: the third bodies' node rate needs the local time of the ascending node, "
                             f"hours in [0, 24], got {ltan_h}")
    i_first = float(sun_synchronous_inclination_rad(a, 0.0 if e is None else e, earth))
    body_rates = _third_body_mean_rates(a, earth, bodies, epoch, ltan_h)

    def solve(ecc: float, i_guess: float) -> float:
        def resid(i: float) -> float:
            zonal = float(secular_rates(np.array([a, 0.0, ecc, i, 0.0, 0.0]), earth)[4])
            return zonal + float(body_rates(ecc, i)[4]) - SUN_SYNCHRONOUS_RATE_RADPS

        lo, hi = max(np.pi / 2 + 1e-6, i_guess - 0.05), min(np.pi, i_guess + 0.05)
        return float(brentq(resid, lo, hi, xtol=1e-13))

    frozen = e is None and 3 in earth.zonals
    i = solve(0.0 if e is None else float(e), i_first)
    for _ in range(2 if frozen else 0):  # the frozen e depends on i (sin i), i on e (eta): two rounds settle it
        i = solve(float(np.hypot(*frozen_eccentricity(a, i, earth))), i)
    return i


def _check_rgt(revs: int, days: int) -> None:
    if int(revs) != revs or revs < 1:
        raise ValueError(f"revs: must be a positive integer number of revolutions, got {revs}")
    if int(days) != days or days < 1:
        raise ValueError(f"days: must be a positive integer number of nodal days, got {days}")
    if not 0.9 <= revs / days <= 17.0:
        raise ValueError(f"revs/days: must be in [0.9, 17] revolutions per day (LEO to beyond GEO), "
                         f"got {revs}/{days} = {revs / days:.3f}")


def _kepler_guess(revs: int, days: int, earth: EarthModel) -> float:
    n = revs * earth.rotation_radps / days
    return (earth.mu_m3ps2 / n**2) ** (1.0 / 3.0)


def repeat_ground_track_a_m(revs: int, days: int, i_rad: float, e: float = 0.0,
                            earth: EarthModel = DEFAULT_EARTH, rates: RatesFn | None = None) -> float:
    """Mean semi-major axis giving exactly ``revs`` nodal revolutions in ``days`` nodal days.

    Condition (Vallado, 4th ed., ch. 11, repeat-ground-track orbits)::

        revs * (omega_E - raan') = days * (argp' + M')

    the nodal period ``2 pi / (argp' + M')`` times ``revs`` equals ``days`` nodal days of
    ``2 pi / (omega_E - raan')``, with the first-order J2 secular rates. Solved for ``a`` by Brent's
    method about the Keplerian guess. ``revs`` and ``days`` should be coprime for ``days`` to be
    the true repeat cycle (not enforced).

    Parameters
    ----------
    revs, days : positive integers. i_rad : mean inclination, rad. e : mean eccentricity.
    rates : optional secular-rate function ``rates(mean_elements (6,), earth) -> (6,)`` in the layout
        ``(a, ex, ey, i, raan, alpha)`` (e.g. ``sim.kernels.secular.secular_rates``, which adds J2^2 and
        J3..J6 terms); its ``[4]`` and ``[5]`` replace the first-order node and latitude rates.

    Returns
    -------
    Mean semi-major axis, m.
    """
    _check_rgt(revs, days)
    if not 0.0 <= i_rad <= np.pi:
        raise ValueError(f"i_rad: must be in [0, pi] rad, got {i_rad}")
    if not 0.0 <= e < 1.0:
        raise ValueError(f"e: must be in [0, 1), got {e}")
    a0 = _kepler_guess(revs, days, earth)
    return float(brentq(_rgt_residual, 0.9 * a0, 1.1 * a0, args=(revs, days, i_rad, e, earth, rates),
                        xtol=1e-6, rtol=1e-15))


def sun_synchronous_repeat_ground_track(revs: int, days: int, e: float = 0.0, earth: EarthModel = DEFAULT_EARTH,
                                        rates: RatesFn | None = None) -> tuple[float, float]:
    """Mean ``(a_m, i_rad)`` of the sun-synchronous orbit with a ``revs``-in-``days`` ground track.

    Solves the repeat condition of :func:`repeat_ground_track_a_m` with ``i = i_sso(a)`` from
    :func:`sun_synchronous_inclination_rad` substituted (one equation in ``a``; Brent's method).
    For TerraSAR-X (167 revolutions in 11 days) this gives mean a = 6883.5 km, i = 97.42 deg
    (osculating a at the node 6892.9 km; see the module docstring). With ``rates`` (see
    :func:`repeat_ground_track_a_m`) the sun-synchronous inclination is solved numerically from that
    theory's node rate instead of the closed form.
    """
    _check_rgt(revs, days)
    if not 0.0 <= e < 1.0:
        raise ValueError(f"e: must be in [0, 1), got {e}")

    def resid(a):
        return _rgt_residual(a, revs, days, _sso_inclination(a, e, earth, rates), e, earth, rates)

    a0 = _kepler_guess(revs, days, earth)
    a = float(brentq(resid, 0.95 * a0, 1.05 * a0, xtol=1e-6, rtol=1e-15))
    return a, _sso_inclination(a, e, earth, rates)


def frozen_eccentricity(a_m: float, i_rad: float, earth: EarthModel = DEFAULT_EARTH) -> tuple[float, float]:
    """Mean eccentricity vector ``(ex, ey)`` of the J2/J3 frozen orbit (argp = 90 deg).

    With the long-period J3 term, the perigee rate vanishes at argp = 90 deg when (first order in e
    and J3/J2; Chobotov, *Orbital Mechanics*, 3rd ed., ch. on frozen orbits; Vallado, 4th ed., ch. 11)::

        e_f = -(J3 Re) / (2 J2 a) sin i

    positive for the Earth (J3 < 0), so the vector is ``(0, e_f)`` in the nonsingular convention
    ``ex = e cos argp``, ``ey = e sin argp``. J3 is taken from ``earth.zonals[3]`` when the model
    carries it, else the default ``EARTH_J3``.

    Returns
    -------
    ``(ex, ey)`` mean eccentricity vector (dimensionless); about (0, 1.07e-3) at 514 km, 97.4 deg.
    """
    _check_a_e(a_m, 0.0)
    if not 0.0 <= i_rad <= np.pi:
        raise ValueError(f"i_rad: must be in [0, pi] rad, got {i_rad}")
    j3 = earth.zonals.get(3, EARTH_J3)
    e_f = -(j3 * earth.re_m) / (2.0 * earth.j2 * a_m) * np.sin(i_rad)
    return 0.0, float(e_f)
