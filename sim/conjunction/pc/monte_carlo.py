"""Monte Carlo 2-D Pc of one conjunction: sampling in the encounter plane, Clopper-Pearson interval."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from sim.conjunction.pc.plane import PcStatus, plane_inputs

__all__ = ["McResult", "pc_monte_carlo_2d"]


@dataclass(frozen=True, eq=False)
class McResult:
    """Monte Carlo estimate: ``pc = hits/trials`` with a Clopper-Pearson ``confidence`` interval."""

    pc: float
    ci_low: float
    ci_high: float
    hits: int
    trials: int
    confidence: float
    status: int



def pc_monte_carlo_2d(miss_xz_m, cov_xz_m2, hbr_m, *, n_samples: int = 1_000_000, rng=None,
                      confidence: float = 0.95, chunk: int = 1_000_000) -> McResult:
    """Monte Carlo 2-D Pc of ONE conjunction: sample ``u ~ N(0, C)`` in the plane, count ``|u - m| <= R``.

    The (clipped) covariance is factored by its eigen-decomposition, so PSD matrices work. ``rng`` is a
    ``numpy.random.Generator`` or an int seed (default seed 0). The interval is Clopper-Pearson (1934):
    ``[B(alpha/2; k, n-k+1), B(1-alpha/2; k+1, n-k)]`` with B the beta quantile.
    """
    if int(n_samples) < 1:
        raise ValueError(f"n_samples: must be >= 1, got {n_samples}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: must be in (0, 1), got {confidence}")
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(0 if rng is None else rng)
    m = np.asarray(miss_xz_m, dtype=float).reshape(2)
    _, p1, p2, s1, s2, r, status, bad, p_log = plane_inputs(m, np.asarray(cov_xz_m2, dtype=float).reshape(2, 2),
                                                             float(hbr_m), None)
    n = int(n_samples)
    if status[0] & PcStatus.INVALID_COVARIANCE:
        return McResult(float("nan"), float("nan"), float("nan"), 0, 0, confidence, int(status[0]))
    if status[0] & PcStatus.DETERMINED:  # certain hit or miss: no sampling (0 trials), the exact value
        pc = float(np.exp(p_log[0]))
        return McResult(pc, pc, pc, 0, 0, confidence, int(status[0]))
    if r[0] == 0:
        return McResult(0.0, 0.0, 0.0, 0, n, confidence, int(status[0]))
    hits, done = 0, 0
    while done < n:
        k = min(chunk, n - done)
        u = rng.standard_normal((k, 2)) * np.array([s1[0], s2[0]])
        hits += int(np.count_nonzero((u[:, 0] - p1[0]) ** 2 + (u[:, 1] - p2[0]) ** 2 <= r[0] ** 2))
        done += k
    alpha = 1.0 - confidence
    lo = 0.0 if hits == 0 else float(special.betaincinv(hits, n - hits + 1, alpha / 2))
    hi = 1.0 if hits == n else float(special.betaincinv(hits + 1, n - hits, 1 - alpha / 2))
    return McResult(hits / n, lo, hi, hits, n, confidence, int(status[0]))
