"""The discrete-event core: a heap of ``(t_ns, priority, seq, event)`` and g-function root location.

The scheduler is a heap and nothing more (SimPy's model): events at the same nanosecond run in
priority order, then in the order they were scheduled (``seq``), so a run is deterministic. What an
event is is an :class:`EventKind`; the engine maps each kind to one handler in a table built once
(:class:`sim.engine.simulation.Simulation`; Orekit's ``EventHandler``), so adding an event is a member
here, a handler and one table entry.

Continuous conditions (altitude floor, node or latitude crossings, box exits) are *g-functions* of
time located by root finding between checks (Orekit's detector model): :func:`locate_roots` samples
``g`` every ``max_check_s``, brackets sign changes and refines each with Brent's method to
``threshold_s`` (default 0.1 ms, well inside the 1 ms the engine promises).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum

import numpy as np
from scipy.optimize import brentq


class Priority(IntEnum):
    """Order of events that fall on the same nanosecond (lower runs first)."""

    SOLAR_ACTIVITY = 0
    FAULT = 10
    BURN_END = 20
    BURN_START = 30
    MANOEUVRE = 40
    POLICY_CHECK = 50
    SCREENING = 60
    SAMPLE = 70
    CHECKPOINT = 80
    END = 90


class EventKind(StrEnum):
    """What an event is (its value is the name checkpoints and queue snapshots store)."""

    SAMPLE = "sample"
    POLICY_CHECK = "policy_check"
    TASK = "task"
    MANOEUVRE = "manoeuvre"
    RESOLVE_LATITUDE = "resolve_latitude"
    BURN_START = "burn_start"
    BURN_END = "burn_end"
    FAULT = "fault"
    SOLAR_ACTIVITY = "solar_activity"
    END = "end"


#: Events that concern one satellite (``data["sat_id"]``): only that satellite is propagated to the event time.
SATELLITE_KINDS = frozenset({EventKind.MANOEUVRE, EventKind.BURN_START, EventKind.BURN_END,
                             EventKind.RESOLVE_LATITUDE})
#: Events that need no propagation at all.
CLOCKLESS_KINDS = frozenset({EventKind.FAULT, EventKind.SOLAR_ACTIVITY})


@dataclass(frozen=True)
class Event:
    """A scheduled event: ``kind`` selects the handler, ``data`` is a small JSON-able payload."""

    t_ns: int
    priority: int
    kind: EventKind
    data: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", EventKind(self.kind))  # a name (from a snapshot) or a member

    def to_dict(self) -> dict:
        return {"t_ns": int(self.t_ns), "priority": int(self.priority), "kind": self.kind.value, "data": self.data}

    @staticmethod
    def from_dict(d: dict) -> Event:
        return Event(int(d["t_ns"]), int(d["priority"]), EventKind(d["kind"]), dict(d.get("data", {})))


class EventQueue:
    """Min-heap of events ordered by ``(t_ns, priority, seq)``; ``seq`` is the insertion counter."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, int, Event]] = []
        self._seq = itertools.count()

    def push(self, event: Event) -> None:
        if not isinstance(event.t_ns, int | np.integer):
            raise TypeError(f"t_ns: expected an integer number of nanoseconds, got {event.t_ns!r}")
        heapq.heappush(self._heap, (int(event.t_ns), int(event.priority), next(self._seq), event))

    def pop(self) -> Event:
        return heapq.heappop(self._heap)[3]

    def peek(self) -> Event | None:
        return self._heap[0][3] if self._heap else None

    def pop_due(self, t_ns: int) -> list[Event]:
        """Pop every event at exactly ``t_ns`` (in order)."""
        out = []
        while self._heap and self._heap[0][0] == t_ns:
            out.append(heapq.heappop(self._heap)[3])
        return out

    def __len__(self) -> int:
        return len(self._heap)

    def entries(self) -> list[tuple[int, int, int, Event]]:
        """The queued ``(t_ns, priority, seq, event)`` keys, in no particular order (for look-ahead)."""
        return list(self._heap)

    def snapshot(self) -> list[dict]:
        """The queue as a JSON-able list in pop order (for checkpoints)."""
        return [e.to_dict() for *_k, e in sorted(self._heap)]

    @staticmethod
    def restore(items: list[dict]) -> EventQueue:
        q = EventQueue()
        for d in items:
            q.push(Event.from_dict(d))
        return q


@dataclass(frozen=True)
class DetectorSettings:
    """How a g-function is searched: sampled every ``max_check_s``, roots refined to ``threshold_s``."""

    max_check_s: float = 60.0
    threshold_s: float = 1e-4

    def __post_init__(self) -> None:
        if not self.max_check_s > 0:
            raise ValueError(f"max_check_s: must be > 0 s, got {self.max_check_s}")
        if not self.threshold_s > 0:
            raise ValueError(f"threshold_s: must be > 0 s, got {self.threshold_s}")


def locate_roots(g: Callable[[float], float], t0_s: float, t1_s: float,
                 settings: DetectorSettings = DetectorSettings(), direction: int = 0,
                 first_only: bool = False) -> list[float]:
    """Times in ``[t0_s, t1_s]`` where the scalar g-function changes sign.

    Parameters
    ----------
    g : scalar function of time (seconds).
    t0_s, t1_s : search interval, s.
    settings : sampling step and root tolerance.
    direction : +1 only increasing crossings, -1 only decreasing, 0 both.
    first_only : stop at the first root.

    Notes
    -----
    As with any sampled detector, two roots closer than ``max_check_s`` may both be missed; choose
    ``max_check_s`` below half the shortest interval between crossings (e.g. a tenth of an orbit for nodes).
    """
    if t1_s < t0_s:
        raise ValueError("t1_s: must be >= t0_s")
    n = max(1, int(np.ceil((t1_s - t0_s) / settings.max_check_s)))
    ts = np.linspace(t0_s, t1_s, n + 1)
    roots = []
    ga = g(ts[0])
    for ta, tb in itertools.pairwise(ts):
        gb = g(tb)
        if ga == 0.0 and ta == t0_s:
            if direction == 0 or np.sign(gb) == direction:
                roots.append(ta)
        elif np.sign(ga) != np.sign(gb) and np.isfinite(ga) and np.isfinite(gb):
            rising = gb > ga
            if direction == 0 or (direction > 0) == rising:
                if gb == 0.0:
                    roots.append(tb)
                else:
                    roots.append(brentq(g, ta, tb, xtol=settings.threshold_s, rtol=4 * np.finfo(float).eps))
        if first_only and roots:
            break
        ga = gb
    return roots
