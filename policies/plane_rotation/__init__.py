"""policies.plane_rotation.policy."""

from __future__ import annotations

from policies.plane_rotation.planner import PlanError, PlannerOptions, RevisitProblem, impulsive_optimum, plan_revisit
from policies.plane_rotation.policy import FiniteBurn, PlaneRotationPolicy
from policies.plane_rotation.time import LinearTime, MeanElementTime

__all__ = [
    "FiniteBurn",
    "LinearTime",
    "MeanElementTime",
    "PlanError",
    "PlaneRotationPolicy",
    "PlannerOptions",
    "RevisitProblem",
    "impulsive_optimum",
    "plan_revisit",
]
