"""Ground-point revisit by rotating the orbit plane with a finite normal burn (Veselovskiy 1970).

The decision of V. V. Veselovskiy, "A simple algorithm for rotating the plane of an orbit in the central
and noncentral gravitational field of the Earth" (1970): one burn along ``+-(r x v)`` of limited thrust on a
satellite of variable mass, switched on near the impulsive optimum and cut off at the root of a functional
that predicts the free flight after cut-off, so that the satellite flies over a chosen ground point on a
later pass. The pieces:

- :mod:`policies.plane_rotation.model` -- the kernels: variable-mass thrust (eqs. 2.4-2.5, 2.20-2.26),
  the plane equations in Kopnin's gamma variables (eqs. 2.9-2.10, App. 1, App. 3), the analytic J2 free
  flight (eq. 3.41), the prediction (eq. 3.44) and the cut-off functional (eq. 2.18, App. 3);
- :mod:`policies.plane_rotation.time` -- the time relation ``t = f(v)`` (eq. 3.47 and a mean-element one);
- :mod:`policies.plane_rotation.planner` -- the planner, :func:`plan_revisit` (pure: SI in, a frozen
  :class:`RevisitPlan` out);
- this module -- the policy wrapper the engine's registry names ``plane_rotation``.

=====================  ===========================================================================
Input                  ``FleetView`` (time, ids, status, inertial states, masses, thrust, Isp).
Output                 one finite burn per satellite (``sat_id, t_ns, duration_s, thrust_n, attitude
                       "rtn", dir = (0, 0, +-1)``), planned once at the first check.
Config                 ``target_lat_deg``, ``target_lon_deg``, ``revolutions``, ``thrust_n``, ``isp_s``
                       (0: the satellite's own), ``field``, ``approximation``, ``lead_angle_deg``,
                       ``pass_kind``, ``sat_id`` ("" for every active satellite), ``theta0_deg``.
=====================  ===========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.base import PolicyBase
from policies.plane_rotation.planner import (
    ImpulsiveReference,
    PlanError,
    PlannerOptions,
    RevisitPlan,
    RevisitProblem,
    impulsive_optimum,
    plan_revisit,
)
from sim.core.time import seconds_to_ns
from sim.engine import BurnTable, Plan
from sim.io.schema.types import Field

__all__ = ["FiniteBurn", "ImpulsiveReference", "PlanError", "PlaneRotationConfig", "PlaneRotationPolicy",
           "PlannerOptions", "RevisitPlan", "RevisitProblem", "impulsive_optimum", "plan_revisit"]


@dataclass(frozen=True)
class FiniteBurn:
    """One planned finite burn: constant ``thrust_n`` for ``duration_s`` from ``t_start_s`` (s since the
    epoch), direction fixed in RTN (``(0, 0, +1)``: along ``r x v``)."""

    sat_id: str
    t_start_s: float
    duration_s: float
    thrust_n: float
    isp_s: float
    attitude: str = "rtn"
    direction_rtn: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def as_row(self, policy: str = "plane_rotation") -> dict:
        """The burn as a :class:`sim.engine.manoeuvres.BurnTable` row."""
        d1, d2, d3 = self.direction_rtn
        return {"sat_id": self.sat_id, "t_ns": int(seconds_to_ns(self.t_start_s)),
                "duration_s": self.duration_s, "thrust_n": self.thrust_n, "attitude": self.attitude,
                "dir_1": d1, "dir_2": d2, "dir_3": d3, "kind": "plane_rotation", "policy": policy}


@dataclass(frozen=True)
class PlaneRotationConfig:
    """SI config of :class:`PlaneRotationPolicy` (built from its ``PARAMS`` by :mod:`policies.base`)."""

    target_lat_rad: float
    target_lon_rad: float
    revolutions: int
    thrust_n: float
    isp_s: float
    field: str
    approximation: int
    lead_angle_rad: float
    pass_kind: str
    sat_id: str
    theta0_rad: float

    def __post_init__(self) -> None:
        if not abs(self.target_lat_rad) <= np.pi / 2:
            raise ValueError(f"target_lat_rad: must be in [-pi/2, pi/2] rad, got {self.target_lat_rad}")
        if self.revolutions < 1:
            raise ValueError(f"revolutions: must be >= 1, got {self.revolutions}")


class PlaneRotationPolicy(PolicyBase):
    """Plan, once, the normal burn that makes each satellite fly over a ground point (module docstring)."""

    name = "plane_rotation"
    Config = PlaneRotationConfig
    PARAMS = (
        Field("target_lat_deg", "float", "geocentric latitude of the ground point, deg", 0.0, ge=-90.0, le=90.0),
        Field("target_lon_deg", "float", "east longitude of the ground point (Earth-fixed), deg",
              0.0, ge=-360.0, le=360.0),
        Field("revolutions", "int", "fly over the point on the pass about this many revolutions on",
              1, ge=1, le=50),
        Field("thrust_n", "float", "thrust of the burn, N (0: the satellite's thruster)", 0.0, ge=0.0),
        Field("isp_s", "float", "specific impulse, s (0: the satellite's)", 0.0, ge=0.0),
        Field("field", "str", "planner model: 'central' (Appendix 1) or 'j2' (Appendix 3)",
              "j2", choices=("central", "j2")),
        Field("approximation", "int", "switch-on: 1 at the impulsive optimum, 2 centred on it",
              2, ge=1, le=2),
        Field("lead_angle_deg", "float", "arc before the encounter of the impulsive optimum searched, deg",
              90.0, ge=1.0, le=359.0),
        Field("pass_kind", "str", "crossing of the target latitude: 'auto', 'ascending' or 'descending'",
              "auto", choices=("auto", "ascending", "descending")),
        Field("sat_id", "str", "satellite to rotate ('' for every active satellite)", ""),
        Field("theta0_deg", "float", "Earth rotation angle at the scenario epoch, deg", 0.0, ge=-360.0, le=360.0),
    )

    def __init__(self, config: PlaneRotationConfig, context=None) -> None:
        super().__init__(config, context)
        self._done: set[str] = set()
        self.plans: dict[str, RevisitPlan] = {}

    def _problem(self, view, k: int) -> RevisitProblem:
        c, e = self.config, view.earth
        thrust = c.thrust_n if c.thrust_n > 0 else float(view.thrust_n[k])
        isp = c.isp_s if c.isp_s > 0 else float(view.isp_s[k])
        return RevisitProblem(np.asarray(view.state_eci[k], dtype=float), float(view.t_s),
                              float(view.mass_kg[k]), thrust, isp, c.target_lat_rad, c.target_lon_rad,
                              int(c.revolutions), e.mu_m3ps2, e.re_m, e.j2, e.rotation_radps,
                              theta0_rad=c.theta0_rad, pass_kind=c.pass_kind)

    def plan(self, view) -> list[FiniteBurn]:
        """Plan the burn of every selected satellite not planned yet; infeasible ones get no burn.

        ``view`` needs ``t_s``, ``ids``, ``state_eci`` (n, 6), ``mass_kg``, ``thrust_n``, ``isp_s`` (n,),
        ``earth`` and optionally ``active`` (n,) booleans. The plans are kept in :attr:`plans`.
        """
        c = self.config
        opts = PlannerOptions(field=c.field, approximation=int(c.approximation),
                              lead_angle_rad=c.lead_angle_rad)
        active = getattr(view, "active", np.ones(len(view.ids), dtype=bool))
        burns = []
        for k, sid in enumerate(view.ids):
            if sid in self._done or not active[k] or (c.sat_id and sid != c.sat_id):
                continue
            self._done.add(sid)
            try:
                p = plan_revisit(self._problem(view, k), opts)
            except PlanError:
                continue
            self.plans[sid] = p
            burns.append(FiniteBurn(sat_id=sid, t_start_s=p.t_on_s, duration_s=p.burn_s, thrust_n=p.thrust_n,
                                    isp_s=p.isp_s, direction_rtn=(0.0, 0.0, float(p.thrust_sign))))
        return burns

    def check(self, view) -> Plan:
        """The policy protocol: the planned burns as a :class:`sim.engine.manoeuvres.Plan`."""
        rows = [b.as_row(self.name) for b in self.plan(view)]
        return Plan(burns=BurnTable.from_rows(rows))

    def get_state(self) -> dict:
        return {"done": sorted(self._done)}

    def set_state(self, state: dict) -> None:
        self._done = set(state.get("done", []))
