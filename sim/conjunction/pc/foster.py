"""Foster's 2-D Pc integral over the hard-body disk, reduced to 1-D and integrated adaptively in log space.

Foster & Estes (NASA JSC-25898, 1992), reduced to 1-D as in Alfano (2005, "A numerical implementation of
spherical object collision probability", J. Astronaut. Sci. 53(1)): along the minor axis the Gaussian is
integrated analytically (erf/erfcx), along the major axis numerically with a vectorised adaptive
Gauss-Legendre rule *in log space*, so the relative precision holds from Pc ~ 1 down to Pc far below the
double range (``log_pc`` stays finite).
"""

from __future__ import annotations

import numpy as np
from scipy import special

from sim.conjunction.pc.plane import Pc2D, PcStatus, finish, plane_inputs

__all__ = ["pc_foster_2d"]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)
_SQRT1_2 = np.sqrt(0.5)


def _log_interval_prob(p2, h, s2):
    """log of P(|Z - p2| <= h) for Z ~ N(0, s2^2), p2 >= 0, h >= 0, accurate in both tails.

    Straddling (h > p2): ``(erf(b) + erf(-a))/2``, a sum of positives. Tail (h <= p2):
    ``Q(a) - Q(b) = Q(a) (1 - exp(d))`` with ``Q(t) = erfcx(t/sqrt2) exp(-t^2/2)/2`` and
    ``d = -2 p2 h/s2^2 + log erfcx(b/sqrt2) - log erfcx(a/sqrt2)`` (no cancellation in ``b^2 - a^2``).
    """
    a = (p2 - h) / s2
    b = (p2 + h) / s2
    with np.errstate(divide="ignore", invalid="ignore"):
        straddle = np.log(0.5 * (special.erf(b * _SQRT1_2) + special.erf(-a * _SQRT1_2)))
        ea, eb = special.erfcx(a * _SQRT1_2), special.erfcx(b * _SQRT1_2)
        d = -2.0 * p2 * h / (s2 * s2) + np.log(eb) - np.log(ea)
        tail = np.log(0.5 * ea) - 0.5 * a * a + np.log(-np.expm1(d))
    return np.where(h > p2, straddle, tail)


def _log_integrand(th, p1, p2, s1, s2, r):
    """log f(theta): x = p1 + R sin(theta) along the major axis, half-chord h = R cos(theta)."""
    x = p1 + r * np.sin(th)
    h = r * np.cos(th)
    with np.errstate(divide="ignore"):
        return (np.log(h) - _LOG_SQRT_2PI - np.log(s1) - 0.5 * (x / s1) ** 2
                + _log_interval_prob(p2, h, s2))


def _breakpoints(p1, p2, s1, s2, r, n_uniform=8, grade=4.0, n_grade=24):
    """Initial partition of [-pi/2, pi/2]: uniform, plus the integrand's features (see pc_foster_2d),
    each surrounded by a geometric mesh (ratio ``grade``) down to the finest theta scale of the
    integrand, ``w = s2 / (R (1 + k))`` (k: Mahalanobis distance of the disk), so that no peak narrower
    than the uniform intervals can be missed by the first rule evaluations.
    """
    n = p1.size
    uni = np.broadcast_to(np.linspace(-np.pi / 2, np.pi / 2, n_uniform + 1), (n, n_uniform + 1))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        t_outer = np.where(p1 < r, -np.arcsin(np.minimum(p1 / r, 1.0)), np.nan)
        t_inner = np.where(p2 < r, np.arccos(np.minimum(p2 / r, 1.0)), np.nan)
        # Boundary point of the disk closest to the origin in the Mahalanobis metric, tau in [0, pi/2]:
        tau = np.linspace(0.0, np.pi / 2, 65)[None, :]
        f = ((p1[:, None] - r[:, None] * np.cos(tau)) / s1[:, None]) ** 2 + \
            ((p2[:, None] - r[:, None] * np.sin(tau)) / s2[:, None]) ** 2
        tau = tau[0, np.argmin(f, axis=1)]
        for _ in range(4):
            ct, st = np.cos(tau), np.sin(tau)
            g1 = 2 * r * ((p1 - r * ct) * st / s1 ** 2 - (p2 - r * st) * ct / s2 ** 2)
            g2 = 2 * r * ((r * st * st + (p1 - r * ct) * ct) / s1 ** 2
                          + (r * ct * ct + (p2 - r * st) * st) / s2 ** 2)
            tau = np.clip(tau - np.where(g2 > 0, g1 / g2, 0.0), 0.0, np.pi / 2)
        t_close = -np.arcsin(np.cos(tau))
        inside = p1 * p1 + p2 * p2 <= r * r
        k = np.where(inside, 0.0, np.sqrt(((p1 - r * np.cos(tau)) / s1) ** 2 + ((p2 - r * np.sin(tau)) / s2) ** 2))
        w = s2 / (r * (1.0 + k))
    feats = np.stack([t_outer, t_inner, -t_inner, t_close], axis=1)
    steps = w[:, None] * grade ** np.arange(n_grade)[None, :]
    steps = np.where(steps < 1.0, steps, np.nan)
    graded = (feats[:, :, None] + np.concatenate([steps, -steps], axis=1)[:, None, :]).reshape(n, -1)
    pts = np.concatenate([uni, feats, np.clip(graded, -np.pi / 2, np.pi / 2)], axis=1)
    pts = np.where(np.isfinite(pts), pts, -np.pi / 2)
    return np.sort(pts, axis=1)


def _gl_eval(ci, a, b, prm):
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    th = mid[:, None] + half[:, None] * _GL_X[None, :]
    g = _log_integrand(th, *(q[ci][:, None] for q in prm))
    return g, half


def _adaptive_log_pc(p1, p2, s1, s2, r, rtol, max_levels=60, max_intervals=4_000_000):
    """Vectorised adaptive bisection with a 10-point Gauss-Legendre rule on each interval.

    Values are kept scaled by ``exp(-L)`` per conjunction, ``L`` the running maximum of the log integrand,
    so no value over- or underflows. A pair of halves is accepted when it changes its parent's value by
    less than ``rtol * max(own value, total * width/pi)``; the integrand is positive, so the summed
    change is <= 2 rtol total (conservative: it is the parent's error, the halves are far better).
    ``rtol`` is floored at ``100 eps |log f|max``: the relative precision of exp(log f) itself.
    """
    n = p1.size
    prm = (p1, p2, s1, s2, r)
    bp = _breakpoints(p1, p2, s1, s2, r)
    a, b = bp[:, :-1].ravel(), bp[:, 1:].ravel()
    ci = np.repeat(np.arange(n), bp.shape[1] - 1)
    keep = b - a > 1e-14
    ci, a, b = ci[keep], a[keep], b[keep]
    g, half = _gl_eval(ci, a, b, prm)
    big = np.full(n, -np.inf)
    np.maximum.at(big, ci, g.max(axis=1))
    scale = np.where(np.isfinite(big), big, 0.0)
    val = half * (np.exp(g - scale[ci, None]) @ _GL_W)
    acc = np.zeros(n)
    converged = np.ones(n, dtype=bool)
    for _ in range(max_levels):
        if ci.size == 0:
            break
        if ci.size > max_intervals:
            converged[np.unique(ci)] = False
            break
        mid = 0.5 * (a + b)
        ci2, a2, b2 = np.concatenate([ci, ci]), np.concatenate([a, mid]), np.concatenate([mid, b])
        g2, half2 = _gl_eval(ci2, a2, b2, prm)
        np.maximum.at(big, ci2, g2.max(axis=1))
        new_scale = np.where(np.isfinite(big), big, 0.0)
        fac = np.exp(scale - new_scale)
        acc *= fac
        val = val * fac[ci]
        scale = new_scale
        v2 = half2 * (np.exp(g2 - scale[ci2, None]) @ _GL_W)
        k = ci.size
        vl, vr = v2[:k], v2[k:]
        child = vl + vr
        total = acc.copy()
        np.add.at(total, ci, child)
        width = b - a
        tol = np.maximum(rtol, 100 * np.finfo(float).eps * np.abs(scale))[ci]
        ok = (np.abs(child - val) <= tol * np.maximum(child, total[ci] * width / np.pi)) | (width < 1e-13)
        np.add.at(acc, ci[ok], child[ok])
        nk = ~ok
        ci = np.concatenate([ci[nk], ci[nk]])
        a, b = np.concatenate([a[nk], mid[nk]]), np.concatenate([mid[nk], b[nk]])
        val = np.concatenate([vl[nk], vr[nk]])
    else:
        converged[np.unique(ci)] = False
    np.add.at(acc, ci, val)
    with np.errstate(divide="ignore"):
        return scale + np.log(acc), converged



def pc_foster_2d(miss_xz_m, cov_xz_m2, hbr_m, *, relative_speed_mps=None, rtol: float = 1e-10) -> Pc2D:
    """Foster 2-D Pc, the Gaussian integrated over the hard-body disk, for one or many conjunctions.

    ``Pc = (1/2pi sqrt|C|) iint_{|u - m| <= R} exp(-u^T C^-1 u / 2) du`` (Foster & Estes 1992). In the
    principal axes (s1 >= s2, miss |p1|, |p2|) with ``x = p1 + R sin(theta)``, ``h = R cos(theta)``
    (Alfano 2005, with the chord written in theta so that the integrand is smooth)::

        Pc = int_{-pi/2}^{pi/2} R cos(theta) phi(x/s1)/s1 [Phi((p2 + h)/s2) - Phi((p2 - h)/s2)] d theta

    integrated adaptively in log space. Initial breakpoints sit on the integrand's features: the
    major-axis peak (``x = 0``), the chord edges crossing the minor axis (``h = p2``), and the disk point
    closest to the origin in the Mahalanobis metric (the peak when Pc is tiny).

    Parameters
    ----------
    miss_xz_m : ``(2,)`` or ``(n, 2)`` miss vector in the plane, m.
    cov_xz_m2 : ``(2, 2)`` or ``(n, 2, 2)`` plane covariance, m^2.
    hbr_m : scalar or ``(n,)`` hard-body radius, m (>= 0; 0 gives Pc = 0).
    relative_speed_mps : optional scalar or ``(n,)``; zero flags the pair and gives NaN.
    rtol : requested relative accuracy (the achieved one is usually far better, see the tests).

    Example
    -------
    >>> round(float(pc_foster_2d([0.0, 10.0], [[625.0, 0.0], [0.0, 2500.0]], 5.0).pc), 6)  # Chan case 1
    0.009742
    """
    shape, p1, p2, s1, s2, r, status, skip, p_log = plane_inputs(miss_xz_m, cov_xz_m2, hbr_m, relative_speed_mps)
    todo = ~skip
    if todo.any():
        lp, conv = _adaptive_log_pc(p1[todo], p2[todo], s1[todo], s2[todo], r[todo], rtol)
        p_log[todo] = lp
        status[np.flatnonzero(todo)[~conv]] |= PcStatus.NOT_CONVERGED
    return finish(p_log, status, s1, s2, r, shape)
