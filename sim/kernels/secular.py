"""Secular rates of the mean elements under the Earth's zonal field: the one home of the J2 rates.

Two theories, kept apart on purpose:

- :func:`j2_secular_rates_radps`: the classical first-order J2 rates of the mean Keplerian angles (Vallado,
  *Fundamentals of Astrodynamics and Applications*, 4th ed., ch. 9; Brouwer 1959 to first order), used where
  a closed form is the point: orbit design (:mod:`constellations.sso`), the light chief propagation of
  :mod:`sim.kernels.roe`, the dense replay track of :mod:`sim.record.rerun`;
- :func:`secular_rates`: the rates of keepsim's mean-element theory, the one the mean propagator and the
  planners integrate: Brouwer's J2 and J2^2 terms, the Eckstein–Hechler J2^2 term in the mean argument of
  latitude, and the Eckstein–Hechler J3..J6 terms when ``earth.zonals`` has them (see
  :mod:`sim.kernels.mean_elements`, "Secular rates", for the choice of terms).
  :func:`j2_secular_part` is its J2 part in fewer array passes, for the propagator's stepping
  (:mod:`sim.propagation.mean_run`); the two are checked equal to 1e-13 in the tests, but they round
  differently, so each caller keeps the one it has.
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import DEFAULT_EARTH, EarthModel
from sim.kernels.mean_elements import frozen_terms, has_zonals, zonal_g
from sim.kernels.shapes import as_rows, like_input

__all__ = ["j2_secular_part", "j2_secular_rates_radps", "secular_rates"]


def j2_secular_rates_radps(a_m, e, i_rad, earth: EarthModel = DEFAULT_EARTH):
    """First-order J2 secular rates of the mean elements (Vallado, *Fundamentals of
    Astrodynamics and Applications*, 4th ed., ch. 9; Brouwer 1959).

    ``raan' = -3/2 n J2 (Re/p)^2 cos i``, ``argp' = 3/4 n J2 (Re/p)^2 (5 cos^2 i - 1)``,
    ``M' = n [1 + 3/4 J2 (Re/p)^2 sqrt(1-e^2) (3 cos^2 i - 1)]`` with ``n = sqrt(mu/a^3)``, ``p = a(1-e^2)``.

    Returns
    -------
    ``(raan_dot, argp_dot, mean_anomaly_dot)`` in rad/s, each broadcast over the inputs.
    """
    a = np.asarray(a_m, dtype=float)
    e = np.asarray(e, dtype=float)
    n = np.sqrt(earth.mu_m3ps2 / a**3)
    eta = np.sqrt(1.0 - e * e)
    g = earth.j2 * (earth.re_m / (a * eta * eta)) ** 2
    c = np.cos(i_rad)
    return -1.5 * n * g * c, 0.75 * n * g * (5 * c * c - 1), n * (1 + 0.75 * g * eta * (3 * c * c - 1))


def secular_rates(mean_nonsingular: np.ndarray, earth: EarthModel) -> np.ndarray:
    """Time derivatives of the mean elements under the zonal field (no drag).

    With ``n = sqrt(mu/a^3)``, ``eta = sqrt(1 - e^2)``, ``theta = cos i``, ``g = J2/2 (Re/a)^2 / eta^4``
    (Brouwer's gamma_2'):

    - ``d raan/dt = n [-3 g theta + 3/8 g^2 theta ((-5 + 12 eta + 9 eta^2)
      + theta^2 (-35 - 36 eta - 5 eta^2))]`` (first term: ``-3/2 n J2 (Re/p)^2 cos i``);
    - ``d argp/dt = n [3/2 g (5 theta^2 - 1) + 3/32 g^2 (-35 + 24 eta + 25 eta^2
      + theta^2 (90 - 192 eta - 126 eta^2) + theta^4 (385 + 360 eta + 45 eta^2))]``, applied as the
      rotation ``d ex/dt = -argp_dot ey``, ``d ey/dt = argp_dot ex``. With zonals, EH's rotation about
      the frozen point ``(0, eps2)`` with ellipticity ``eps1``, ``d ex/dt = -w ((1 - eps1) ey - eps2)``,
      ``d ey/dt = w (1 + eps1) ex``, is written to first order with ``f1 = rdpom eps1`` and
      ``f2 = rdpom eps2`` (``rdpom = w / n`` at first order), which stay regular at the critical
      inclination: ``d ex/dt = -w ey + n (f1 ey + f2)``, ``d ey/dt = w ex + n f1 ex``;
    - ``d alpha/dt = n [1 + 3/2 g (eta (3 theta^2 - 1) + 5 theta^2 - 1)
      + 9/4 J2^2 (Re/a)^4 (9 - 263/12 s^2 + 341/24 s^4)]``, s = sin i (J2^2: Eckstein–Hechler);
    - ``da/dt = di/dt = 0``; J3..J6 (if in ``earth.zonals``): Eckstein–Hechler near-circular terms.

    References: Brouwer (1959), secular parts of l'', g'', h''; Eckstein & Hechler (1970).

    Parameters
    ----------
    mean_nonsingular : (6,) or (n, 6) mean elements.
    earth : Earth constants.

    Returns
    -------
    (6,) or (n, 6) rates ``(m/s, 1/s, 1/s, rad/s, rad/s, rad/s)``.
    """
    m, single = as_rows(mean_nonsingular, "mean_nonsingular", copy=True)
    a, ex, ey, inc = m[:, 0], m[:, 1], m[:, 2], m[:, 3]
    n0 = np.sqrt(earth.mu_m3ps2 / a**3)
    eta = np.sqrt(1.0 - (ex * ex + ey * ey))
    eta2 = eta * eta
    gam = 0.5 * earth.j2 * (earth.re_m / a) ** 2 / eta2**2
    th = np.cos(inc)
    th2 = th * th
    s = np.sin(inc)
    s2 = s * s
    g = zonal_g(a, earth)
    raan_dot = -3.0 * gam * th + 0.375 * gam**2 * th * ((-5.0 + 12.0 * eta + 9.0 * eta2)
                                                        + th2 * (-35.0 - 36.0 * eta - 5.0 * eta2))
    argp_dot = 1.5 * gam * (5.0 * th2 - 1.0) + 3.0 / 32.0 * gam**2 * (
        -35.0 + 24.0 * eta + 25.0 * eta2 + th2 * (90.0 - 192.0 * eta - 126.0 * eta2)
        + th2 * th2 * (385.0 + 360.0 * eta + 45.0 * eta2))
    alpha_dot = (1.0 + 1.5 * gam * (eta * (3.0 * th2 - 1.0) + 5.0 * th2 - 1.0)
                 + 2.25 * g[2] ** 2 * (9.0 - 263.0 / 12.0 * s2 + 341.0 / 24.0 * s2 * s2))
    w = n0 * argp_dot
    dex = -w * ey
    dey = w * ex
    if has_zonals(earth):
        g4, g6 = g[4], g[6]
        s4, s6 = s2 * s2, s2 * s2 * s2
        _, rdpomp, f1, f2 = frozen_terms(g, s2, s)
        w = w + n0 * rdpomp
        dex = -w * ey + n0 * (f1 * ey + f2)
        dey = w * ex + n0 * f1 * ex
        raan_dot = raan_dot + th * (0.9375 * g4 * (7.0 * s2 - 4.0)
                                    + 3.28125 * g6 * (2.0 - 9.0 * s2 + 8.25 * s4))
        alpha_dot = alpha_dot + (15.0 / 16.0 * g4 * (8.0 - 31.0 * s2 + 24.5 * s4)
                                 + 105.0 / 32.0 * g6 * (-10.0 / 3.0 + 25.0 * s2 - 48.75 * s4 + 27.5 * s6))
    zero = np.zeros_like(a)
    out = np.stack([zero, dex, dey, zero, n0 * raan_dot, n0 * alpha_dot], axis=1)
    return like_input(out, single)


def j2_secular_part(a_m, e2, i_rad, earth: EarthModel):
    """J2 part of :func:`secular_rates` as ``(w, raan_dot, alpha_dot)``, rad/s, (n,) each.

    ``w`` is the apsidal rate (``d ex/dt = -w ey``, ``d ey/dt = w ex``); the same equations (Brouwer 1959
    first order and J2^2, Eckstein–Hechler J2^2 in alpha) with fewer array passes, checked equal in the tests.
    ``a_m`` mean semi-major axis (n,), ``e2`` the squared mean eccentricity (n,), ``i_rad`` the inclination (n,).
    """
    inv_a = 1.0 / a_m
    n0 = np.sqrt(earth.mu_m3ps2 * inv_a) * inv_a
    eta2 = 1.0 - e2
    eta = np.sqrt(eta2)
    q2 = earth.re_m * inv_a
    q2 *= q2
    gam = (0.5 * earth.j2) * q2 / (eta2 * eta2)
    th = np.cos(i_rad)
    th2 = th * th
    s2 = 1.0 - th2
    ng = n0 * gam
    raan = ng * th * (-3.0 + 0.375 * gam * ((-5.0 + eta * (12.0 + 9.0 * eta))
                                            - th2 * (35.0 + eta * (36.0 + 5.0 * eta))))
    w = ng * (1.5 * (5.0 * th2 - 1.0) + 3.0 / 32.0 * gam * (
        -35.0 + eta * (24.0 + 25.0 * eta) + th2 * (90.0 - eta * (192.0 + 126.0 * eta)
                                                   + th2 * (385.0 + eta * (360.0 + 45.0 * eta)))))
    j2q2 = earth.j2 * q2
    alpha = n0 * (1.0 + 1.5 * gam * (eta * (3.0 * th2 - 1.0) + 5.0 * th2 - 1.0)
                  + 2.25 * j2q2 * j2q2 * (9.0 - s2 * (263.0 / 12.0 - 341.0 / 24.0 * s2)))
    return w, raan, alpha
