"""Orbit-averaged (single-averaged) lunisolar rates of the mean elements, in vector (Milankovitch) form.

The tidal potential of a body of gravitational parameter ``mu_b`` at geocentric position ``s = d s_hat``
is expanded in Legendre polynomials of ``r / d`` (the indirect term, the body's pull on the Earth,
removes the degree-1 term); its degree-2 (quadrupole) and degree-3 (octupole) terms are averaged over
the satellite's Kepler orbit with the body held fixed over that orbit (one orbit is 1.5 h, a lunar month
27 d). With ``<r r^T> = a^2 [(1 - e^2)/2 I + 5/2 e e^T - 1/2 j j^T]`` (``j = sqrt(1 - e^2) h_hat``, ``e``
the eccentricity vector) the averaged disturbing functions are::

    R2 = mu_b a^2 / (4 d^3) [1 - 6 e^2 + 15 (e.s)^2 - 3 (j.s)^2]
    R3 = 5 mu_b a^3 / (16 d^4) (e.s) [24 e^2 - 3 - 35 (e.s)^2 + 15 (j.s)^2]

(``R3`` from the orbit averages ``<r^3 P3>``, worked out in the eccentric anomaly; it vanishes for a
circular orbit but its gradient in ``e`` does not, so it is the leading forcing of a near-circular
eccentricity vector by the Moon, ~2 % of ``mu_b a / d^3`` per ``n a``). The vectors move by Milankovitch's
equations (S. Tremaine, J. Touma & F. Namouni, *Satellite dynamics on the Laplace surface*, Astron. J.
137, 3706, 2009, sec. 2; J. Touma, S. Tremaine & M. Kazandjian, *Gauss's method for secular dynamics,
softened*, MNRAS 394, 1085, 2009; R. R. Allan & G. E. Cook, *The long-period motion of the plane of a
distant circular orbit*, Proc. R. Soc. A 280, 1964, for the circular case)::

    dj/dt = (j x grad_j R + e x grad_e R) / sqrt(mu a)
    de/dt = (j x grad_e R + e x grad_j R) / sqrt(mu a)

with ``R`` the disturbing function (the acceleration is ``+grad R``); a is constant. The vectors are
written in the orbit's node frame ``(n_hat, m_hat, h_hat)`` (``n_hat`` the ascending node, ``m_hat = h_hat x
n_hat``), where ``e = (ex, ey, 0)`` and ``j = (0, 0, sqrt(1 - e^2))``; then ``di/dt = -dj_y / eta``,
``draan/dt = dj_x / (eta sin i)``, ``dex/dt = de_x + cos i draan/dt ey``, ``dey/dt = de_y - cos i draan/dt ex``
(the node frame turns with the node). The mean argument of latitude follows Lagrange's planetary
equations (Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., ch. 9, Lagrangian form of
the variation of parameters)::

    dalpha/dt = -(2 / (n a)) dR/da + eta / ((1 + eta) n a^2) e dR/de - cos i draan/dt

(``dR/da = (2 R2 + 3 R3) / a``; the Kepler mean motion and the zonal terms come from
:func:`sim.kernels.secular.secular_rates`). For a circular orbit this is ``dh_hat/dt = -(3 mu_b / (2 n d^3))
(h_hat . s_hat)(h_hat x s_hat)`` and ``dalpha/dt = -(mu_b / (n d^3)) (1 - 3 (h_hat . s_hat)^2) - cos i
draan/dt``.

What is neglected
-----------------
- Degree >= 4 of the tidal expansion: relative to the quadrupole ``O((a/d)^2)``, ~3e-4 for the Moon at
  LEO (measured at 700 km against the exact tide: 3e-4 in i and raan, 7e-4 in alpha, 3e-3 in the
  octupole-driven e-vector rate), 1e-8 for the Sun.
- The body's motion over one orbit (``O(T_orbit / T_month)`` in the short-period terms, which average out)
  and the short-period terms themselves (osculating ``a`` oscillates by ~0.5 m at 2u; mean and osculating
  elements are related by the J2 theory only); the cross terms of third body and J2 (second order).
- The body is a point mass; the Earth's offset from the Earth-Moon barycentre is the ephemeris's business
  (:mod:`sim.forces.third_body`).
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import EarthModel
from sim.forces.third_body import MU_M3PS2
from sim.kernels.shapes import as_rows, like_input

__all__ = ["third_body_rates", "tidal_a_offset_m", "tidal_rates"]

#: Below this ``|sin i|`` the node is undefined: raan and its terms in ex, ey, alpha are set to 0.
MIN_SIN_I = 1e-12


def _node_frame(inc, raan):
    """(n, 3) unit vectors n_hat, m_hat, h_hat of the node frame, in the inertial frame."""
    ci, si, co, so = np.cos(inc), np.sin(inc), np.cos(raan), np.sin(raan)
    zero = np.zeros_like(inc)
    n_hat = np.stack([co, so, zero], axis=1)
    m_hat = np.stack([-ci * so, ci * co, si], axis=1)
    h_hat = np.stack([si * so, -si * co, ci], axis=1)
    return n_hat, m_hat, h_hat


def tidal_rates(a, ex, ey, inc, s_node, d_m, mu_b, mu):
    """Averaged quadrupole + octupole rates of one body for (n,) orbits (kernel of :func:`third_body_rates`).

    Parameters
    ----------
    a, ex, ey, inc : (n,) mean elements (m, -, -, rad).
    s_node : (n, 3) unit vector to the body in each orbit's node frame ``(n_hat, m_hat, h_hat)``.
    d_m : (n,) distance of the body, m.
    mu_b, mu : gravitational parameters of the body and the Earth, m^3/s^2.

    Returns
    -------
    (n, 6) ``(0, dex/dt, dey/dt, di/dt, draan/dt, dalpha/dt)``, 1/s and rad/s (alpha without the mean motion).
    """
    sx, sy, sz = s_node[:, 0], s_node[:, 1], s_node[:, 2]
    e2 = ex * ex + ey * ey
    eta = np.sqrt(1.0 - e2)
    es = ex * sx + ey * sy
    js = eta * sz
    k2 = mu_b * a * a / (4.0 * d_m**3)
    k3 = 5.0 * mu_b * a**3 / (16.0 * d_m**4)
    big = 24.0 * e2 - 3.0 - 35.0 * es * es + 15.0 * js * js
    r2 = k2 * (1.0 - 6.0 * e2 + 15.0 * es * es - 3.0 * js * js)
    r3 = k3 * es * big
    # Gradients: grad_e R = ge_e e + ge_s s, grad_j R = gj_s s (quadrupole and octupole terms together).
    ge_e = -12.0 * k2 + 48.0 * k3 * es
    ge_s = 30.0 * k2 * es + k3 * (big - 70.0 * es * es)
    gj_s = -6.0 * k2 * js + 30.0 * k3 * es * js
    gex, gey, gez = ge_e * ex + ge_s * sx, ge_e * ey + ge_s * sy, ge_s * sz
    gjx, gjy, gjz = gj_s * sx, gj_s * sy, gj_s * sz
    ang = np.sqrt(mu * a)
    # j x g = eta (-g_y, g_x, 0); e x g = (ey g_z, -ex g_z, ex g_y - ey g_x).
    dj_x = (-eta * gjy + ey * gez) / ang
    dj_y = (eta * gjx - ex * gez) / ang
    de_x = (-eta * gey + ey * gjz) / ang
    de_y = (eta * gex - ex * gjz) / ang
    si, ci = np.sin(inc), np.cos(inc)
    big_i = np.abs(si) > MIN_SIN_I
    raan_dot = np.divide(dj_x, eta * si, out=np.zeros_like(a), where=big_i)
    n_mean = ang / (a * a)
    h_s2 = sz * sz
    e_dr_de = k2 * (-12.0 * e2 + 30.0 * es * es + 6.0 * e2 * h_s2) + k3 * es * (
        big + 48.0 * e2 - 70.0 * es * es - 30.0 * e2 * h_s2)
    out = np.empty((a.shape[0], 6))
    out[:, 0] = 0.0
    out[:, 1] = de_x + ci * raan_dot * ey
    out[:, 2] = de_y - ci * raan_dot * ex
    out[:, 3] = -dj_y / eta
    out[:, 4] = raan_dot
    out[:, 5] = (-2.0 * (2.0 * r2 + 3.0 * r3) / (n_mean * a * a) + eta / ((1.0 + eta) * n_mean * a * a) * e_dr_de
                 - ci * raan_dot)
    return out


def _averaged_potential(a, ex, ey, s_node, d_m, mu_b):
    """``R2 + R3`` of the module docstring, m^2/s^2, (n,)."""
    sx, sy, sz = s_node[:, 0], s_node[:, 1], s_node[:, 2]
    e2 = ex * ex + ey * ey
    es = ex * sx + ey * sy
    js2 = (1.0 - e2) * sz * sz
    return (mu_b * a * a / (4.0 * d_m**3) * (1.0 - 6.0 * e2 + 15.0 * es * es - 3.0 * js2)
            + 5.0 * mu_b * a**3 / (16.0 * d_m**4) * es * (24.0 * e2 - 3.0 - 35.0 * es * es + 15.0 * js2))


def _node_components(s, n_hat, m_hat, h_hat):
    d = np.linalg.norm(s, axis=1)
    s_hat = s / d[:, None]
    return np.stack([np.einsum("ij,ij->i", s_hat, n_hat), np.einsum("ij,ij->i", s_hat, m_hat),
                     np.einsum("ij,ij->i", s_hat, h_hat)], axis=1), d


def tidal_a_offset_m(r_m: np.ndarray, mean_nonsingular: np.ndarray, body_positions_m: dict[str, np.ndarray],
                     earth: EarthModel, mu_m3ps2: dict[str, float] | None = None) -> np.ndarray:
    """Osculating minus mean semi-major axis caused by the third bodies at the satellite's position, m.

    With the bodies fixed the energy ``v^2/2 - mu/r - R(r)`` is conserved, so the osculating ``a`` follows
    the disturbing function: ``a_osc - a_mean = (2 a^2 / mu) (R(r) - Rbar)``, with the exact point-mass
    ``R(r) = mu_b (1/|s - r| - 1/|s| - r.s/|s|^3)`` (Montenbruck & Gill, *Satellite Orbits*, 2000, sec. 3.3)
    and its orbit average ``Rbar`` of the module docstring (first order in the perturbation). It reaches
    ~1 m at LEO (Moon and Sun together), i.e. ~12 km of along-track drift in 90 days if a mean state is
    made from an osculating one without it: convert with it in both directions whenever the mean-element
    path runs with third bodies.

    Parameters
    ----------
    r_m : (3,) or (n, 3) inertial positions, m.
    mean_nonsingular : (6,) or (n, 6) the matching mean elements (only a, ex, ey, i, raan are used).
    body_positions_m, earth, mu_m3ps2 : as :func:`third_body_rates`.

    Returns
    -------
    () or (n,) ``a_osc - a_mean``, m.
    """
    if mu_m3ps2 is None:
        mu_m3ps2 = MU_M3PS2
    m, single = as_rows(mean_nonsingular, "mean_nonsingular")
    r, _ = as_rows(r_m, "r_m", 3)
    n = m.shape[0]
    r = np.broadcast_to(r, (n, 3))
    a = m[:, 0]
    frame = _node_frame(m[:, 3], m[:, 4])
    pot = np.zeros(n)
    for name, pos in body_positions_m.items():
        mu_b = float(mu_m3ps2[name])
        s = np.broadcast_to(np.asarray(pos, dtype=float), (n, 3))
        s_node, d = _node_components(s, *frame)
        exact = mu_b * (1.0 / np.linalg.norm(s - r, axis=1) - 1.0 / d - np.einsum("ij,ij->i", r, s) / d**3)
        pot += exact - _averaged_potential(a, m[:, 1], m[:, 2], s_node, d, mu_b)
    out = 2.0 * a * a / earth.mu_m3ps2 * pot
    return like_input(out, single)


def third_body_rates(mean_nonsingular: np.ndarray, body_positions_m: dict[str, np.ndarray], earth: EarthModel,
                     mu_m3ps2: dict[str, float] | None = None) -> np.ndarray:
    """Orbit-averaged rates of the mean elements caused by third bodies (see the module docstring).

    Parameters
    ----------
    mean_nonsingular : (6,) or (n, 6) mean ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)`` in keepsim's inertial frame.
    body_positions_m : ``{name: (3,) or (n, 3)}`` geocentric inertial positions of the bodies, m
        (:func:`sim.forces.third_body.position_m`), held fixed over the orbit.
    earth : Earth constants (``mu_m3ps2``).
    mu_m3ps2 : gravitational parameters by body name, m^3/s^2 (default
        :data:`sim.forces.third_body.MU_M3PS2`).

    Returns
    -------
    (6,) or (n, 6) ``(0, dex/dt 1/s, dey/dt 1/s, di/dt rad/s, draan/dt rad/s, dalpha/dt rad/s)``, the
    sum over the bodies; ``dalpha/dt`` excludes the Kepler mean motion.

    Example
    -------
    >>> import numpy as np
    >>> from sim.core.constants import EarthModel
    >>> m = np.array([6378137.0 + 700e3, 0.0, 0.0, np.radians(98.0), 0.0, 0.0])
    >>> rates = third_body_rates(m, {"sun": np.array([1.496e11, 0.0, 0.0])}, EarthModel())
    >>> rates.shape
    (6,)
    """
    if mu_m3ps2 is None:
        mu_m3ps2 = MU_M3PS2
    m, single = as_rows(mean_nonsingular, "mean_nonsingular")
    n = m.shape[0]
    out = np.zeros((n, 6))
    if n == 0:
        return like_input(out, single)
    a, ex, ey, inc, raan = m[:, 0], m[:, 1], m[:, 2], m[:, 3], m[:, 4]
    n_hat, m_hat, h_hat = _node_frame(inc, raan)
    for name, pos in body_positions_m.items():
        if name not in mu_m3ps2:
            raise ValueError(f"body_positions_m: unknown body {name!r}; known: {', '.join(sorted(mu_m3ps2))}")
        s = np.broadcast_to(np.asarray(pos, dtype=float), (n, 3))
        s_node, d = _node_components(s, n_hat, m_hat, h_hat)
        out += tidal_rates(a, ex, ey, inc, s_node, d, float(mu_m3ps2[name]), earth.mu_m3ps2)
    return like_input(out, single)
