"""The simulation engine: a discrete-event loop that flies a fleet, lets a policy decide and records it all.

A run is a :class:`Simulation` (the scheduler and its table of event handlers) over one
:class:`EngineState` (everything that changes: fleet, clocks, density fits, burns in progress, queue,
random streams, the policy's and tasks' state), acted on by components: the propagator
(:mod:`sim.engine.advance`), the manoeuvre executor (:mod:`sim.engine.burns`) and the observer
(:mod:`sim.engine.observe`). Checkpoints save and restore that state whole (:func:`save_checkpoint`,
:func:`restore_simulation`).

What to import from here:

- to *build and run* an engine (:mod:`sim.jobs`): :class:`Simulation`, :class:`EngineConfig`,
  :class:`Fleet`, :class:`Fault`, the checkpoint functions;
- to *write a policy* (:mod:`policies`): :class:`FleetView` (what a check sees), :class:`Plan`,
  :class:`ImpulseTable`, :class:`BurnTable` (what it returns); the :class:`PlanError` it may meet is in
  :mod:`sim.core.errors`;
- to *write a task or a plan screen* (the collision checks of :mod:`policies.avoidance`): the
  :class:`EngineContext` it is given (``view``, ``pending``, ``commit``, ``emit``, ``record``);
- to *add an event*: a member of :class:`EventKind`, a :class:`Priority`, a handler and its entry in
  :attr:`Simulation.handlers`.
"""

from __future__ import annotations

from sim.engine.advance import MEAN_MIN_GROUP, FleetPropagator
from sim.engine.checkpoint import (
    CHECKPOINT_NAME,
    FORMAT_VERSION,
    fingerprint,
    load_checkpoint,
    restore_simulation,
    save_checkpoint,
    verify_parts,
)
from sim.engine.context import EngineContext
from sim.engine.events import DetectorSettings, Event, EventKind, EventQueue, Priority, locate_roots
from sim.engine.faults import Fault
from sim.engine.fleet import ACTIVE, REENTERED, STATUS_NAMES, Fleet, FleetView, make_view
from sim.engine.manoeuvres import BurnTable, ImpulseTable, Plan, apply_impulse
from sim.engine.samples import sample_columns
from sim.engine.simulation import EngineConfig, Simulation
from sim.engine.state import EngineState

__all__ = [
    "ACTIVE",
    "BurnTable",
    "CHECKPOINT_NAME",
    "DetectorSettings",
    "EngineConfig",
    "EngineContext",
    "EngineState",
    "Event",
    "EventKind",
    "EventQueue",
    "FORMAT_VERSION",
    "Fault",
    "Fleet",
    "FleetPropagator",
    "FleetView",
    "ImpulseTable",
    "MEAN_MIN_GROUP",
    "Plan",
    "Priority",
    "REENTERED",
    "STATUS_NAMES",
    "Simulation",
    "apply_impulse",
    "fingerprint",
    "load_checkpoint",
    "locate_roots",
    "make_view",
    "restore_simulation",
    "sample_columns",
    "save_checkpoint",
    "verify_parts",
]
