"""The one OSQP helper: build once per problem shape, update vectors, warm start, check the status.

:class:`QPProblem` owns one OSQP 1.x solver per problem *shape*: the sparse CSC matrices ``P`` (upper
triangle) and ``A`` are assembled once; afterwards only the vectors ``q, l, u`` (and optionally the
matrix values, same sparsity) are updated, every update is checked for its name, length and
finiteness, the solver is warm-started from the last good solution, and its status is checked after
every solve. Solver trouble (infeasible, unbounded, iteration limit, non-convex) never raises: it
comes back as a :class:`QPResult` with ``ok=False``, a status string and a message, so the policy can
log it and fall back to a safe action. Misuse (wrong names, lengths, NaN) raises ``ValueError``.

The problem is OSQP's standard form (Stellato et al., "OSQP: an operator splitting solver for
quadratic programs", Math. Prog. Comp. 12, 2020)::

    minimise  x'Px / 2 + q'x   subject to   l <= A x <= u

This is the only module that imports ``osqp``; problem formulations (e.g.
:mod:`policies.qp.impulse`) build their matrices and hand them to :class:`QPProblem`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import osqp
import scipy.sparse as sp

#: OSQP status values -> keepsim status strings. ``ok`` only for "solved".
_STATUS = {
    osqp.SolverStatus.OSQP_SOLVED: "solved",
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: "solved_inaccurate",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: "infeasible",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: "infeasible",
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE: "unbounded",
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE: "unbounded",
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: "max_iter",
    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED: "time_limit",
    osqp.SolverStatus.OSQP_NON_CVX: "non_convex",
    osqp.SolverStatus.OSQP_SIGINT: "interrupted",
    osqp.SolverStatus.OSQP_UNSOLVED: "unsolved",
}
_UPDATE_NAMES = ("q", "l", "u", "Px", "Ax")


@dataclass(frozen=True)
class QPSettings:
    """Reproducible OSQP settings (every one fixed here, none left to the library default).

    Tolerances are absolute/relative on OSQP's residuals; polishing (an active-set refinement after
    ADMM) is on, which makes LP-like solutions exact to ~1e-9 when it succeeds (``QPResult.polished``);
    ADMM alone converges slowly on nearly linear programs, so the tolerances are moderate (1e-5) and
    polishing does the rest. ``rho`` adapts
    every ``adaptive_rho_interval`` iterations (iteration-based, OSQP_ADAPTIVE_RHO_UPDATE_ITERATIONS,
    never time-based) and there is no time limit, so the same calls give the same iterates on any
    machine. ``accept_inaccurate`` lets "solved_inaccurate" count as ok (off by default).
    """

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    eps_prim_inf: float = 1e-5
    eps_dual_inf: float = 1e-5
    max_iter: int = 20000
    polishing: bool = True
    polish_refine_iter: int = 5
    rho: float = 1.0
    sigma: float = 1e-6
    alpha: float = 1.6
    scaling: int = 10
    adaptive_rho_interval: int = 25
    check_termination: int = 5
    accept_inaccurate: bool = False

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel", "eps_prim_inf", "eps_dual_inf", "rho", "sigma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        if not 0.0 < self.alpha < 2.0:
            raise ValueError(f"alpha: must be in (0, 2), got {self.alpha}")
        for name in ("max_iter", "adaptive_rho_interval", "check_termination"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {getattr(self, name)}")

    def to_osqp(self) -> dict:
        """Keyword settings for ``osqp.OSQP.setup``."""
        kw = asdict(self)
        kw.pop("accept_inaccurate")
        kw["polishing"] = int(self.polishing)
        kw.update(verbose=False, warm_starting=True, adaptive_rho=1, scaled_termination=False,
                  time_limit=1e10)  # OSQP 1.x rejects time_limit <= 0; 1e10 s means "none"
        return kw


@dataclass(frozen=True)
class QPResult:
    """Outcome of one solve. ``x``, ``y`` are NaN unless ``ok``.

    ``status`` is one of "solved", "solved_inaccurate", "infeasible", "unbounded", "max_iter",
    "time_limit", "non_convex", "interrupted", "unsolved"; ``osqp_status`` is OSQP's own name.
    """

    ok: bool
    status: str
    message: str
    x: np.ndarray
    y: np.ndarray
    objective: float
    iterations: int
    polished: bool
    osqp_status: str
    primal_residual: float
    dual_residual: float


def _vector(value, n: int, name: str, allow_inf: bool) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (n,):
        raise ValueError(f"{name}: expected length {n}, got shape {v.shape}")
    bad = np.isnan(v) if allow_inf else ~np.isfinite(v)
    if np.any(bad):
        what = "NaN" if allow_inf else "non-finite"
        raise ValueError(f"{name}: {what} values at indices {np.flatnonzero(bad)[:10].tolist()}")
    return v


def _csc(matrix, name: str) -> sp.csc_matrix:
    if not sp.issparse(matrix):
        raise ValueError(f"{name}: expected a scipy.sparse matrix, got {type(matrix).__name__}")
    m = sp.csc_matrix(matrix, dtype=float)
    m.sum_duplicates()
    m.sort_indices()
    if not np.all(np.isfinite(m.data)):
        raise ValueError(f"{name}: contains non-finite entries")
    return m


class QPProblem:
    """One OSQP instance for one problem shape (build once, update vectors, check the status).

    Parameters
    ----------
    P : (n, n) sparse, positive semidefinite; only its upper triangle is kept. Its sparsity pattern
        (stored entries, zeros included) is fixed for the life of the object.
    q : (n,) linear cost.
    A : (m, n) sparse constraint matrix; fixed pattern as for ``P``.
    l, u : (m,) bounds, ``-inf``/``+inf`` allowed, ``l <= u``.
    settings : :class:`QPSettings`.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> qp = QPProblem(sp.eye(2), np.zeros(2), sp.eye(2), np.array([1.0, -1.0]), np.array([2.0, 1.0]))
    >>> res = qp.solve()
    >>> res.ok, bool(np.allclose(res.x, [1.0, 0.0], atol=1e-8))
    (True, True)
    """

    def __init__(self, P, q, A, l, u, settings: QPSettings | None = None):  # noqa: E741
        self.settings = settings or QPSettings()
        p = sp.triu(_csc(P, "P"), format="csc")
        a = _csc(A, "A")
        n = p.shape[0]
        if p.shape != (n, n) or a.shape[1] != n:
            raise ValueError(f"P, A: P must be (n, n) and A (m, n); got P {p.shape}, A {a.shape}")
        self.n, self.m = n, a.shape[0]
        self._p, self._a = p, a
        self._q = _vector(q, n, "q", allow_inf=False)
        self._l = _vector(l, self.m, "l", allow_inf=True)
        self._u = _vector(u, self.m, "u", allow_inf=True)
        self._check_bounds(self._l, self._u)
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(p, self._q, a, self._l, self._u, **self.settings.to_osqp())
        except osqp.OSQPException as exc:  # e.g. P not positive semidefinite
            raise ValueError(f"P, A: OSQP setup rejected the problem data (error {exc.args})") from exc
        self._good: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def p_nnz(self) -> int:
        """Number of stored entries of the upper triangle of P (length of ``Px``)."""
        return self._p.nnz

    @property
    def a_nnz(self) -> int:
        """Number of stored entries of A (length of ``Ax``)."""
        return self._a.nnz

    @staticmethod
    def _check_bounds(lo: np.ndarray, hi: np.ndarray) -> None:
        bad = lo > hi
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"l, u: need l <= u, got l[{i}] = {lo[i]} > u[{i}] = {hi[i]} "
                             f"({int(bad.sum())} rows)")

    def pattern_values(self, matrix, which: str) -> np.ndarray:
        """Values of a new sparse ``P`` or ``A`` in the stored pattern order (for ``Px``/``Ax``).

        Raises ``ValueError`` if ``matrix`` has a nonzero outside the pattern fixed at construction.
        """
        if which not in ("P", "A"):
            raise ValueError(f"which: expected 'P' or 'A', got {which!r}")
        ref = self._p if which == "P" else self._a
        new = _csc(matrix, which)
        new = sp.triu(new, format="csc") if which == "P" else new
        if new.shape != ref.shape:
            raise ValueError(f"{which}: expected shape {ref.shape}, got {new.shape}")
        mask = sp.csc_matrix((np.ones(ref.nnz), ref.indices, ref.indptr), shape=ref.shape)
        outside = new - new.multiply(mask)
        if outside.count_nonzero():
            raise ValueError(f"{which}: {outside.count_nonzero()} nonzeros outside the fixed sparsity pattern")
        rows = ref.indices
        cols = np.repeat(np.arange(ref.shape[1]), np.diff(ref.indptr))
        return np.asarray(new[rows, cols]).ravel()

    def update(self, **kwargs) -> None:
        """Checked update by name: ``q``, ``l``, ``u`` (vectors) and ``Px``, ``Ax`` (pattern values)."""
        unknown = sorted(set(kwargs) - set(_UPDATE_NAMES))
        if unknown:
            raise ValueError(f"update: unknown names {unknown}, expected some of {_UPDATE_NAMES}")
        self.update_vectors(q=kwargs.get("q"), l=kwargs.get("l"), u=kwargs.get("u"))
        if kwargs.get("Px") is not None or kwargs.get("Ax") is not None:
            self.update_matrices(Px=kwargs.get("Px"), Ax=kwargs.get("Ax"))

    def update_vectors(self, q=None, l=None, u=None, validate: bool = True) -> None:  # noqa: E741
        """Replace any of ``q`` (n,), ``l`` (m,), ``u`` (m,); lengths, NaN and ``l <= u`` are checked
        (``validate=False``: the caller guarantees them, for hot loops)."""
        if not validate:
            kw = {k: v for k, v in (("q", q), ("l", l), ("u", u)) if v is not None}
            if "l" in kw or "u" in kw:
                kw["l"] = self._l if l is None else l
                kw["u"] = self._u if u is None else u
            self._solver.update(**kw)
            self._q = kw.get("q", self._q)
            self._l, self._u = kw.get("l", self._l), kw.get("u", self._u)
            return
        q_new = self._q if q is None else _vector(q, self.n, "q", allow_inf=False)
        l_new = self._l if l is None else _vector(l, self.m, "l", allow_inf=True)
        u_new = self._u if u is None else _vector(u, self.m, "u", allow_inf=True)
        self._check_bounds(l_new, u_new)
        kw = {}
        if q is not None:
            kw["q"] = q_new
        if l is not None or u is not None:  # OSQP checks l <= u against the old pair: send both
            kw["l"], kw["u"] = l_new, u_new
        if kw:
            self._solver.update(**kw)
        self._q, self._l, self._u = q_new, l_new, u_new

    def update_matrices(self, Px=None, Ax=None) -> None:  # noqa: N803
        """Replace the values of P (upper triangle) and/or A, same sparsity (see :meth:`pattern_values`)."""
        kw = {}
        if Px is not None:
            kw["Px"] = _vector(Px, self.p_nnz, "Px", allow_inf=False)
        if Ax is not None:
            kw["Ax"] = _vector(Ax, self.a_nnz, "Ax", allow_inf=False)
        if kw:
            self._solver.update(**kw)
            if "Px" in kw:
                self._p.data = kw["Px"].copy()
            if "Ax" in kw:
                self._a.data = kw["Ax"].copy()

    @property
    def warm_start_point(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(x, y)`` the next solve starts from (the last good solution), or ``None``."""
        return self._good

    def set_warm_start(self, x, y) -> None:
        """Start the next solve from ``x`` (n,) and ``y`` (m,) instead of the last good solution."""
        self._good = (_vector(x, self.n, "x", allow_inf=False), _vector(y, self.m, "y", allow_inf=False))

    def solve(self) -> QPResult:
        """Solve from the last good solution (or zero); never raises on solver failure."""
        x0, y0 = self._good if self._good is not None else (np.zeros(self.n), np.zeros(self.m))
        self._solver.warm_start(x=x0, y=y0)
        res = self._solver.solve(raise_error=False)
        info = res.info
        code = osqp.SolverStatus(info.status_val)
        status = _STATUS.get(code, "unsolved")
        ok = status == "solved" or (status == "solved_inaccurate" and self.settings.accept_inaccurate)
        x = np.array(res.x, dtype=float)
        y = np.array(res.y, dtype=float)
        if ok and not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            ok, status = False, "unsolved"
        if ok:
            self._good = (x.copy(), y.copy())
            msg = f"{status} in {info.iter} iterations (polish status {info.status_polish})"
        else:
            msg = (f"OSQP returned {code.name} after {info.iter} iterations "
                   f"(primal residual {info.prim_res:.3g}, dual residual {info.dual_res:.3g})")
            x = np.full(self.n, np.nan)
            y = np.full(self.m, np.nan)
        return QPResult(ok=ok, status=status, message=msg, x=x, y=y,
                        objective=float(info.obj_val) if ok else float("nan"), iterations=int(info.iter),
                        polished=bool(ok and info.status_polish == 1),
                        osqp_status=code.name, primal_residual=float(info.prim_res),
                        dual_residual=float(info.dual_res))
