"""sim.engine.simulation."""

from __future__ import annotations

from sim.engine.advance import MEAN_MIN_GROUP, FleetAdvance
from sim.engine.checkpoint import (
    CHECKPOINT_NAME,
    fingerprint,
    load_checkpoint,
    restore_simulation,
    save_checkpoint,
    verify_parts,
)
from sim.engine.events import DetectorSettings, Event, EventQueue, Priority, locate_roots
from sim.engine.fleet import ACTIVE, REENTERED, STATUS_NAMES, Fleet, FleetView, make_view
from sim.engine.manoeuvres import BurnTable, ImpulseTable, Plan, apply_impulse
from sim.engine.simulation import NS, EngineConfig, Fault, Simulation, sample_columns

__all__ = [
    "ACTIVE",
    "BurnTable",
    "CHECKPOINT_NAME",
    "DetectorSettings",
    "EngineConfig",
    "Event",
    "EventQueue",
    "Fault",
    "Fleet",
    "FleetAdvance",
    "FleetView",
    "ImpulseTable",
    "MEAN_MIN_GROUP",
    "NS",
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
