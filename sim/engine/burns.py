"""Executing manoeuvres: impulses, finite burns and argument-of-latitude targets of committed plans.

The engine's side of "policies decide, the engine executes": an impulse is applied (with execution
errors, faults and the propellant check) or refused with an event; a finite burn switches the
thrust parameters on for its duration and its executed Δv is recorded at its end; an impulse given
at an argument of latitude is turned into a time by root finding on dense output. Every outcome is
sent to the recorders as a manoeuvre row.

:class:`ManoeuvreExecution` is a mixin of :class:`sim.engine.simulation.Simulation`: its methods rely on the
attributes set in ``Simulation.__init__`` (``fleet``, ``force``, ``config``, ``queue``, ``recorders``,
``fit``, ``burning``, ``burn``, ``burn_meta``, ``missed_done``, ``rng_exec``, ``rng_fault``), on
``Simulation._emit_event`` and on ``_orbit_period_s``/``_dense_single`` of
:class:`sim.engine.advance.FleetAdvance`.
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import G0_MPS2
from sim.engine.events import DetectorSettings, Event, Priority, locate_roots
from sim.engine.fleet import ACTIVE
from sim.engine.manoeuvres import apply_impulse, perturb_dv, propellant_for_dv_kg
from sim.kernels.elements import cartesian_to_nonsingular
from sim.kernels.frames import eci_to_rtn
from sim.propagation.numerical import STATUS_OK

NS = 1_000_000_000


class ManoeuvreExecution:
    """Execution of committed impulses and finite burns (a mixin of :class:`sim.engine.simulation.Simulation`)."""

    def _on_resolve_latitude(self, ev: Event) -> None:
        """Turn 'at argument of latitude u' into a time: the next crossing of u after now (g = sin(u - u*))."""
        k = self.fleet.index[ev.data["sat_id"]]
        if self.fleet.status[k] != ACTIVE:
            return
        target = ev.data["u_rad"]
        period = self._orbit_period_s(k)
        res = self._dense_single(k, 1.05 * period)
        if res is None or res.status[0] != STATUS_OK:
            return
        mu = self.force.earth.mu_m3ps2

        def g(t):
            u = cartesian_to_nonsingular(res.dense(t)[0, :6], mu)[5]
            return np.sin(u - target)

        roots = locate_roots(g, 0.0, 1.05 * period, DetectorSettings(max_check_s=period / 16), direction=+1,
                             first_only=True)
        if not roots:
            self._emit_event(ev.t_ns, ev.data["sat_id"], "manoeuvre_unresolved", "argument of latitude not reached")
            return
        data = dict(ev.data)
        data["u_rad"] = float("nan")
        self.queue.push(Event(int(ev.t_ns + round(roots[0] * NS)), Priority.MANOEUVRE, "manoeuvre", data))

    def _thruster_unavailable(self, k: int, t_ns: int) -> str | None:
        sid = self.fleet.ids[k]
        for j, fault in enumerate(self.config.faults):
            if fault.sat_id != sid:
                continue
            if fault.kind == "thruster_outage" and fault.start_ns <= t_ns < fault.end_ns:
                return "thruster_outage"
            if fault.kind == "missed_manoeuvre":
                if fault.probability > 0:
                    if self.rng_fault[k].random() < fault.probability:
                        return "missed_manoeuvre"
                elif t_ns >= fault.start_ns and (sid, j) not in self.missed_done:
                    self.missed_done.add((sid, j))
                    return "missed_manoeuvre"
        return None

    def _error_biases(self, k: int, t_ns: int) -> tuple[float, float]:
        mag, point = 0.0, 0.0
        sid = self.fleet.ids[k]
        for fault in self.config.faults:
            if fault.sat_id == sid and fault.start_ns <= t_ns < fault.end_ns:
                if fault.kind == "magnitude_error":
                    mag += fault.value
                elif fault.kind == "pointing_error":
                    point += fault.value
        return mag, point

    def _on_manoeuvre(self, ev: Event) -> None:
        f = self.fleet
        k = f.index[ev.data["sat_id"]]
        if f.status[k] != ACTIVE:
            return
        planned = np.array(ev.data["dv_rtn_mps"], dtype=float)
        row = {"t_ns": int(ev.t_ns), "sat_id": f.ids[k], "kind": ev.data["kind"], "policy": ev.data["policy"],
               "type": "impulse", "planned_dv_r_mps": planned[0], "planned_dv_t_mps": planned[1],
               "planned_dv_n_mps": planned[2], "duration_s": 0.0, "mass_before_kg": float(f.mass_kg[k])}
        reason = self._thruster_unavailable(k, ev.t_ns)
        if reason is None:
            mag_bias, point_bias = self._error_biases(k, ev.t_ns)
            c = self.config
            dv = perturb_dv(planned, c.magnitude_sigma_frac, c.pointing_sigma_rad, self.rng_exec[k], mag_bias,
                            point_bias)
            need = float(propellant_for_dv_kg(f.mass_kg[k], np.linalg.norm(dv), f.isp_s[k]))
            if need > f.propellant_kg[k] + 1e-12:
                reason = "propellant"
        if reason is not None:
            self._record_manoeuvre(row, np.zeros(3), "refused_" + reason, float(f.mass_kg[k]))
            self._emit_event(ev.t_ns, f.ids[k], "burn_refused",
                             f"{ev.data['kind']} burn of {np.linalg.norm(planned):.4g} m/s refused: {reason}")
            return
        f.state_eci[k] = apply_impulse(f.state_eci[k], dv)
        f.mass_kg[k] -= need
        f.dv_cum_mps[k] += np.linalg.norm(dv)
        f.n_manoeuvres[k] += 1
        self.fit["until_s"][k] = -np.inf
        self._record_manoeuvre(row, dv, "executed", float(f.mass_kg[k]))
        if f.propellant_kg[k] <= 1e-9 * f.mass_kg[k]:
            self._emit_event(ev.t_ns, f.ids[k], "propellant_exhausted", "tank empty")

    def _record_manoeuvre(self, row: dict, dv_rtn: np.ndarray, status: str, mass_after: float) -> None:
        row = dict(row)
        row.update({"dv_r_mps": float(dv_rtn[0]), "dv_t_mps": float(dv_rtn[1]), "dv_n_mps": float(dv_rtn[2]),
                    "dv_mps": float(np.linalg.norm(dv_rtn)), "mass_after_kg": mass_after, "status": status})
        for r in self.recorders:
            if hasattr(r, "on_manoeuvre"):
                r.on_manoeuvre(row)

    def _on_burn_start(self, ev: Event) -> None:
        f = self.fleet
        d = ev.data
        k = f.index[d["sat_id"]]
        if f.status[k] != ACTIVE:
            return
        mdot = d["thrust_n"] / (f.isp_s[k] * G0_MPS2)
        need = mdot * d["duration_s"]
        reason = self._thruster_unavailable(k, ev.t_ns)
        if reason is None and need > f.propellant_kg[k] + 1e-12:
            reason = "propellant"
        if reason is None and self.burning[k]:
            reason = "overlapping_burn"
        if reason is not None:
            row = {"t_ns": int(ev.t_ns), "sat_id": f.ids[k], "kind": d["kind"], "policy": d["policy"],
                   "type": "finite", "planned_dv_r_mps": np.nan, "planned_dv_t_mps": np.nan,
                   "planned_dv_n_mps": np.nan, "duration_s": d["duration_s"], "mass_before_kg": float(f.mass_kg[k])}
            self._record_manoeuvre(row, np.zeros(3), "refused_" + reason, float(f.mass_kg[k]))
            self._emit_event(ev.t_ns, f.ids[k], "burn_refused",
                             f"finite burn of {d['duration_s']:.1f} s refused: {reason}")
            return
        mag_bias, point_bias = self._error_biases(k, ev.t_ns)
        direction = perturb_dv(np.array(d["dir"]), self.config.magnitude_sigma_frac, self.config.pointing_sigma_rad,
                               self.rng_exec[k], mag_bias, point_bias)
        thrust_vec = d["thrust_n"] * direction
        b = self.burn
        for name in ("f_r", "f_t", "f_n", "f_x", "f_y", "f_z"):
            b[name][k] = 0.0
        keys = ("f_r", "f_t", "f_n") if d["attitude"] == "rtn" else ("f_x", "f_y", "f_z")
        for name, val in zip(keys, thrust_vec, strict=True):
            b[name][k] = val
        b["mdot"][k] = np.linalg.norm(thrust_vec) / (f.isp_s[k] * G0_MPS2)
        b["mass0"][k] = f.mass_kg[k]
        b["t0_ns"][k] = ev.t_ns
        self.burning[k] = True
        self.burn_meta[k] = dict(d)
        end = ev.t_ns + int(round(d["duration_s"] * NS))
        self.queue.push(Event(int(end), Priority.BURN_END, "burn_end", {"sat_id": d["sat_id"]}))

    def _on_burn_end(self, ev: Event) -> None:
        f = self.fleet
        k = f.index[ev.data["sat_id"]]
        if not self.burning[k]:
            return
        self.burning[k] = False
        d = self.burn_meta.pop(k, {})
        m0, m1 = self.burn["mass0"][k], f.mass_kg[k]
        dv = float(f.isp_s[k] * G0_MPS2 * np.log(m0 / m1))
        direction = np.array([self.burn["f_r"][k], self.burn["f_t"][k], self.burn["f_n"][k]])
        if d.get("attitude") == "inertial":
            inertial = np.array([self.burn["f_x"][k], self.burn["f_y"][k], self.burn["f_z"][k]])
            direction = eci_to_rtn(inertial, f.state_eci[k])
        direction = direction / max(np.linalg.norm(direction), 1e-300)
        f.dv_cum_mps[k] += dv
        f.n_manoeuvres[k] += 1
        self.fit["until_s"][k] = -np.inf
        row = {"t_ns": int(self.burn["t0_ns"][k]), "sat_id": f.ids[k], "kind": d.get("kind", "burn"),
               "policy": d.get("policy", ""), "type": "finite", "planned_dv_r_mps": np.nan,
               "planned_dv_t_mps": np.nan, "planned_dv_n_mps": np.nan, "duration_s": d.get("duration_s", 0.0),
               "mass_before_kg": float(m0)}
        self._record_manoeuvre(row, dv * direction, "executed", float(m1))
