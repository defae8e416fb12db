"""Osculating <-> mean near-circular elements under the zonal field (Eckstein–Hechler theory).

Element set
-----------
Mean (and osculating) elements here are ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``: the nonsingular
set of :mod:`sim.kernels.elements` with the *mean* argument of latitude ``alpha = argp + M`` in place of the
true one ``u``. Convert between the two with :func:`true_to_mean_latitude_elements` and
:func:`mean_to_true_latitude_elements`. Every kernel takes ``(6,)`` or ``(n, 6)`` and returns the same
leading shape; no angle is wrapped (continuous inputs give continuous outputs).

Theory
------
The short-period terms are those of the Eckstein–Hechler analytic model for near-circular orbits
(M. C. Eckstein & F. Hechler, *A reliable derivation of the perturbations due to any zonal
geopotential harmonic*, ESRO/ESOC, 1970; the CNES near-circular model, also the one in Orekit's
``EcksteinHechlerPropagator``):

- J2 to first order, with the model's J2^2 refinements of the semi-major-axis terms (the factor
  ``1/rdl`` and the ``0.75 J2^2 sin^2 i`` terms of the cos 2 alpha and cos 4 alpha harmonics). For
  ``a`` the first-order J2 term is used in its closed form exact in e (the energy integral; Brouwer's
  short-period ``a`` term), ``delta_a / a = J2 (Re/a)^2 [(1 - 3/2 sin^2 i) ((a/r)^3 - (1 - e^2)^-3/2)
  + 3/2 sin^2 i (a/r)^3 cos 2u]`` on the mean orbit, whose expansion to first order in e is EH's;
- if ``earth.zonals`` is not empty, the model's J3..J6 terms as well (short-period terms in ``a`` and
  the long-period J3/J5 terms in ``i``, ``raan``, ``alpha``). Those long-period terms divide by
  ``4 - 5 sin^2 i`` and by ``sin i``: with zonals, rows within 1e-3 of the critical inclination in
  ``sin^2 i`` (63.43 deg, 116.57 deg) or with ``sin^2 i < 1e-10`` come back as NaN. The J2-only model is
  regular at every inclination.

The other short-period terms are expanded to first order in the eccentricity (errors ~J2 e^2). Against
a numerical J2 orbit at 700 km, 98.2 deg, the mean ``a`` found from the osculating one stays within
0.4 m peak-to-peak at e = 0.001, 3.6 m at e = 0.01 and 18 m at e = 0.05 (there the J2^2 e terms,
absent from the theory, dominate); the mean ``|e|`` within 4e-6 at e <= 0.005 and 6e-5 at e = 0.05.
For a circular orbit the ``a`` term reduces to ``delta_a = (3/2) J2 Re^2 / a sin^2 i cos 2 alpha``.

The inverse map (osculating -> mean) is a fixed-point iteration ``m <- m + (osc - f(m))`` (contraction
factor ~J2, so a few iterations reach 1e-12).

Secular rates (:func:`sim.kernels.secular.secular_rates`, built on this module's coefficients :func:`zonal_g` and
:func:`frozen_terms`): first-order J2 in Brouwer's form, exact in e
(D. Brouwer, *Solution of the problem of artificial satellite theory without drag*, Astron. J. 64,
1959, the secular parts of l'', g'', h''), plus

- raan: Brouwer's J2^2 term (identical to the Eckstein–Hechler one at e = 0);
- eccentricity-vector rotation (argp): Brouwer's J2^2 term;
- alpha: the Eckstein–Hechler J2^2 term. Brouwer's differs because his mean a'' is not the average of
  the osculating a at second order; with mean a defined as here (zero-mean short-period terms, as in
  Eckstein–Hechler) the EH term is the consistent one: for a circular equatorial orbit it gives the
  exact angular rate n (1 + 3 J2 q^2 + 14.625 J2^2 q^4), q = Re/a, together with the node term;
- zonals J3..J6 (if given): the Eckstein–Hechler near-circular secular terms, including the rotation
  of the eccentricity vector about the frozen point ``(0, eps2)`` with ellipticity ``eps1``.

Example
-------
>>> import numpy as np
>>> from sim.core.constants import EarthModel
>>> from sim.kernels.mean_elements import mean_to_osculating, osculating_to_mean
>>> mean = np.array([7.0e6, 1e-3, 0.0, np.radians(98.0), 0.3, 1.0])
>>> back = osculating_to_mean(mean_to_osculating(mean, EarthModel()), EarthModel())
>>> bool(np.allclose(back, mean, rtol=0, atol=1e-9 * np.array([7e6, 1, 1, 1, 1, 1])))
True
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import EarthModel
from sim.kernels.elements import (
    cartesian_to_nonsingular,
    mean_to_true_latitude,
    nonsingular_to_cartesian,
    true_to_mean_latitude,
    wrap_pi,
)
from sim.kernels.shapes import as_rows, like_input

#: Largest eccentricity the near-circular theory accepts.
MAX_ECCENTRICITY = 0.1
#: Half-width, in sin^2 i, of the band about the critical inclination where the zonal terms are NaN.
CRITICAL_BAND_SIN2I = 1e-3


def _validate(el: np.ndarray, earth: EarthModel, name: str) -> None:
    """Raise for finite rows outside the theory's domain (NaN rows pass through as NaN)."""
    finite = np.all(np.isfinite(el), axis=1)
    a = el[finite, 0]
    e = np.hypot(el[finite, 1], el[finite, 2])
    if np.any(a <= earth.re_m):
        raise ValueError(f"{name}: semi-major axis must exceed Re = {earth.re_m} m, got min {a.min()} m")
    if np.any(e >= MAX_ECCENTRICITY):
        raise ValueError(f"{name}: eccentricity must be < {MAX_ECCENTRICITY} for the near-circular theory, "
                         f"got max {e.max()}")


def zonal_g(a: np.ndarray, earth: EarthModel) -> list[np.ndarray]:
    """``g_n = C_n0 (Re/a)^n = -J_n (Re/a)^n`` for n = 0..6 (entries 0, 1 unused)."""
    q = earth.re_m / a
    jn = {2: earth.j2, **earth.zonals}
    return [np.zeros_like(a) if n < 2 else -jn.get(n, 0.0) * q**n for n in range(7)]


def has_zonals(earth: EarthModel) -> bool:
    """Whether ``earth`` carries any of J3..J6 (the zonal terms of the theory are switched on)."""
    return any(earth.zonals.get(n, 0.0) != 0.0 for n in (3, 4, 5, 6))


def frozen_terms(g, s2, s):
    """Eckstein–Hechler J3..J6 eccentricity-vector terms, in forms regular at every inclination.

    Returns ``rdpom`` (J2 rotation factor), ``rdpomp`` (J4/J6 addition to it), ``f1 = rdpom eps1`` and
    ``f2 = rdpom eps2``; EH's ellipticity ``eps1`` and frozen ``ey`` offset ``eps2`` are singular at the
    critical inclination (``rdpom = 0``), their products with ``rdpom`` are not.
    """
    s4, s6 = s2 * s2, s2 * s2 * s2
    g2, g3, g4, g5, g6 = g[2], g[3], g[4], g[5], g[6]
    rdpom = -0.75 * g2 * (4.0 - 5.0 * s2)
    rdpomp = (7.5 * g4 * (1.0 - 31.0 / 8.0 * s2 + 49.0 / 16.0 * s4)
              - 13.125 * g6 * (1.0 - 8.0 * s2 + 129.0 / 8.0 * s4 - 297.0 / 32.0 * s6))
    f1 = 3.0 / 32.0 * (g4 * s2 * (30.0 - 35.0 * s2) - 175.0 * g6 * s2 * (1.0 - 3.0 * s2 + 2.0625 * s4))
    f2 = 3.0 * s / 8.0 * (g3 * (4.0 - 5.0 * s2) - g5 * (10.0 - 35.0 * s2 + 26.25 * s4))
    return rdpom, rdpomp, f1, f2


def short_period_terms(mean_nonsingular: np.ndarray, earth: EarthModel) -> np.ndarray:
    """Osculating minus mean elements (Eckstein–Hechler periodic terms) at the given mean elements.

    Parameters
    ----------
    mean_nonsingular : (6,) or (n, 6) mean ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``.
    earth : Earth constants (``mu_m3ps2`` unused here, ``re_m``, ``j2``, ``zonals``).

    Returns
    -------
    (6,) or (n, 6) ``(delta_a_m, delta_ex, delta_ey, delta_i_rad, delta_raan_rad, delta_alpha_rad)``.
    No validation: see :func:`mean_to_osculating`.
    """
    m, single = as_rows(mean_nonsingular, "mean_nonsingular", copy=True)
    a, ex, ey, inc, _, alpha = m.T
    g = zonal_g(a, earth)
    g2, g3, g4, g5, g6 = g[2], g[3], g[4], g[5], g[6]
    s, c = np.sin(inc), np.cos(inc)
    s2 = s * s
    s4, s6 = s2 * s2, s2 * s2 * s2

    rdl = 1.0 - 1.5 * g2 * (3.0 - 4.0 * s2)
    qq = -1.5 * g2 / rdl
    qa = 0.75 * g2 * g2 * s2
    qb, qc = 0.25 * g4 * s2, 105.0 / 16.0 * g6 * s2
    qd, qe = -0.75 * g3 * s, 3.75 * g5 * s

    # Harmonics cos k alpha, sin k alpha (k = 1..6) as powers of exp(i alpha).
    zk = np.cumprod(np.repeat(np.exp(1j * alpha)[:, None], 6, axis=1), axis=1)
    cl, sl = zk.real, zk.imag
    c1, c2, c3, c4, c6 = cl[:, 0], cl[:, 1], cl[:, 2], cl[:, 3], cl[:, 5]
    s1, s2a, s3, s4a, s5 = sl[:, 0], sl[:, 1], sl[:, 2], sl[:, 3], sl[:, 4]

    # Semi-major axis (relative). J2, first order, exact in e (energy integral, Brouwer's delta_sp a):
    # delta_a / a = J2 (Re/a)^2 [(1 - 3/2 s^2) ((a/r)^3 - eta^-3) + 3/2 s^2 (a/r)^3 cos 2u] on the mean
    # orbit; its expansion to O(e) is EH's (ax1, ay1, axy3) terms. Then EH's J2^2 and J3..J6 terms.
    e2 = ex * ex + ey * ey
    u = mean_to_true_latitude(alpha, ex, ey)
    a_r3 = ((1.0 + ex * np.cos(u) + ey * np.sin(u)) / (1.0 - e2)) ** 3
    eta_m3 = (1.0 - e2) ** -1.5
    da = (-g2 / rdl * ((1.0 - 1.5 * s2) * (a_r3 - eta_m3) + 1.5 * s2 * a_r3 * np.cos(2.0 * u))
          + (qd * (4.0 - 5.0 * s2) + qe * (2.625 * s4 - 3.5 * s2 + 1.0)) * s1
          + (7.0 * qa * (2.0 - 3.0 * s2) + qb * (15.0 - 17.5 * s2)
             + qc * (3.0 * s2 - 1.0 - 33.0 / 16.0 * s4)) * c2
          + (qd * 5.0 / 3.0 * s2 + qe * 7.0 / 6.0 * s2 * (1.0 - 1.125 * s2)) * s3
          + (qa * s2 + 4.375 * qb * s2 + 0.75 * qc * (1.1 * s4 - s2)) * c4
          + 21.0 / 80.0 * qe * s4 * s5 - 11.0 / 80.0 * qc * s4 * c6)
    # Eccentricity vector.
    dex = qq * ((1.0 - 1.25 * s2) * c1 + 0.5 * (3.0 - 5.0 * s2) * ex * c2 + (2.0 - 1.5 * s2) * ey * s2a
                + 7.0 / 12.0 * s2 * c3 + 17.0 / 8.0 * s2 * (ex * c4 + ey * s4a))
    dey = qq * ((1.0 - 1.75 * s2) * s1 + (1.0 - 3.0 * s2) * ex * s2a + (2.0 * s2 - 1.5) * ey * c2
                + 7.0 / 12.0 * s2 * s3 + 17.0 / 8.0 * s2 * (ex * s4a - ey * c4))
    # Node, inclination, mean argument of latitude (J2 short-period part).
    qr = -qq * c
    draan = qr * (3.5 * ex * s1 - 2.5 * ey * c1 - 0.5 * s2a + 7.0 / 6.0 * (ey * c3 - ex * s3))
    qi = 0.5 * qq * s * c
    dinc = qi * (ey * s1 - ex * c1 + c2 + 7.0 / 3.0 * (ex * c3 + ey * s3))
    dalpha = qq * ((7.0 - 77.0 / 8.0 * s2) * ex * s1 + (55.0 / 8.0 * s2 - 7.5) * ey * c1
                   + (1.25 * s2 - 0.5) * s2a + (77.0 / 24.0 * s2 - 7.0 / 6.0) * (ex * s3 - ey * c3))

    if has_zonals(earth):
        # Long-period J3/J5 terms (functions of the eccentricity vector).
        rdpom, _, _, f2 = frozen_terms(g, s2, s)
        with np.errstate(divide="ignore", invalid="ignore"):
            kh = 0.375 / rdpom
            kl = kh / s
            eps2 = f2 / rdpom
        rl = g3 * c * (4.0 - 15.0 * s2) - 2.5 * g5 * c * (4.0 - 42.0 * s2 + 52.5 * s4)
        ih = -g3 * c * (4.0 - 5.0 * s2) + 2.5 * g5 * c * (4.0 - 14.0 * s2 + 10.5 * s4)
        ll = (g3 * (53.0 * s2 - 4.0 - 57.5 * s4)
              + 2.5 * g5 * (4.0 - 96.0 * s2 + 269.5 * s4 - 183.75 * s6))
        draan = draan + kl * ex * rl
        dinc = dinc + kh * (ey - eps2) * ih
        dalpha = dalpha + kl * ex * ll
        bad = (np.abs(s2 - 0.8) < CRITICAL_BAND_SIN2I) | (s2 < 1e-10)
    else:
        bad = np.zeros(a.shape, dtype=bool)

    out = np.stack([a * da, dex, dey, dinc, draan, dalpha], axis=1)
    out[bad] = np.nan
    return like_input(out, single)


def mean_to_osculating(mean_nonsingular: np.ndarray, earth: EarthModel) -> np.ndarray:
    """Osculating ``(a, ex, ey, i, raan, alpha)`` from mean ones: ``osc = mean + short_period(mean)``.

    Parameters
    ----------
    mean_nonsingular : (6,) or (n, 6) mean elements (m, -, -, rad, rad, rad); NaN rows give NaN rows.
    earth : Earth constants (``re_m``, ``j2``, ``zonals``).

    Returns
    -------
    (6,) or (n, 6) osculating elements, same units.

    Raises
    ------
    ValueError : a finite row has ``a <= re_m`` or ``e >= MAX_ECCENTRICITY``.
    """
    m, single = as_rows(mean_nonsingular, "mean_nonsingular", copy=True)
    _validate(m, earth, "mean_nonsingular")
    return like_input(m + short_period_terms(m, earth), single)


def osculating_to_mean(osc_nonsingular: np.ndarray, earth: EarthModel, tol: float = 1e-12,
                       max_iter: int = 30) -> np.ndarray:
    """Mean elements from osculating ones, by fixed-point iteration of :func:`mean_to_osculating`.

    Iterates ``m <- m + (osc - mean_to_osculating(m))`` (angle residuals wrapped to [-pi, pi)) until the
    update is below ``tol`` (relative for ``a``, absolute for ``ex``, ``ey`` and the angles in rad).

    Parameters
    ----------
    osc_nonsingular : (6,) or (n, 6) osculating ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``.
    earth : Earth constants.
    tol : convergence threshold (dimensionless / rad), > 0.
    max_iter : iteration limit, >= 1.

    Returns
    -------
    (6,) or (n, 6) mean elements. Rows that did not converge within ``max_iter``, or whose iterate left
    the theory's domain, are NaN (no exception). ``raan`` and ``alpha`` stay on the input's branch.
    """
    if not tol > 0:
        raise ValueError(f"tol: must be > 0, got {tol}")
    if max_iter < 1:
        raise ValueError(f"max_iter: must be >= 1, got {max_iter}")
    osc, single = as_rows(osc_nonsingular, "osc_nonsingular", copy=True)
    _validate(osc, earth, "osc_nonsingular")
    # Iterate on angles reduced to [-pi, pi) so the tolerance is not limited by large unwrapped angles.
    offset = np.zeros_like(osc)
    offset[:, 4:] = osc[:, 4:] - wrap_pi(osc[:, 4:])
    target = osc - offset
    out = np.full_like(osc, np.nan)
    active = np.flatnonzero(np.all(np.isfinite(osc), axis=1))
    mean = target[active].copy()
    for _ in range(max_iter):
        if active.size == 0:
            break
        resid = target[active] - (mean + short_period_terms(mean, earth))
        resid[:, 4:] = wrap_pi(resid[:, 4:])
        mean += resid
        size = np.abs(resid)
        size[:, 0] /= np.abs(mean[:, 0])
        e = np.hypot(mean[:, 1], mean[:, 2])
        broken = ~np.all(np.isfinite(mean), axis=1) | (mean[:, 0] <= earth.re_m) | (e >= MAX_ECCENTRICITY)
        done = np.all(size < tol, axis=1) & ~broken
        out[active[done]] = mean[done]
        keep = ~(done | broken)
        active, mean = active[keep], mean[keep]
    out += offset
    return like_input(out, single)


def true_to_mean_latitude_elements(ns_u: np.ndarray) -> np.ndarray:
    """``(a, ex, ey, i, raan, u)`` (true argument of latitude) -> ``(a, ex, ey, i, raan, alpha)``."""
    el, single = as_rows(ns_u, "ns_u", copy=True)
    el[:, 5] = true_to_mean_latitude(el[:, 5], el[:, 1], el[:, 2])
    return like_input(el, single)


def mean_to_true_latitude_elements(ns_alpha: np.ndarray) -> np.ndarray:
    """``(a, ex, ey, i, raan, alpha)`` (mean argument of latitude) -> ``(a, ex, ey, i, raan, u)``."""
    el, single = as_rows(ns_alpha, "ns_alpha", copy=True)
    el[:, 5] = mean_to_true_latitude(el[:, 5], el[:, 1], el[:, 2])
    return like_input(el, single)


def cartesian_to_mean(state_eci: np.ndarray, earth: EarthModel, tol: float = 1e-12,
                      max_iter: int = 30) -> np.ndarray:
    """Mean ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)`` from inertial states ``(6,)`` or ``(n, 6)``
    (m, m/s). Non-converged rows are NaN (see :func:`osculating_to_mean`)."""
    osc = true_to_mean_latitude_elements(cartesian_to_nonsingular(state_eci, earth.mu_m3ps2))
    return osculating_to_mean(osc, earth, tol=tol, max_iter=max_iter)


def mean_to_cartesian(mean_nonsingular: np.ndarray, earth: EarthModel) -> np.ndarray:
    """Inertial state ``(x, y, z, vx, vy, vz)`` (m, m/s) from mean elements ``(6,)`` or ``(n, 6)``."""
    osc = mean_to_osculating(mean_nonsingular, earth)
    return nonsingular_to_cartesian(mean_to_true_latitude_elements(osc), earth.mu_m3ps2)
