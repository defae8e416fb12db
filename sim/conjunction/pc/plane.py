"""Shared front and back of the 2-D plane Pc kernels: status flags, principal axes, NPD remediation, Pc2D.

Non-positive-definite covariances follow CARA's eigenvalue clipping (Hall, Hejduk & Johnson 2017,
"Remediating non-positive definite state covariances for collision probability estimation"): eigenvalues of
the 2x2 plane covariance below ``(1e-4 HBR)^2`` are raised to that level and ``PcStatus.REMEDIATED`` is
set; if the larger eigenvalue is not positive the case is ``INVALID_COVARIANCE`` (Pc NaN). Zero relative
velocity gives NaN with ``ZERO_RELATIVE_VELOCITY``. Batch kernels never raise for such per-pair trouble.

Two cases are decided without an estimator (``DETERMINED``), so that every method gives the same, exact answer:
a zero plane covariance (the miss is known exactly: Pc = 1 inside the hard-body circle, 0 outside), and a
hard-body circle that covers the miss by ``SATURATION_SIGMAS`` major standard deviations or more (the mass
outside a circle of radius ``rho`` about the mean is at most ``exp(-rho^2 / (2 sigma_major^2))``, Rayleigh's
tail of the isotropic bound; at 9 sigma that is 2.6e-18, below half an ulp of 1, so Pc = 1 to double
precision, where an estimator overflows or underflows for a huge radius).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["PcStatus", "Pc2D", "NPD_CLIP_FRACTION", "SATURATION_SIGMAS"]

#: Eigenvalue clipping level as a fraction of HBR (CARA ``PcCircle``: ``Fclip = 1e-4``).
NPD_CLIP_FRACTION = 1e-4
#: A hard-body circle reaching this many major standard deviations beyond the miss gives Pc = 1 (module docstring).
SATURATION_SIGMAS = 9.0


class PcStatus(enum.IntFlag):
    """Per-conjunction flags (bitwise OR)."""

    OK = 0
    REMEDIATED = 1              #: plane covariance eigenvalue(s) clipped to (1e-4 HBR)^2
    ZERO_RELATIVE_VELOCITY = 2  #: |v1 - v2| = 0: 2-D Pc undefined, NaN
    INVALID_COVARIANCE = 4      #: non-finite or larger eigenvalue <= 0: NaN
    NOT_CONVERGED = 8           #: quadrature stopped before reaching rtol (value still returned)
    DETERMINED = 16             #: Pc is 0 or 1 exactly (zero covariance, or a saturating hard-body circle)
    NPD_INPUT = 32              #: an input position covariance is not positive semi-definite

    def names(self) -> list[str]:
        return [f.name.lower() for f in PcStatus if f and f in self]



@dataclass(frozen=True, eq=False)
class Pc2D:
    """Output of the plane kernels; every field has the leading shape of the input (``()`` or ``(n,)``).

    ``log_pc`` is the natural log of Pc, finite even when ``pc`` underflows to 0 (``-inf`` for Pc = 0
    exactly, NaN when undefined). ``sigma_*_m`` are the (clipped) principal standard deviations.
    """

    pc: np.ndarray
    log_pc: np.ndarray
    status: np.ndarray
    sigma_major_m: np.ndarray
    sigma_minor_m: np.ndarray



def _principal(miss_xz_m, cov_xz_m2, hbr_m):
    """Eigen-decompose the plane covariances, clip (CARA rule), express the miss in principal axes."""
    m = np.atleast_2d(np.asarray(miss_xz_m, dtype=float))
    c = np.asarray(cov_xz_m2, dtype=float)
    c = c.reshape((1, 2, 2)) if c.ndim == 2 else c
    n = max(m.shape[0], c.shape[0], np.size(hbr_m))
    m = np.broadcast_to(m, (n, 2))
    c = np.broadcast_to(c, (n, 2, 2))
    r = np.broadcast_to(np.asarray(hbr_m, dtype=float).ravel(), (n,))
    a, b, d = c[:, 0, 0], 0.5 * (c[:, 0, 1] + c[:, 1, 0]), c[:, 1, 1]
    half = np.hypot(0.5 * (a - d), b)
    l1 = 0.5 * (a + d) + half
    det = a * d - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        l2 = np.where(l1 > 0, det / l1, 0.5 * (a + d) - half)
    phi = 0.5 * np.arctan2(2.0 * b, a - d)
    cphi, sphi = np.cos(phi), np.sin(phi)
    p1 = np.abs(m[:, 0] * cphi + m[:, 1] * sphi)
    p2 = np.abs(-m[:, 0] * sphi + m[:, 1] * cphi)
    status = np.zeros(n, dtype=np.int64)
    finite = np.isfinite(a) & np.isfinite(b) & np.isfinite(d) & np.isfinite(m).all(axis=1)
    zero = finite & (a == 0) & (b == 0) & (d == 0)
    bad = (~finite | ~(l1 > 0)) & ~zero
    status[bad] |= PcStatus.INVALID_COVARIANCE
    miss = np.hypot(p1, p2)
    with np.errstate(invalid="ignore", over="ignore"):
        reach = r - miss
        saturated = ~bad & ~zero & (reach >= SATURATION_SIGMAS * np.sqrt(l1)) \
            & (reach >= SATURATION_SIGMAS * NPD_CLIP_FRACTION * r)
        clip = (NPD_CLIP_FRACTION * r) ** 2
    decided = zero | saturated
    status[decided] |= PcStatus.DETERMINED
    low = ~bad & ~decided & (r > 0) & (l2 < clip)
    status[low] |= PcStatus.REMEDIATED
    l2 = np.where(low, clip, l2)
    with np.errstate(invalid="ignore"):
        s1 = np.where(decided, np.sqrt(np.maximum(l1, 0.0)), np.sqrt(np.maximum(l1, clip)))
        s2 = np.where(decided, np.sqrt(np.maximum(l2, 0.0)), np.sqrt(l2))
    log_decided = np.where(decided, np.where(miss <= r, 0.0, -np.inf), np.nan)
    return p1, p2, s1, s2, r, status, bad, log_decided


def finish(p_log, status, s1, s2, r, shape):
    p_log = np.where(r == 0, -np.inf, p_log)
    undefined = (status & (PcStatus.INVALID_COVARIANCE | PcStatus.ZERO_RELATIVE_VELOCITY)) != 0
    p_log = np.where(undefined, np.nan, np.minimum(p_log, 0.0))
    out = [np.exp(p_log), p_log, status, s1, s2]
    return Pc2D(*(np.asarray(q).reshape(shape) for q in out))


def plane_inputs(miss_xz_m, cov_xz_m2, hbr_m, relative_speed_mps):
    """Validate and prepare the plane inputs of a batch: ``(shape, p1, p2, s1, s2, r, status, skip, p_log)``.

    ``p_log`` holds the decided rows' log Pc (0 or -inf, see the module docstring) and NaN elsewhere; the
    estimators fill the rows not in ``skip`` (skipped: invalid, zero relative speed, zero radius, decided)."""
    m = np.asarray(miss_xz_m, dtype=float)
    if m.shape[-1:] != (2,) or np.asarray(cov_xz_m2).shape[-2:] != (2, 2):
        raise ValueError(f"miss_xz_m/cov_xz_m2: expected (..., 2) and (..., 2, 2), got {m.shape} "
                         f"and {np.shape(cov_xz_m2)}")
    if np.any(np.asarray(hbr_m) < 0):
        raise ValueError(f"hbr_m: must be >= 0 m, got {hbr_m}")
    shape = np.broadcast_shapes(m.shape[:-1], np.shape(cov_xz_m2)[:-2], np.shape(hbr_m))
    p1, p2, s1, s2, r, status, bad, p_log = _principal(m, cov_xz_m2, hbr_m)
    if relative_speed_mps is not None:
        zero_v = np.broadcast_to(np.asarray(relative_speed_mps, dtype=float).ravel(), r.shape) == 0
        status[zero_v] |= PcStatus.ZERO_RELATIVE_VELOCITY
        bad = bad | zero_v
    return shape, p1, p2, s1, s2, r, status, bad | (r == 0) | ~np.isnan(p_log), p_log
