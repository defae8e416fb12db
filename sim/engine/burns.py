"""Committing and executing manoeuvres: impulses, finite burns and argument-of-latitude targets of plans.

The engine's side of "policies decide, the engine executes": committing a plan schedules its rows as
events; an impulse is applied (with execution errors, faults and the propellant check) or refused with
an event; a finite burn switches the thrust parameters on for its duration and its executed Δv is
recorded at its end; an impulse given at an argument of latitude is turned into a time by root finding
on dense output. Every outcome is sent to the recorders as a manoeuvre row.

A satellite *runs dry* when its tank is empty (at the start of the run or after a burn) or when a planned
burn, with its execution errors, needs more propellant than is left: the burn is refused
(``refused_propellant``), the event ``propellant_exhausted`` is logged once (its value: the propellant
left, kg) and the fleet's ``exhausted_ns`` holds the time. From then on its usable propellant is zero: the
policies' view shows none (so they plan nothing more for it) and any burn still planned is refused, so
what follows is free drift, and the summary says so.

:class:`ManoeuvreExecutor` is a component of :class:`sim.engine.simulation.Simulation`: it acts on the run's
:class:`sim.engine.state.EngineState` (fleet, queue, burns in progress, fits, random streams) and asks the
:class:`sim.engine.advance.FleetPropagator` for orbit periods and dense output.
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import G0_MPS2
from sim.core.time import NS_PER_S as NS
from sim.engine.advance import FleetPropagator
from sim.engine.events import DetectorSettings, Event, EventKind, Priority, locate_roots
from sim.engine.faults import error_biases, thruster_unavailable
from sim.engine.fleet import ACTIVE
from sim.engine.manoeuvres import Plan, apply_impulse, perturb_dv, propellant_for_dv_kg
from sim.engine.recorders import Recorders
from sim.engine.state import EngineState
from sim.kernels.elements import cartesian_to_nonsingular
from sim.kernels.frames import eci_to_rtn
from sim.propagation.numerical import STATUS_OK

#: A tank holding less than this fraction of the satellite's mass is empty (rounding of the rocket equation).
EMPTY_TANK_FRAC = 1e-9
#: Propellant a burn may need beyond what is left (rounding of the rocket equation), kg.
PROPELLANT_SLACK_KG = 1e-12


class ManoeuvreExecutor:
    """Commits plans and executes their impulses and finite burns, acting on ``state``.

    Parameters
    ----------
    state : the run's state.
    force : force model (its Earth for the argument of latitude).
    config : :class:`sim.engine.simulation.EngineConfig` (execution errors, faults).
    propagator : the run's propagator (orbit periods and dense output of one satellite).
    recorders : where manoeuvre rows and refusal events go.
    """

    def __init__(self, state: EngineState, force, config, propagator: FleetPropagator, recorders: Recorders) -> None:
        self.state = state
        self.force = force
        self.config = config
        self.propagator = propagator
        self.recorders = recorders

    def commit(self, plan: Plan) -> None:
        """Schedule the manoeuvres of a validated plan."""
        st = self.state
        imp = plan.impulses
        for k in range(len(imp)):
            data = {"sat_id": str(imp.sat_id[k]), "dv_rtn_mps": [float(imp.dv_r_mps[k]), float(imp.dv_t_mps[k]),
                                                                  float(imp.dv_n_mps[k])],
                    "kind": str(imp.kind[k]), "policy": str(imp.policy[k]), "u_rad": float(imp.u_rad[k])}
            kind = EventKind.MANOEUVRE if not np.isfinite(imp.u_rad[k]) else EventKind.RESOLVE_LATITUDE
            st.queue.push(Event(int(imp.t_ns[k]), Priority.MANOEUVRE, kind, data))
            i = st.fleet.index[data["sat_id"]]
            st.pending_until_ns[i] = max(st.pending_until_ns[i], int(imp.t_ns[k]))
        b = plan.burns
        for k in range(len(b)):
            data = {"sat_id": str(b.sat_id[k]), "duration_s": float(b.duration_s[k]), "thrust_n": float(b.thrust_n[k]),
                    "attitude": str(b.attitude[k]), "dir": [float(b.dir_1[k]), float(b.dir_2[k]), float(b.dir_3[k])],
                    "kind": str(b.kind[k]), "policy": str(b.policy[k])}
            st.queue.push(Event(int(b.t_ns[k]), Priority.BURN_START, EventKind.BURN_START, data))
            i = st.fleet.index[data["sat_id"]]
            end = int(b.t_ns[k]) + int(round(float(b.duration_s[k]) * NS))
            st.pending_until_ns[i] = max(st.pending_until_ns[i], end)

    def on_resolve_latitude(self, ev: Event) -> None:
        """Turn 'at argument of latitude u' into a time: the next crossing of u after now (g = sin(u - u*))."""
        fleet = self.state.fleet
        k = fleet.index[ev.data["sat_id"]]
        if fleet.status[k] != ACTIVE:
            return
        target = ev.data["u_rad"]
        period = self.propagator.orbit_period_s(k)
        res = self.propagator.dense_single(k, 1.05 * period)
        if res is None or res.status[0] != STATUS_OK:
            return
        mu = self.force.earth.mu_m3ps2

        def g(t):
            u = cartesian_to_nonsingular(res.dense(t)[0, :6], mu)[5]
            return np.sin(u - target)

        roots = locate_roots(g, 0.0, 1.05 * period, DetectorSettings(max_check_s=period / 16), direction=+1,
                             first_only=True)
        if not roots:
            self.recorders.event(ev.t_ns, ev.data["sat_id"], "manoeuvre_unresolved", "argument of latitude not reached")
            return
        data = dict(ev.data)
        data["u_rad"] = float("nan")
        self.state.queue.push(Event(int(ev.t_ns + round(roots[0] * NS)), Priority.MANOEUVRE, EventKind.MANOEUVRE,
                                    data))

    def mark_empty_tanks(self, t_ns: int) -> None:
        """Declare dry every active satellite whose tank is empty at ``t_ns`` (the start of a run)."""
        f = self.state.fleet
        empty = (f.status == ACTIVE) & (f.exhausted_ns < 0) & (f.propellant_kg <= EMPTY_TANK_FRAC * f.mass_kg)
        for k in np.flatnonzero(empty):
            self._run_dry(int(k), t_ns, "no propellant at the start of the run")

    def _run_dry(self, k: int, t_ns: int, why: str) -> None:
        """Satellite ``k`` has run out of propellant at ``t_ns``: note the time and log it (once)."""
        f = self.state.fleet
        if f.exhausted_ns[k] >= 0:
            return
        f.exhausted_ns[k] = t_ns
        left_kg = max(float(f.propellant_kg[k]), 0.0)
        self.recorders.event(t_ns, f.ids[k], "propellant_exhausted",
                             f"propellant exhausted: {why}; no further burn is flown, the satellite drifts freely",
                             left_kg)

    def _unavailable(self, k: int, t_ns: int) -> str | None:
        """Why satellite ``k`` cannot burn at ``t_ns`` before any propellant is reckoned: it has run dry, or a
        fault (:func:`sim.engine.faults.thruster_unavailable`); None if it can."""
        st = self.state
        if st.fleet.exhausted_ns[k] >= 0:
            return "propellant"
        return thruster_unavailable(self.config.faults, st.fleet.ids[k], t_ns, st.streams.faults[k], st.missed_done)

    def _short_of_propellant(self, k: int, need_kg: float) -> str | None:
        """Why the tank of satellite ``k`` cannot deliver ``need_kg`` (how much it needs and has), or None."""
        left_kg = float(self.state.fleet.propellant_kg[k])
        if need_kg > left_kg + PROPELLANT_SLACK_KG:
            return f"needs {need_kg:.4g} kg, {max(left_kg, 0.0):.4g} kg left"
        return None

    def _refuse(self, row: dict, k: int, t_ns: int, reason: str, message: str) -> None:
        """Record a refused manoeuvre (zero Δv, ``refused_<reason>``) and its ``burn_refused`` event."""
        f = self.state.fleet
        self._record_manoeuvre(row, np.zeros(3), "refused_" + reason, float(f.mass_kg[k]))
        self.recorders.event(t_ns, f.ids[k], "burn_refused", f"{message} refused: {reason}")

    def on_manoeuvre(self, ev: Event) -> None:
        f = self.state.fleet
        k = f.index[ev.data["sat_id"]]
        if f.status[k] != ACTIVE:
            return
        planned = np.array(ev.data["dv_rtn_mps"], dtype=float)
        row = {"t_ns": int(ev.t_ns), "sat_id": f.ids[k], "kind": ev.data["kind"], "policy": ev.data["policy"],
               "type": "impulse", "planned_dv_r_mps": planned[0], "planned_dv_t_mps": planned[1],
               "planned_dv_n_mps": planned[2], "duration_s": 0.0, "mass_before_kg": float(f.mass_kg[k])}
        what = f"{ev.data['kind']} burn of {np.linalg.norm(planned):.4g} m/s"
        reason = self._unavailable(k, ev.t_ns)
        short = None
        if reason is None:
            mag_bias, point_bias = error_biases(self.config.faults, f.ids[k], ev.t_ns)
            c = self.config
            dv = perturb_dv(planned, c.magnitude_sigma_frac, c.pointing_sigma_rad, self.state.streams.execution[k],
                            mag_bias, point_bias)
            need = float(propellant_for_dv_kg(f.mass_kg[k], np.linalg.norm(dv), f.isp_s[k]))
            short = self._short_of_propellant(k, need)
            reason = "propellant" if short is not None else None
        if reason is not None:
            self._refuse(row, k, ev.t_ns, reason, what)
            if short is not None:
                self._run_dry(k, ev.t_ns, f"the {what} {short}")
            return
        f.state_eci[k] = apply_impulse(f.state_eci[k], dv)
        f.mass_kg[k] -= need
        f.dv_cum_mps[k] += np.linalg.norm(dv)
        f.n_manoeuvres[k] += 1
        self.state.fits.expire(k)
        self._record_manoeuvre(row, dv, "executed", float(f.mass_kg[k]))
        self._check_tank(k, ev.t_ns)

    def _check_tank(self, k: int, t_ns: int) -> None:
        """After a burn: declare satellite ``k`` dry if its tank is now empty."""
        f = self.state.fleet
        if f.propellant_kg[k] <= EMPTY_TANK_FRAC * f.mass_kg[k]:
            self._run_dry(k, t_ns, "tank empty after the burn")

    def _record_manoeuvre(self, row: dict, dv_rtn: np.ndarray, status: str, mass_after: float) -> None:
        row = dict(row)
        row.update({"dv_r_mps": float(dv_rtn[0]), "dv_t_mps": float(dv_rtn[1]), "dv_n_mps": float(dv_rtn[2]),
                    "dv_mps": float(np.linalg.norm(dv_rtn)), "mass_after_kg": mass_after, "status": status})
        self.recorders.manoeuvre(row)

    def on_burn_start(self, ev: Event) -> None:
        f = self.state.fleet
        d = ev.data
        k = f.index[d["sat_id"]]
        if f.status[k] != ACTIVE:
            return
        b = self.state.burns
        what = f"finite burn of {d['duration_s']:.1f} s"
        reason = self._unavailable(k, ev.t_ns)
        if reason is None and b.burning[k]:
            reason = "overlapping_burn"
        short = None
        if reason is None:
            mag_bias, point_bias = error_biases(self.config.faults, f.ids[k], ev.t_ns)
            direction = perturb_dv(np.array(d["dir"]), self.config.magnitude_sigma_frac,
                                   self.config.pointing_sigma_rad, self.state.streams.execution[k], mag_bias,
                                   point_bias)
            thrust_vec = d["thrust_n"] * direction
            short = self._short_of_propellant(k, np.linalg.norm(thrust_vec) / (f.isp_s[k] * G0_MPS2) * d["duration_s"])
            reason = "propellant" if short is not None else None
        if reason is not None:
            row = {"t_ns": int(ev.t_ns), "sat_id": f.ids[k], "kind": d["kind"], "policy": d["policy"],
                   "type": "finite", "planned_dv_r_mps": np.nan, "planned_dv_t_mps": np.nan,
                   "planned_dv_n_mps": np.nan, "duration_s": d["duration_s"], "mass_before_kg": float(f.mass_kg[k])}
            self._refuse(row, k, ev.t_ns, reason, what)
            if short is not None:
                self._run_dry(k, ev.t_ns, f"the {what} {short}")
            return
        rtn = (b.thrust_r_n, b.thrust_t_n, b.thrust_n_n)
        inertial = (b.thrust_x_n, b.thrust_y_n, b.thrust_z_n)
        for component in rtn + inertial:
            component[k] = 0.0
        for component, val in zip(rtn if d["attitude"] == "rtn" else inertial, thrust_vec, strict=True):
            component[k] = val
        b.mdot_kgps[k] = np.linalg.norm(thrust_vec) / (f.isp_s[k] * G0_MPS2)
        b.mass0_kg[k] = f.mass_kg[k]
        b.t0_ns[k] = ev.t_ns
        b.burning[k] = True
        self.state.burn_rows[k] = dict(d)
        end = ev.t_ns + int(round(d["duration_s"] * NS))
        self.state.queue.push(Event(int(end), Priority.BURN_END, EventKind.BURN_END, {"sat_id": d["sat_id"]}))

    def on_burn_end(self, ev: Event) -> None:
        f = self.state.fleet
        b = self.state.burns
        k = f.index[ev.data["sat_id"]]
        if not b.burning[k]:
            return
        b.burning[k] = False
        d = self.state.burn_rows.pop(k, {})
        m0, m1 = b.mass0_kg[k], f.mass_kg[k]
        dv = float(f.isp_s[k] * G0_MPS2 * np.log(m0 / m1))
        direction = np.array([b.thrust_r_n[k], b.thrust_t_n[k], b.thrust_n_n[k]])
        if d.get("attitude") == "inertial":
            inertial = np.array([b.thrust_x_n[k], b.thrust_y_n[k], b.thrust_z_n[k]])
            direction = eci_to_rtn(inertial, f.state_eci[k])
        direction = direction / max(np.linalg.norm(direction), 1e-300)
        f.dv_cum_mps[k] += dv
        f.n_manoeuvres[k] += 1
        self.state.fits.expire(k)
        row = {"t_ns": int(b.t0_ns[k]), "sat_id": f.ids[k], "kind": d.get("kind", "burn"),
               "policy": d.get("policy", ""), "type": "finite", "planned_dv_r_mps": np.nan,
               "planned_dv_t_mps": np.nan, "planned_dv_n_mps": np.nan, "duration_s": d.get("duration_s", 0.0),
               "mass_before_kg": float(m0)}
        self._record_manoeuvre(row, dv * direction, "executed", float(m1))
        self._check_tank(k, ev.t_ns)
