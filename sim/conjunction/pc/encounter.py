"""The encounter frame: RTN-to-inertial covariance rotation and the projection onto the encounter plane.

Encounter frame (NASA CARA convention, ``PcCircle``): ``y = dv/|dv|`` (``dv = v1 - v2``), ``z = (dr x dv)
/|dr x dv|``, ``x = y x z``; the combined position covariance ``cov1 + cov2`` is projected onto (x, z) and
the miss vector placed at ``(|dr|, 0)`` (states as given, no TCA refinement) or, with ``miss="tca"``, at
the linear closest approach ``(dr . x, 0)``. Shapes: ``(3,)`` vectors or ``(n, 3)`` batches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EncounterPlane", "cov_rtn_to_eci", "encounter_plane"]


@dataclass(frozen=True, eq=False)
class EncounterPlane:
    """Encounter-plane geometry; leading shape ``()`` or ``(n,)``.

    miss_xz_m ``(..., 2)`` m, cov_xz_m2 ``(..., 2, 2)`` m^2, relative_speed_mps ``(...)``,
    basis ``(..., 3, 3)`` rows x, y, z (``basis @ vec_eci`` gives encounter-frame components).
    """

    miss_xz_m: np.ndarray
    cov_xz_m2: np.ndarray
    relative_speed_mps: np.ndarray
    miss_distance_m: np.ndarray
    basis: np.ndarray



def cov_rtn_to_eci(cov_rtn, r_eci_m, v_eci_mps) -> np.ndarray:
    """Rotate an RTN covariance (CCSDS CDM convention) to the inertial frame of ``r``, ``v``.

    ``C_eci = R6 C_rtn R6^T`` with ``R6 = blockdiag(R, R)`` and ``R = [r_hat t_hat n_hat]`` (columns),
    ``r_hat = r/|r|``, ``n_hat = r x v/|r x v|``, ``t_hat = n_hat x r_hat`` (CCSDS 508.0-B-1;
    no ``omega x r`` term in the velocity block, as in CARA's CDM processing).

    Parameters: cov_rtn ``(3, 3)``/``(6, 6)`` or ``(n, k, k)`` (m^2, m^2/s, m^2/s^2); r_eci_m, v_eci_mps
    ``(3,)`` or ``(n, 3)``. Returns the same shape as ``cov_rtn``.
    """
    c = np.asarray(cov_rtn, dtype=float)
    r = np.asarray(r_eci_m, dtype=float)
    v = np.asarray(v_eci_mps, dtype=float)
    k = c.shape[-1]
    if c.shape[-2:] not in ((3, 3), (6, 6)):
        raise ValueError(f"cov_rtn: expected (..., 3, 3) or (..., 6, 6), got shape {c.shape}")
    rhat = r / np.linalg.norm(r, axis=-1, keepdims=True)
    h = np.cross(r, v)
    nhat = h / np.linalg.norm(h, axis=-1, keepdims=True)
    rot = np.stack([rhat, np.cross(nhat, rhat), nhat], axis=-1)  # columns r, t, n
    rk = np.zeros(rot.shape[:-2] + (k, k))
    for i in range(0, k, 3):
        rk[..., i:i + 3, i:i + 3] = rot
    return rk @ c @ np.swapaxes(rk, -1, -2)


def _unit(a):
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0), n[..., 0]


def encounter_plane(r1_m, v1_mps, cov1_m2, r2_m, v2_mps, cov2_m2, *, miss: str = "given") -> EncounterPlane:
    """Encounter-plane miss vector and combined covariance (CARA convention, module docstring).

    Parameters
    ----------
    r1_m, v1_mps, r2_m, v2_mps : ``(3,)`` or ``(n, 3)`` inertial position (m) and velocity (m/s).
    cov1_m2, cov2_m2 : ``(3, 3)``/``(6, 6)`` or ``(n, k, k)`` inertial covariances; position block used.
    miss : ``"given"`` puts the miss at ``(|dr|, 0)`` (CARA "NoAdj"); ``"tca"`` at ``(dr . x, 0)``, the
        linear time of closest approach (both states moved along their velocities).

    When ``dr x dv = 0`` (zero miss, or ``dr`` along ``dv``) any unit ``z`` normal to ``y`` is used; with
    zero relative velocity ``y`` is arbitrary and the Pc kernels return NaN for that pair.
    """
    if miss not in ("given", "tca"):
        raise ValueError(f"miss: expected 'given' or 'tca', got {miss!r}")
    dr = np.asarray(r1_m, dtype=float) - np.asarray(r2_m, dtype=float)
    dv = np.asarray(v1_mps, dtype=float) - np.asarray(v2_mps, dtype=float)
    c = np.asarray(cov1_m2, dtype=float)[..., :3, :3] + np.asarray(cov2_m2, dtype=float)[..., :3, :3]
    dr, dv = np.broadcast_arrays(dr, dv)
    c = np.broadcast_to(c, dr.shape[:-1] + (3, 3))
    c = 0.5 * (c + np.swapaxes(c, -1, -2))
    y, speed = _unit(dv)
    # Fallback axis for degenerate cases: the Cartesian axis least aligned with y.
    y = np.where(speed[..., None] > 0, y, np.array([0.0, 1.0, 0.0]))
    e = np.eye(3)[np.argmin(np.abs(y), axis=-1)]
    z, hn = _unit(np.cross(dr, dv))
    z_alt, _ = _unit(np.cross(y, e))
    z = np.where((hn > 0)[..., None], z, z_alt)
    x = np.cross(y, z)
    basis = np.stack([x, y, z], axis=-2)
    pxz = basis[..., [0, 2], :]
    cov_xz = pxz @ c @ np.swapaxes(pxz, -1, -2)
    dist = np.linalg.norm(dr, axis=-1)
    xm = dist if miss == "given" else np.abs(np.einsum("...i,...i->...", dr, x))
    miss_xz = np.stack([xm, np.zeros_like(xm)], axis=-1)
    return EncounterPlane(miss_xz, cov_xz, speed, dist, basis)
