"""The keeping planner both keeping policies have: who is due, one L1 plan each, and the safe fallback.

A :class:`KeepingPlanner` is given a reference (:class:`policies.keeping.reference.KeepingReference`: what the
satellites are held against and the forcing of their deviations), the boxes it holds
(:class:`policies.keeping.outputs.BoxedOutputs`) and the shared settings
(:class:`policies.keeping.settings.PlannerSettings`). At every check (:meth:`KeepingPlanner.plan`) the free
drift of every satellite is predicted with the linear model over a look-ahead of one check interval plus a
lead; a satellite that would leave a box gets a plan: the L1 fuel-optimal impulses (OSQP,
:mod:`policies.qp`) in a window of slots that opens shortly before the predicted exit, subject to every box
at every check over the longest horizon one correction allows (:meth:`BoxedOutputs.cycle_horizon`; for a
start at the box edge it is the parabolic cycle ``T = sqrt(32 W / (3 n |a_dot|))``). Spending the whole box
each cycle is what makes the cadence the parabolic one and the cost the drag make-up.

The planner's model has the J2 coupling of the impulses' element changes into node, perigee and phase
(:meth:`policies.keeping.model.Grid.response`), so a node box sees that an inclination error keeps moving the
node. The plane outputs (i, RAAN, LTAN, the ground-track box's plane part) have their own, longer horizon
(:meth:`BoxedOutputs.plane_horizon`): the longest time one correction can hold them against the curvature of
their free drift (the cross-wind's and the Sun's and Moon's inclination rate), up to
:data:`policies.keeping.outputs.PLANE_HORIZON_MAX_S`. Over it, pushing the node back is not a plan (the node
drifts out again), and the L1 plan removes the inclination error that drives it: a box on the node is held
by removing its cause. Normal burns are planned only when a plane output would leave its box within two
along-track horizons (a plan for an along-track exit alone is tangential), and the model's node rate is
calibrated on the observed node (:meth:`KeepingPlanner.calibrate_node`), so that one plane correction lasts
the plane horizon.

If the plan is infeasible or does not converge, the planner falls back to a logged safe action: a
tangential pair that restores the mean semi-major axis to the reference (the deadband action), at the
first pair of slots the burn windows allow (:mod:`policies.keeping.burn_windows`). The solving of one
satellite's plan, with its retries, is :mod:`policies.keeping.solve`.
"""

from __future__ import annotations

import numpy as np

from policies.keeping.burn_windows import allowed_slots, first_allowed_pair, windows_configured
from policies.keeping.cache import PlannerCache, planner_key
from policies.keeping.model import (
    GROUND_TRACK_U_RAD,
    PLANE_OUTPUTS,
    Grid,
    J2Coupling,
    along_track_drift,
    deviation_state,
    free_drift,
    j2_rate_differences,
)
from policies.keeping.outputs import BoxedOutputs
from policies.keeping.reference import KeepingReference, LtanReference
from policies.keeping.settings import PlannerSettings
from policies.keeping.solve import PlanProblem, solve_plan
from sim.core.time import NS_PER_S
from sim.engine import FleetView
from sim.kernels.elements import wrap_pi
from sim.kernels.secular import secular_rates

#: Averaging time of the node-rate calibration (:meth:`KeepingPlanner.calibrate_node`), s: long against the noise
#: of the mean node (its differences over a check interval), short against a year.
NODE_CALIBRATION_S = 30 * 86400.0


class KeepingPlanner:
    """The shared keeping machinery of one policy (module docstring).

    ``name``: the policy's name (the rows' ``policy`` and the events' text); ``context``: the
    :class:`policies.base.PolicyContext`. State (saved by :meth:`get_state`): ``busy_until_ns`` (n,), no plan
    for a satellite before it (its owner may set it, e.g. during a group raise), the plan and fallback
    counters, the node-rate calibration and every planner's warm start. ``events``: the events logged since
    the policy last drained them (its owner may append its own).
    """

    def __init__(self, name: str, reference: KeepingReference, outputs: BoxedOutputs, settings: PlannerSettings,
                 context) -> None:
        self.name = name
        self.reference = reference
        self.outputs = outputs
        self.settings = settings
        self.context = context
        n_sat = len(context.ids)
        self.busy_until_ns = np.full(n_sat, -1, dtype=np.int64)
        self.node_bias_radps = np.zeros(n_sat)  # calibrated node-rate error of the model (calibrate_node)
        self.node_obs = np.full((n_sat, 3), np.nan)  # (t_s, node deviation, model node rate) at the last check
        self.normal_burn_ns = np.full(n_sat, -1, dtype=np.int64)  # last planned normal burn
        self.cache = PlannerCache()
        self.events: list[tuple[str, str, str]] = []
        self.n_plans = 0
        self.n_fallbacks = 0
        boxes = outputs.boxes
        self.components = ("t", "n") if boxes.out_of_plane else ("t",)
        # two slots (u = 0, pi) suffice for a and the phase; e and the plane need four (u = 0, pi/2, pi, 3 pi/2)
        auto = 4 if (boxes.out_of_plane or boxes.ecc is not None) else 2
        self.slots_per_orbit = settings.slots_per_orbit or auto
        # the Sun's and Moon's year-mean tilt and turn of a sun-synchronous plane, for the plane boxes' drift model
        # (with an LTAN box they are in its reference; otherwise the node is held against the zonal rate)
        self.bodies = None
        if reference.ltan is None and boxes.out_of_plane and context.third_body:
            self.bodies = LtanReference.build(context)

    # ------------------------------------------------------------------ planning set-up
    def _planner(self, a0: float, i0: float, earth, max_orbits: int, plane_orbits: int = 0):
        """The shell's grid and cached OSQP planner (:class:`policies.keeping.cache.PlannerCache`)."""
        def build() -> tuple[Grid, np.ndarray]:
            mu = earth.mu_m3ps2
            lam0 = np.sqrt(mu / a0**3)
            rates = secular_rates(np.array([a0, 0.0, 0.0, i0, 0.0, 0.0]), earth)
            grid = Grid(r0_m=a0, mu_m3ps2=mu, i_ref_rad=i0, period_s=2 * np.pi / lam0,
                        slots_per_orbit=self.slots_per_orbit, window_orbits=self.settings.window_orbits,
                        max_orbits=max_orbits, plane_orbits=plane_orbits, earth=earth, node_from_da=False,
                        time_scale=float(lam0 / (rates[5] + np.cos(i0) * rates[4])))
            g = grid.response(self.components, self.outputs.indices)
            if self.outputs.boxes.ground_track_m is not None:
                rows = self.outputs.ground_track_rows(np.moveaxis(g, 1, -1), a0, i0, lam0, earth)  # (m, k, c, 2K)
                g = np.concatenate([g, np.moveaxis(rows, -1, 1)], axis=1)
            return grid, g

        return self.cache.get(planner_key(a0, i0, max_orbits, plane_orbits), build)

    def _drift(self, a0, mu, i0, t, x_now, drag_t, d_udot, d_raandot, u_now, plane: dict) -> np.ndarray:
        """Free drift (n, m, len(outputs)) of the constrained outputs; the along-track output alone in closed form."""
        outs = list(self.outputs.indices)
        if outs == [0]:
            return along_track_drift(a0, mu, i0, t, x_now, drag_t, d_udot, d_raandot, plane.get("d_idot"),
                                     plane.get("coupling"))[..., None]
        return free_drift(a0, mu, i0, t, x_now, drag_t, d_udot, d_raandot, u_now, **plane)[..., outs]

    def _allowed_slots(self, view: FleetView, k: int, lead_s: float, grid: Grid, to_real: float):
        """The slots the configured burn windows allow (:mod:`policies.keeping.burn_windows`), or ``None``."""
        if not windows_configured(self.settings):
            return None
        t = view.t_s + lead_s + grid.slot_times_s * to_real
        return allowed_slots(self.settings, view.epoch, t, view.mean_nonsingular[k], view.earth, grid.slot_u_rad)

    # ------------------------------------------------------------------ planning
    def plan(self, view: FleetView) -> list[dict]:
        """Impulse rows of every satellite that would leave a box before the next check (shells of one reference
        radius and inclination share a planner, planned in order of first appearance)."""
        active = np.flatnonzero(view.active & (view.propellant_kg > 0) & (self.busy_until_ns < view.t_ns))
        if active.size == 0:
            return []
        ref = self.reference.mean(view)[active]
        mean = view.mean_nonsingular[active]
        ok = np.all(np.isfinite(mean), axis=1) & np.all(np.isfinite(ref), axis=1)
        active, ref, mean = active[ok], ref[ok], mean[ok]
        keys = np.stack([np.round(ref[:, 0], 0), np.round(ref[:, 3], 6)], axis=1)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        rows = []
        for g in np.argsort(first):
            members = np.flatnonzero(inverse.ravel() == g)
            rows += self._plan_shell(view, active[members], ref[members], mean[members])
        return rows

    def _plan_shell(self, view: FleetView, idx: np.ndarray, ref: np.ndarray, mean: np.ndarray) -> list[dict]:
        """Plan every satellite of one reference shell that would leave a box before the next check.

        Times: the linear model runs in *model time* (its phase ``phi = lambda0 t``); the reference's
        argument of latitude advances at the J2 rate ``u_dot``, so real time = model time
        ``* lambda0 / u_dot`` keeps the slots and checks at the intended reference phases.
        """
        earth = view.earth
        c = self.settings
        boxes = self.outputs.boxes
        safety = self.outputs.safety
        ltan = self.reference.ltan
        mu = earth.mu_m3ps2
        a0, i0 = float(ref[0, 0]), float(ref[0, 3])
        lam0 = float(np.sqrt(mu / a0**3))
        period = 2 * np.pi / lam0
        rates = secular_rates(ref, earth)
        to_real = lam0 / (rates[:, 5] + np.cos(ref[:, 3]) * rates[:, 4])  # real s per model s
        x_now = deviation_state(mean, ref, a0, mu)
        drag_t = self.reference.drag_t_mps2(view, idx, mean)
        d_udot, d_raandot = j2_rate_differences(mean, ref, earth)
        if ltan is not None:  # the sun-synchronous references' node moves at n_sun, not at the J2 rate
            d_udot = d_udot + ltan.alpha_rate_offset_radps[idx]
            d_raandot = d_raandot + ltan.raan_rate_offset_radps[idx]
        outs = list(self.outputs.indices)
        coupling = J2Coupling.at(ref[:, 0], ref[:, 3], earth)
        # the node's J2 coupling to da is left out of the plans (see Grid.response): take the current da's out of
        # the node rate difference too
        d_raandot = d_raandot - coupling.raan_per_da * (mean[:, 0] - ref[:, 0])
        plane = {"coupling": J2Coupling(0.0 * coupling.raan_per_da, coupling.raan_per_i, coupling.phase_per_da,
                                        coupling.phase_per_i, coupling.perigee_radps)}
        has_plane = any(o in outs for o in PLANE_OUTPUTS)
        if has_plane:  # the cross-wind of the rotating atmosphere turns the plane
            d_idot, d_raandot_drag = self.reference.plane_drag_rates(view, idx, mean)
            if ltan is not None:  # and the Sun's and Moon's year-mean tilt of a sun-synchronous plane
                d_idot = d_idot + ltan.idot_radps[idx]
            if self.bodies is not None:  # (the node: in the LTAN reference's rate offset, otherwise here)
                d_idot = d_idot + self.bodies.idot_radps[idx]
                d_raandot = d_raandot + self.bodies.body_raan_radps[idx]
            d_raandot = d_raandot + d_raandot_drag
            plane["d_idot"] = d_idot
            d_raandot = d_raandot + self.calibrate_node(view.t_s, idx, wrap_pi(mean[:, 4] - ref[:, 4]), d_raandot)
        half = self.outputs.half_widths()
        u_now = np.mod(ref[:, 5], 2 * np.pi)
        node = np.mod(-u_now, 2 * np.pi) / lam0  # model time to the reference's next node
        # 1) who would leave a box before the next check (+ lead)? probe every quarter orbit
        lookahead = self.context.check_interval_s + (c.lead_orbits + 2) * period
        n_probe = int(np.ceil(4 * lookahead / period)) + 1
        t_probe = 0.25 * period * np.arange(n_probe)  # shared by the shell's satellites
        probe = self._drift(a0, mu, i0, t_probe, x_now, drag_t, d_udot, d_raandot, u_now, plane)
        outside = np.any(np.abs(probe) > safety * half, axis=2)  # act before the aimed-at box is left
        if boxes.ground_track_m is not None:
            track_probe = self.outputs.ground_track_rows(probe, a0, i0, lam0, earth)[..., :GROUND_TRACK_U_RAD.size]
            outside |= np.any(np.abs(track_probe) > safety * boxes.ground_track_m, axis=2)
        first = np.argmax(outside, axis=1)
        first_exit = np.where(outside.any(axis=1), t_probe[first] * to_real, np.inf)
        due = np.flatnonzero(first_exit <= lookahead)
        if due.size == 0:
            return []
        # whose plane (i, node, the ground-track box's plane part) would leave its box soon: only their plans burn
        # normal; the others' plans (along-track exits) leave the plane to the plane's own plans, each of which
        # holds it over the plane horizon with one correction (re-planning the plane at every along-track plan
        # would restart that horizon each time and pay its first step again and again)
        plane_cols = np.array([o in PLANE_OUTPUTS for o in outs])
        plane_out = np.zeros(outside.shape, dtype=bool)
        if plane_cols.any():
            plane_out |= np.any(np.abs(probe[..., plane_cols]) > safety * half[plane_cols], axis=2)
        if boxes.ground_track_m is not None:
            plane_part = self.outputs.ground_track_rows(probe, a0, i0, lam0, earth)[..., GROUND_TRACK_U_RAD.size:]
            plane_bound = self.outputs.ground_track_plane_bound(a0, i0, lam0, earth)
            plane_out |= np.any(np.abs(plane_part) > safety * plane_bound, axis=2)
        plane_now = plane_out[due].any(axis=1)
        plane_sub = {k: (v.take(due) if isinstance(v, J2Coupling) else v[due]) for k, v in plane.items()}
        # 2) one plan per due satellite, all with the shell's cached planner
        w = boxes.along_track_m
        curv = np.maximum(3.0 * np.abs(drag_t[due]), 1e-30)
        longest = float(np.max(2.0 * np.sqrt(8.0 * w / curv)))
        max_orbits = int(min(4096, 2 ** np.ceil(np.log2(max(16.0, min(longest, 1e12) / period)))))
        plane_orbits = 0
        if has_plane:  # the plane outputs' horizon (before the window opens: the lead does not change it much)
            h_along = self.outputs.cycle_horizon(probe[due, 0, 0], drag_t[due], max_orbits * period)
            h_plane = self.outputs.plane_horizon(plane_sub["d_idot"], coupling.take(due), h_along, a0, i0, lam0, earth)
            plane_orbits = int(min(8192, 2 ** np.ceil(np.log2(max(1.0, float(np.max(h_plane)) / period)))))
        grid, planner = self._planner(a0, i0, earth, max_orbits, plane_orbits)
        tc = grid.check_times_s
        start = np.maximum(first_exit[due] / to_real[due] - (c.lead_orbits + 1.0) * period, 60.0 / to_real[due])
        leads = node[due] + np.ceil(np.maximum(start - node[due], 0.0) / period) * period  # windows open at a node
        frees = self._drift(a0, mu, i0, leads[:, None] + tc[None, :], x_now[due], drag_t[due], d_udot[due],
                            d_raandot[due], u_now[due], plane_sub)
        horizons = self.outputs.cycle_horizon(frees[:, 0, 0], drag_t[due], max_orbits * period)
        plane_h = (self.outputs.plane_horizon(plane_sub["d_idot"], coupling.take(due), horizons, a0, i0, lam0, earth)
                   if has_plane else horizons)
        bounds = np.broadcast_to(half, (due.size, tc.size, half.size)).copy()
        is_plane = np.array([o in PLANE_OUTPUTS for o in outs])
        is_track = np.zeros(len(outs), dtype=bool)
        if boxes.ground_track_m is not None:
            k_u = GROUND_TRACK_U_RAD.size
            frees = np.concatenate([frees, self.outputs.ground_track_rows(frees, a0, i0, lam0, earth)], axis=2)
            track_b = np.concatenate([np.full(k_u, boxes.ground_track_m),
                                      np.full(k_u, self.outputs.ground_track_plane_bound(a0, i0, lam0, earth))])
            bounds = np.concatenate([bounds, np.broadcast_to(track_b, (due.size, tc.size, 2 * k_u))], axis=2)
            is_plane = np.concatenate([is_plane, np.arange(2 * k_u) >= k_u])
            is_track = np.concatenate([is_track, np.ones(2 * k_u, dtype=bool)])
        problem = PlanProblem(tc=tc, period_s=period, is_plane=is_plane, is_track=is_track, safety=safety,
                              components=self.components)
        problem.cut(bounds, horizons, plane_h)
        # a plane output that would leave its box within two along-track horizons (before the plan after next)
        # is planned now, while a correction limited per slot (max_dv_per_burn_mps) can still be completed by the
        # next plan
        soon = (tc[None, :] <= 2.0 * horizons[:, None])[:, :, None] & is_plane[None, None, :]
        plane_now |= np.any(soon & (np.abs(frees) > safety * bounds), axis=(1, 2))
        # aim at SAFETY x box, except over the first two orbits: there the deviation the satellite already has
        # cannot be undone at once, so it may stay where it is (but not grow), or within the box itself (a
        # deviation far outside, e.g. an injection error, is then removed at the best slots of the window, not
        # at the first ones)
        early = tc <= 2 * period
        now_dev = np.abs(frees[:, 0]) / np.where(np.isfinite(bounds[:, 0]), bounds[:, 0], np.inf)  # fraction of box
        relief = np.maximum(now_dev, safety) / safety
        bounds[:, early] = bounds[:, early] * relief[:, None, :]
        dv_max = np.full((due.size, grid.slot_times_s.size, len(self.components)), c.max_dv_per_burn_mps)
        if "n" in self.components:  # plans for an along-track exit alone: tangential, the plane left alone
            dv_max[~plane_now, :, self.components.index("n")] = 0.0
            # (and no ground-track rows: their along-track share is the along-track box; their plane part, which
            # tangential burns cannot move, is the plane plans')
            bounds[np.ix_(~plane_now, np.arange(tc.size), np.flatnonzero(is_plane | is_track))] = np.inf
        allowed = None
        if windows_configured(c):
            allowed = np.stack([self._allowed_slots(view, int(idx[j]), leads[jj] * to_real[j], grid, to_real[j])
                                for jj, j in enumerate(due)])
        plans = planner.solve_many(frees, -safety * bounds, safety * bounds, dv_max, allowed)
        rows: list[dict] = []
        for jj, j in enumerate(due):
            k = int(idx[j])
            lead = float(leads[jj])
            t_w_ns = view.t_ns + int(round(lead * to_real[j] * NS_PER_S))
            slots_ok = None if allowed is None else allowed[jj]
            plan, along_only = solve_plan(problem, self.cache, planner, frees[jj], bounds[jj], plans[jj], dv_max[jj],
                                          slots_ok, horizons[jj:jj + 1], plane_h[jj:jj + 1], bool(plane_now[jj]))
            if along_only:  # (the event texts are output: they keep the keys' word, "windows")
                self.events.append(("plane_plan_infeasible", f"{self.name}: no plan holds the plane windows; "
                                                             "along-track plan only", view.ids[k]))
            self.n_plans += 1
            if plan.ok:
                new = self._rows_from_plan(view.ids[k], plan.dv_mps, grid, t_w_ns, to_real[j])
            else:
                self.n_fallbacks += 1
                self.events.append(("plan_fallback", f"{self.name}: OSQP {plan.status}: {plan.message} (and no "
                                                     "exact LP plan); restoring mean a with a tangential pair",
                                    view.ids[k]))
                new = self._fallback_rows(view.ids[k], ref[j, 0] - mean[j, 0], lam0, period, grid, slots_ok, t_w_ns,
                                          to_real[j])
            if any(r.get("dv_n_mps", 0.0) for r in new):
                self.normal_burn_ns[k] = max(r["t_ns"] for r in new)
            if new:
                spacing = max(c.min_burn_spacing_s, period * to_real[j])
                self.busy_until_ns[k] = max(r["t_ns"] for r in new) + int(spacing * NS_PER_S)
            rows += new
        return rows

    def calibrate_node(self, t_s: float, idx: np.ndarray, d_raan_rad: np.ndarray, model_rate_radps: np.ndarray
                       ) -> np.ndarray:
        """The node-rate error (n,) of the planner's model, rad/s, calibrated on the satellites' own node.

        The secular theory's node rate and that of the flown field differ a little (J2 alone: ~5e-13 rad/s at
        TerraSAR-X's orbit, mean theory against the numerical J2 field); over a plane horizon of months that is
        the width of a tight node box, and a plan that counts on its inclination's drift to turn the node
        back finds the node at the box's edge early and pushes it. Between two checks with no normal burn in
        between, the observed change of the node deviation is compared with the model's rate (trapezoid of the
        two checks' rates) and the error is averaged over :data:`NODE_CALIBRATION_S` (exponentially weighted),
        the usual calibration of a ground-track keeping's drift model from the orbit determination. The estimate
        is added to the model's node rate.
        """
        prev = self.node_obs[idx]
        dt = t_s - prev[:, 0]
        ok = np.isfinite(prev[:, 0]) & (dt > 0) & (self.normal_burn_ns[idx] < np.nan_to_num(prev[:, 0]) * NS_PER_S)
        with np.errstate(invalid="ignore", divide="ignore"):
            observed = wrap_pi(d_raan_rad - prev[:, 1]) / dt
            error = observed - 0.5 * (prev[:, 2] + model_rate_radps) - self.node_bias_radps[idx]
            gain = dt / (dt + NODE_CALIBRATION_S)
        upd = idx[ok]
        self.node_bias_radps[upd] += gain[ok] * error[ok]
        self.node_obs[idx] = np.stack([np.full(len(idx), t_s), d_raan_rad, model_rate_radps], axis=1)
        return self.node_bias_radps[idx]

    def _rows_from_plan(self, sat_id: str, dv: np.ndarray, grid: Grid, t_w_ns: int, to_real: float) -> list[dict]:
        """Impulse rows of a plan; slots below 0.1 % of the plan's largest impulse (ADMM residue) are dropped."""
        rows = []
        floor = max(1e-6, 1e-3 * float(np.max(np.abs(dv), initial=0.0)))
        for j, t_rel in enumerate(grid.slot_times_s * to_real):
            comp = dict(zip(self.components, dv[j], strict=True))
            if sum(abs(v) for v in comp.values()) < floor:
                continue
            rows.append({"sat_id": sat_id, "t_ns": t_w_ns + int(round(t_rel * NS_PER_S)), "dv_r_mps": 0.0,
                         "dv_t_mps": float(comp.get("t", 0.0)), "dv_n_mps": float(comp.get("n", 0.0)),
                         "kind": "keeping", "policy": self.name})
        return rows

    def _fallback_rows(self, sat_id: str, da_m: float, lam0: float, period: float, grid: Grid, slots_ok,
                       t_w_ns: int, to_real: float) -> list[dict]:
        """The safe action: a tangential pair restoring the mean a (``dv = n da / 4`` each, half an orbit apart)
        at the first pair of slots the burn windows allow (:func:`policies.keeping.burn_windows.first_allowed_pair`)."""
        from_slot = first_allowed_pair(slots_ok, grid.slots_per_orbit)
        dv = 0.25 * lam0 * da_m
        t0 = grid.slot_times_s[from_slot]  # inside the windows
        return [{"sat_id": sat_id, "t_ns": t_w_ns + int(round((t0 + dt) * to_real * NS_PER_S)), "dv_t_mps": dv,
                 "kind": "fallback", "policy": self.name} for dt in (0.0, period / 2)]

    # ------------------------------------------------------------------ state
    def drain_events(self) -> list[tuple[str, str, str]]:
        """The events logged since the last drain (the engine writes them to ``events.parquet``)."""
        out, self.events = self.events, []
        return out

    def get_state(self) -> dict:
        """Busy times, counters, the node calibration and every planner's OSQP warm start (so a resumed run
        plans identically)."""
        return {"busy_until_ns": self.busy_until_ns.tolist(), "n_plans": self.n_plans,
                "n_fallbacks": self.n_fallbacks, "warm_starts": self.cache.warm_starts(),
                "node_bias_radps": self.node_bias_radps.tolist(), "node_obs": self.node_obs.tolist(),
                "normal_burn_ns": self.normal_burn_ns.tolist()}

    def set_state(self, state: dict) -> None:
        self.busy_until_ns = np.asarray(state["busy_until_ns"], dtype=np.int64)
        self.n_plans = int(state.get("n_plans", 0))
        self.n_fallbacks = int(state.get("n_fallbacks", 0))
        if "node_bias_radps" in state:
            self.node_bias_radps = np.asarray(state["node_bias_radps"], dtype=float)
            self.node_obs = np.asarray(state["node_obs"], dtype=float).reshape(-1, 3)
            self.normal_burn_ns = np.asarray(state["normal_burn_ns"], dtype=np.int64)
        self.cache.restore(state.get("warm_starts", []))
