"""The engine's outputs: one object that hands samples, manoeuvres, events and extra rows to the recorders.

A recorder is any object with some of ``on_sample(t_ns, columns)``, ``on_manoeuvre(row)``,
``on_event(row)``, ``on_row(table, row)`` (and ``flush()``, called by the run, not the engine); a method it
lacks is a table it does not keep (:mod:`sim.record` has the recorders).
"""

from __future__ import annotations

import numpy as np


class Recorders:
    """The recorders of a run, in order; each output goes to those that have its method."""

    def __init__(self, recorders=()) -> None:
        self.recorders = list(recorders)

    def __bool__(self) -> bool:
        return bool(self.recorders)

    def sample(self, t_ns: int, columns: dict) -> None:
        for r in self.recorders:
            if hasattr(r, "on_sample"):
                r.on_sample(t_ns, columns)

    def manoeuvre(self, row: dict) -> None:
        for r in self.recorders:
            if hasattr(r, "on_manoeuvre"):
                r.on_manoeuvre(row)

    def event(self, t_ns: int, sat_id: str, kind: str, message: str, value: float = np.nan) -> None:
        """One row of the events table (``value``: the number the event is about, NaN if none)."""
        row = {"t_ns": int(t_ns), "sat_id": sat_id, "kind": kind, "message": message, "value": float(value)}
        for r in self.recorders:
            if hasattr(r, "on_event"):
                r.on_event(row)

    def row(self, table: str, row: dict) -> None:
        """One row of an extra table (e.g. ``conjunctions``)."""
        for r in self.recorders:
            if hasattr(r, "on_row"):
                r.on_row(table, row)
