"""Reference frames: inertial <-> RTN (radial, transverse, normal) and inertial <-> Earth-fixed.

The inertial frame is the one the states are given in (J2 about its +Z axis). The Earth-fixed frame
is the inertial frame rotated about +Z by the Earth rotation angle ``theta(t) = theta0 + omega t``
(no precession, nutation or polar motion: consistent with a zonal-only field about inertial +Z).

RTN axes (CCSDS convention): ``r_hat = r/|r|``, ``n_hat = (r x v)/|r x v|``, ``t_hat = n_hat x r_hat``.
Shapes: states ``(6,)`` or ``(n, 6)``; vectors ``(3,)`` or ``(n, 3)``.
"""

from __future__ import annotations

import math

import numpy as np


def rtn_basis(state: np.ndarray) -> np.ndarray:
    """RTN unit vectors as the rows of a matrix: shape ``(3, 3)`` or ``(n, 3, 3)``.

    ``basis @ x_eci`` gives RTN components; ``basis.T @ x_rtn`` (or ``einsum('nji,nj->ni')``) gives ECI.
    """
    s = np.asarray(state, dtype=float)
    r = s[..., :3]
    v = s[..., 3:6]
    rhat = r / np.sqrt(np.sum(r * r, axis=-1, keepdims=True))
    h = _cross(r, v)
    nhat = h / np.sqrt(np.sum(h * h, axis=-1, keepdims=True))
    that = _cross(nhat, rhat)
    return np.stack([rhat, that, nhat], axis=-2)


def _rtn_to_eci_one(w: list[float], s: list[float]) -> np.ndarray:
    """:func:`rtn_to_eci` of one vector ``w`` (3,) for one state ``s`` (6,), in Python floats."""
    x, y, z, vx, vy, vz = s[:6]
    r = math.sqrt(x * x + y * y + z * z)
    rh = (x / r, y / r, z / r)
    hx, hy, hz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    h = math.sqrt(hx * hx + hy * hy + hz * hz)
    nh = (hx / h, hy / h, hz / h)
    th = (nh[1] * rh[2] - nh[2] * rh[1], nh[2] * rh[0] - nh[0] * rh[2], nh[0] * rh[1] - nh[1] * rh[0])
    return np.array([w[0] * rh[i] + w[1] * th[i] + w[2] * nh[i] for i in range(3)])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis (3,) (``np.cross`` costs ~50 us per call on single vectors)."""
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=-1)


def eci_to_rtn(vec_eci: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Components of inertial vectors in the RTN frame of ``state`` (same leading shape)."""
    basis = rtn_basis(state)
    return np.einsum("...ij,...j->...i", basis, np.asarray(vec_eci, dtype=float))


def rtn_to_eci(vec_rtn: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Inertial components of vectors given in the RTN frame of ``state``."""
    if np.ndim(state) == 1 and np.ndim(vec_rtn) == 1:  # one vector (every executed impulse): scalar arithmetic
        return _rtn_to_eci_one([float(x) for x in vec_rtn], [float(x) for x in state])
    basis = rtn_basis(state)
    return np.einsum("...ji,...j->...i", basis, np.asarray(vec_rtn, dtype=float))


def relative_rtn(chief: np.ndarray, deputy: np.ndarray) -> np.ndarray:
    """Relative position and velocity of ``deputy`` in the rotating RTN frame of ``chief``.

    Returns ``(..., 6)``: position in RTN (m) and velocity seen in the rotating frame (m/s),
    ``v_rel = C (v_d - v_c) - omega x rho`` with ``omega = (r x v)/r^2`` along n_hat.
    """
    c = np.asarray(chief, dtype=float)
    d = np.asarray(deputy, dtype=float)
    basis = rtn_basis(c)
    dr = np.einsum("...ij,...j->...i", basis, d[..., :3] - c[..., :3])
    dv = np.einsum("...ij,...j->...i", basis, d[..., 3:6] - c[..., 3:6])
    r2 = np.einsum("...i,...i->...", c[..., :3], c[..., :3])
    w = np.linalg.norm(np.cross(c[..., :3], c[..., 3:6]), axis=-1) / r2
    omega = np.zeros_like(dr)
    omega[..., 2] = w
    return np.concatenate([dr, dv - np.cross(omega, dr)], axis=-1)


def rotation_z(angle_rad) -> np.ndarray:
    """Active rotation matrices about +Z: ``(3, 3)`` or ``(n, 3, 3)``."""
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def eci_to_ecef(r_eci_m: np.ndarray, theta_rad) -> np.ndarray:
    """Earth-fixed position from inertial position for Earth rotation angle(s) ``theta_rad``."""
    rot = rotation_z(-np.asarray(theta_rad, dtype=float))
    return np.einsum("...ij,...j->...i", rot, np.asarray(r_eci_m, dtype=float))


def ecef_to_eci(r_ecef_m: np.ndarray, theta_rad) -> np.ndarray:
    """Inertial position from Earth-fixed position (inverse of :func:`eci_to_ecef`)."""
    rot = rotation_z(np.asarray(theta_rad, dtype=float))
    return np.einsum("...ij,...j->...i", rot, np.asarray(r_ecef_m, dtype=float))


def geocentric_lat_lon(r_ecef_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Geocentric latitude and east longitude (radians) of Earth-fixed positions."""
    r = np.asarray(r_ecef_m, dtype=float)
    lon = np.arctan2(r[..., 1], r[..., 0])
    lat = np.arctan2(r[..., 2], np.hypot(r[..., 0], r[..., 1]))
    return lat, lon


def geodetic_lat_lon_height(r_ecef_m: np.ndarray, re_m: float, flattening: float):
    """Geodetic latitude, longitude (rad) and height (m) above the ellipsoid (Bowring, 2 iterations).

    Accurate to well under a millimetre for LEO heights.
    """
    r = np.asarray(r_ecef_m, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    e2 = flattening * (2.0 - flattening)
    b = re_m * (1.0 - flattening)
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    lat = np.arctan2(z, p * (1.0 - e2))
    for _ in range(3):
        sl = np.sin(lat)
        n = re_m / np.sqrt(1.0 - e2 * sl * sl)
        h = np.where(np.abs(np.cos(lat)) > 1e-10, p / np.maximum(np.cos(lat), 1e-300) - n,
                     np.abs(z) - b)
        lat = np.arctan2(z, p * (1.0 - e2 * n / (n + h)))
    sl = np.sin(lat)
    n = re_m / np.sqrt(1.0 - e2 * sl * sl)
    cl = np.cos(lat)
    h = np.where(np.abs(cl) > 1e-10, p / np.where(np.abs(cl) > 1e-10, cl, 1.0) - n, np.abs(z) - b)
    return lat, lon, h
