"""The fuel-optimal (L1) impulsive planner: candidate burn slots and the L1 QP formulation.

:func:`candidate_slots` puts candidate burn times on a grid of the minimum spacing, restricted to
allowed windows. :class:`L1ImpulsePlanner` is the generic fuel-optimal impulsive formulation (see its
docstring); it takes any response matrix, typically :func:`sim.kernels.linear.impulse_response_matrix`,
builds the LP/QP matrices (boxes, per-component and per-slot bounds) and solves them with the one
OSQP helper, :class:`policies.qp.solver.QPProblem` (this module does not import ``osqp``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from policies.qp.solver import QPProblem, QPResult, QPSettings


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
    response : (m, n_out, k, c) output per unit impulse (e.g. :func:`sim.kernels.linear.impulse_response_matrix`,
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
    >>> from sim.kernels.linear import impulse_response_matrix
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
        self._track_dense = self._dense_track(a)
        self._n_track = len(self._rows)
        n_fixed = a.shape[0] - self._n_track
        sw = np.ones(k) if slot_weights is None else np.asarray(slot_weights, dtype=float)
        if sw.shape != (k,) or np.any(~np.isfinite(sw)) or np.any(sw <= 0):
            raise ValueError(f"slot_weights: expected (k,) = ({k},) positive values, got {slot_weights}")
        q = np.tile((sw[:, None] * w[None, :]).ravel(), 2)  # the cost divided by s, in the variables dv / s
        lo = np.r_[np.full(self._n_track, -np.inf), np.zeros(n_fixed)]
        hi = np.r_[np.full(self._n_track, np.inf), np.zeros(n_fixed)]
        self._qp = QPProblem(regularisation * sp.eye(2 * self._nv, format="csc"), q, a, lo, hi, settings)
        self._q_cost, self._reg = q, float(regularisation)
        self._g = flat.copy()

    def warm_start(self) -> dict | None:
        """Where the next solve starts, JSON-able (``{"x", "y", "sv"}``: OSQP's primal and dual point and the
        impulse scale they are in), for a checkpoint; ``None`` before the first good solve."""
        point = self._qp.warm_start_point
        if point is None:
            return None
        return {"x": point[0].tolist(), "y": point[1].tolist(), "sv": self._sv}

    def restore_warm_start(self, x, y, sv: float) -> None:
        """Continue from a checkpointed :meth:`warm_start` (a resumed run then plans bit-identically)."""
        self._qp.set_warm_start(np.asarray(x), np.asarray(y))
        self._sv = float(sv)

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

    def _dense_track(self, a: sp.csc_matrix) -> np.ndarray | None:
        """The tracked block of ``A`` as a dense (rows, 2 nv) array for the warm-start guess (``None``
        when too large to be worth it)."""
        n_track = len(self._rows)
        return a[:n_track].toarray() if n_track * a.shape[1] <= 2_000_000 else None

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
        a = self._assemble(flat)
        self._qp.update_matrices(Ax=self._qp.pattern_values(a, "A"))
        self._track_dense = self._dense_track(a)
        self._g = flat.copy()

    def _dv_scale(self, below: np.ndarray, above: np.ndarray, dmax: np.ndarray) -> np.ndarray:
        """The variable scale ``s`` (B,) of each problem of a batch (fixed, or from its worst box excess);
        ``below``, ``above`` (B, rows), ``dmax`` (B, k, c)."""
        n = below.shape[0]
        if self._sv_fixed is not None:
            return np.full(n, float(self._sv_fixed))
        excess = np.maximum(np.maximum(below, above), 0.0) / self._scale
        sv = np.max(excess, axis=1, initial=0.0)
        top = dmax.reshape(n, -1).max(axis=1, initial=0.0)
        none_needed = ~np.isfinite(sv) | (sv <= 0.0)  # no burn needed: any scale will do
        capped = np.where(top > 0, np.clip(sv, 1e-9, np.where(top > 0, top, 1.0)), sv)
        return np.where(none_needed, np.where(top > 0, top, 1.0), capped)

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
            return self._solve_batch(np.asarray(free_drift, dtype=float)[None],
                                     np.asarray(lower, dtype=float).reshape(1, -1),
                                     np.asarray(upper, dtype=float).reshape(1, -1),
                                     np.broadcast_to(np.asarray(dv_max_mps, dtype=float), (1, k, c)).copy(),
                                     np.ones((1, k), dtype=bool) if allowed is None
                                     else np.asarray(allowed, bool).reshape(1, k))[0]
        return self.solve_many(np.asarray(free_drift, dtype=float)[None], lower, upper, dv_max_mps,
                               None if allowed is None else np.asarray(allowed)[None])[0]

    def solve_many(self, free_drift, lower, upper, dv_max_mps, allowed=None) -> list[ImpulsePlan]:
        """Plan B independent problems of this planner's response in turn (vectors prepared at once).

        Same as B calls of :meth:`solve` in order (each warm-started from the one before), with the
        per-problem vectors (scales, bounds, warm-start guesses) built as (B, ...) arrays.

        Parameters
        ----------
        free_drift : (B, m, n_out) tracked outputs without impulses.
        lower, upper : broadcastable to (B, m, n_out).
        dv_max_mps : broadcastable to (B, k, c), m/s (>= 0).
        allowed : optional (B, k) bool.
        """
        m_, n_out, k, c = self.shape
        free = np.asarray(free_drift, dtype=float)
        if free.ndim != 3 or free.shape[1:] != (m_, n_out) or not np.all(np.isfinite(free)):
            raise ValueError(f"free_drift: expected finite shape (B, {m_}, {n_out}), got {free.shape}")
        b = free.shape[0]
        try:
            lo = np.broadcast_to(np.asarray(lower, dtype=float), (b, m_, n_out)).reshape(b, -1)
            hi = np.broadcast_to(np.asarray(upper, dtype=float), (b, m_, n_out)).reshape(b, -1)
            dmax = np.broadcast_to(np.asarray(dv_max_mps, dtype=float), (b, k, c)).copy()
        except ValueError as exc:
            raise ValueError(f"lower, upper, dv_max_mps: shapes do not broadcast ({exc})") from exc
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise ValueError("lower, upper: need lower <= upper and no NaN")
        if np.any(~np.isfinite(dmax)) or np.any(dmax < 0):
            raise ValueError(f"dv_max_mps: must be finite and >= 0 m/s, got {dv_max_mps}")
        ok_slot = np.ones((b, k), dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
        if ok_slot.shape != (b, k):
            raise ValueError(f"allowed: expected shape ({b}, {k}), got {ok_slot.shape}")
        return self._solve_batch(free, lo, hi, dmax, ok_slot)

    def _crash(self, l_track, u_track, var_hi, slot_hi, tol: float = 1e-9):
        """One-row active-set guesses (B problems), as OSQP's warm starts where they are the optimum.

        The usual keeping problem has one binding row: the most violated one, restored by the single
        impulse variable that is cheapest per unit effect on it. That point ``x`` and the duals making it
        stationary (``y_j`` on the row, ``P x + q + A^T y = 0`` on the variables' bound rows) are a KKT
        point if ``x`` satisfies every row and the bound duals have the right sign; being convex, the
        QP then has this optimum, and OSQP started there stops at its first termination check (measured
        on 7,736 plans of the 1,584-satellite shell: 5 iterations instead of 172 on average, same plans).
        Elsewhere ADMM starts from the previous solution as before.

        Returns ``(certified (B,), x (B, 2 nv), y (B, m))``; rows of uncertified problems are unused.
        """
        b, n_track = l_track.shape
        nv2 = 2 * self._nv
        n_rows = n_track + nv2 + (0 if slot_hi is None else slot_hi.shape[1])
        x = np.zeros((b, nv2))
        y = np.zeros((b, n_rows))
        if n_track == 0 or self._track_dense is None:
            return np.zeros(b, dtype=bool), x, y
        rng = np.arange(b)
        excess = np.maximum(l_track, -u_track)
        j = np.argmax(excess, axis=1)
        violated = excess[rng, j] > 0
        lo_side = l_track[rng, j] > 0
        row = self._track_dense[j]  # (B, 2 nv)
        usable = np.where(lo_side[:, None], row > 0, row < 0) & (var_hi > 0)
        eff = np.where(usable, np.abs(row) / self._q_cost, -np.inf)
        v = np.argmax(eff, axis=1)
        a_jv = row[rng, v]
        target = np.where(lo_side, l_track[rng, j], u_track[rng, j])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_v = np.where(violated & usable[rng, v], target / np.where(a_jv != 0, a_jv, 1.0), 0.0)
        ok = ~violated | (usable[rng, v] & (x_v > 0) & (x_v <= var_hi[rng, v]))
        if slot_hi is not None:
            ok &= ~violated | (x_v <= slot_hi[rng, (v % self._nv) // self._c])
        x[rng, v] = x_v
        ax = self._track_dense[:, v].T * x_v[:, None]  # (B, n_track): only variable v moves
        ok &= np.all(ax >= l_track - tol, axis=1) & np.all(ax <= u_track + tol, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            y_j = np.where(violated, -(self._q_cost[v] + self._reg * x_v) / np.where(a_jv != 0, a_jv, 1.0), 0.0)
        y[rng, j] = y_j
        y_bound = -(self._q_cost + self._reg * x + row * y_j[:, None])
        y_bound[rng, v] = np.where(violated, 0.0, y_bound[rng, v])
        ok &= ~np.any((y_bound > tol) & (var_hi > 0), axis=1)  # a variable at 0 that would lower the cost
        y[:, n_track:n_track + nv2] = y_bound
        return ok, x, y

    def _solve_batch(self, free, lo, hi, dmax, ok_slot) -> list[ImpulsePlan]:
        """Solve B checked problems in order: ``free`` (B, m, n_out), ``lo``/``hi`` (B, m n_out),
        ``dmax`` (B, k, c) (modified: disallowed slots set to 0), ``ok_slot`` (B, k)."""
        m_, n_out, k, c = self.shape
        b = free.shape[0]
        dmax[~ok_slot] = 0.0
        rows = self._rows
        f = free.reshape(b, -1)[:, rows]
        sv = self._dv_scale(lo[:, rows] - f, f - hi[:, rows], dmax)
        l_track = (lo[:, rows] - f) / (self._scale * sv[:, None])
        u_track = (hi[:, rows] - f) / (self._scale * sv[:, None])
        var_hi = np.tile(dmax.reshape(b, -1), 2) / sv[:, None]
        l_all = [l_track, np.zeros((b, 2 * self._nv))]
        u_all = [u_track, var_hi]
        slot_hi = None
        if self._slot_max is not None:
            slot_hi = np.where(ok_slot, self._slot_max / sv[:, None], 0.0)
            l_all.append(np.zeros((b, k)))
            u_all.append(slot_hi)
        l_all, u_all = np.concatenate(l_all, axis=1), np.concatenate(u_all, axis=1)
        certified, x_crash, y_crash = self._crash(l_track, u_track, var_hi, slot_hi)
        n_free = m_ * n_out - len(rows)
        note = f"; {n_free} uncontrollable rows left unconstrained" if n_free else ""
        plans = []
        for i in range(b):
            if certified[i]:
                self._qp.set_warm_start(x_crash[i], y_crash[i])
            elif self._qp.warm_start_point is not None and sv[i] != self._sv:  # same plan in the new units
                x_old, y_old = self._qp.warm_start_point
                self._qp.set_warm_start(x_old * (self._sv / sv[i]), y_old)
            self._sv = float(sv[i])
            self._qp.update_vectors(l=l_all[i], u=u_all[i], validate=False)
            res = self._qp.solve()
            if not res.ok:
                nan = np.full((k, c), np.nan)
                plans.append(ImpulsePlan(False, res.status, res.message, nan, np.full((m_, n_out), np.nan),
                                         float("nan"), float("nan"), res))
                continue
            dv = (res.x[: self._nv] - res.x[self._nv :]).reshape(k, c) * self._sv
            pred = free[i].ravel() + self._g @ dv.ravel()
            viol = np.maximum(lo[i] - pred, pred - hi[i])[rows]
            max_viol = float(max(np.max(viol, initial=0.0), 0.0))
            plans.append(ImpulsePlan(True, res.status, res.message + note, dv, pred.reshape(m_, n_out),
                                     float(np.abs(dv).sum()), max_viol, res))
        return plans
