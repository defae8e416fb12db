"""The OSQP helper and the L1 (fuel-optimal) impulsive planner every planning policy uses.

:mod:`.solver` is the one place ``osqp`` is called: :class:`QPProblem` (a problem with a fixed sparsity
pattern, updated in place and warm-started), :class:`QPSettings`, :class:`QPResult`. :mod:`.impulse` builds
the L1 impulse problem on it: :class:`L1ImpulsePlanner` (``min sum w |dv|`` subject to boxes on the predicted
outputs, per-slot limits and allowed slots; batch solves, warm starts a checkpoint can save),
:class:`ImpulsePlan`, and :func:`candidate_slots`. Import from here: ``from policies.qp import L1ImpulsePlanner``.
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
