"""The simulation engine: one event loop over the whole fleet.

Events are handled in ``(t_ns, priority, seq)`` order (:mod:`sim.engine.events`). Before a fleet-wide event
(a sample, a policy check, a task) every satellite is advanced to its time in batch calls
(:mod:`sim.propagation.numerical`); before an event that concerns one satellite (a burn) only that
satellite is (each satellite keeps its own clock), together with every other satellite that has a
burn before the next fleet-wide event, each to its own (:meth:`Simulation._advance_ahead`). Policies decide
(:meth:`Simulation._on_policy_check`), the engine executes (impulses, finite burns, reentries,
faults) and recorders observe (samples, manoeuvres, events). The engine never imports a policy's
internals and never imports ``rerun``.

This module holds the scheduler, the event dispatch and observing/committing; advancing satellites
to a time is :mod:`sim.engine.advance` and executing manoeuvres :mod:`sim.engine.burns` (mixins of
:class:`Simulation`).

State that changes during a run (fleet arrays, density fits, burns in progress, random generators,
the event queue, the policy's own state) is saved at checkpoints (:mod:`sim.engine.checkpoint`), so an
interrupted run resumes to the same tables as an uninterrupted one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from constellations.sso import is_sun_synchronous, local_time_of_ascending_node_s
from sim.engine.advance import MAX_STEP_S as MAX_STEP_S
from sim.engine.advance import FleetAdvance
from sim.engine.advance import _altitude_m as _altitude_m
from sim.engine.burns import ManoeuvreExecution
from sim.engine.events import DetectorSettings, Event, EventQueue, Priority
from sim.engine.fleet import ACTIVE, Fleet, make_view
from sim.engine.manoeuvres import Plan, PlanError, validate_plan
from sim.engine.row_memo import RowMemo
from sim.kernels.elements import cartesian_to_nonsingular
from sim.kernels.frames import geodetic_lat_lon_height
from sim.kernels.mean_elements import cartesian_to_mean
from sim.propagation.fleet import ForceModel

NS = 1_000_000_000
#: Events that concern one satellite: only that satellite is propagated to the event time.
SATELLITE_EVENTS = frozenset({"manoeuvre", "burn_start", "burn_end", "resolve_latitude"})
#: Events that need no propagation at all.
CLOCKLESS_EVENTS = frozenset({"fault", "solar_activity"})


@dataclass(frozen=True)
class Fault:
    """An injected fault: ``kind`` in thruster_outage | missed_manoeuvre | magnitude_error | pointing_error."""

    kind: str
    sat_id: str
    start_ns: int = 0
    end_ns: int = 2**62
    value: float = 0.0
    probability: float = 0.0


@dataclass(frozen=True)
class EngineConfig:
    """Engine settings (SI; times in integer nanoseconds)."""

    epoch: np.datetime64
    duration_ns: int
    sample_step_ns: int = 3600 * NS
    check_interval_ns: int = 86400 * NS
    first_check_ns: int = 0
    reentry_floor_m: float = 150e3
    magnitude_sigma_frac: float = 0.0
    pointing_sigma_rad: float = 0.0
    nav_position_sigma_m: float = 0.0
    nav_velocity_sigma_mps: float = 0.0
    faults: tuple[Fault, ...] = ()
    checkpoint_every_samples: int = 24
    detector: DetectorSettings = field(default_factory=lambda: DetectorSettings(max_check_s=60.0))
    #: "numerical" (heyoka Taylor integration) or "mean" (semi-analytic mean elements, coasting arcs only)
    fidelity: str = "numerical"


class Simulation(FleetAdvance, ManoeuvreExecution):
    """Run a fleet under a force model with a policy plugged in.

    Parameters
    ----------
    fleet : the satellites (the engine mutates it).
    force : force model (Earth, atmosphere, tolerance).
    policy : object with ``check(view) -> Plan`` (and optionally ``tracked``, ``boxes``,
        ``get_state``/``set_state``).
    config : :class:`EngineConfig`.
    recorders : objects with ``on_sample(t_ns, columns)``, ``on_manoeuvre(row)``, ``on_event(row)``,
        ``flush()``; all optional methods.
    seed : run seed; every satellite gets its own streams (execution, navigation, faults).
    plan_screen : optional ``screen(plan, view, sim) -> Plan`` hook called on every plan before it is
        committed (the collision check).
    mean_elements : optional ``fn(states (n, 6)) -> (n, 6)`` giving the mean elements policies see;
        default: :func:`sim.kernels.mean_elements.cartesian_to_mean` with the force model's Earth (the theory of
        the mean-element fast path, whose conversions it then shares).
    tasks : periodic fleet-wide jobs (e.g. conjunction screening): objects with ``name``,
        ``interval_ns``, ``first_ns`` and ``run(sim, t_ns)`` (optionally ``get_state``/``set_state``). They
        run at fleet-synchronised times and may emit events, record rows and commit plans.
    """

    def __init__(self, fleet: Fleet, force: ForceModel, policy, config: EngineConfig, recorders=(), seed: int = 0,
                 plan_screen=None, mean_elements=None, tasks=()):
        self.fleet = fleet
        self.tasks = list(tasks)
        self.force = force
        self.policy = policy
        self.config = config
        self.recorders = list(recorders)
        self.plan_screen = plan_screen
        self.t_ns = 0
        self.t_sat_ns = np.zeros(len(fleet), dtype=np.int64)
        self.queue = EventQueue()
        n = len(fleet)
        streams = [s.spawn(3) for s in np.random.SeedSequence(seed).spawn(n)]  # per satellite: exec, nav, faults
        self.rng_exec = [np.random.default_rng(c[0]) for c in streams]
        self.rng_nav = [np.random.default_rng(c[1]) for c in streams]
        self.rng_fault = [np.random.default_rng(c[2]) for c in streams]
        # mean elements of the view (default: the engine's own theory, shared with its mean fast path)
        self._theory_mean = RowMemo(lambda st: cartesian_to_mean(st, force.earth), n)
        self._view_mean = self._theory_mean if mean_elements is None else RowMemo(mean_elements, n)
        # density fit per satellite (refreshed when leaving its altitude span or its validity time)
        self.fit = {k: np.full(n, np.nan) for k in ("h_ref_m", "c0", "c1", "c2", "lo", "hi", "until_s")}
        self.fit["until_s"][:] = -np.inf
        # finite burns in progress
        self.burning = np.zeros(n, dtype=bool)
        self.burn = {k: np.zeros(n) for k in ("f_r", "f_t", "f_n", "f_x", "f_y", "f_z", "mdot", "mass0", "t0_ns")}
        self.burn_meta: dict[int, dict] = {}
        self.pending_until_ns = np.full(n, -1, dtype=np.int64)
        self.missed_done: set[tuple[str, int]] = set()
        self.n_samples = 0
        self.stop_requested = False

    # ------------------------------------------------------------------ set-up
    def schedule_initial(self) -> None:
        c = self.config
        self.queue.push(Event(0, Priority.SAMPLE, "sample"))
        if c.check_interval_ns > 0:
            self.queue.push(Event(int(c.first_check_ns), Priority.POLICY_CHECK, "policy_check"))
        for k, f in enumerate(c.faults):
            if f.kind in ("thruster_outage", "magnitude_error", "pointing_error") and f.start_ns <= c.duration_ns:
                self.queue.push(Event(int(f.start_ns), Priority.FAULT, "fault", {"index": k, "phase": "start"}))
                if f.end_ns <= c.duration_ns:
                    self.queue.push(Event(int(f.end_ns), Priority.FAULT, "fault", {"index": k, "phase": "end"}))
        change = getattr(self.force.atmosphere, "change_times_s", None)
        if callable(change):
            for t in change(0.0, c.duration_ns / NS):
                if 0 < t < c.duration_ns / NS:
                    self.queue.push(Event(int(round(t * NS)), Priority.SOLAR_ACTIVITY, "solar_activity"))
        for k, task in enumerate(self.tasks):
            first = int(getattr(task, "first_ns", 0))
            if first <= c.duration_ns:
                self.queue.push(Event(first, Priority.SCREENING, "task", {"index": k}))
        self.queue.push(Event(int(c.duration_ns), Priority.END, "end"))

    # ------------------------------------------------------------------ main loop
    def run(self, until_ns: int | None = None, on_checkpoint=None, progress=None) -> None:
        """Process events up to ``until_ns`` (default: the end of the run)."""
        end = self.config.duration_ns if until_ns is None else until_ns
        while len(self.queue) and self.queue.peek().t_ns <= end and not self.stop_requested:
            t_next = self.queue.peek().t_ns
            due = self.queue.pop_due(t_next)
            for j, ev in enumerate(due):
                sat = ev.data.get("sat_id") if ev.kind in SATELLITE_EVENTS else None
                if sat is None:
                    if ev.kind not in CLOCKLESS_EVENTS:
                        self._advance_to(ev.t_ns)
                else:
                    k = self.fleet.index[sat]
                    if self.t_sat_ns[k] < ev.t_ns and all(e.kind in SATELLITE_EVENTS for e in due[j + 1:]):
                        self._advance_ahead(due[j:], end)
                    self._advance_to(ev.t_ns, np.array([k]))
                self.t_ns = max(self.t_ns, ev.t_ns)
                getattr(self, "_on_" + ev.kind)(ev)
                if ev.kind == "sample" and on_checkpoint is not None:
                    every = max(1, self.config.checkpoint_every_samples)
                    if self.n_samples % every == 0:
                        on_checkpoint(self)
                if ev.kind == "end":
                    self.stop_requested = True
            if progress is not None:
                progress(self)

    def _advance_ahead(self, now: list[Event], end_ns: int) -> None:
        """Bring the satellites of the satellite events due now (``now``: popped, not yet handled) and every
        other satellite with an event before the next fleet-wide one to the time of its own next event,
        in shared batches.

        Until a fleet-wide event (sample, check, task, solar-activity change, fault) nothing reads or
        changes a satellite but its own events, so advancing each one to its next event now gives the
        state it would have had there; burns of many satellites then cost one batched propagation per
        round instead of one call each. A satellite's next event is its earliest one, counting those due
        now (already out of the queue).
        """
        stop = (end_ns + 1, -1, -1)
        entries = self.queue.entries()
        for t, prio, seq, e in entries:
            if e.kind not in SATELLITE_EVENTS and (t, prio, seq) < stop:
                stop = (t, prio, seq)
        first: dict[str, int] = {}
        for e in now:  # due now: before anything still queued
            first.setdefault(e.data["sat_id"], e.t_ns)
        for t, prio, seq, e in entries:
            if e.kind in SATELLITE_EVENTS and (t, prio, seq) < stop and t < first.get(e.data["sat_id"], stop[0] + 1):
                first[e.data["sat_id"]] = t
        idx = np.fromiter((self.fleet.index[s] for s in first), dtype=np.int64, count=len(first))
        self._advance_each(idx, np.fromiter(first.values(), dtype=np.int64, count=len(first)))

    # ------------------------------------------------------------------ status
    def _retire(self, k: int, status: int, t_ns: int, kind: str, message: str) -> None:
        f = self.fleet
        f.status[k] = status
        f.retired_ns[k] = t_ns
        self.burning[k] = False
        self._emit_event(t_ns, f.ids[k], kind, message, np.linalg.norm(f.state_eci[k, :3]) - self.force.earth.re_m)

    def _emit_event(self, t_ns: int, sat_id: str, kind: str, message: str, value: float = np.nan) -> None:
        row = {"t_ns": int(t_ns), "sat_id": sat_id, "kind": kind, "message": message, "value": float(value)}
        for r in self.recorders:
            if hasattr(r, "on_event"):
                r.on_event(row)

    def emit_event(self, t_ns: int, sat_id: str, kind: str, message: str, value: float = np.nan) -> None:
        """Log an event (for tasks and hooks)."""
        self._emit_event(t_ns, sat_id, kind, message, value)

    def record(self, table: str, row: dict) -> None:
        """Send a row of an extra table (e.g. ``conjunctions``) to the recorders."""
        for r in self.recorders:
            if hasattr(r, "on_row"):
                r.on_row(table, row)

    def _on_task(self, ev: Event) -> None:
        task = self.tasks[ev.data["index"]]
        task.run(self, ev.t_ns)
        nxt = ev.t_ns + int(task.interval_ns)
        if task.interval_ns > 0 and nxt <= self.config.duration_ns:
            self.queue.push(Event(int(nxt), Priority.SCREENING, "task", {"index": ev.data["index"]}))

    # ------------------------------------------------------------------ handlers
    def _on_end(self, ev: Event) -> None:
        self._emit_event(ev.t_ns, "", "end", "end of run")

    def _on_solar_activity(self, ev: Event) -> None:
        self.fit["until_s"][:] = -np.inf

    def _on_fault(self, ev: Event) -> None:
        fault = self.config.faults[ev.data["index"]]
        self._emit_event(ev.t_ns, fault.sat_id, f"fault_{fault.kind}_{ev.data['phase']}",
                         f"{fault.kind} {ev.data['phase']}", fault.value)

    def observe(self, nav_noise: bool = False):
        """Osculating and mean elements of the fleet now (optionally with navigation noise)."""
        f = self.fleet
        state = f.state_eci.copy()
        active = f.status == ACTIVE
        c = self.config
        if nav_noise and (c.nav_position_sigma_m > 0 or c.nav_velocity_sigma_mps > 0):
            for k in np.flatnonzero(active):
                g = self.rng_nav[k]
                state[k, :3] += g.normal(0.0, c.nav_position_sigma_m, 3) if c.nav_position_sigma_m > 0 else 0.0
                state[k, 3:] += g.normal(0.0, c.nav_velocity_sigma_mps, 3) if c.nav_velocity_sigma_mps > 0 else 0.0
        osc = np.full((len(f), 6), np.nan)
        mean = np.full((len(f), 6), np.nan)
        if np.any(active):
            osc[active] = cartesian_to_nonsingular(state[active], self.force.earth.mu_m3ps2)
            mean[active] = self._view_mean(np.flatnonzero(active), state[active])
        return state, osc, mean

    def view(self, nav_noise: bool = True):
        state, osc, mean = self.observe(nav_noise=nav_noise)
        return make_view(self.fleet, self.t_ns, self.config.epoch, self.force.earth, state, osc, mean,
                         extras={"pending_until_ns": self.pending_until_ns.copy(), "burning": self.burning.copy()})

    def _on_sample(self, ev: Event) -> None:
        self.n_samples += 1
        nxt = ev.t_ns + self.config.sample_step_ns
        if nxt <= self.config.duration_ns:
            self.queue.push(Event(int(nxt), Priority.SAMPLE, "sample"))
        elif ev.t_ns < self.config.duration_ns:
            self.queue.push(Event(int(self.config.duration_ns), Priority.SAMPLE, "sample"))
        if not self.recorders:
            return
        view = self.view(nav_noise=False)
        tracked = self.policy.tracked(view) if hasattr(self.policy, "tracked") else {}
        cols = sample_columns(self, view, tracked)
        for r in self.recorders:
            if hasattr(r, "on_sample"):
                r.on_sample(ev.t_ns, cols)

    def _on_policy_check(self, ev: Event) -> None:
        nxt = ev.t_ns + self.config.check_interval_ns
        if nxt < self.config.duration_ns and not ev.data.get("on_demand"):
            self.queue.push(Event(int(nxt), Priority.POLICY_CHECK, "policy_check"))
        view = self.view(nav_noise=True)
        name = getattr(self.policy, "name", type(self.policy).__name__)
        try:
            plan = validate_plan(self.policy.check(view), set(self.fleet.ids), ev.t_ns, name)
        except PlanError as exc:
            self._emit_event(ev.t_ns, "", "plan_rejected", str(exc))
            return
        for kind, message, sat in getattr(self.policy, "drain_events", lambda: [])():
            self._emit_event(ev.t_ns, sat, kind, message)
        if self.plan_screen is not None and len(plan):
            plan = self.plan_screen(plan, view, self)
        self.commit(plan)
        for t in plan.recheck_ns:
            if t <= self.config.duration_ns:
                self.queue.push(Event(int(t), Priority.POLICY_CHECK, "policy_check", {"on_demand": True}))

    def commit(self, plan: Plan) -> None:
        """Schedule the manoeuvres of a validated plan."""
        imp = plan.impulses
        for k in range(len(imp)):
            data = {"sat_id": str(imp.sat_id[k]), "dv_rtn_mps": [float(imp.dv_r_mps[k]), float(imp.dv_t_mps[k]),
                                                                  float(imp.dv_n_mps[k])],
                    "kind": str(imp.kind[k]), "policy": str(imp.policy[k]), "u_rad": float(imp.u_rad[k])}
            kind = "manoeuvre" if not np.isfinite(imp.u_rad[k]) else "resolve_latitude"
            self.queue.push(Event(int(imp.t_ns[k]), Priority.MANOEUVRE, kind, data))
            i = self.fleet.index[data["sat_id"]]
            self.pending_until_ns[i] = max(self.pending_until_ns[i], int(imp.t_ns[k]))
        b = plan.burns
        for k in range(len(b)):
            data = {"sat_id": str(b.sat_id[k]), "duration_s": float(b.duration_s[k]), "thrust_n": float(b.thrust_n[k]),
                    "attitude": str(b.attitude[k]), "dir": [float(b.dir_1[k]), float(b.dir_2[k]), float(b.dir_3[k])],
                    "kind": str(b.kind[k]), "policy": str(b.policy[k])}
            self.queue.push(Event(int(b.t_ns[k]), Priority.BURN_START, "burn_start", data))
            i = self.fleet.index[data["sat_id"]]
            end = int(b.t_ns[k]) + int(round(float(b.duration_s[k]) * NS))
            self.pending_until_ns[i] = max(self.pending_until_ns[i], end)


def _sun_synchronous(sim: Simulation) -> np.ndarray:
    """Which satellites' nominal slots are sun-synchronous (:func:`constellations.sso.is_sun_synchronous`:
    nominal mean node rate the Sun's mean motion within 1 %), found once per run."""
    nominal = sim.fleet.nominal_mean
    cached = getattr(sim, "_sso_mask", None)
    if cached is None or cached[0] is not nominal:
        cached = (nominal, is_sun_synchronous(nominal, sim.force.earth))
        sim._sso_mask = cached
    return cached[1]


def sample_columns(sim: Simulation, view, tracked: dict) -> dict:
    """Columns of one sample (one value per satellite), as the recorders store them.

    Besides the states, elements, mass and Δv columns, ``ltan_s`` is the mean-solar local time of the
    ascending node of the mean RAAN (:func:`constellations.sso.local_time_of_ascending_node_s`), seconds of
    day in [0, 86400), for satellites whose nominal slot is sun-synchronous (nominal mean node rate the
    Sun's mean motion within 1 %, :func:`constellations.sso.is_sun_synchronous`) and NaN for the others.
    """

    f = sim.fleet
    earth = sim.force.earth
    state = view.state_eci
    r = np.linalg.norm(state[:, :3], axis=1)
    if earth.earth_shape == "ellipsoid":
        _lat, _lon, alt = geodetic_lat_lon_height(state[:, :3], earth.re_m, earth.flattening)
    else:
        alt = r - earth.re_m
    cols = {"sat_id": np.asarray(f.ids, dtype=object), "status": f.status.copy(),
            "x_m": state[:, 0], "y_m": state[:, 1], "z_m": state[:, 2],
            "vx_mps": state[:, 3], "vy_mps": state[:, 4], "vz_mps": state[:, 5],
            "a_m": view.osc_nonsingular[:, 0], "ex": view.osc_nonsingular[:, 1], "ey": view.osc_nonsingular[:, 2],
            "i_rad": view.osc_nonsingular[:, 3],
            "raan_rad": view.osc_nonsingular[:, 4], "u_rad": view.osc_nonsingular[:, 5],
            "mean_a_m": view.mean_nonsingular[:, 0], "mean_ex": view.mean_nonsingular[:, 1],
            "mean_ey": view.mean_nonsingular[:, 2],
            "mean_i_rad": view.mean_nonsingular[:, 3], "mean_raan_rad": view.mean_nonsingular[:, 4],
            "mean_alpha_rad": view.mean_nonsingular[:, 5], "altitude_m": alt, "mass_kg": f.mass_kg.copy(),
            "dv_cum_mps": f.dv_cum_mps.copy(), "drag_dv_mps": f.drag_dv_mps.copy()}
    sso = _sun_synchronous(sim)
    ltan = np.full(len(f), np.nan)
    if np.any(sso):
        ltan[sso] = local_time_of_ascending_node_s(view.mean_nonsingular[sso, 4], sim.config.epoch, view.t_s)
    cols["ltan_s"] = ltan
    for name, values in tracked.items():
        cols["dev_" + name if not name.startswith("dev_") else name] = np.asarray(values, dtype=float)
    return cols
