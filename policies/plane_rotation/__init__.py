"""Orbit-plane rotation by finite thrust (Veselovskiy's algorithm, the seed document): turning a satellite's
plane so that it passes over a ground point at a chosen time.

The planner (:func:`plan_revisit` for a :class:`RevisitProblem`, :func:`impulsive_optimum` for the impulsive
bound) solves the switching times of the normal thrust on the linear (:class:`LinearTime`) or mean-element
(:class:`MeanElementTime`) time model; :class:`PlaneRotationPolicy` flies such a plan in a run as
:class:`FiniteBurn` arcs. Used by ``keepsim revisit`` (:mod:`sim.jobs.revisit`); import from here."""

from __future__ import annotations

from policies.plane_rotation.planner import PlannerOptions, RevisitProblem, impulsive_optimum, plan_revisit
from policies.plane_rotation.policy import FiniteBurn, PlaneRotationPolicy
from policies.plane_rotation.time import LinearTime, MeanElementTime

__all__ = [
    "FiniteBurn",
    "LinearTime",
    "MeanElementTime",
    "PlaneRotationPolicy",
    "PlannerOptions",
    "RevisitProblem",
    "impulsive_optimum",
    "plan_revisit",
]
