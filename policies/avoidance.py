"""Collision avoidance: the screening task, minimum-dv avoidance plans, and the collision check of every plan.

``make_collision_hooks(scenario, setup, ctx) -> (plan_screen, tasks)`` is what :func:`sim.jobs.run.make_simulation`
calls when ``[screening] enabled``:

=================  =========================================================================================
Task               every ``interval_days``: screen the fleet (all pairs) and the catalogue over
                   ``horizon_days`` with the trajectories the satellites will fly (pending impulses included),
                   record every encounter inside the volume (``conjunctions`` table), log those above threshold
                   (``conjunction`` events) and commit an avoidance plan for each (``avoidance`` impulses).
Plan check         ``plan_screen(plan, context)``: every satellite of a keeping plan is screened with and
                   without the plan; a plan that creates an encounter above threshold is shifted by whole
                   orbits (same argument of latitude, so the same keeping effect) or, failing that, deferred
                   (its rows dropped: the keeping policy plans again at a later check). Logged as events.
Formation pairs    not screened with covariances: the minimum radial-normal separation of their relative
                   orbit is recorded (``kind = "formation"``) and logged when below ``min_rn_separation_m``.
=================  =========================================================================================

Avoidance plan (:class:`AvoidancePlanner`). For each encounter above threshold of satellite ``k`` the miss
``m`` (``r_k - r_other`` on encounter-plane axes) must leave the region where Pc exceeds half the threshold
(and the disk of radius ``1.1 miss_limit``). That region is convex (an ellipse for a small hard body), so any
tangent half-plane ``n . m >= h(n)`` (``h`` its support function, from Foster Pc on rays of the plane) is a
safe linearised separation constraint; with the linear model ``m = m0 + P B^T G dv`` (``G`` Baranov's impulse
response at the TCA, :func:`sim.kernels.linear.impulse_response_matrix`; ``B`` the RTN basis at the TCA; ``P`` the
plane axes) the cheapest normal for one encounter is ``min_n (h(n) - n . m0) / max |n^T P B^T G|`` (the L1
optimum of one linear constraint puts the whole impulse on the most effective slot and component). The plan is
then the L1 fuel-optimal solution of all of the satellite's encounters together (OSQP,
:class:`policies.qp.L1ImpulsePlanner`), burns allowed from now to ``avoidance_lead_orbits`` before the last TCA,
and it is iterated against the nonlinear propagation: the satellite is re-screened with the plan (which also
screens the manoeuvre itself); encounters still above threshold are re-linearised about the propagated miss and
their required separation raised, new ones are added as constraints, until none is left (or the plan is
logged as ``avoidance_failed``). The keeping policy brings the satellite back to its box at its next checks.
"""

from __future__ import annotations

import numpy as np

from policies.qp import L1ImpulsePlanner
from sim.conjunction import (
    CatalogueGrid,
    Screener,
    ScreeningConfig,
    conjunction_rows,
    formation_separation_m,
    pending_impulses,
)
from sim.conjunction.pc import cov_rtn_to_eci, pc_foster_2d
from sim.core.time import NS_PER_S as NS
from sim.engine import EngineContext, FleetView, ImpulseTable, Plan
from sim.io.tle import read_catalogue
from sim.kernels.frames import rtn_basis
from sim.kernels.linear import impulse_response_matrix

#: Avoidance aims at this fraction of the Pc threshold, and this factor on the miss limit.
PC_MARGIN = 0.5
MISS_MARGIN = 1.1
#: Encounters of two screenings are the same when they involve the same objects and their TCAs differ less.
SAME_TCA_S = 300.0
#: Normals tried per encounter and rays on which the Pc boundary is located.
N_NORMALS = 72
N_RAYS = 72


def _match(names_a, tca_a, names_b, tca_b) -> bool:
    return names_a == names_b and abs(tca_a - tca_b) < SAME_TCA_S


def _index(view: FleetView) -> dict[str, int]:
    """Row of each satellite id in ``view``."""
    return {sid: k for k, sid in enumerate(view.ids)}


def _screen_args(view: FleetView, t_ns: int) -> tuple:
    """The fleet arguments of :meth:`sim.conjunction.Screener.screen` at ``t_ns`` (the engine's own states)."""
    return (t_ns / NS, view.state_eci, view.mass_kg, view.cd_area_m2, view.status == 0)


def safe_support(cov_xz_m2: np.ndarray, hbr_m: float, pc_limit: float, miss_limit_m: float | None,
                 normals: np.ndarray) -> np.ndarray:
    """Support function ``h(n)`` (m) of the unsafe region {Pc > pc_limit} U {|m| < miss_limit} for unit
    normals ``(q, 2)``: every miss with ``n . m >= h(n)`` is safe. ``-inf`` where nothing is unsafe.

    The Pc boundary is located on :data:`N_RAYS` rays ``s L u`` (``C = L L^T``) by bisection on Foster's Pc
    (monotone along rays: Anderson's inequality for a centred Gaussian and a disk moved outwards); the support
    of the sampled boundary is widened by ``(pi / N_RAYS)^2`` to cover the chords between rays.
    """
    h = np.full(len(normals), -np.inf)
    if miss_limit_m is not None:
        h[:] = MISS_MARGIN * miss_limit_m
    if float(pc_foster_2d([0.0, 0.0], cov_xz_m2, hbr_m, rtol=1e-6).pc) <= pc_limit:
        return h
    chol = np.linalg.cholesky(cov_xz_m2 + 1e-9 * np.eye(2))
    phi = 2 * np.pi * np.arange(N_RAYS) / N_RAYS
    rays = (chol @ np.stack([np.cos(phi), np.sin(phi)])).T  # (N_RAYS, 2), unit Mahalanobis length
    sig_min = float(np.sqrt(np.min(np.linalg.eigvalsh(cov_xz_m2))))
    lo, hi = np.zeros(N_RAYS), np.full(N_RAYS, 40.0 + hbr_m / max(sig_min, 1e-9))
    cov = np.broadcast_to(cov_xz_m2, (N_RAYS, 2, 2))
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        above = pc_foster_2d(mid[:, None] * rays, cov, hbr_m, rtol=1e-6).pc > pc_limit
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    boundary = hi[:, None] * rays
    # the hull of the sampled boundary lies inside the true convex boundary by up to ~(pi/N)^2/2 of its size
    return np.maximum(h, (1.0 + (np.pi / N_RAYS) ** 2) * np.max(normals @ boundary.T, axis=1))


class AvoidancePlanner:
    """Plans the minimum-dv avoidance of one satellite's encounters (module docstring)."""

    COMPONENTS = ("r", "t", "n")

    def __init__(self, screener: Screener, config: ScreeningConfig, mu_m3ps2: float) -> None:
        self.screener = screener
        self.config = config
        self.mu = mu_m3ps2
        th = 2 * np.pi * np.arange(N_NORMALS) / N_NORMALS
        self.normals = np.stack([np.cos(th), np.sin(th)], axis=1)

    def _linearise(self, res, e: int, slots_s: np.ndarray, period_s: float):
        """``(A (2, k*3), m0 (2,), cov_xz (2, 2), key)`` of encounter ``e`` of a single-primary screening."""

        enc = res.encounters
        s1 = np.r_[enc.r1[e], enc.v1[e]]
        dr, dv = enc.r1[e] - enc.r2[e], enc.v1[e] - enc.v2[e]
        y = dv / np.linalg.norm(dv)
        x0 = dr - (dr @ y) * y
        x0 = x0 / np.linalg.norm(x0) if np.linalg.norm(x0) > 1e-6 else np.cross(y, rtn_basis(s1)[2])
        plane = np.stack([x0, np.cross(y, x0)])
        a = 1.0 / (2.0 / np.linalg.norm(enc.r1[e]) - enc.v1[e] @ enc.v1[e] / self.mu)
        g = impulse_response_matrix(a, self.mu, slots_s, [enc.tca_s[e]], outputs=("dr_m", "along_m", "z_m"))[0]
        disp = np.einsum("ji,jkc->ikc", rtn_basis(s1), g).reshape(3, -1)  # inertial displacement per unit dv
        c1 = cov_rtn_to_eci(res.cov1_rtn_m2[e], enc.r1[e], enc.v1[e])
        c2 = cov_rtn_to_eci(res.cov2_rtn_m2[e], enc.r2[e], enc.v2[e])
        cov = plane @ (c1 + c2) @ plane.T
        return plane @ disp, plane @ dr, 0.5 * (cov + cov.T), (res.names[enc.j[e]], float(enc.tca_s[e]))

    def plan(self, context: EngineContext, k: int, t_now_ns: int):
        """Impulse rows for satellite ``k`` and a report dict; rows empty when nothing is needed or possible."""

        c = self.config
        f = context.view()
        pending = pending_impulses(context.pending(), _index(f), f.state_eci, f.mass_kg, t_now_ns, self.mu)
        args = _screen_args(f, t_now_ns)
        res = self.screener.screen(*args, impulses=pending, primaries=[k])
        todo = np.flatnonzero(res.action)
        report = {"sat_id": f.ids[k], "n_encounters": int(todo.size), "dv_mps": 0.0, "ok": True, "iterations": 0,
                  "pc_before": float(np.max(res.pc[todo], initial=0.0)), "pc_after": float("nan")}
        if todo.size == 0:
            return [], report
        a = 1.0 / (2.0 / np.linalg.norm(f.state_eci[k, :3]) - f.state_eci[k, 3:] @ f.state_eci[k, 3:] / self.mu)
        period = 2 * np.pi * np.sqrt(a**3 / self.mu)
        slots = self._slots(res.encounters.tca_s[todo], period)
        if slots.size == 0:
            report.update(ok=False, reason="too late: TCA within minutes")
            return [], report
        cons: list[dict] = []
        for e in todo:
            cons.append(self._constraint(res, e, slots, period))
        dv = np.zeros((slots.size, 3))
        for it in range(8):
            report["iterations"] = it + 1
            g = np.stack([q["g"] for q in cons])[:, None].reshape(len(cons), 1, slots.size, 3)
            free = np.array([[q["free"]] for q in cons])
            lower = np.array([[q["h"] * q["scale"]] for q in cons])
            planner = L1ImpulsePlanner(g, regularisation=1e-3)
            sol = planner.solve(free, lower, np.inf, c.max_avoidance_dv_mps)
            if not sol.ok:
                report.update(ok=False, reason=f"OSQP {sol.status}")
                return [], report
            dv = np.where(np.abs(sol.dv_mps) >= max(1e-6, 1e-3 * np.max(np.abs(sol.dv_mps))), sol.dv_mps, 0.0)
            mine = [(k, float(t), dv[j]) for j, t in enumerate(slots) if np.any(dv[j])]
            check = self.screener.screen(*args, impulses=pending + mine, primaries=[k])
            bad = np.flatnonzero(check.action)
            report["pc_after"] = float(np.max(check.pc, initial=0.0))
            if bad.size == 0:
                rows = [{"sat_id": f.ids[k], "t_ns": t_now_ns + int(round(t * NS)), "dv_r_mps": float(v[0]),
                         "dv_t_mps": float(v[1]), "dv_n_mps": float(v[2]), "kind": "avoidance",
                         "policy": "avoidance"} for _, t, v in mine]
                report["dv_mps"] = float(sum(np.linalg.norm(v) for *_x, v in mine))
                report["check"] = check
                return rows, report
            for e in bad:
                key = (check.names[check.encounters.j[e]], float(check.encounters.tca_s[e]))
                old = next((q for q in cons if _match(q["key"][0], q["key"][1], *key)), None)
                new = self._constraint(check, e, slots, period, dv, normal=None if old is None else old["n"])
                if old is None:
                    cons.append(new)
                else:  # re-linearised about the propagated miss, and a larger required separation
                    old.update(g=new["g"], free=new["free"], key=key, scale=old["scale"] * 1.25)
        report.update(ok=False, reason="not below threshold after 8 iterations")
        return [], report

    def _slots(self, tcas: np.ndarray, period: float) -> np.ndarray:
        """Candidate burn times (s from now): for each TCA, every 1/16 orbit from ``lead + window`` to ``lead``
        orbits before it (from 2 minutes before the TCA when that is past), never earlier than 2 minutes."""
        c = self.config
        out = []
        for tca in np.unique(np.round(tcas)):
            last = tca - c.avoidance_lead_orbits * period
            if last < 120.0:
                last = tca - 120.0
            first = max(120.0, tca - (c.avoidance_lead_orbits + c.avoidance_window_orbits) * period)
            if last >= first:
                out.append(last - period / 16 * np.arange(int((last - first) / (period / 16)) + 1))
        return np.unique(np.round(np.concatenate(out), 3)) if out else np.zeros(0)

    def _constraint(self, res, e: int, slots: np.ndarray, period: float, dv_now=None, normal=None) -> dict:
        """One linearised separation constraint ``n^T (m0 + A (dv - dv_now)) >= h(n)``, as planner rows."""
        amat, m0, cov, key = self._linearise(res, e, slots, period)
        c = self.config
        h_all = safe_support(cov, c.hbr_m, PC_MARGIN * c.pc_threshold, c.miss_limit_m, self.normals)
        if normal is None:
            gain = np.max(np.abs(self.normals @ amat), axis=1)
            need = np.maximum(h_all - self.normals @ m0, 0.0)
            j = int(np.argmin(np.where(gain > 0, need / np.where(gain > 0, gain, 1.0), np.inf)))
        else:
            j = int(np.argmin(np.linalg.norm(self.normals - normal, axis=1)))
        n = self.normals[j]
        g = n @ amat
        base = 0.0 if dv_now is None else float(g @ dv_now.ravel())
        return {"g": g, "free": float(n @ m0) - base, "h": float(h_all[j]), "n": n, "key": key, "scale": 1.0}


class ScreeningTask:
    """The periodic screening of a run (see the module docstring); counters are its checkpointed state."""

    name = "screening"

    def __init__(self, hooks: CollisionHooks) -> None:
        self.hooks = hooks
        self.interval_ns = int(round(hooks.config.interval_s * NS))
        self.first_ns = 0

    def run(self, context: EngineContext, t_ns: int) -> None:
        self.hooks.screen_and_avoid(context, t_ns)

    def get_state(self) -> dict:
        return dict(self.hooks.stats)

    def set_state(self, state: dict) -> None:
        self.hooks.stats.update(state)

    def summary_extra(self) -> dict:
        return {"collision": self.hooks.summary()}


class CollisionHooks:
    """Screening, avoidance and plan checks of one run (built by :func:`make_collision_hooks`)."""

    def __init__(self, scenario, setup) -> None:
        self.config = ScreeningConfig.from_scenario(scenario.screening)
        self.force = setup.force
        self.epoch = scenario.epoch
        ids = setup.fleet.ids
        catalogue = None
        if scenario.screening.catalog_file:
            catalogue = CatalogueGrid(read_catalogue(scenario.screening.catalog_file), scenario.epoch)
        self.formations = []
        form = getattr(scenario, "formation", None)
        if form is not None and form.chief in ids and form.deputy in ids:
            self.formations.append((form.chief, form.deputy, float(form.min_rn_separation_m or 0.0)))
        self.screener = Screener(self.config, setup.force, ids, catalogue,
                                 exclude_pairs=[(a, b) for a, b, _ in self.formations],
                                 cr_area_m2=setup.fleet.cr_area_m2)
        self.planner = AvoidancePlanner(self.screener, self.config, setup.force.earth.mu_m3ps2)
        self.stats = {"n_screenings": 0, "n_rows": 0, "n_above_threshold": 0, "n_avoidance_plans": 0,
                      "n_avoidance_burns": 0, "avoidance_dv_mps": 0.0, "n_avoidance_failed": 0,
                      "n_plans_screened": 0, "n_plans_shifted": 0, "n_plans_deferred": 0, "seen": []}

    # ------------------------------------------------------------------ task
    def screen_and_avoid(self, context: EngineContext, t_ns: int) -> None:
        f = context.view()
        mu = self.force.earth.mu_m3ps2
        pending = pending_impulses(context.pending(), _index(f), f.state_eci, f.mass_kg, t_ns, mu)
        res = self.screener.screen(*_screen_args(f, t_ns), impulses=pending)
        self.stats["n_screenings"] += 1
        rows = conjunction_rows(res.encounters, res.names, res.pc, res.pc_status, t_ns, t_ns / NS)
        for row, act in zip(rows, res.action, strict=True):
            row["above_threshold"] = bool(act)
            context.record("conjunctions", row)
        self.stats["n_rows"] += len(rows)
        due: dict[int, float] = {}
        for e in np.flatnonzero(res.action):
            row = rows[e]
            key = f"{row['primary_id']}|{row['secondary_id']}|{round(row['tca_ns'] / NS / SAME_TCA_S)}"
            if key not in self.stats["seen"]:
                self.stats["seen"].append(key)
                self.stats["n_above_threshold"] += 1
            context.emit(row["primary_id"], "conjunction",
                           f"{row['secondary_id']} at TCA +{(row['tca_ns'] - t_ns) / 3.6e12:.2f} h: miss "
                           f"{row['miss_m']:.0f} m, Pc {row['pc']:.2e}", row["pc"])
            k = int(res.fleet_rows[res.encounters.i[e]])
            due[k] = min(due.get(k, np.inf), float(res.encounters.tca_s[e]))
        for form in self.formations:
            self._formation(context, f, t_ns, *form)
        if not self.config.avoidance:
            return
        for k in sorted(due, key=due.get):
            plan_rows, rep = self.planner.plan(context, k, t_ns)
            if plan_rows:
                context.commit(Plan(impulses=ImpulseTable.from_rows(plan_rows)))
                chk = rep["check"]
                for row, act in zip(conjunction_rows(chk.encounters, chk.names, chk.pc, chk.pc_status, t_ns, t_ns / NS,
                                                     kinds=["avoidance_check"] * len(chk.encounters)),
                                    chk.action, strict=True):
                    row["above_threshold"] = bool(act)
                    context.record("conjunctions", row)
                self.stats["n_avoidance_plans"] += 1
                self.stats["n_avoidance_burns"] += len(plan_rows)
                self.stats["avoidance_dv_mps"] += rep["dv_mps"]
                context.emit(f.ids[k], "avoidance_planned",
                               f"{len(plan_rows)} burns, {rep['dv_mps'] * 1e3:.2f} mm/s: Pc {rep['pc_before']:.2e} "
                               f"-> {rep['pc_after']:.2e} after {rep['iterations']} iteration(s)", rep["dv_mps"])
            elif not rep["ok"]:
                self.stats["n_avoidance_failed"] += 1
                context.emit(f.ids[k], "avoidance_failed", rep.get("reason", ""), rep["pc_before"])

    def _formation(self, context: EngineContext, f: FleetView, t_ns: int, chief: str, deputy: str,
                   limit_m: float) -> None:
        i, j = f.index(chief), f.index(deputy)
        if f.status[i] != 0 or f.status[j] != 0:
            return
        mean = f.mean_nonsingular
        sep = float(formation_separation_m(mean[i], mean[j])[0])
        context.record("conjunctions", {"screened_t_ns": int(t_ns), "primary_id": chief, "secondary_id": deputy,
                                    "tca_ns": int(t_ns), "min_rn_separation_m": sep, "kind": "formation",
                                    "above_threshold": bool(sep < limit_m)})
        if sep < limit_m:
            context.emit(deputy, "formation_separation_low",
                           f"radial-normal separation from {chief} {sep:.1f} m < {limit_m:.1f} m", sep)

    # ------------------------------------------------------------------ plan check
    def _created(self, args: tuple, k: int, base, others, mine, horizon_s: float) -> list[int]:
        """Encounters above threshold of satellite ``k`` with ``mine`` that it does not have without them."""
        res = self.screener.screen(*args, impulses=others + mine, primaries=[k], horizon_s=horizon_s)
        before = [(base.names[base.encounters.j[e]], base.encounters.tca_s[e]) for e in np.flatnonzero(base.action)]
        return [int(e) for e in np.flatnonzero(res.action)
                if not any(_match(res.names[res.encounters.j[e]], res.encounters.tca_s[e], *b) for b in before)]

    def plan_screen(self, plan: Plan, context: EngineContext) -> Plan:
        """Screen every satellite of ``plan``; shift or defer the rows that would create an encounter."""
        imp = plan.impulses
        if not len(imp):
            return plan
        f = context.view()
        t_ns = int(f.t_ns)
        mu = self.force.earth.mu_m3ps2
        index = _index(f)
        pending = pending_impulses(context.pending(), index, f.state_eci, f.mass_kg, t_ns, mu)
        args = _screen_args(f, t_ns)
        keep = np.ones(len(imp), dtype=bool)
        t_off = np.zeros(len(imp), dtype=np.int64)
        sats = sorted({str(s) for s in imp.sat_id})
        self.stats["n_plans_screened"] += 1
        for sid in sats:
            k = index[sid]
            rows = np.flatnonzero(imp.sat_id == sid)
            horizon = min(3 * self.config.horizon_s,
                          max(self.config.horizon_s, (imp.t_ns[rows].max() - t_ns) / NS + self.config.horizon_s))
            base = self.screener.screen(*args, impulses=pending, primaries=[k], horizon_s=horizon)
            a = 1.0 / (2.0 / np.linalg.norm(f.state_eci[k, :3]) - f.state_eci[k, 3:] @ f.state_eci[k, 3:] / mu)
            period_ns = int(round(2 * np.pi * np.sqrt(a**3 / mu) * NS))
            done = False
            for shift in range(4):
                mine = [(k, (imp.t_ns[r] + shift * period_ns - t_ns) / NS, imp.dv_rtn_mps()[r]) for r in rows]
                created = self._created(args, k, base, pending, mine, horizon)
                if not created:
                    t_off[rows] = shift * period_ns
                    if shift:
                        self.stats["n_plans_shifted"] += 1
                        context.emit(sid, "plan_shifted", f"keeping burns moved {shift} orbit(s) later: "
                                       "they would have created an encounter above threshold", shift)
                    done = True
                    break
            if not done:
                keep[rows] = False
                self.stats["n_plans_deferred"] += 1
                context.emit(sid, "plan_deferred", f"{rows.size} keeping burns dropped: every shift tried "
                               "would create an encounter above threshold", rows.size)
        if keep.all() and not t_off.any():
            return plan
        cols = {c: getattr(imp, c)[keep] for c in ("sat_id", "dv_r_mps", "dv_t_mps", "dv_n_mps", "kind", "policy",
                                                    "u_rad")}
        return Plan(impulses=ImpulseTable(t_ns=(imp.t_ns + t_off)[keep], **cols), burns=plan.burns)

    def summary(self) -> dict:
        out = {k: v for k, v in self.stats.items() if k != "seen"}
        return out


def make_collision_hooks(scenario, setup, ctx):
    """``(plan_screen or None, [ScreeningTask])`` for :func:`sim.jobs.run.make_simulation`."""
    hooks = CollisionHooks(scenario, setup)
    return (hooks.plan_screen if hooks.config.screen_plans else None), [ScreeningTask(hooks)]
