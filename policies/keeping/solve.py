"""One satellite's keeping plan with its retries: what the planner does when the first L1 plan fails.

:func:`solve_plan` takes the batch solve's plan of one satellite (:meth:`policies.qp.L1ImpulsePlanner.solve_many`)
and, while it is not ``ok``, tries in turn: the exact LP of the same problem (ADMM may stall on a degenerate
LP, :func:`policies.keeping.lp_plan.l1_plan`); shorter horizons (0.7, 0.5: the drift model may overestimate
what one burn can hold); during acquisition (the satellite outside its box now) the first checks left
unconstrained; for a plane plan, the plane held over shorter horizons (0.25, 0.1, 0 of its own, down to the
along-track one); and finally the along-track box alone with tangential burns (the plane left to the next
plan). What is still not ``ok`` is the planner's fallback (:mod:`policies.keeping.planner`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.keeping.cache import PlannerCache
from policies.qp import L1ImpulsePlanner


@dataclass(frozen=True)
class PlanProblem:
    """The rows of one shell's plans: check times ``tc`` (m,) and the model ``period_s``, which rows are plane
    rows (``is_plane``) and ground-track rows (``is_track``), the ``safety`` factor the plans aim inside the boxes
    by, and the impulse ``components``."""

    tc: np.ndarray
    period_s: float
    is_plane: np.ndarray
    is_track: np.ndarray
    safety: float
    components: tuple[str, ...]

    def cut(self, b: np.ndarray, h_along: np.ndarray, h_plane: np.ndarray) -> None:
        """No rows of ``b`` (B, m, rows) beyond the along-track / plane horizons (B,) of their output kind."""
        tc, is_plane = self.tc, self.is_plane
        b[(tc[None, :] > h_along[:, None])[:, :, None] & ~is_plane[None, None, :]] = np.inf
        b[(tc[None, :] > h_plane[:, None])[:, :, None] & is_plane[None, None, :]] = np.inf


def solve_plan(problem: PlanProblem, cache: PlannerCache, planner: L1ImpulsePlanner, free: np.ndarray,
               bound: np.ndarray, plan, dv_max: np.ndarray, slots_ok, horizon: np.ndarray, plane_h: np.ndarray,
               plane_now: bool):
    """The plan of one satellite (module docstring) and whether it holds the along-track box only.

    ``free`` (m, rows) its free drift, ``bound`` (m, rows) its box half-widths (modified in place by the
    retries), ``plan`` the batch solve's result, ``dv_max`` (k, c) the impulse limits, ``slots_ok`` the slots
    the burn windows allow (or ``None``), ``horizon`` and ``plane_h`` (1,) its along-track and plane horizons,
    ``plane_now`` whether its plan may burn normal. Returns ``(plan, along_track_only)``.
    """
    tc, period, safety = problem.tc, problem.period_s, problem.safety
    outside_now = bool(np.any(np.abs(free[0]) > bound[0]))
    bound0 = bound.copy()
    for attempt in range(5):
        if not plan.ok:  # ADMM may stall on a degenerate LP: solve it exactly
            exact = cache.exact_plan(planner, free, -safety * bound, safety * bound, dv_max, slots_ok)
            plan = exact if exact.ok else plan
        if plan.ok:
            break
        if attempt < 2:  # a shorter horizon (the drift model may overestimate what one burn can hold)
            f = (0.7, 0.5)[attempt]
            problem.cut(bound[None], f * horizon, f * plane_h)
        elif outside_now:  # acquisition: the first checks may stay outside (the box is not reachable at once)
            bound[tc <= (4 ** (attempt - 1)) * period] = np.inf
        else:
            break
        plan = planner.solve(free, -safety * bound, safety * bound, dv_max, slots_ok, validate=False)
    for f in (0.25, 0.1, 0.0) if not plan.ok and plane_now else ():
        # the plane cannot be held over its whole horizon by one plan (the model lacks e.g. the Sun's and
        # Moon's periodic tilt of the plane): hold it over a shorter one, down to the along-track horizon
        bound = bound0.copy()
        problem.cut(bound[None], horizon, np.maximum(f * plane_h, horizon))
        if outside_now:
            bound[tc <= 2 * period] = np.inf
        plan = planner.solve(free, -safety * bound, safety * bound, dv_max, slots_ok, validate=False)
        if not plan.ok:
            exact = cache.exact_plan(planner, free, -safety * bound, safety * bound, dv_max, slots_ok)
            plan = exact if exact.ok else plan
        if plan.ok:
            break
    if not plan.ok and plane_now and "n" in problem.components:
        # the plane cannot be held by one plan (e.g. the Sun's and Moon's periodic tilt of the plane, which
        # the model does not have): keep the along-track box at least, and leave the plane to the next plan
        bound = bound0.copy()
        bound[:, problem.is_plane | problem.is_track] = np.inf
        tangential = dv_max.copy()
        tangential[:, problem.components.index("n")] = 0.0
        plan = planner.solve(free, -safety * bound, safety * bound, tangential, slots_ok, validate=False)
        if not plan.ok:
            exact = cache.exact_plan(planner, free, -safety * bound, safety * bound, tangential, slots_ok)
            plan = exact if exact.ok else plan
        return plan, bool(plan.ok)
    return plan, False
