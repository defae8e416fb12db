"""Quasi-nonsingular relative orbital elements (ROE) of a deputy with respect to a chief.

Element layout
--------------
Mean nonsingular elements (input) ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)`` with ``alpha = argp + M``
the MEAN argument of latitude. Relative elements (output), dimensionless, in this order::

    roe = (da, dlambda, dex, dey, dix, diy)
    da      = (a_d - a_c) / a_c
    dlambda = (alpha_d - alpha_c) + (raan_d - raan_c) cos i_c
    dex,dey = e_d - e_c                       (eccentricity-vector difference)
    dix,diy = (i_d - i_c, (raan_d - raan_c) sin i_c)

D'Amico, *Autonomous formation flying in low Earth orbit*, PhD thesis, TU Delft, 2010, ch. 2;
D'Amico & Montenbruck, "Proximity operations of formation-flying spacecraft using an
eccentricity/inclination vector separation", JGCD 29(3), 2006, sec. II. Multiply by ``a_c`` for metres
(``a_c * |de|`` is the "a delta e" of the helix).

What the module offers
----------------------
- :func:`roe_from_mean` and its inverse :func:`deputy_from_roe`;
- the first-order map ROE -> relative position/velocity in the chief RTN frame (:func:`rtn_from_roe`,
  :func:`roe_from_rtn`), valid for a near-circular chief and separations << a;
- J2 secular evolution (:func:`roe_stm_j2`, :func:`propagate_roe_j2`, :func:`propagate_chief_secular_j2`);
- the e/i-vector geometry: :func:`ei_angle_rad`, :func:`min_rn_separation_m`.

Shapes: element arrays are ``(..., 6)`` (pairs of chief/deputy broadcast together); time arrays
``(m,)`` add an axis before the components: ``(..., m, 6)``.
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import DEFAULT_EARTH, EarthModel
from sim.kernels.elements import wrap_pi
from sim.kernels.secular import j2_secular_rates_radps

__all__ = [
    "deputy_from_roe",
    "ei_angle_rad",
    "min_rn_separation_m",
    "propagate_chief_secular_j2",
    "propagate_roe_j2",
    "roe_from_mean",
    "roe_from_rtn",
    "roe_stm_j2",
    "rtn_from_mean",
    "rtn_from_roe",
    "rtn_matrix",
]


def _elements(x: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] != 6:
        raise ValueError(f"{name}: expected shape (..., 6), got {arr.shape}")
    return arr


def _check_chief(chief: np.ndarray) -> None:
    if np.any(chief[..., 0] <= 0):
        raise ValueError(f"chief_mean: a_m must be > 0 m, got min {np.min(chief[..., 0])} m")
    si = np.sin(chief[..., 3])
    if np.any(np.abs(si) < 1e-8):
        raise ValueError("chief_mean: i_rad must be away from 0 and pi (node undefined, diy singular)")


def roe_from_mean(chief_mean: np.ndarray, deputy_mean: np.ndarray) -> np.ndarray:
    """Quasi-nonsingular ROE of deputies with respect to chiefs (D'Amico 2010, ch. 2).

    Parameters
    ----------
    chief_mean, deputy_mean : (..., 6) mean nonsingular elements ``(a_m, ex, ey, i_rad, raan_rad,
        alpha_rad)``; the leading shapes broadcast (one chief against many deputies, or pairs).

    Returns
    -------
    (..., 6) ``(da, dlambda, dex, dey, dix, diy)``, dimensionless. Angle differences are wrapped to
    [-pi, pi).

    Examples
    --------
    >>> import numpy as np
    >>> c = np.array([7e6, 0.0, 0.0, 1.7, 0.0, 0.0])
    >>> d = c + np.array([0.0, 1e-4, 0.0, 0.0, 0.0, 0.0])
    >>> float(roe_from_mean(c, d)[2])
    0.0001
    """
    c = _elements(chief_mean, "chief_mean")
    d = _elements(deputy_mean, "deputy_mean")
    _check_chief(c)
    c, d = np.broadcast_arrays(c, d)
    draan = wrap_pi(d[..., 4] - c[..., 4])
    dalpha = wrap_pi(d[..., 5] - c[..., 5])
    ci, si = np.cos(c[..., 3]), np.sin(c[..., 3])
    return np.stack([
        (d[..., 0] - c[..., 0]) / c[..., 0],
        wrap_pi(dalpha + draan * ci),
        d[..., 1] - c[..., 1],
        d[..., 2] - c[..., 2],
        d[..., 3] - c[..., 3],
        draan * si,
    ], axis=-1)


def deputy_from_roe(chief_mean: np.ndarray, roe: np.ndarray) -> np.ndarray:
    """Deputy mean nonsingular elements from the chief's and the ROE (exact inverse of
    :func:`roe_from_mean`).

    Parameters
    ----------
    chief_mean : (..., 6) chief mean elements ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``.
    roe : (..., 6) ``(da, dlambda, dex, dey, dix, diy)``, dimensionless (broadcast with the chief).

    Returns
    -------
    (..., 6) deputy mean elements; ``raan`` and ``alpha`` are not wrapped.
    """
    c = _elements(chief_mean, "chief_mean")
    r = _elements(roe, "roe")
    _check_chief(c)
    c, r = np.broadcast_arrays(c, r)
    draan = r[..., 5] / np.sin(c[..., 3])
    return np.stack([
        c[..., 0] * (1.0 + r[..., 0]),
        c[..., 1] + r[..., 2],
        c[..., 2] + r[..., 3],
        c[..., 3] + r[..., 4],
        c[..., 4] + draan,
        c[..., 5] + r[..., 1] - draan * np.cos(c[..., 3]),
    ], axis=-1)


def rtn_matrix(u_rad: np.ndarray) -> np.ndarray:
    """The 6x6 map ``x_rtn / (a, a, a, a n, a n, a n) = M(u) roe`` for a near-circular chief.

    Rows (D'Amico 2010, ch. 2; D'Amico & Montenbruck 2006, sec. II), with ``u`` the chief's mean
    argument of latitude::

        dr_R / a     = da - dex cos u - dey sin u
        dr_T / a     = dlambda + 2 dex sin u - 2 dey cos u
        dr_N / a     = dix sin u - diy cos u
        dv_R / (a n) = dex sin u - dey cos u
        dv_T / (a n) = -3/2 da + 2 dex cos u + 2 dey sin u
        dv_N / (a n) = dix cos u + diy sin u

    The ``-3/2 n da t`` along-track drift is carried by ``dlambda`` itself (see :func:`roe_stm_j2`),
    so the map is instantaneous. Velocities are rates of the RTN components (rotating frame), as in
    :func:`sim.kernels.frames.relative_rtn`. Signs checked against exact Cartesian differences in the tests.

    Returns
    -------
    (..., 6, 6) for ``u_rad`` of shape ``(...)``.
    """
    u = np.asarray(u_rad, dtype=float)
    cu, su = np.cos(u), np.sin(u)
    z, o = np.zeros_like(u), np.ones_like(u)
    rows = [
        [o, z, -cu, -su, z, z],
        [z, o, 2 * su, -2 * cu, z, z],
        [z, z, z, z, su, -cu],
        [z, z, su, -cu, z, z],
        [-1.5 * o, z, 2 * cu, 2 * su, z, z],
        [z, z, z, z, cu, su],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def _scales(a_m, mu_m3ps2):
    a = np.asarray(a_m, dtype=float)
    an = a * np.sqrt(mu_m3ps2 / a**3)
    return np.stack([a, a, a, an, an, an], axis=-1)


def rtn_from_roe(roe: np.ndarray, a_m, u_rad, mu_m3ps2: float = DEFAULT_EARTH.mu_m3ps2) -> np.ndarray:
    """Relative position (m) and rotating-frame velocity (m/s) in the chief RTN frame from ROE.

    Parameters
    ----------
    roe : (..., 6) ROE, dimensionless.
    a_m : chief semi-major axis, m, broadcastable to ``roe[..., 0]``.
    u_rad : chief mean argument of latitude, rad, broadcastable to ``roe[..., 0]``.
    mu_m3ps2 : gravitational parameter.

    Returns
    -------
    (..., 6) ``(dr_R, dr_T, dr_N, dv_R, dv_T, dv_N)`` in m and m/s. First order in the separation
    and in the chief eccentricity: errors ~ |rho|^2 / a and ~ e_c |rho| (see :func:`rtn_matrix`).
    """
    r = _elements(roe, "roe")
    shape = np.broadcast_shapes(r.shape[:-1], np.shape(a_m), np.shape(u_rad))
    r = np.broadcast_to(r, shape + (6,))
    m = rtn_matrix(np.broadcast_to(u_rad, shape))
    return np.einsum("...ij,...j->...i", m, r) * _scales(np.broadcast_to(a_m, shape), mu_m3ps2)


def roe_from_rtn(x_rtn: np.ndarray, a_m, u_rad, mu_m3ps2: float = DEFAULT_EARTH.mu_m3ps2) -> np.ndarray:
    """Inverse of :func:`rtn_from_roe`: ROE from a relative RTN state (m, m/s), same conventions."""
    x = _elements(x_rtn, "x_rtn")
    shape = np.broadcast_shapes(x.shape[:-1], np.shape(a_m), np.shape(u_rad))
    x = np.broadcast_to(x, shape + (6,))
    y = x / _scales(np.broadcast_to(a_m, shape), mu_m3ps2)
    m = rtn_matrix(np.broadcast_to(u_rad, shape))
    return np.linalg.solve(m, y[..., None])[..., 0]


def rtn_from_mean(chief_mean: np.ndarray, deputy_mean: np.ndarray,
                  mu_m3ps2: float = DEFAULT_EARTH.mu_m3ps2) -> np.ndarray:
    """Linearised relative RTN state (m, m/s) of deputies from mean elements of both: (..., 6)."""
    c = _elements(chief_mean, "chief_mean")
    return rtn_from_roe(roe_from_mean(c, deputy_mean), c[..., 0], c[..., 5], mu_m3ps2)


def propagate_chief_secular_j2(chief_mean: np.ndarray, t_s, earth: EarthModel = DEFAULT_EARTH) -> np.ndarray:
    """Mean elements under first-order J2 secular rates only (a, |e|, i constant; e vector rotates).

    A light stand-in for the full mean propagator, enough to give the chief's mean argument of
    latitude for :func:`rtn_from_roe` along a :func:`propagate_roe_j2` arc.

    Parameters
    ----------
    chief_mean : (..., 6) mean elements. t_s : (m,) seconds from the elements' epoch.

    Returns
    -------
    (..., m, 6) mean elements; angles not wrapped.
    """
    c = _elements(chief_mean, "chief_mean")[..., None, :]
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    e = np.hypot(c[..., 1], c[..., 2])
    draan, dargp, dm = j2_secular_rates_radps(c[..., 0], e, c[..., 3], earth)
    rot = dargp * t
    cr, sr = np.cos(rot), np.sin(rot)
    out = np.broadcast_to(c, c.shape[:-2] + (t.size, 6)).copy()
    out[..., 1] = c[..., 1] * cr - c[..., 2] * sr
    out[..., 2] = c[..., 1] * sr + c[..., 2] * cr
    out[..., 4] = c[..., 4] + draan * t
    out[..., 5] = c[..., 5] + (dargp + dm) * t
    return out


def roe_stm_j2(chief_mean: np.ndarray, dt_s, earth: EarthModel = DEFAULT_EARTH) -> np.ndarray:
    """State transition matrix of the ROE under Keplerian motion plus J2 secular effects.

    Near-circular form: the first-order J2 rates linearised about the chief, keeping terms in
    ``da`` and ``dix`` and neglecting those proportional to the chief eccentricity (Koenig, Guffanti &
    D'Amico, "New state transition matrices for spacecraft relative motion in perturbed orbits",
    JGCD 40(7), 2017, their J2 STM with e_c -> 0; D'Amico 2010, sec. 2.4). With
    ``kappa = 3/4 n J2 (Re/p)^2``, ``eta = sqrt(1-e_c^2)``, ``P = 3 cos^2 i - 1``, ``Q = 5 cos^2 i - 1``::

        dlambda' = -(3/2 n + 7/2 kappa (1+eta) P) da - kappa (4+3 eta) sin 2i dix
        de'      = kappa Q  J de      (rotation of de at the perigee rate; J = [[0,-1],[1,0]])
        diy'     = 7/2 kappa sin 2i da + 2 kappa sin^2 i dix
        da' = dix' = 0

    (derived as differences of the absolute rates of :func:`sim.kernels.secular.j2_secular_rates_radps`; verified in the
    tests against differenced secular propagation of both spacecraft).

    Parameters
    ----------
    chief_mean : (..., 6) chief mean elements at the start.
    dt_s : (m,) propagation times, s.

    Returns
    -------
    (..., m, 6, 6) with ``roe(t) = Phi(t) @ roe(0)``.
    """
    c = _elements(chief_mean, "chief_mean")
    _check_chief(c)
    t = np.atleast_1d(np.asarray(dt_s, dtype=float))
    a = c[..., 0][..., None]
    i = c[..., 3][..., None]
    e2 = (c[..., 1] ** 2 + c[..., 2] ** 2)[..., None]
    eta = np.sqrt(1.0 - e2)
    n = np.sqrt(earth.mu_m3ps2 / a**3)
    kappa = 0.75 * n * earth.j2 * (earth.re_m / (a * (1.0 - e2))) ** 2
    ci, si = np.cos(i), np.sin(i)
    p_ = 3 * ci * ci - 1
    q_ = 5 * ci * ci - 1
    s2 = 2 * si * ci
    rot = kappa * q_ * t
    cr, sr = np.cos(rot), np.sin(rot)
    phi = np.zeros(np.broadcast_shapes(a.shape, t.shape) + (6, 6))
    for k in range(6):
        phi[..., k, k] = 1.0
    phi[..., 1, 0] = -(1.5 * n + 3.5 * kappa * (1 + eta) * p_) * t
    phi[..., 1, 4] = -kappa * (4 + 3 * eta) * s2 * t
    phi[..., 2, 2] = cr
    phi[..., 2, 3] = -sr
    phi[..., 3, 2] = sr
    phi[..., 3, 3] = cr
    phi[..., 5, 0] = 3.5 * kappa * s2 * t
    phi[..., 5, 4] = 2 * kappa * si * si * t
    return phi


def propagate_roe_j2(roe0: np.ndarray, chief_mean0: np.ndarray, t_s,
                     earth: EarthModel = DEFAULT_EARTH) -> np.ndarray:
    """ROE at times ``t_s`` from ROE and chief mean elements at t = 0 (:func:`roe_stm_j2`).

    Parameters
    ----------
    roe0 : (..., 6) initial ROE (dimensionless), broadcast with ``chief_mean0`` (..., 6).
    t_s : (m,) times since the initial epoch, s.

    Returns
    -------
    (..., m, 6) ROE; pair with :func:`propagate_chief_secular_j2` for the chief's ``a`` and ``alpha``
    and :func:`rtn_from_roe` for the relative trajectory.

    Examples
    --------
    >>> import numpy as np
    >>> chief = np.array([6892945.0, 0.0, 0.0, np.deg2rad(97.44), 0.0, 0.0])
    >>> roe0 = np.array([0.0, 0.0, 0.0, 300.0, 0.0, 1000.0]) / chief[0]
    >>> propagate_roe_j2(roe0, chief, [0.0, 86400.0]).shape
    (2, 6)
    """
    r = _elements(roe0, "roe0")
    phi = roe_stm_j2(chief_mean0, t_s, earth)
    return np.einsum("...ij,...j->...i", phi, r[..., None, :])


def ei_angle_rad(roe: np.ndarray) -> np.ndarray:
    """Angle between the relative eccentricity and inclination vectors, rad in [0, pi]: (...,).

    0 (or pi) means parallel (anti-parallel) vectors, the passively safe helix; pi/2 means
    perpendicular, where the radial-normal separation vanishes (D'Amico & Montenbruck 2006, sec. II).
    """
    r = _elements(roe, "roe")
    de = r[..., 2:4]
    di = r[..., 4:6]
    cross = de[..., 0] * di[..., 1] - de[..., 1] * di[..., 0]
    dot = np.einsum("...i,...i->...", de, di)
    return np.abs(np.arctan2(cross, dot))


def min_rn_separation_m(roe: np.ndarray, a_m) -> np.ndarray:
    """Minimum separation in the radial-normal plane over one orbit, m: (...,).

    With ``da = 0`` the relative orbit projected on the R-N plane is
    ``dr_R = -a |de| cos(u - phi)``, ``dr_N = a |di| sin(u - theta)``. Minimising
    ``dr_R^2 + dr_N^2`` over u (write it as a constant plus ``A cos 2u + B sin 2u``) gives::

        d_min = sqrt(2) a |de . di| / sqrt(|de|^2 + |di|^2 + |de + di| |de - di|)

    which is ``a min(|de|, |di|)`` for parallel vectors and 0 for perpendicular ones
    (D'Amico & Montenbruck 2006, sec. II; re-derived here, checked against brute force in the tests).
    The ``da`` and ``dlambda`` components are ignored (``da != 0`` offsets the radial coordinate).

    Parameters
    ----------
    roe : (..., 6) ROE. a_m : chief semi-major axis, m, broadcastable.
    """
    r = _elements(roe, "roe")
    de = r[..., 2:4]
    di = r[..., 4:6]
    dot = np.abs(np.einsum("...i,...i->...", de, di))
    s = np.einsum("...i,...i->...", de, de) + np.einsum("...i,...i->...", di, di)
    plus = np.linalg.norm(de + di, axis=-1)
    minus = np.linalg.norm(de - di, axis=-1)
    den = s + plus * minus
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(den > 0, np.sqrt(2.0) * dot / np.sqrt(np.where(den > 0, den, 1.0)), 0.0)
    return np.asarray(a_m, dtype=float) * frac
