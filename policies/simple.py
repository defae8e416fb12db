"""Baseline policies: ``none`` (never manoeuvre) and ``deadband`` (restore decayed mean a).

``deadband`` is the baseline the QP policies are compared to: when a satellite's mean semi-major axis
has decayed ``max_decay_km`` below its nominal value, it is restored with two equal tangential burns
half an orbit apart (a Hohmann pair, which leaves the eccentricity unchanged to first order). Each burn
is ``dv = n da / 4`` (Gauss: ``da = 2 dv / n`` for a tangential impulse on a circular orbit), so the pair
costs ``n da / 2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.base import PolicyBase
from sim.engine import FleetView, ImpulseTable, Plan
from sim.io.schema.types import Field


@dataclass(frozen=True)
class NoneConfig:
    pass


class NonePolicy(PolicyBase):
    """Never manoeuvres (free drift: the reference for drag and decay)."""

    name = "none"
    Config = NoneConfig
    PARAMS = ()

    def check(self, view: FleetView) -> Plan:
        return Plan()


@dataclass(frozen=True)
class DeadbandConfig:
    max_decay_m: float
    target_offset_m: float
    first_burn_delay_s: float


class DeadbandPolicy(PolicyBase):
    """Restore mean a to nominal (+ offset) with a tangential pair when it has decayed ``max_decay_km``.

    ==============  =================================================================
    Tracks          ``a_decay_m`` = nominal mean a - current mean a (box: max_decay)
    Plans           two tangential impulses ``n (a_target - a) / 4`` each, T/2 apart
    ==============  =================================================================
    """

    name = "deadband"
    Config = DeadbandConfig
    PARAMS = (
        Field("max_decay_km", "float", "decay of mean a below nominal that triggers a restore, km",
              1.0, gt=0.0),
        Field("target_offset_km", "float", "restore to nominal + this offset, km", 0.0, ge=-50.0, le=50.0),
        Field("first_burn_delay_s", "float", "delay from the check to the first burn, s", 60.0, ge=0.0),
    )

    def __init__(self, config, context) -> None:
        super().__init__(config, context)
        self._busy_until_ns = np.full(len(context.ids), -1, dtype=np.int64)

    def tracked(self, view: FleetView) -> dict[str, np.ndarray]:
        return {"a_decay_m": view.nominal_mean[:, 0] - view.mean_nonsingular[:, 0]}

    def boxes(self) -> dict[str, float]:
        return {"a_decay_m": self.config.max_decay_m}

    def check(self, view: FleetView) -> Plan:
        mu = view.earth.mu_m3ps2
        a = view.mean_nonsingular[:, 0]
        a_target = view.nominal_mean[:, 0] + self.config.target_offset_m
        due = (view.active & (view.nominal_mean[:, 0] - a >= self.config.max_decay_m)
               & (self._busy_until_ns < view.t_ns) & (view.propellant_kg > 0))
        rows = []
        for k in np.flatnonzero(due):
            n = np.sqrt(mu / a[k] ** 3)
            dv = 0.25 * n * (a_target[k] - a[k])
            t1 = view.t_ns + int(round(self.config.first_burn_delay_s * 1e9))
            t2 = t1 + int(round(np.pi / n * 1e9))
            for t in (t1, t2):
                rows.append({"sat_id": view.ids[k], "t_ns": t, "dv_r_mps": 0.0, "dv_t_mps": dv, "dv_n_mps": 0.0,
                             "kind": "orbit_raise", "policy": self.name})
            self._busy_until_ns[k] = t2
        return Plan(impulses=ImpulseTable.from_rows(rows))

    def get_state(self) -> dict:
        return {"busy_until_ns": self._busy_until_ns.tolist()}

    def set_state(self, state: dict) -> None:
        self._busy_until_ns = np.asarray(state["busy_until_ns"], dtype=np.int64)
