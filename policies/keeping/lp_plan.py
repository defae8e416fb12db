"""The exact L1 (fuel-optimal) impulsive plan as a linear program, for the plans ADMM does not finish.

The keeping plans are LPs: minimise ``sum_jc w_j |dv_jc|`` subject to ``lower <= free + G dv <= upper`` on every
constrained row and ``|dv_jc| <= dv_max``. :class:`policies.qp.impulse.L1ImpulsePlanner` solves them with
OSQP (with a small quadratic term that makes the optimum unique), which is fast for the usual plan with one
binding row but can stall on degenerate problems with many nearly parallel binding rows (a plane box or a
ground-track box constrained at many checks and arguments of latitude). :func:`l1_plan` solves the same LP
with the dual simplex of HiGHS (``scipy.optimize.linprog``), exactly, in the split ``dv = p - m``,
``p, m >= 0`` (Dantzig's reformulation of an absolute-value objective).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog


@dataclass(frozen=True)
class LPPlan:
    """An exact plan: ``dv_mps`` (k, c) (NaN unless ``ok``), HiGHS's ``status`` text and ``message``."""

    ok: bool
    status: str
    message: str
    dv_mps: np.ndarray


def l1_plan(response: np.ndarray, free: np.ndarray, lower: np.ndarray, upper: np.ndarray, dv_max_mps,
            allowed: np.ndarray | None = None, slot_weights: np.ndarray | None = None) -> LPPlan:
    """Fuel-optimal impulses of one plan, exactly.

    Parameters
    ----------
    response : (m, n_out, k, c) output per unit impulse (the planner's ``G``).
    free : (m, n_out) free drift of the outputs; ``lower``, ``upper`` broadcastable to it (infinite: no row).
    dv_max_mps : largest impulse per slot and component, m/s (scalar, or broadcastable to (k, c)).
    allowed : optional (k,) bool, the slots that may burn.
    slot_weights : optional (k,) cost factors per slot.

    Returns
    -------
    :class:`LPPlan`.

    Examples
    --------
    >>> g = np.array([[[[1.0]]], [[[2.0]]]])  # two checks, one output, one slot, one component
    >>> plan = l1_plan(g, np.array([[3.0], [6.0]]), -1.0, 1.0, 10.0)
    >>> round(float(plan.dv_mps[0, 0]), 6)
    -2.5
    """
    m, n_out, k, c = response.shape
    g = response.reshape(m * n_out, k * c)
    f = np.asarray(free, dtype=float).reshape(-1)
    lo = np.broadcast_to(np.asarray(lower, dtype=float), (m, n_out)).reshape(-1)
    hi = np.broadcast_to(np.asarray(upper, dtype=float), (m, n_out)).reshape(-1)
    rows = (np.isfinite(lo) | np.isfinite(hi)) & np.any(g != 0.0, axis=1)
    w = np.repeat(np.ones(k) if slot_weights is None else np.asarray(slot_weights, dtype=float), c)
    cap = np.broadcast_to(np.asarray(dv_max_mps, dtype=float), (k, c)).reshape(-1).copy()
    if allowed is not None:
        cap[~np.repeat(np.asarray(allowed, dtype=bool), c)] = 0.0
    gr = sp.csr_matrix(g[rows])
    a_ub, b_ub = [], []
    up, dn = np.isfinite(hi[rows]), np.isfinite(lo[rows])
    if up.any():
        a_ub.append(sp.hstack([gr[up], -gr[up]]))
        b_ub.append(hi[rows][up] - f[rows][up])
    if dn.any():
        a_ub.append(sp.hstack([-gr[dn], gr[dn]]))
        b_ub.append(f[rows][dn] - lo[rows][dn])
    if not a_ub:
        return LPPlan(True, "optimal", "no constrained rows", np.zeros((k, c)))
    res = linprog(np.concatenate([w, w]), A_ub=sp.vstack(a_ub).tocsr(), b_ub=np.concatenate(b_ub),
                  bounds=np.stack([np.zeros(2 * k * c), np.tile(cap, 2)], axis=1), method="highs-ds")
    if res.status != 0:
        return LPPlan(False, f"highs_{res.status}", str(res.message), np.full((k, c), np.nan))
    x = res.x
    return LPPlan(True, "optimal", "exact LP (HiGHS)", (x[: k * c] - x[k * c :]).reshape(k, c))
