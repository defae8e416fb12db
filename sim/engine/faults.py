"""Injected faults: what they are, and the one place that decides what a fault does to a thruster at a time.

A :class:`Fault` is built from a scenario's ``[[faults]]`` entry (:func:`sim.jobs.assemble.build_setup`)
with its times in integer nanoseconds since the epoch. Its window is ``[start_ns, end_ns)``.

====================  ========================================================================================
``thruster_outage``   every burn of the satellite inside the window is refused (:meth:`Fault.is_outage_at`, the
                      one test of an outage: the formation policy reads outages with it as health telemetry).
``missed_manoeuvre``  with ``probability`` > 0 each burn is missed with that probability (one draw of the
                      satellite's fault stream per burn); otherwise the first burn at or after ``start_ns``.
``magnitude_error``   a bias of ``value`` (fraction) on the magnitude of burns inside the window.
``pointing_error``    a bias of ``value`` (rad) on the pointing of burns inside the window.
====================  ========================================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Fault kinds whose window starts and ends are logged as events.
WINDOWED_KINDS = ("thruster_outage", "magnitude_error", "pointing_error")


@dataclass(frozen=True)
class Fault:
    """An injected fault: ``kind`` in thruster_outage | missed_manoeuvre | magnitude_error | pointing_error."""

    kind: str
    sat_id: str
    start_ns: int = 0
    end_ns: int = 2**62
    value: float = 0.0
    probability: float = 0.0

    def active_at(self, t_ns: int) -> bool:
        """Whether ``t_ns`` is inside the fault's window ``[start_ns, end_ns)``."""
        return self.start_ns <= t_ns < self.end_ns

    def is_outage_at(self, t_ns: int) -> bool:
        """Whether this is a thruster outage in force at ``t_ns``."""
        return self.kind == "thruster_outage" and self.active_at(t_ns)


def thruster_unavailable(faults: tuple[Fault, ...], sat_id: str, t_ns: int, rng: np.random.Generator,
                          missed_done: set[tuple[str, int]]) -> str | None:
    """Why a burn of ``sat_id`` at ``t_ns`` cannot fire (``"thruster_outage"``, ``"missed_manoeuvre"``) or None.

    Faults are looked at in scenario order and the first that applies decides, so the fault stream ``rng``
    is drawn once per probabilistic missed-manoeuvre fault met before it. A one-shot missed manoeuvre is
    entered in ``missed_done`` as ``(sat_id, fault index)`` (checkpointed engine state).
    """
    for j, fault in enumerate(faults):
        if fault.sat_id != sat_id:
            continue
        if fault.is_outage_at(t_ns):
            return "thruster_outage"
        if fault.kind == "missed_manoeuvre":
            if fault.probability > 0:
                if rng.random() < fault.probability:
                    return "missed_manoeuvre"
            elif t_ns >= fault.start_ns and (sat_id, j) not in missed_done:
                missed_done.add((sat_id, j))
                return "missed_manoeuvre"
    return None


def error_biases(faults: tuple[Fault, ...], sat_id: str, t_ns: int) -> tuple[float, float]:
    """Magnitude (fraction) and pointing (rad) biases of burns of ``sat_id`` at ``t_ns``: sums over the faults
    in force."""
    mag, point = 0.0, 0.0
    for fault in faults:
        if fault.sat_id == sat_id and fault.active_at(t_ns):
            if fault.kind == "magnitude_error":
                mag += fault.value
            elif fault.kind == "pointing_error":
                point += fault.value
    return mag, point
