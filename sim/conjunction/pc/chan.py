"""Chan's equal-area series for the 2-D Pc (F. K. Chan, *Spacecraft Collision Probability*, 2008, ch. 5).

The disk is replaced by the equal-area disk of the isotropic problem, ``u = R^2/(s1 s2)``,
``v = (x/s1)^2 + (z/s2)^2``, and the isotropic integral is the non-central chi-square (Rician) sum
``sum_m Poisson(m; v/2) P(m+1, u/2)``, summed here to convergence in log space (exact when ``s1 == s2``).
"""

from __future__ import annotations

import numpy as np
from scipy import special

from sim.conjunction.pc.plane import Pc2D, finish, plane_inputs

__all__ = ["pc_chan_2d"]


def _log_gammainc_lower(a, x):
    """log P(a, x) (regularised lower incomplete gamma), no underflow: series when P is tiny."""
    p = special.gammainc(a, x)
    with np.errstate(divide="ignore"):
        out = np.log(p)
    small = p < 1e-280
    if np.any(small):
        a_s, x_s = np.broadcast_to(a, p.shape)[small], np.broadcast_to(x, p.shape)[small]
        term, tot = np.ones_like(x_s), np.ones_like(x_s)
        for k in range(1, 2000):  # P = x^a e^-x / Gamma(a+1) sum_k x^k / ((a+1)..(a+k)), x < a + 1 here
            term = term * x_s / (a_s + k)
            tot += term
            if np.all(term < 1e-17 * tot):
                break
        with np.errstate(divide="ignore"):
            out[small] = a_s * np.log(x_s) - x_s - special.gammaln(a_s + 1) + np.log(tot)
    return out


def _rician_log_far(u, v):
    """log of the same isotropic disk integral written as the Rician (non-central chi-square, 2 dof)
    integral ``int_0^u 1/2 exp(-(w+v)/2) I0(sqrt(v w)) dw``, for a miss so large in sigmas that the series'
    peak cannot be located in double precision. The integrand grows towards the disk edge, so a
    Gauss-Legendre rule on the last few e-folding lengths below ``u`` carries the whole integral."""
    z_edge = np.sqrt(v * u)
    slope = 0.5 * (np.sqrt(v / u) - 1.0) if z_edge > 1.0 else 0.0  # d ln f / dw at the edge
    span = u if slope * u <= 40.0 else 40.0 / slope
    x, w = np.polynomial.legendre.leggauss(64)
    nodes = u - 0.5 * span * (x + 1.0)
    z = np.sqrt(v * nodes)
    log_f = -0.5 * (nodes + v) + z + np.log(special.i0e(z)) - np.log(2.0)
    return special.logsumexp(log_f, b=0.5 * span * w)


def _chan_log_one(u, v):
    """log sum_m Poisson(m; v/2) P(m+1, u/2), the isotropic disk integral (Chan 2008, ch. 5).

    The terms are log-concave in m (a Poisson pmf times a Poisson survival function), so the peak m* is
    found by a refining grid search and the sum taken over m* +- (12 sqrt(m*) + 60) terms.
    """
    lam, x = 0.5 * v, 0.5 * u

    def log_terms(m):
        return special.xlogy(m, lam) - lam - special.gammaln(m + 1) + _log_gammainc_lower(m + 1, x)

    lo, hi = 0.0, np.ceil(lam + 40 * np.sqrt(lam) + 40)
    while hi - lo > 64:
        grid = np.linspace(lo, hi, 65)
        i = int(np.argmax(log_terms(np.round(grid))))
        new_lo, new_hi = grid[max(i - 1, 0)], grid[min(i + 1, 64)]
        if new_hi - new_lo >= hi - lo:  # float resolution of m reached (miss of ~1e8 sigmas or more)
            break
        lo, hi = new_lo, new_hi
    if hi - lo > 64:
        return _rician_log_far(u, v)
    m_star = np.arange(np.floor(lo), np.ceil(hi) + 1)
    m_star = m_star[np.argmax(log_terms(m_star))]
    width = 12 * np.sqrt(m_star + 1) + 60
    lo_m = max(0.0, m_star - width)
    if 2 * width < 20_000:
        m = np.arange(lo_m, m_star + width + 1)
        return special.logsumexp(log_terms(m))
    # a very wide peak (huge miss in sigmas): the terms vary smoothly, sum = integral on a strided grid
    m, step = np.linspace(lo_m, m_star + width, 20_001, retstep=True)
    return special.logsumexp(log_terms(np.round(m))) + np.log(step)


def pc_chan_2d(miss_xz_m, cov_xz_m2, hbr_m, *, relative_speed_mps=None) -> Pc2D:
    """Chan's equal-area series for the 2-D Pc (same inputs and output as :func:`pc_foster_2d`).

    ``Pc = sum_{m>=0} e^{-v/2} (v/2)^m/m! * [1 - e^{-u/2} sum_{k<=m} (u/2)^k/k!]`` with ``u = R^2/(s1 s2)``
    and ``v = (p1/s1)^2 + (p2/s2)^2`` (Chan 2008, ch. 5; the bracket is ``P(m+1, u/2)``). Exact for an
    isotropic covariance; otherwise the error grows with ``s1/s2`` and ``R/s2`` (the equal-area disk).
    """
    shape, p1, p2, s1, s2, r, status, skip, p_log = plane_inputs(miss_xz_m, cov_xz_m2, hbr_m, relative_speed_mps)
    for i in np.flatnonzero(~skip):
        p_log[i] = _chan_log_one(r[i] ** 2 / (s1[i] * s2[i]), (p1[i] / s1[i]) ** 2 + (p2[i] / s2[i]) ** 2)
    return finish(p_log, status, s1, s2, r, shape)
