"""Deputy ROE keeping for the formation policy: free drift, boxes, and the L1 plan of one window.

:class:`DeputyKeeping` is a mixin of :class:`policies.formation.policy.FormationPolicy` (its methods are the
policy's): it predicts the deputy's free ROE drift (J2 STM plus differential drag), checks it against the
boxes and the e/i safety bound, and plans the fuel-optimal impulses of one window of slots with
:class:`policies.qp.L1ImpulsePlanner` (shorter horizons, acquisition and partial corrections when that is
infeasible), raising the bound until the exact orbit-minimum separation holds. It uses the policy's
``config``, ``context``, ``kc``/``kd``, ``deputy``, ``target_m``, ``e_hat``, ``limit_m``, ``_planners``,
``_events``, ``REGULARISATION`` and the burn-time helper of :class:`policies.formation.burns.FormationBurns`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from policies.formation.model import gauss_roe_matrix, safety_rows
from policies.keeping import drag_along_track_mps2
from policies.qp import L1ImpulsePlanner, QPSettings
from sim.core.time import NS_PER_S
from sim.engine import FleetView
from sim.kernels.roe import roe_stm_j2
from sim.kernels.secular import secular_rates
from sim.record.formation import orbit_min_rn_separation_m

#: Plans aim inside the boxes by this factor (linear model, ADMM tolerance).
SAFETY = 0.9
PLAN_SETTINGS = QPSettings(eps_abs=2e-3, eps_rel=2e-3, eps_prim_inf=2e-4, eps_dual_inf=2e-4, rho=0.1, max_iter=4000)
class DeputyKeeping:
    """The deputy's ROE keeping plan (mixin of :class:`policies.formation.policy.FormationPolicy`)."""

    # ------------------------------------------------------------------ deputy ROE keeping
    def _grid(self, view: FleetView):
        """Chief mean motion and argument-of-latitude rate, period, and the model's time scales."""
        c = view.mean_nonsingular[self.kc]
        mu = view.earth.mu_m3ps2
        n = float(np.sqrt(mu / c[0] ** 3))
        u_dot = float(secular_rates(c, view.earth)[5])
        return c, n, u_dot, 2 * np.pi / u_dot

    def _check_times(self, period: float) -> np.ndarray:
        s, w = self.config.slots_per_orbit, self.config.window_orbits
        between = (np.arange(s * w) + 0.5) / s  # one row between each pair of slots: during the manoeuvres
        after = w + np.array([0.5, 1.0, 2.0])
        later = np.arange(w + 4, self.config.max_orbits + 1, 2.0)  # de rotates slowly: every other orbit
        return np.concatenate([between, after, later]) * period

    def _planner(self, chief: np.ndarray, phase_index: int):
        """Check times (m,) and a fresh L1 planner for a window starting at slot phase ``phase_index``.

        The response is built for the chief's ``a`` rounded to 1 km and ``i`` to 1e-4 rad (circular), so it
        depends on the grid cell only, not on when it was first needed."""
        s, w = self.config.slots_per_orbit, self.config.window_orbits
        key = (round(float(chief[0]), -3), round(float(chief[3]), 4), phase_index)
        if key not in self._planners:
            chief = np.array([key[0], 0.0, 0.0, key[1], 0.0, 0.0])
            n = float(np.sqrt(self.context.earth.mu_m3ps2 / key[0] ** 3))
            period = 2 * np.pi / float(secular_rates(chief, self.context.earth)[5])
            slots = np.arange(s * w) * period / s
            u_slots = 2 * np.pi * (phase_index + np.arange(s * w)) / s
            tc = self._check_times(period)
            dt = tc[:, None] - slots[None, :]
            phi = roe_stm_j2(chief, np.clip(dt, 0.0, None).ravel(), self.context.earth).reshape(dt.shape + (6, 6))
            b = gauss_roe_matrix(u_slots, n)  # (k, 6, 3)
            g = np.einsum("mkij,kjc->mikc", phi, b) * (dt > 0)[:, None, :, None]  # (m, 6, k, 3)
            safe = safety_rows(np.moveaxis(g, 1, -1), self.e_hat)  # (m, k, 3, 2)
            g = np.concatenate([g, np.moveaxis(safe, -1, 1)], axis=1)
            self._planners[key] = (tc, g)
        # a new solver per plan (the response is cached): no warm start carried over from earlier plans, so a
        # plan depends on the state at its check only and a resumed run plans as an uninterrupted one
        tc, g = self._planners[key]
        k = g.shape[2]
        tilt = 1.0 + 1e-2 * np.arange(k) / max(k - 1, 1)
        return tc, L1ImpulsePlanner(g, regularisation=self.REGULARISATION, settings=PLAN_SETTINGS, slot_weights=tilt)

    def _free(self, chief: np.ndarray, y_now: np.ndarray, tau_s: np.ndarray, d_t_mps2: float, n: float) -> np.ndarray:
        """Free ``a roe`` (m, 6) at times ``tau_s`` from now: J2 STM plus the differential drag response."""
        phi = roe_stm_j2(chief, tau_s, self.context.earth)
        y = np.einsum("mij,j->mi", phi, y_now)
        y[:, 0] += 2.0 * d_t_mps2 * tau_s / n
        y[:, 1] += -1.5 * d_t_mps2 * tau_s**2
        return y

    def _outputs(self, y: np.ndarray) -> np.ndarray:
        return np.concatenate([y - self.target_m, safety_rows(y, self.e_hat)], axis=-1)

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        half = np.array([c.da_box_m, c.along_track_box_m, c.de_box_m, c.de_box_m, c.di_box_m, c.di_box_m])
        lo = np.r_[-SAFETY * half, np.full(2, self.limit_m + c.safety_margin_m)]
        hi = np.r_[SAFETY * half, np.full(2, np.inf)]
        return lo, hi

    def _formation_rows(self, view: FleetView, taken: list[tuple[int, int]]) -> list[dict]:
        c = self.config
        chief, n, u_dot, period = self._grid(view)
        y_now = self._roe_m(view)
        ball = view.cd_area_m2[[self.kc, self.kd]] / view.mass_kg[[self.kc, self.kd]]
        drag = drag_along_track_mps2(view.mean_nonsingular[[self.kc, self.kd]],
                                     ball, self.context.atmosphere, view.earth,
                                     view.t_s)
        d_t = float(drag[1] - drag[0])
        lo, hi = self._bounds()
        lookahead = self.context.check_interval_s + (c.lead_orbits + c.window_orbits + 1) * period
        probe_t = np.arange(0.0, lookahead + 1.0, period / 4)
        probe = self._outputs(self._free(chief, y_now, probe_t, d_t, n))
        if not np.any((probe < lo) | (probe > hi)):
            return []
        # the window opens at the first slot phase of the chief's mean argument of latitude after the lead
        s = c.slots_per_orbit
        u_now = float(np.mod(chief[5], 2 * np.pi))
        p = int(np.ceil((u_now + c.lead_orbits * 2 * np.pi) / (2 * np.pi / s)))
        dt_w = (p * 2 * np.pi / s - u_now) / u_dot
        tc, planner = self._planner(chief, p % s)
        dv_max = c.max_dv_per_burn_mps
        thrust = float(view.thrust_n[self.kd])
        if np.isfinite(thrust) and thrust > 0:
            dv_max = min(dv_max, 0.8 * (period / s) * thrust / float(view.mass_kg[self.kd]))
        half = 0.5 * self._duration_s(view, self.kd, dv_max) * NS_PER_S + 60 * NS_PER_S
        for _ in range(4):  # slots must keep clear of the deputy's committed burns: else a later orbit
            t_slot = view.t_ns + np.round((dt_w + np.arange(s * c.window_orbits) * period / s) * NS_PER_S)
            allowed = np.array([not any(t - half < b and a < t + half for a, b in taken) for t in t_slot])
            if allowed.sum() >= 2:
                break
            dt_w += period
        y_free = self._free(chief, y_now, dt_w + tc, d_t, n)
        free = self._outputs(y_free)
        rate = abs(roe_stm_j2(chief, [1.0], self.context.earth)[0, 3, 2]) * np.hypot(*self.target_m[2:4])
        cross = 2 * SAFETY * c.de_box_m / rate if rate > 0 else np.inf
        horizon = float(np.clip(c.horizon_factor * cross, (c.window_orbits + 1) * period, tc[-1]))
        lower, upper = np.broadcast_to(lo, free.shape).copy(), np.broadcast_to(hi, free.shape).copy()
        after = tc > c.window_orbits * period  # after the last slot: no drift left (a da within da_hold)
        lower[after, 0], upper[after, 0] = -c.da_hold_m, c.da_hold_m
        lower[tc > horizon], upper[tc > horizon] = -np.inf, np.inf
        plan = None
        err_free = np.abs(free[:, :6])
        for attempt in range(9):
            if attempt in (1, 2):  # a shorter horizon
                lower[tc > horizon * (0.7, 0.5)[attempt - 1]] = -np.inf
                upper[tc > horizon * (0.7, 0.5)[attempt - 1]] = np.inf
            elif attempt in (3, 4, 5):  # acquisition: the first rows may stay outside (the box is too far)
                early = tc <= (c.window_orbits + 2 ** (attempt - 3)) * period
                lower[early, :6], upper[early, :6] = -np.inf, np.inf
                lower[early, 6:] = np.minimum(lower[early, 6:], free[early, 6:])
            elif attempt >= 6:  # a partial correction: reduce the errors by half (a fifth, a twentieth) and
                keep = (0.5, 0.8, 0.95)[attempt - 6]  # leave the separation no worse than the free drift
                late = np.isfinite(upper[:, 2])
                wide = np.maximum(upper[late, :6], keep * err_free[late])
                lower[late, :6], upper[late, :6] = -wide, wide
                lower[:, 6:] = np.minimum(lower[:, 6:], free[:, 6:])
            plan = planner.solve(free, lower, upper, dv_max, allowed)
            if plan.ok:
                plan = self._enforce_separation(planner, free, lower, upper, dv_max, allowed, plan, chief[0])
            if plan.ok:
                plan = self._sparsify(planner, free, lower, upper, dv_max, allowed, plan, chief[0])
                break
        self.last_plan = {"attempt": attempt, "horizon_s": horizon, "status": plan.status}
        self.n_plans += 1
        if plan is None or not plan.ok:
            self.n_fallbacks += 1
            self._events.append(("plan_fallback", f"{self.name}: OSQP {plan.status}: {plan.message}; "
                                                  "no formation burn this check", self.deputy))
            return []
        floor = max(1e-6, 1e-3 * float(np.max(np.abs(plan.dv_mps), initial=0.0)))
        rows = []
        for j in range(plan.dv_mps.shape[0]):
            dv = plan.dv_mps[j]
            if np.abs(dv).sum() < floor:
                continue
            t_ns = view.t_ns + int(round((dt_w + j * period / s) * NS_PER_S))
            rows.append({"sat_id": self.deputy, "t_ns": t_ns, "dv_r_mps": float(dv[0]), "dv_t_mps": float(dv[1]),
                         "dv_n_mps": float(dv[2]), "kind": "formation", "policy": self.name})
        return rows

    def _sparsify(self, planner, free, lower, upper, dv_max, allowed, plan, a_m):
        """Re-solve with only the slots that carry >= 5 % of the plan's L1 norm (the small quadratic term
        spreads a degenerate L1 optimum over neighbouring slots; fewer, larger burns cost the same)."""
        weight = np.abs(plan.dv_mps).sum(axis=1)
        keep = weight >= 0.05 * weight.sum()
        if keep.all() or not keep.any():
            return plan
        mask = keep if allowed is None else keep & allowed
        sparse = planner.solve(free, lower, upper, dv_max, mask)
        if sparse.ok:
            sparse = self._enforce_separation(planner, free, lower, upper, dv_max, mask, sparse, a_m)
        return sparse if sparse.ok and sparse.total_dv_mps <= 1.05 * plan.total_dv_mps else plan

    def _enforce_separation(self, planner, free, lower, upper, dv_max, allowed, plan, a_m):
        """Check the plan's predicted ROE with the exact orbit-minimum separation; raise the bound if short."""
        lower = lower.copy()
        # the limit, or (where the free drift is already below it) no worse than the free drift
        need = np.minimum(self.limit_m, orbit_min_rn_separation_m((free[:, :6] + self.target_m) / a_m, a_m))
        for _ in range(3):
            y = plan.predicted[:, :6] + self.target_m  # the planner's predicted a roe at the check rows
            rows = np.isfinite(lower[:, 6])
            sep = orbit_min_rn_separation_m(y / a_m, a_m)
            short = float(np.max(np.where(rows, need - sep, -np.inf), initial=-np.inf))
            if short <= 0:
                return plan
            lower[rows, 6:] += short + 1.0
            plan = planner.solve(free, lower, upper, dv_max, allowed)
            if not plan.ok:
                return plan
        return dataclasses.replace(plan, ok=False, status="unsafe", message="separation bound not met after 3 tries")
