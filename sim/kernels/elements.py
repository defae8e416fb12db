"""Orbital element conversions: Cartesian <-> Keplerian <-> near-circular nonsingular.

Every kernel takes a state of shape ``(6,)`` or ``(n, 6)`` (satellites first, components last) and
returns the same leading shape. Angles are radians, lengths metres, speeds m/s.

Element sets
------------
Keplerian ``(a_m, e, i_rad, raan_rad, argp_rad, mean_anomaly_rad)``; elliptic orbits only.

Nonsingular ``(a_m, ex, ey, i_rad, raan_rad, u_rad)`` with ``ex = e cos(argp)``, ``ey = e sin(argp)``
and ``u = argp + true anomaly`` the (true) argument of latitude. It stays regular at e = 0; it is
singular only at i = 0 (where the node is undefined and ``raan`` is set to 0).

The mean argument of latitude ``alpha = argp + M`` is what averaged theories use; convert with
:func:`true_to_mean_latitude` / :func:`mean_to_true_latitude`.

References: Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., algorithms 9-10
(RV2COE, COE2RV); the nonsingular form follows the near-circular elements of Eckstein & Hechler
(CNES, 1970) as used by Orekit's ``CircularOrbit``.
"""

from __future__ import annotations

import numpy as np

from sim.kernels.shapes import as_rows, like_input

TWO_PI = 2.0 * np.pi


def wrap_2pi(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap angles to [0, 2 pi)."""
    return np.mod(angle_rad, TWO_PI)


def wrap_pi(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return np.mod(np.asarray(angle_rad) + np.pi, TWO_PI) - np.pi


def solve_kepler(mean_anomaly_rad: np.ndarray, e: np.ndarray, tol: float = 1e-15) -> np.ndarray:
    """Eccentric anomaly E from M = E - e sin E (elliptic, vectorised Newton iteration)."""
    m = np.asarray(mean_anomaly_rad, dtype=float)
    e = np.asarray(e, dtype=float)
    mw = wrap_pi(m)
    ecc = np.where(e < 0.8, mw, np.pi * np.sign(mw) + (mw == 0))
    ecc = np.broadcast_to(ecc, np.broadcast_shapes(mw.shape, e.shape)).copy()
    for _ in range(50):
        f = ecc - e * np.sin(ecc) - mw
        step = f / (1.0 - e * np.cos(ecc))
        ecc = ecc - step
        if np.all(np.abs(step) < tol):
            break
    return ecc + (m - mw)


def true_from_eccentric(ecc_anomaly_rad, e):
    """True anomaly from eccentric anomaly (elliptic)."""
    return 2.0 * np.arctan2(np.sqrt(1.0 + e) * np.sin(ecc_anomaly_rad / 2.0),
                            np.sqrt(1.0 - e) * np.cos(ecc_anomaly_rad / 2.0))


def eccentric_from_true(true_anomaly_rad, e):
    """Eccentric anomaly from true anomaly (elliptic)."""
    return 2.0 * np.arctan2(np.sqrt(1.0 - e) * np.sin(true_anomaly_rad / 2.0),
                            np.sqrt(1.0 + e) * np.cos(true_anomaly_rad / 2.0))


def mean_from_true(true_anomaly_rad, e):
    """Mean anomaly from true anomaly (elliptic); continuous in the angle (no wrapping)."""
    nu = np.asarray(true_anomaly_rad, dtype=float)
    nw = wrap_pi(nu)
    big_e = eccentric_from_true(nw, e)
    return big_e - e * np.sin(big_e) + (nu - nw)


def true_from_mean(mean_anomaly_rad, e):
    """True anomaly from mean anomaly (elliptic); continuous in the angle (no wrapping)."""
    m = np.asarray(mean_anomaly_rad, dtype=float)
    mw = wrap_pi(m)
    return true_from_eccentric(solve_kepler(mw, e), e) + (m - mw)


def true_to_mean_latitude(u_rad, ex, ey):
    """Mean argument of latitude alpha = argp + M from the true one u = argp + nu (nonsingular)."""
    e = np.hypot(ex, ey)
    argp = np.arctan2(ey, ex)
    nu = np.asarray(u_rad) - argp
    return argp + mean_from_true(nu, e)


def mean_to_true_latitude(alpha_rad, ex, ey):
    """True argument of latitude u from the mean one alpha = argp + M (nonsingular)."""
    e = np.hypot(ex, ey)
    argp = np.arctan2(ey, ex)
    return argp + true_from_mean(np.asarray(alpha_rad) - argp, e)


def mean_circular_position_eci(mean_nonsingular: np.ndarray, alpha_rad) -> np.ndarray:
    """Positions (k, 3) on the circle of radius ``a`` in the mean plane of ``mean_nonsingular`` (6,) at mean arguments
    of latitude ``alpha_rad`` (k,) (taken to true ones with the mean e-vector): where a satellite will be,
    to the kilometre, for burn windows (shadow, station masks)."""
    a, ex, ey, inc, raan = np.asarray(mean_nonsingular, dtype=float)[:5]
    u = mean_to_true_latitude(np.asarray(alpha_rad, dtype=float), ex, ey)
    c_o, s_o, c_i, s_i = np.cos(raan), np.sin(raan), np.cos(inc), np.sin(inc)
    cu, su = np.cos(u), np.sin(u)
    return a * np.stack([c_o * cu - s_o * su * c_i, s_o * cu + c_o * su * c_i, su * s_i], axis=-1)


def _plane_axes(i, raan, u):
    """Unit radial and along-track (in-plane, 90 deg ahead) vectors for argument of latitude u."""
    cO, sO = np.cos(raan), np.sin(raan)
    ci, si = np.cos(i), np.sin(i)
    cu, su = np.cos(u), np.sin(u)
    p = np.stack([cO, sO, np.zeros_like(cO)], axis=-1)
    q = np.stack([-sO * ci, cO * ci, si], axis=-1)
    rhat = cu[:, None] * p + su[:, None] * q
    that = -su[:, None] * p + cu[:, None] * q
    return rhat, that


def nonsingular_to_cartesian(elements: np.ndarray, mu_m3ps2: float) -> np.ndarray:
    """Cartesian state ``(x, y, z, vx, vy, vz)`` from nonsingular elements ``(a, ex, ey, i, raan, u)``.

    Parameters
    ----------
    elements : (6,) or (n, 6) array, metres and radians.
    mu_m3ps2 : gravitational parameter, m^3/s^2.
    """
    el, single = as_rows(elements, "elements")
    a, ex, ey, i, raan, u = el.T
    e2 = ex * ex + ey * ey
    if np.any(e2 >= 1.0) or np.any(a <= 0):
        raise ValueError("elements: nonsingular conversion needs an elliptic orbit (a > 0, e < 1)")
    p = a * (1.0 - e2)
    ecosnu = ex * np.cos(u) + ey * np.sin(u)
    esinnu = ex * np.sin(u) - ey * np.cos(u)
    r = p / (1.0 + ecosnu)
    sq = np.sqrt(mu_m3ps2 / p)
    rhat, that = _plane_axes(i, raan, u)
    out = np.empty_like(el)
    out[:, :3] = r[:, None] * rhat
    out[:, 3:] = (sq * esinnu)[:, None] * rhat + (sq * (1.0 + ecosnu))[:, None] * that
    return like_input(out, single)


def cartesian_to_nonsingular(state: np.ndarray, mu_m3ps2: float) -> np.ndarray:
    """Nonsingular elements ``(a, ex, ey, i, raan, u)`` from a Cartesian state (inverse of above).

    ``raan`` and ``u`` are wrapped to [0, 2 pi). For i = 0 the node is undefined: raan = 0 and u is
    measured from +X.
    """
    s, single = as_rows(state, "state")
    r = s[:, :3]
    v = s[:, 3:]
    rn = np.linalg.norm(r, axis=1)
    v2 = np.einsum("ij,ij->i", v, v)
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=1)
    if np.any(hn <= 0):
        raise ValueError("state: rectilinear orbit (r parallel to v) has no orbital plane")
    energy = v2 / 2.0 - mu_m3ps2 / rn
    if np.any(energy >= 0):
        raise ValueError("state: orbit is not elliptic (specific energy >= 0)")
    a = -mu_m3ps2 / (2.0 * energy)
    w = h / hn[:, None]
    i = np.arccos(np.clip(w[:, 2], -1.0, 1.0))
    raan = np.arctan2(w[:, 0], -w[:, 1])
    equatorial = np.hypot(w[:, 0], w[:, 1]) < 1e-14
    raan = np.where(equatorial, 0.0, raan)
    node = np.stack([np.cos(raan), np.sin(raan), np.zeros_like(raan)], axis=1)
    m = np.cross(w, node)
    rdotv = np.einsum("ij,ij->i", r, v)
    evec = ((v2 - mu_m3ps2 / rn)[:, None] * r - rdotv[:, None] * v) / mu_m3ps2
    ex = np.einsum("ij,ij->i", evec, node)
    ey = np.einsum("ij,ij->i", evec, m)
    u = np.arctan2(np.einsum("ij,ij->i", r, m), np.einsum("ij,ij->i", r, node))
    out = np.stack([a, ex, ey, i, wrap_2pi(raan), wrap_2pi(u)], axis=1)
    return like_input(out, single)


def keplerian_to_nonsingular(kep: np.ndarray) -> np.ndarray:
    """``(a, e, i, raan, argp, M)`` -> ``(a, ex, ey, i, raan, u)``."""
    k, single = as_rows(kep, "kep")
    a, e, i, raan, argp, m = k.T
    if np.any((e < 0) | (e >= 1)):
        raise ValueError("e: Keplerian elements need 0 <= e < 1")
    nu = true_from_mean(m, e)
    out = np.stack([a, e * np.cos(argp), e * np.sin(argp), i, raan, wrap_2pi(argp + nu)], axis=1)
    return like_input(out, single)


def nonsingular_to_keplerian(ns: np.ndarray) -> np.ndarray:
    """``(a, ex, ey, i, raan, u)`` -> ``(a, e, i, raan, argp, M)``; argp = 0 when e = 0."""
    n, single = as_rows(ns, "ns")
    a, ex, ey, i, raan, u = n.T
    e = np.hypot(ex, ey)
    argp = wrap_2pi(np.arctan2(ey, ex))
    m = wrap_2pi(mean_from_true(u - argp, e))
    out = np.stack([a, e, i, raan, argp, m], axis=1)
    return like_input(out, single)


def keplerian_to_cartesian(kep: np.ndarray, mu_m3ps2: float) -> np.ndarray:
    """Cartesian state from Keplerian elements ``(a, e, i, raan, argp, M)``."""
    return nonsingular_to_cartesian(keplerian_to_nonsingular(kep), mu_m3ps2)


def cartesian_to_keplerian(state: np.ndarray, mu_m3ps2: float) -> np.ndarray:
    """Keplerian elements ``(a, e, i, raan, argp, M)`` from a Cartesian state."""
    return nonsingular_to_keplerian(cartesian_to_nonsingular(state, mu_m3ps2))


def mean_motion_radps(a_m, mu_m3ps2: float):
    """Keplerian mean motion n = sqrt(mu / a^3), rad/s."""
    return np.sqrt(mu_m3ps2 / np.asarray(a_m, dtype=float) ** 3)
