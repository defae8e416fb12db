"""Station keeping: the absolute and relative policies, one keeping planner, and the model they plan with.

Naming rule: a *box* is the half-width of a limit on a deviation the policy holds (along-track, a, e, i, RAAN,
LTAN, ground-track distance), a *window* is only ever a span of time or argument of latitude in which burns
may fall (the window of slots of one plan, the burn windows of eclipse and station masks); the user-facing
keys keep their historical names (``sma_window_km``, ``ecc_window``, ``incl_window_deg``, ``raan_window_deg``,
``ltan_window_s``, ``ground_track_tube_m`` are boxes), mapped to the code names in
:mod:`policies.keeping.settings`.

The house: a keeping policy *has* a :class:`KeepingPlanner` (:mod:`.planner`: who is due, the L1 plans and
their retries in :mod:`.solve`, the OSQP planners in :mod:`.cache`, the horizons of the held outputs in
:mod:`.outputs`, the fallback pair, the node calibration) and a *reference* (:class:`KeepingReference`), and
the two policies differ only in these and in their own decisions:

- :class:`AbsolutePolicy` (:mod:`.absolute`, registry name ``absolute``): the reference is the satellite's
  nominal slot moved by the J2 secular rates (:class:`SlotReference`, :func:`reference_mean`; the node of a
  sun-synchronous slot on the mean Sun with an LTAN box);
- :class:`RelativePolicy` (:mod:`.relative`, ``relative``): the reference is the shell's common mode
  (:class:`CommonModeReference`, :mod:`.common_mode`), with the group raises of :mod:`.group_raise`.

The shared pieces: the planner keys (:data:`PLANNER_PARAMS`, :class:`PlannerSettings`) and the boxes
(:class:`KeepingBoxes`) in :mod:`.settings`; the linear model with its J2 coupling (:class:`Grid`,
:class:`J2Coupling`, :func:`free_drift`, ...) in :mod:`.model`; the burn windows in :mod:`.burn_windows`; the
exact LP in :mod:`.lp_plan`. Import from here: ``from policies.keeping import AbsolutePolicy, ...``.
"""

from __future__ import annotations

from policies.keeping.absolute import AbsoluteConfig, AbsolutePolicy
from policies.keeping.common_mode import CommonModeReference, common_mode_deviation
from policies.keeping.group_raise import band_cycles, hohmann_pair_dv_mps, raise_spacing_offset_m
from policies.keeping.model import (
    Grid,
    J2Coupling,
    along_track_drift,
    deviation_state,
    drag_along_track_mps2,
    free_drift,
    ground_track_offset_m,
    j2_rate_differences,
)
from policies.keeping.planner import NODE_CALIBRATION_S, KeepingPlanner
from policies.keeping.reference import KeepingReference, LtanReference, SlotReference, reference_mean
from policies.keeping.relative import RelativeConfig, RelativePolicy
from policies.keeping.settings import PLANNER_PARAMS, KeepingBoxes, PlannerSettings

__all__ = [
    "NODE_CALIBRATION_S",
    "PLANNER_PARAMS",
    "AbsoluteConfig",
    "AbsolutePolicy",
    "CommonModeReference",
    "Grid",
    "J2Coupling",
    "KeepingBoxes",
    "KeepingPlanner",
    "KeepingReference",
    "LtanReference",
    "PlannerSettings",
    "RelativeConfig",
    "RelativePolicy",
    "SlotReference",
    "along_track_drift",
    "band_cycles",
    "common_mode_deviation",
    "deviation_state",
    "drag_along_track_mps2",
    "free_drift",
    "ground_track_offset_m",
    "hohmann_pair_dv_mps",
    "j2_rate_differences",
    "raise_spacing_offset_m",
    "reference_mean",
]
