"""Absolute station keeping: every satellite held near its own reference slot, planned with OSQP.

The reference of a satellite is its nominal slot (mean elements at the epoch) moved with the J2
secular rates and no drag (Baranov's "absolute keeping", ch. 8.2; :class:`policies.keeping.reference.SlotReference`).
Held deviations (mean elements, :mod:`policies.keeping.model`; code names -> keys in :mod:`policies.keeping.settings`):

- along-track ``a (d alpha + cos i d raan)`` inside ``+/- along_track_box_km`` (always);
- semi-major-axis and eccentricity-vector boxes (``sma_window_km``, ``ecc_window``; optional);
- inclination and RAAN boxes (``incl_window_deg``, ``raan_window_deg``; optional; corrected by normal burns at
  the right node), or for a sun-synchronous orbit a box on the local time of the ascending node against the
  MEAN Sun (``ltan_window_s``): ``ltan_s`` is the mean-solar LTAN of the satellite's mean RAAN now minus
  its nominal slot's at the epoch (:func:`sim.kernels.sun.ltan_deviation_s`). For those satellites (nominal
  mean node rate the Sun's mean motion within 1 %, :func:`sim.kernels.sun.is_sun_synchronous`) the reference
  RAAN moves with the mean Sun, not with the J2 rate, and the reference's mean latitude takes the opposite
  ``cos i`` share so that the along-track reference is unchanged (:class:`policies.keeping.reference.LtanReference`);
  the planner's node drift is then the satellite's zonal node rate (plus the year-mean lunisolar one, when
  the run has third bodies) minus ``n_sun``, so a slot whose node rate differs from the Sun's is seen to drift
  in LTAN. For other satellites ``ltan_s`` is the RAAN deviation from the J2-moved slot, in seconds of
  hour angle;
- the ground-track box for repeat-ground-track orbits (``ground_track_tube_m``): the distance of the ground
  track from the reference's Earth-fixed track at every latitude
  (:func:`policies.keeping.model.ground_track_offset_m`, from ``di``, ``draan`` and the along-track (time)
  offset turned into longitude by the Earth's rotation), held inside ``+/- ground_track_tube_m`` at six
  arguments of latitude per check; tracked as its largest value over the orbit (``ground_track_m``,
  boxed) and its RMS over the orbit (``ground_track_rms_m``).

The planning (who is due, the L1 plans, their horizons, the J2 coupling, the node calibration, the burn
windows and the fallback pair) is the shared :class:`policies.keeping.planner.KeepingPlanner`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.base import PolicyBase
from policies.keeping.outputs import BoxedOutputs, tracked_deviations
from policies.keeping.planner import KeepingPlanner
from policies.keeping.reference import LtanReference, SlotReference
from policies.keeping.settings import PLANNER_PARAMS, KeepingBoxes, PlannerSettings
from sim.engine import FleetView, ImpulseTable, Plan
from sim.io.schema.types import Field


@dataclass(frozen=True)
class AbsoluteConfig(PlannerSettings):
    """The absolute policy's keys in SI (field names are the keys' SI twins; :meth:`AbsolutePolicy.boxes_of`
    maps them to :class:`policies.keeping.settings.KeepingBoxes`)."""

    along_track_box_m: float
    sma_window_m: float | None
    ecc_window: float | None
    incl_window_rad: float | None
    raan_window_rad: float | None
    ltan_window_s: float | None
    ground_track_tube_m: float | None


class AbsolutePolicy(PolicyBase):
    """Hold each satellite in its own slot (see the module docstring).

    ==============  =======================================================================
    Tracks          ``along_track_m`` (+ ``a_m``, ``ex``/``ey``, ``i_rad``,
                    ``raan_rad``, ``ltan_s``, ``ground_track_m`` when configured)
    Plans           tangential (and normal, with i/RAAN/LTAN/ground-track boxes) impulses at reference phases
    ==============  =======================================================================
    """

    name = "absolute"
    Config = AbsoluteConfig
    #: Plans aim inside the boxes by this factor (the linear model and the ADMM tolerance are not exact).
    SAFETY = 0.97
    PARAMS = (
        Field("along_track_box_km", "float", "half-width of the along-track (argument-of-latitude) box, as a distance",
              10.0, gt=0.0),
        Field("sma_window_km", "float", "half-width of the mean semi-major-axis window (optional), km",
              None, gt=0.0),
        Field("ecc_window", "float", "half-width of the window on each eccentricity-vector component (optional)",
              None, gt=0.0),
        Field("incl_window_deg", "float", "half-width of the inclination window (optional), deg",
              None, gt=0.0),
        Field("raan_window_deg", "float", "half-width of the RAAN window (optional), deg", None, gt=0.0),
        Field("ltan_window_s", "float", "half-width of the local-time-of-ascending-node window (SSO), s",
              None, gt=0.0),
        Field("ground_track_tube_m", "float", "half-width of the ground-track tube at the equator (RGT orbits), m",
              None, gt=0.0),
        *PLANNER_PARAMS,
    )

    @staticmethod
    def boxes_of(config: AbsoluteConfig) -> KeepingBoxes:
        """The held boxes of a config (the keys ``*_window_*`` and ``ground_track_tube_m`` are boxes)."""
        return KeepingBoxes(along_track_m=config.along_track_box_m, a_m=config.sma_window_m, ecc=config.ecc_window,
                            i_rad=config.incl_window_rad, raan_rad=config.raan_window_rad,
                            ltan_s=config.ltan_window_s, ground_track_m=config.ground_track_tube_m)

    def __init__(self, config: AbsoluteConfig, context) -> None:
        super().__init__(config, context)
        boxes = self.boxes_of(config)
        ltan = LtanReference.build(context) if boxes.ltan_s is not None else None
        self.reference = SlotReference(context.atmosphere, ltan)
        outputs = BoxedOutputs(boxes, self.SAFETY, config.horizon_factor)
        self.planner = KeepingPlanner(self.name, self.reference, outputs, config, context)

    def tracked(self, view: FleetView) -> dict[str, np.ndarray]:
        return tracked_deviations(view, self.reference.mean(view), self.planner.outputs.boxes, self.reference.ltan)

    def boxes(self) -> dict[str, float]:
        return self.planner.outputs.boxes.tracked()

    def check(self, view: FleetView) -> Plan:
        return Plan(impulses=ImpulseTable.from_rows(self.planner.plan(view)))

    def drain_events(self) -> list[tuple[str, str, str]]:
        return self.planner.drain_events()

    @property
    def n_fallbacks(self) -> int:
        """Plans that fell back to the safe pair (``n_fallback_plans`` in the summary)."""
        return self.planner.n_fallbacks

    def get_state(self) -> dict:
        return self.planner.get_state()

    def set_state(self, state: dict) -> None:
        self.planner.set_state(state)
