"""Compatibility facade: the OSQP helper and the L1 impulsive planner under their historical path.

The code lives in :mod:`policies.qp.solver` (the one OSQP helper: :class:`QPSettings`,
:class:`QPResult`, :class:`QPProblem`) and :mod:`policies.qp.impulse` (the fuel-optimal
formulation: :func:`candidate_slots`, :class:`ImpulsePlan`, :class:`L1ImpulsePlanner`); this module
only re-exports them so ``from policies.qp import ...`` keeps working.
"""

from __future__ import annotations

from policies.qp.impulse import ImpulsePlan, L1ImpulsePlanner, candidate_slots
from policies.qp.solver import QPProblem, QPResult, QPSettings

__all__ = [
    "ImpulsePlan",
    "L1ImpulsePlanner",
    "QPProblem",
    "QPResult",
    "QPSettings",
    "candidate_slots",
]
