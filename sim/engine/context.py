"""What a task or a plan screen may do to a run: look, see what is scheduled, commit, and log.

Tasks (``run(context, t_ns)``, e.g. the conjunction screening of :mod:`policies.avoidance`) and plan screens
(``screen(plan, context) -> Plan``) get an :class:`EngineContext`, never the
:class:`sim.engine.simulation.Simulation`: they cannot move a clock, touch the queue or a satellite, only do
what this table lists:

=================  ==============================================================================================
``t_ns``           the engine's clock, ns since the epoch;
``view()``         the fleet now (:class:`sim.engine.fleet.FleetView`; the engine's own states unless
                   ``nav_noise=True``, the navigation the policies get);
``pending()``      the scheduled events in the order they will run, as JSON-able dicts
                   (:meth:`sim.engine.events.EventQueue.snapshot`; what
                   :func:`sim.conjunction.pending_impulses` reads);
``commit(plan)``   schedule a plan's manoeuvres, as the policy's are;
``emit(...)``      log an event (a row of the events table) at ``t_ns``;
``record(...)``    send a row of an extra table (e.g. ``conjunctions``) to the recorders.
=================  ==============================================================================================
"""

from __future__ import annotations

import numpy as np

from sim.engine.burns import ManoeuvreExecutor
from sim.engine.fleet import FleetView
from sim.engine.manoeuvres import Plan
from sim.engine.observe import FleetObserver
from sim.engine.recorders import Recorders
from sim.engine.state import EngineState


class EngineContext:
    """The narrow face of a running engine for tasks and plan screens (module docstring)."""

    def __init__(self, state: EngineState, observer: FleetObserver, executor: ManoeuvreExecutor,
                 recorders: Recorders) -> None:
        self._state = state
        self._observer = observer
        self._executor = executor
        self._recorders = recorders

    @property
    def t_ns(self) -> int:
        return int(self._state.t_ns)

    def view(self, nav_noise: bool = False) -> FleetView:
        return self._observer.view(nav_noise=nav_noise)

    def pending(self) -> list[dict]:
        return self._state.queue.snapshot()

    def commit(self, plan: Plan) -> None:
        self._executor.commit(plan)

    def emit(self, sat_id: str, kind: str, message: str, value: float = np.nan) -> None:
        self._recorders.event(self._state.t_ns, sat_id, kind, message, value)

    def record(self, table: str, row: dict) -> None:
        self._recorders.row(table, row)
