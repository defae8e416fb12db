"""The keeping plans' OSQP planners, one per reference shell and horizon, with their warm starts.

Slots and checks are fixed in the reference's phase, so the response of every satellite of a shell is the
same (:mod:`policies.keeping.model`): one :class:`policies.qp.L1ImpulsePlanner` per key ``(a0 to 1 m, i0 to
1e-6 rad, max_orbits[, plane_orbits])`` is built once and kept (its OSQP factorisation and warm start serve
every later plan). :class:`PlannerCache` holds them, evicts those a moving reference leaves behind
(:meth:`PlannerCache.evict_stale`), saves and restores their warm starts (a resumed run plans identically),
and solves a problem ADMM did not finish as an exact LP (:meth:`PlannerCache.exact_plan`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from policies.keeping.lp_plan import LPPlan, l1_plan
from policies.keeping.model import Grid
from policies.qp import L1ImpulsePlanner, QPSettings

#: Planners of one shell whose reference radii differ by less than this are the same shell moving (m).
STALE_PLANNER_M = 1000.0
#: OSQP settings of the keeping plans: polishing makes the (LP-like) optimum exact; ADMM only has to
#: find the active set, so moderate tolerances suffice (measured on 400 plans of the 1,584-satellite shell:
#: median ~220 iterations, 99.75 % polished, ~1 ms per plan; over-relaxation alpha = 1 converged fastest).
PLAN_SETTINGS = QPSettings(eps_abs=1e-3, eps_rel=1e-3, eps_prim_inf=1e-4, eps_dual_inf=1e-4, alpha=1.0)
#: Quadratic regulariser of the L1 plan (small: keeps the optimum sparse, one or two burns per cycle).
REGULARISATION = 1e-3


def planner_key(a0: float, i0: float, max_orbits: int, plane_orbits: int = 0) -> tuple:
    """The cache key of a shell's planner (the plane horizon only when it is longer than the along-track one)."""
    return (round(a0, 0), round(i0, 6), max_orbits) + ((plane_orbits,) if plane_orbits > max_orbits else ())


class PlannerCache:
    """The planners of one policy by :func:`planner_key` (module docstring)."""

    def __init__(self) -> None:
        self.planners: dict[tuple, tuple[Grid, L1ImpulsePlanner]] = {}
        self.responses: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # id(planner) -> (response, slot weights)
        self.pending_warm: dict[tuple, dict] = {}

    def get(self, key: tuple, build: Callable[[], tuple[Grid, np.ndarray]]) -> tuple[Grid, L1ImpulsePlanner]:
        """The planner of ``key``; if there is none, ``build()`` gives its grid and response ``(m, rows, k, c)``
        and a planner is made (preferring early slots among equal-cost plans), started from a checkpointed
        warm start if there is one, and the stale planners of the same shell are evicted."""
        if key not in self.planners:
            grid, g = build()
            k = grid.slot_times_s.size
            tilt = 1.0 + 1e-2 * np.arange(k) / max(k - 1, 1)  # prefer early slots among equal-cost plans
            planner = L1ImpulsePlanner(g, regularisation=REGULARISATION, settings=PLAN_SETTINGS, slot_weights=tilt)
            warm = self.pending_warm.pop(key, None)
            if warm is not None:  # resumed run: continue from the checkpointed warm start (bit-identical plans)
                planner.restore_warm_start(warm["x"], warm["y"], warm["sv"])
            self.evict_stale(key)
            self.planners[key] = (grid, planner)
            self.responses[id(planner)] = (g, tilt)
        return self.planners[key]

    def evict_stale(self, key: tuple) -> None:
        """Forget the planners (and checkpointed warm starts) of the same shell at a reference radius within
        :data:`STALE_PLANNER_M` of ``key``'s: a reference that moves (the relative policy's common a decays
        every check) would otherwise leave one planner per metre behind, in memory and in every checkpoint.
        Shells further apart keep their own. The rule depends only on the keys, so a resumed run evicts
        exactly as the uninterrupted one did (its warm starts are those of the live planners)."""
        def stale(other: tuple) -> bool:
            return other != key and other[1:] == key[1:] and abs(other[0] - key[0]) < STALE_PLANNER_M
        for other in [k for k in self.planners if stale(k)]:
            _grid, planner = self.planners.pop(other)
            self.responses.pop(id(planner), None)
        for other in [k for k in self.pending_warm if stale(k)]:
            del self.pending_warm[other]

    def exact_plan(self, planner: L1ImpulsePlanner, free: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                   dv_max: np.ndarray, slots_ok) -> LPPlan:
        """The plan as an exact LP (:func:`policies.keeping.lp_plan.l1_plan`), for a problem ADMM did not finish."""
        g, tilt = self.responses[id(planner)]
        return l1_plan(g, free, lower, upper, dv_max, slots_ok, tilt)

    def warm_starts(self) -> list[dict]:
        """Every live planner's warm start with its key (JSON-able), for a checkpoint."""
        warm = []
        for key, (_grid, planner) in self.planners.items():
            point = planner.warm_start()
            if point is not None:
                warm.append({"key": list(key), **point})
        return warm

    def restore(self, warm_starts: list[dict]) -> None:
        """Forget every planner and keep the checkpointed warm starts for the planners built next."""
        self.planners = {}
        self.responses = {}
        self.pending_warm = {(float(w["key"][0]), float(w["key"][1]), *(int(v) for v in w["key"][2:])): w
                             for w in warm_starts}
