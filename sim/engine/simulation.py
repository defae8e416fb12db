"""The simulation engine: one event loop over the whole fleet, built from components that share one state.

Events are handled in ``(t_ns, priority, seq)`` order (:mod:`sim.engine.events`), each by the handler the
table :attr:`Simulation.handlers` gives its :class:`sim.engine.events.EventKind`. Before a fleet-wide event
(a sample, a policy check, a task) every satellite is advanced to its time in batch calls; before an event
that concerns one satellite (a burn) only that satellite is (each satellite keeps its own clock), together
with every other satellite that has a burn before the next fleet-wide event, each to its own
(:meth:`Simulation._advance_ahead`). Policies decide (the policy check), the engine executes (impulses,
finite burns, reentries, faults) and recorders observe (samples, manoeuvres, events). The engine never
imports a policy's internals and never imports ``rerun``.

The :class:`Simulation` is the scheduler and the handler table. What changes during a run is one
:class:`sim.engine.state.EngineState`; the components act on it:

==============================================  ===============================================================
:class:`sim.engine.advance.FleetPropagator`     advancing satellites to a time (propagation, reentry)
:class:`sim.engine.burns.ManoeuvreExecutor`     committing plans, executing impulses and finite burns
:class:`sim.engine.observe.FleetObserver`       the elements and the read-only views of the fleet
:class:`sim.engine.context.EngineContext`       what tasks and plan screens may do (view, pending, commit,
                                                emit, record)
==============================================  ===============================================================

The state is saved at checkpoints (:mod:`sim.engine.checkpoint`), so an interrupted run resumes to the
same tables as an uninterrupted one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.core.errors import PlanError
from sim.core.time import NS_PER_S as NS
from sim.engine.advance import FleetPropagator
from sim.engine.burns import ManoeuvreExecutor
from sim.engine.context import EngineContext
from sim.engine.events import CLOCKLESS_KINDS, SATELLITE_KINDS, DetectorSettings, Event, EventKind, Priority
from sim.engine.faults import WINDOWED_KINDS, Fault
from sim.engine.fleet import Fleet, FleetView
from sim.engine.manoeuvres import validate_plan
from sim.engine.observe import FleetObserver
from sim.engine.recorders import Recorders
from sim.engine.row_memo import RowMemo
from sim.engine.samples import sample_columns
from sim.engine.state import EngineState
from sim.kernels.mean_elements import cartesian_to_mean
from sim.propagation.fleet import ForceModel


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


class Simulation:
    """Run a fleet under a force model with a policy plugged in.

    Parameters
    ----------
    fleet : the satellites (the engine mutates it).
    force : force model (Earth, atmosphere, tolerance).
    policy : object with ``check(view) -> Plan`` (and optionally ``tracked``, ``boxes``, ``drain_events``,
        ``get_state``/``set_state``).
    config : :class:`EngineConfig`.
    recorders : objects with ``on_sample(t_ns, columns)``, ``on_manoeuvre(row)``, ``on_event(row)``,
        ``on_row(table, row)``, ``flush()``; all optional methods (:mod:`sim.engine.recorders`).
    seed : run seed; every satellite gets its own streams (execution, navigation, faults).
    plan_screen : optional ``screen(plan, context) -> Plan`` hook called on every plan before it is
        committed (the collision check); ``context`` is the run's :class:`sim.engine.context.EngineContext`.
    mean_elements : optional ``fn(states (n, 6)) -> (n, 6)`` giving the mean elements policies see;
        default: :func:`sim.kernels.mean_elements.cartesian_to_mean` with the force model's Earth (the theory of
        the mean-element fast path, whose conversions it then shares).
    tasks : periodic fleet-wide jobs (e.g. conjunction screening): objects with ``name``,
        ``interval_ns``, ``first_ns`` and ``run(context, t_ns)`` (optionally ``get_state``/``set_state``). They
        run at fleet-synchronised times and may emit events, record rows and commit plans through the context.
    """

    def __init__(self, fleet: Fleet, force: ForceModel, policy, config: EngineConfig, recorders=(), seed: int = 0,
                 plan_screen=None, mean_elements=None, tasks=()):
        n = len(fleet)
        self.force = force
        self.config = config
        self.plan_screen = plan_screen
        self.recorders = Recorders(recorders)
        self.state = EngineState.initial(fleet, policy, tasks, seed)
        # mean elements of the view (default: the engine's own theory, shared with its mean fast path)
        theory_mean = RowMemo(lambda st: cartesian_to_mean(st, force.earth), n)
        view_mean = theory_mean if mean_elements is None else RowMemo(mean_elements, n)
        self.propagator = FleetPropagator(self.state, force, config, theory_mean, self.recorders)
        self.observer = FleetObserver(self.state, force, config, view_mean)
        self.executor = ManoeuvreExecutor(self.state, force, config, self.propagator, self.recorders)
        self.context = EngineContext(self.state, self.observer, self.executor, self.recorders)
        self.stop_requested = False
        #: The handler of each event kind (one table, built once).
        self.handlers = {
            EventKind.SAMPLE: self._on_sample,
            EventKind.POLICY_CHECK: self._on_policy_check,
            EventKind.TASK: self._on_task,
            EventKind.MANOEUVRE: self.executor.on_manoeuvre,
            EventKind.RESOLVE_LATITUDE: self.executor.on_resolve_latitude,
            EventKind.BURN_START: self.executor.on_burn_start,
            EventKind.BURN_END: self.executor.on_burn_end,
            EventKind.FAULT: self._on_fault,
            EventKind.SOLAR_ACTIVITY: self._on_solar_activity,
            EventKind.END: self._on_end,
        }

    # ------------------------------------------------------------------ what the run reads
    @property
    def fleet(self) -> Fleet:
        return self.state.fleet

    @property
    def policy(self):
        return self.state.policy

    @property
    def tasks(self) -> tuple:
        return self.state.tasks

    @property
    def t_ns(self) -> int:
        """The engine's clock, ns since the epoch."""
        return self.state.t_ns

    @property
    def n_samples(self) -> int:
        return self.state.n_samples

    def request_stop(self) -> None:
        """Stop the loop after the events of the current instant (SIGTERM, an interrupted test run)."""
        self.stop_requested = True

    def view(self, nav_noise: bool = True) -> FleetView:
        """The fleet now as a policy sees it (with navigation noise unless ``nav_noise`` is false)."""
        return self.observer.view(nav_noise=nav_noise)

    # ------------------------------------------------------------------ set-up
    def schedule_initial(self) -> None:
        """Schedule the first events of a fresh run (and log the satellites that start with an empty tank)."""
        c = self.config
        q = self.state.queue
        self.executor.mark_empty_tanks(0)
        q.push(Event(0, Priority.SAMPLE, EventKind.SAMPLE))
        if c.check_interval_ns > 0:
            q.push(Event(int(c.first_check_ns), Priority.POLICY_CHECK, EventKind.POLICY_CHECK))
        for k, f in enumerate(c.faults):
            if f.kind in WINDOWED_KINDS and f.start_ns <= c.duration_ns:
                q.push(Event(int(f.start_ns), Priority.FAULT, EventKind.FAULT, {"index": k, "phase": "start"}))
                if f.end_ns <= c.duration_ns:
                    q.push(Event(int(f.end_ns), Priority.FAULT, EventKind.FAULT, {"index": k, "phase": "end"}))
        change = getattr(self.force.atmosphere, "change_times_s", None)
        if callable(change):
            for t in change(0.0, c.duration_ns / NS):
                if 0 < t < c.duration_ns / NS:
                    q.push(Event(int(round(t * NS)), Priority.SOLAR_ACTIVITY, EventKind.SOLAR_ACTIVITY))
        for k, task in enumerate(self.tasks):
            first = int(getattr(task, "first_ns", 0))
            if first <= c.duration_ns:
                q.push(Event(first, Priority.SCREENING, EventKind.TASK, {"index": k}))
        q.push(Event(int(c.duration_ns), Priority.END, EventKind.END))

    # ------------------------------------------------------------------ main loop
    def run(self, until_ns: int | None = None, on_checkpoint=None, progress=None) -> None:
        """Process events up to ``until_ns`` (default: the end of the run)."""
        st = self.state
        end = self.config.duration_ns if until_ns is None else until_ns
        while len(st.queue) and st.queue.peek().t_ns <= end and not self.stop_requested:
            t_next = st.queue.peek().t_ns
            due = st.queue.pop_due(t_next)
            for j, ev in enumerate(due):
                sat = ev.data.get("sat_id") if ev.kind in SATELLITE_KINDS else None
                if sat is None:
                    if ev.kind not in CLOCKLESS_KINDS:
                        self.propagator.advance_to(ev.t_ns)
                else:
                    k = st.fleet.index[sat]
                    if st.t_sat_ns[k] < ev.t_ns and all(e.kind in SATELLITE_KINDS for e in due[j + 1:]):
                        self._advance_ahead(due[j:], end)
                    self.propagator.advance_to(ev.t_ns, np.array([k]))
                st.t_ns = max(st.t_ns, ev.t_ns)
                self.handlers[ev.kind](ev)
                if ev.kind == EventKind.SAMPLE and on_checkpoint is not None:
                    every = max(1, self.config.checkpoint_every_samples)
                    if st.n_samples % every == 0:
                        on_checkpoint(self)
                if ev.kind == EventKind.END:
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
        entries = self.state.queue.entries()
        for t, prio, seq, e in entries:
            if e.kind not in SATELLITE_KINDS and (t, prio, seq) < stop:
                stop = (t, prio, seq)
        first: dict[str, int] = {}
        for e in now:  # due now: before anything still queued
            first.setdefault(e.data["sat_id"], e.t_ns)
        for t, prio, seq, e in entries:
            if e.kind in SATELLITE_KINDS and (t, prio, seq) < stop and t < first.get(e.data["sat_id"], stop[0] + 1):
                first[e.data["sat_id"]] = t
        index = self.state.fleet.index
        idx = np.fromiter((index[s] for s in first), dtype=np.int64, count=len(first))
        self.propagator.advance_each(idx, np.fromiter(first.values(), dtype=np.int64, count=len(first)))

    # ------------------------------------------------------------------ handlers
    def _on_task(self, ev: Event) -> None:
        task = self.tasks[ev.data["index"]]
        task.run(self.context, ev.t_ns)
        nxt = ev.t_ns + int(task.interval_ns)
        if task.interval_ns > 0 and nxt <= self.config.duration_ns:
            self.state.queue.push(Event(int(nxt), Priority.SCREENING, EventKind.TASK, {"index": ev.data["index"]}))

    def _on_end(self, ev: Event) -> None:
        self.recorders.event(ev.t_ns, "", "end", "end of run")

    def _on_solar_activity(self, ev: Event) -> None:
        self.state.fits.expire()

    def _on_fault(self, ev: Event) -> None:
        fault = self.config.faults[ev.data["index"]]
        self.recorders.event(ev.t_ns, fault.sat_id, f"fault_{fault.kind}_{ev.data['phase']}",
                             f"{fault.kind} {ev.data['phase']}", fault.value)

    def _on_sample(self, ev: Event) -> None:
        st = self.state
        c = self.config
        st.n_samples += 1
        nxt = ev.t_ns + c.sample_step_ns
        if nxt <= c.duration_ns:
            st.queue.push(Event(int(nxt), Priority.SAMPLE, EventKind.SAMPLE))
        elif ev.t_ns < c.duration_ns:
            st.queue.push(Event(int(c.duration_ns), Priority.SAMPLE, EventKind.SAMPLE))
        if not self.recorders:
            return
        view = self.view(nav_noise=False)
        tracked = self.policy.tracked(view) if hasattr(self.policy, "tracked") else {}
        self.recorders.sample(ev.t_ns, sample_columns(self, view, tracked))

    def _on_policy_check(self, ev: Event) -> None:
        c = self.config
        nxt = ev.t_ns + c.check_interval_ns
        if nxt < c.duration_ns and not ev.data.get("on_demand"):
            self.state.queue.push(Event(int(nxt), Priority.POLICY_CHECK, EventKind.POLICY_CHECK))
        view = self.view(nav_noise=True)
        policy = self.policy
        name = getattr(policy, "name", type(policy).__name__)
        proposed = policy.check(view)
        try:
            plan = validate_plan(proposed, set(self.fleet.ids), ev.t_ns, name)
        except PlanError as exc:
            self.recorders.event(ev.t_ns, "", "plan_rejected", str(exc))
            return
        for kind, message, sat in getattr(policy, "drain_events", lambda: [])():
            self.recorders.event(ev.t_ns, sat, kind, message)
        if self.plan_screen is not None and len(plan):
            plan = self.plan_screen(plan, self.context)
        self.executor.commit(plan)
        for t in plan.recheck_ns:
            if t <= c.duration_ns:
                self.state.queue.push(Event(int(t), Priority.POLICY_CHECK, EventKind.POLICY_CHECK,
                                            {"on_demand": True}))
