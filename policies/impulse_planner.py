"""The fuel-optimal (L1) impulsive planner: candidate burn slots and the L1 QP formulation.

:func:`candidate_slots` puts candidate burn times on a grid of the minimum spacing, restricted to
allowed windows. :class:`L1ImpulsePlanner` is the generic fuel-optimal impulsive formulation (see its
docstring); it takes any response matrix, typically :func:`sim.linear.impulse_response_matrix`,
builds the LP/QP matrices (boxes, per-component and per-slot bounds) and solves them with the one
OSQP helper, :class:`policies.qp_solver.QPProblem` (this module does not import ``osqp``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from policies.qp_solver import QPProblem, QPResult, QPSettings


def candidate_slots(t_start_s: float, t_end_s: float, min_spacing_s: float,
                    windows_s=None) -> tuple[np.ndarray, np.ndarray]:
    """Candidate burn times on a grid of step ``min_spacing_s``, and which of them are allowed.

    Minimum spacing between burns is enforced by construction: burns can only sit on this grid, so
    two burns are at least one step apart. This is a convex *restriction* of the combinatorial
    "at most one burn in any window of that length" (burns off the grid are not considered), chosen
    so the planner stays a single QP.

    Parameters
    ----------
    t_start_s, t_end_s : first and last candidate time (``t_end_s`` included if on the grid), s.
    min_spacing_s : grid step = minimum spacing between burns, s (> 0).
    windows_s : optional (w, 2) allowed intervals ``[start, end]``, s; slots outside all of them are
        disallowed (their impulse variables are fixed to 0). ``None``: every slot is allowed.

    Returns
    -------
    t_slots_s : (k,) candidate times; allowed : (k,) bool.
    """
    if not (np.isfinite(min_spacing_s) and min_spacing_s > 0):
        raise ValueError(f"min_spacing_s: must be > 0 s, got {min_spacing_s}")
    if not (np.isfinite(t_start_s) and np.isfinite(t_end_s) and t_end_s >= t_start_s):
        raise ValueError(f"t_start_s, t_end_s: need finite t_end_s >= t_start_s, got {t_start_s}, {t_end_s}")
    k = int(np.floor((t_end_s - t_start_s) / min_spacing_s * (1.0 + 1e-12))) + 1
    t = t_start_s + min_spacing_s * np.arange(k)
    if windows_s is None:
        return t, np.ones(k, dtype=bool)
    w = np.asarray(windows_s, dtype=float).reshape(-1, 2)
    if np.any(w[:, 1] < w[:, 0]) or not np.all(np.isfinite(w)):
        raise ValueError(f"windows_s: need finite [start, end] pairs with end >= start, got {w.tolist()}")
    allowed = np.any((t[:, None] >= w[None, :, 0]) & (t[:, None] <= w[None, :, 1]), axis=1)
    return t, allowed


@dataclass(frozen=True)
class ImpulsePlan:
    """Planner output. ``dv_mps`` (k, c) and ``predicted`` (m, n_out) are NaN unless ``ok``.

    ``max_violation`` is the largest excursion of the predicted tracked outputs outside their boxes
    over the constrained rows (output units; ~0 when ok). ``total_dv_mps`` is ``sum |dv|`` (L1).
    """

    ok: bool
    status: str
    message: str
    dv_mps: np.ndarray
    predicted: np.ndarray
    total_dv_mps: float
    max_violation: float
    qp: QPResult


class L1ImpulsePlanner:
    """Fuel-optimal impulsive plan over a receding horizon (a convex QP, policy-independent).

    With ``G`` the response (check time, tracked output, slot, component) and ``dv = p - m``,
    ``p, m >= 0`` (the usual split of an L1 cost into a linear program)::

        minimise   sum_jc w_c (p_jc + m_jc) + (reg / (2 s)) sum_jc (p_jc^2 + m_jc^2)
        subject to lower <= free + G (p - m) <= upper          (every constrained check row)
                   0 <= p_jc, m_jc <= dv_max_jc   (0 for disallowed slots)
                   sum_c (p_jc + m_jc) <= slot_l1_max           (optional, per slot)

    with ``s = dv_scale_mps`` the typical impulse size. The small quadratic term makes the optimum
    unique (an L1 plan is often degenerate: burns anywhere in a span of slots cost the same) so that
    OSQP's polishing finds the exact active set; it raises the marginal cost of an impulse by the
    fraction ``reg |dv| / s``, so it spreads large impulses a little. Measured excess over the exact
    L1 optimum (HiGHS) with the defaults: <= 0.6 % over 45 drag-keeping problems (2-12 revolutions,
    20-200 m boxes) and <= 0.1 % over 60 random ones; all solved, 1 in 45 not polished (then exact to
    the ADMM tolerance only; ``max_violation`` says by how much, 4 cm on a 50 m box). The optional per-slot
    L1 bound is a conservative polyhedral bound on ``|dv_j|`` (``|dv|_2 <= |dv|_1``). The QP is solved
    in the variables ``dv / s`` with the rows of ``G`` scaled to unit max-norm (conditioning only).

    Rows of ``G`` that are identically zero (e.g. positions checked at the first slot's time) cannot
    be influenced and are *not* constrained (otherwise an already-violated box would make every plan
    infeasible); they still appear in ``predicted``. The sparsity is fixed at construction: a check
    row is kept if it has a nonzero, and it is coupled to slot ``j`` if any of its output/component
    entries for that check time and slot is nonzero (causality); :meth:`update_response` must keep it.

    Parameters
    ----------
    response : (m, n_out, k, c) output per unit impulse (e.g. :func:`sim.linear.impulse_response_matrix`,
        c = 3 RTN components, outputs in m per m/s).
    weights : (c,) cost per m/s of each component (default 1).
    regularisation : ``reg`` > 0, dimensionless (default 0.05: +5 % marginal cost at ``|dv| = s``).
    dv_scale_mps : ``s``, the typical impulse size, m/s. ``None`` (default): chosen at every solve as
        the largest single-component impulse needed to bring one violated row back into its box,
        ``max_i excess_i / max_j |G_ij|`` (vectors only, so it costs nothing).
    slot_l1_max_mps : optional bound on ``sum_c |dv_jc|`` per slot, m/s.
    slot_weights : optional (k,) factors on the cost of each slot (a slight rise with the slot's time
        makes the planner burn as early as the constraints allow instead of spreading a degenerate plan).

    Examples
    --------
    >>> from sim.linear import impulse_response_matrix
    >>> g = impulse_response_matrix(6.9e6, 3.986004418e14, [0.0], [3000.0, 6000.0], outputs=("along_m",))
    >>> plan = L1ImpulsePlanner(g).solve(np.array([[120.0], [240.0]]), -100.0, 100.0, 0.1)
    >>> plan.ok, plan.dv_mps.shape, bool(np.all(np.abs(plan.predicted) <= 100.0 + 1e-6))
    (True, (1, 3), True)
    """

    def __init__(self, response, *, weights=None, regularisation: float = 0.05, dv_scale_mps: float | None = None,
                 slot_l1_max_mps: float | None = None, settings: QPSettings | None = None, slot_weights=None):
        g = np.asarray(response, dtype=float)
        if g.ndim != 4 or not np.all(np.isfinite(g)):
            raise ValueError(f"response: expected finite (m, n_out, k, c), got shape {g.shape}")
        self.shape = g.shape
        m_, n_out, k, c = g.shape
        w = np.ones(c) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (c,) or np.any(~np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"weights: expected (c,) = ({c},) positive values, got {weights}")
        if not (np.isfinite(regularisation) and regularisation > 0):
            raise ValueError(f"regularisation: must be > 0 (dimensionless), got {regularisation}")
        if dv_scale_mps is not None and not (np.isfinite(dv_scale_mps) and dv_scale_mps > 0):
            raise ValueError(f"dv_scale_mps: must be > 0 m/s or None, got {dv_scale_mps}")
        self._sv_fixed = dv_scale_mps
        self._sv = 1.0
        if slot_l1_max_mps is not None and not (np.isfinite(slot_l1_max_mps) and slot_l1_max_mps >= 0):
            raise ValueError(f"slot_l1_max_mps: must be >= 0 m/s, got {slot_l1_max_mps}")
        self._slot_max = slot_l1_max_mps
        flat = g.reshape(m_ * n_out, k * c)
        self._rows = np.flatnonzero(np.any(flat != 0, axis=1))
        seen = np.any(g != 0, axis=(1, 3))  # (m, k)
        self._mask = np.broadcast_to(seen[:, None, :, None], g.shape).reshape(m_ * n_out, k * c)
        self._nv = k * c
        self._k, self._c = k, c
        a = self._assemble(flat)
        self._n_track = len(self._rows)
        n_fixed = a.shape[0] - self._n_track
        sw = np.ones(k) if slot_weights is None else np.asarray(slot_weights, dtype=float)
        if sw.shape != (k,) or np.any(~np.isfinite(sw)) or np.any(sw <= 0):
            raise ValueError(f"slot_weights: expected (k,) = ({k},) positive values, got {slot_weights}")
        q = np.tile((sw[:, None] * w[None, :]).ravel(), 2)  # the cost divided by s, in the variables dv / s
        lo = np.r_[np.full(self._n_track, -np.inf), np.zeros(n_fixed)]
        hi = np.r_[np.full(self._n_track, np.inf), np.zeros(n_fixed)]
        self._qp = QPProblem(regularisation * sp.eye(2 * self._nv, format="csc"), q, a, lo, hi, settings)
        self._g = flat.copy()

    def _assemble(self, flat: np.ndarray) -> sp.csc_matrix:
        """``A = [[Gs, -Gs], [I], [slot L1 rows]]`` with ``Gs`` the row-scaled kept rows of ``G``,
        stored on the fixed pattern (explicit zeros kept)."""
        sub = flat[self._rows]
        scale = np.max(np.abs(sub), axis=1) if sub.size else np.ones(0)
        self._scale = np.where(scale > 0, scale, 1.0)
        r, col = np.nonzero(self._mask[self._rows])
        vals = sub[r, col] / self._scale[r]
        nv, n = self._nv, 2 * self._nv
        track = sp.csc_matrix((np.r_[vals, -vals], (np.r_[r, r], np.r_[col, col + nv])),
                              shape=(len(self._rows), n))
        blocks = [track, sp.eye(n, format="csc")]
        if self._slot_max is not None:
            per_slot = sp.kron(sp.eye(self._k), np.ones((1, self._c)))
            blocks.append(sp.hstack([per_slot, per_slot]))
        return sp.vstack(blocks, format="csc")

    def update_response(self, response) -> None:
        """Replace ``G`` (same shape and sparsity); only the values of ``A`` are sent to OSQP."""
        g = np.asarray(response, dtype=float)
        if g.shape != self.shape or not np.all(np.isfinite(g)):
            raise ValueError(f"response: expected finite shape {self.shape}, got {g.shape}")
        flat = g.reshape(self._g.shape)
        unkept = np.ones(flat.shape[0], dtype=bool)
        unkept[self._rows] = False
        outside = (flat != 0) & (~self._mask | unkept[:, None])
        if np.any(outside):
            raise ValueError(f"response: {int(outside.sum())} nonzeros outside the sparsity fixed at "
                             "construction (build a new planner for a new structure)")
        self._qp.update_matrices(Ax=self._qp.pattern_values(self._assemble(flat), "A"))
        self._g = flat.copy()

    def _dv_scale(self, below: np.ndarray, above: np.ndarray, dmax: np.ndarray) -> float:
        """The variable scale ``s`` for this solve (fixed, or from the worst box excess)."""
        if self._sv_fixed is not None:
            return float(self._sv_fixed)
        excess = np.maximum(np.maximum(below, above), 0.0) / self._scale
        sv = float(np.max(excess, initial=0.0))
        top = float(dmax.max(initial=0.0))
        if not np.isfinite(sv) or sv <= 0.0:
            return top if top > 0 else 1.0  # no burn needed: any scale will do
        return float(np.clip(sv, 1e-9, top)) if top > 0 else sv

    def solve(self, free_drift, lower, upper, dv_max_mps, allowed=None, validate: bool = True) -> ImpulsePlan:
        """Plan impulses for one horizon (only vectors change between calls).

        Parameters
        ----------
        free_drift : (m, n_out) tracked outputs without any impulse (same units as ``G``'s outputs).
        lower, upper : boxes, broadcastable to (m, n_out); ``-inf``/``inf`` leave a side free.
        dv_max_mps : bound on each ``|dv_jc|``: scalar, (c,) or (k, c), m/s (>= 0).
        allowed : optional (k,) bool; disallowed slots have their impulse fixed to 0.
        validate : check the inputs (shapes, NaN, bounds); callers that build them internally, in a hot
            loop, may pass False.
        """
        m_, n_out, k, c = self.shape
        if not validate:
            return self._solve_checked(np.asarray(free_drift, dtype=float), np.asarray(lower, dtype=float).ravel(),
                                       np.asarray(upper, dtype=float).ravel(),
                                       np.broadcast_to(np.asarray(dv_max_mps, dtype=float), (k, c)).copy(),
                                       np.ones(k, dtype=bool) if allowed is None else np.asarray(allowed, bool))
        free = np.asarray(free_drift, dtype=float)
        if free.shape != (m_, n_out) or not np.all(np.isfinite(free)):
            raise ValueError(f"free_drift: expected finite shape {(m_, n_out)}, got {free.shape}")
        try:
            lo = np.broadcast_to(np.asarray(lower, dtype=float), (m_, n_out)).ravel()
            hi = np.broadcast_to(np.asarray(upper, dtype=float), (m_, n_out)).ravel()
            dmax = np.broadcast_to(np.asarray(dv_max_mps, dtype=float), (k, c)).copy()
        except ValueError as exc:
            raise ValueError(f"lower, upper, dv_max_mps: shapes do not broadcast ({exc})") from exc
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise ValueError("lower, upper: need lower <= upper and no NaN")
        if np.any(~np.isfinite(dmax)) or np.any(dmax < 0):
            raise ValueError(f"dv_max_mps: must be finite and >= 0 m/s, got {dv_max_mps}")
        ok_slot = np.ones(k, dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
        if ok_slot.shape != (k,):
            raise ValueError(f"allowed: expected shape ({k},), got {ok_slot.shape}")
        return self._solve_checked(free, lo, hi, dmax, ok_slot)

    def _solve_checked(self, free, lo, hi, dmax, ok_slot) -> ImpulsePlan:
        m_, n_out, k, c = self.shape
        dmax[~ok_slot] = 0.0
        f = free.ravel()[self._rows]
        sv = self._dv_scale(lo[self._rows] - f, f - hi[self._rows], dmax)
        if self._qp.warm_start_point is not None and sv != self._sv:  # same plan in the new units
            x_old, y_old = self._qp.warm_start_point
            self._qp.set_warm_start(x_old * (self._sv / sv), y_old)
        self._sv = sv
        l_track = (lo[self._rows] - f) / (self._scale * sv)
        u_track = (hi[self._rows] - f) / (self._scale * sv)
        var_hi = np.tile(dmax.ravel(), 2) / self._sv
        l_all = [l_track, np.zeros(2 * self._nv)]
        u_all = [u_track, var_hi]
        if self._slot_max is not None:
            l_all.append(np.zeros(k))
            u_all.append(np.where(ok_slot, self._slot_max / self._sv, 0.0))
        self._qp.update_vectors(l=np.concatenate(l_all), u=np.concatenate(u_all), validate=False)
        res = self._qp.solve()
        if not res.ok:
            nan = np.full((k, c), np.nan)
            return ImpulsePlan(False, res.status, res.message, nan, np.full((m_, n_out), np.nan),
                               float("nan"), float("nan"), res)
        dv = (res.x[: self._nv] - res.x[self._nv :]).reshape(k, c) * self._sv
        pred = free.ravel() + self._g @ dv.ravel()
        viol = np.maximum(lo - pred, pred - hi)[self._rows]
        max_viol = float(max(np.max(viol, initial=0.0), 0.0))
        n_free = m_ * n_out - len(self._rows)
        msg = res.message + (f"; {n_free} uncontrollable rows left unconstrained" if n_free else "")
        return ImpulsePlan(True, res.status, msg, dv, pred.reshape(m_, n_out),
                           float(np.abs(dv).sum()), max_viol, res)
