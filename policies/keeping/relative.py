"""Relative station keeping: only the configuration is held; the common mode is left alone.

Baranov (ch. 8.1): in relative keeping the satellites of a shell keep their *relative* positions —
phase spacing within and between planes, and RAAN spacing between planes — while what they do
together (the joint drag decay of a, a launch batch's common offset of a, e, i, node and phase, and
the secular drift all of that implies) is not corrected. Only differential motion costs Δv.

The reference (the nominal slots carried by the shell's common mode, and the drag relative to the
shell's, so that every keeping plan is prograde) is :class:`policies.keeping.common_mode.CommonModeReference`;
the planning is the shared :class:`policies.keeping.planner.KeepingPlanner`'s. This module adds the
decisions of relative keeping: the band of the common mode and the group raises.

**The band.** The common mode is free inside an altitude band ``[h_min, h_max]``: by default centred on
the nominal altitude (``band_around_nominal_km``, ``-15/+15`` km), so the shell flies its nominal
altitude on average and pays the nominal drag; ``altitude_band_km`` gives the band in absolute
altitudes instead. When the shell's mean altitude reaches ``h_min`` the group is raised
(:meth:`RelativePolicy._group_raise`, :mod:`policies.keeping.group_raise`): one Hohmann pair per satellite,
all starting at the same instant (so the configuration stays coherent through the transfer), each taking its
satellite to the raised common mode *plus* the relative semi-major axis that starts its next spacing cycle
(:func:`policies.keeping.group_raise.raise_spacing_offset_m`) — one plan with the share of the raise and the
spacing correction, so no satellite burns against the raise:

- ``common_mode = "free"``: raised back to ``h_max`` (a sawtooth through the band);
- ``common_mode = "floor"``: raised just enough to stay at the floor (``floor_step_km`` above it);
- ``common_mode = "none"``: never raised (missions that tolerate the decay). The summary's
  ``dv_orbit_change_mps`` (Gauss: ``(n/2) (a_end - a_start)``, :mod:`sim.record.accounting`) is then
  minus the Δv worth of the decay, so ``dv_corrected_mps`` is what holding the altitude would have
  cost; ``relative_common_mode`` in ``summary.json`` says how far each shell decayed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.base import PolicyBase
from policies.keeping.common_mode import CommonModeReference
from policies.keeping.group_raise import band_cycles, hohmann_pair_dv_mps, raise_spacing_offset_m
from policies.keeping.model import j2_rate_differences
from policies.keeping.outputs import BoxedOutputs, tracked_deviations
from policies.keeping.planner import KeepingPlanner
from policies.keeping.settings import PLANNER_PARAMS, KeepingBoxes, PlannerSettings
from sim.core.errors import ConfigError
from sim.core.time import NS_PER_S
from sim.engine import FleetView, ImpulseTable, Plan
from sim.io.schema.types import Field
from sim.kernels.elements import wrap_pi

#: Delay from the check that decides a group raise to its first burn, s.
RAISE_DELAY_S = 600.0


@dataclass(frozen=True)
class RelativeConfig(PlannerSettings):
    """The relative policy's keys in SI (field names are the keys' SI twins; ``spacing_box_m`` and
    ``raan_box_rad`` are its :class:`policies.keeping.settings.KeepingBoxes`)."""

    spacing_box_m: float
    raan_box_rad: float | None
    common_mode: str
    altitude_band_m: tuple[float, float] | None
    band_around_nominal_m: tuple[float, float]
    floor_step_m: float


class RelativePolicy(PolicyBase):
    """Hold the configuration (phase and RAAN spacing) of each shell; let the common mode drift.

    ==============  =======================================================================
    Tracks          ``along_track_m`` (phase relative to the configuration), ``raan_rad``
                    (if ``raan_box_deg``), ``common_altitude_m`` (not boxed)
    Plans           prograde differential tangential (and normal) impulses; at the band floor one
                    Hohmann pair per satellite (its share of the raise + its spacing correction)
    Summary         ``relative_common_mode``: per shell the common altitude at the start and end, its
                    change, the Δv worth of that change, the group raises
    ==============  =======================================================================
    """

    name = "relative"
    Config = RelativeConfig
    #: Wider margin than absolute keeping: every burn of a satellite also moves the common mode it is
    #: measured against (by 1/N of its own change), and with prograde-only keeping those steps all go one way,
    #: which the planner's constant reference decay only has on average. Measured on the bundled 24-satellite
    #: shell over a year: with 0.95 the least-drag satellite reached 10.03 km in its 10 km box (one sample), with
    #: 0.90 the largest deviation was 9.83 km (for 1,584 satellites the steps are 66 times smaller).
    SAFETY = 0.90
    PARAMS = (
        Field("spacing_box_km", "float", "half-width on each satellite's phase relative to the configuration, km",
              10.0, gt=0.0),
        Field("raan_box_deg", "float", "half-width on each plane's RAAN relative to the configuration (optional), deg",
              None, gt=0.0),
        Field("common_mode", "str", "'free': raise the group to the band top when it reaches the floor; "
                                     "'floor': hold the group at the floor; 'none': never raise it (the decay is "
                                     "reported)",
              "free", choices=("free", "floor", "none")),
        Field("altitude_band_km", "floats", "[h_min, h_max] band for the common mode in absolute altitudes (overrides "
              "band_around_nominal_km)",
              None, ge=150.0, le=40000.0, length=2),
        Field("band_around_nominal_km", "floats", "[below, above] the nominal altitude: the common mode's band "
              "(centred: the shell flies its nominal altitude on average)",
              [-15.0, 15.0], ge=-1000.0, le=1000.0, length=2),
        Field("floor_step_km", "float", "raise above the floor per restore in 'floor' mode, km", 0.5, gt=0.0),
        *PLANNER_PARAMS,
    )

    def __init__(self, config: RelativeConfig, context) -> None:
        if config.altitude_band_m is not None and not config.altitude_band_m[0] < config.altitude_band_m[1]:
            raise ConfigError("altitude_band_km", f"need h_min < h_max, got {config.altitude_band_m}")
        lo, hi = config.band_around_nominal_m
        if not lo < hi:
            raise ConfigError("band_around_nominal_km", f"need below < above, got {lo / 1e3:g}, {hi / 1e3:g} km")
        super().__init__(config, context)
        self.reference = CommonModeReference(context)
        boxes = KeepingBoxes(along_track_m=config.spacing_box_m, raan_rad=config.raan_box_rad)
        outputs = BoxedOutputs(boxes, self.SAFETY, config.horizon_factor)
        self.planner = KeepingPlanner(self.name, self.reference, outputs, config, context)
        self.n_group_raises = 0
        self._raises: dict[str, int] = {}  # group raises per shell
        self._raise_until_ns: dict[str, int] = {}

    # ------------------------------------------------------------------ tracked deviations
    def tracked(self, view: FleetView) -> dict[str, np.ndarray]:
        ref = self.reference.mean(view)
        out = tracked_deviations(view, ref, self.planner.outputs.boxes, None)
        out["common_altitude_m"] = ref[:, 0] - view.earth.re_m
        return out

    def boxes(self) -> dict[str, float]:
        return self.planner.outputs.boxes.tracked()

    # ------------------------------------------------------------------ planning
    def band(self, nominal_a_m: float, earth) -> tuple[float, float]:
        """The common mode's altitude band ``(h_min, h_max)``, m."""
        if self.config.altitude_band_m is not None:
            return self.config.altitude_band_m
        h = nominal_a_m - earth.re_m
        below, above = self.config.band_around_nominal_m
        return h + below, h + above

    def check(self, view: FleetView) -> Plan:
        ref = self.reference.mean(view)
        shells = self.reference.shells
        rows = []
        raising = np.zeros(len(view.ids), dtype=bool)
        usable = view.active & (view.propellant_kg > 0) & np.all(np.isfinite(view.mean_nonsingular), axis=1)
        for g, sel in self.reference.shell_masks:
            members = np.flatnonzero(sel & usable)
            if members.size == 0:
                continue
            if self._raise_until_ns.get(g, -1) >= view.t_ns:
                raising[sel] = True
                continue
            if self.config.common_mode == "none":
                continue
            h_min, h_max = self.band(float(view.nominal_mean[members[0], 0]), view.earth)
            h_common = float(np.mean(view.mean_nonsingular[members, 0])) - view.earth.re_m
            if h_common <= h_min:
                target = h_max if self.config.common_mode == "free" else h_min + self.config.floor_step_m
                rows += self._group_raise(view, members, g, target - h_common, ref)
                raising[sel] = True
        planned = self.planner.plan(view) if not raising.all() else []
        keep = [r for r in planned if not raising[view.ids.index(r["sat_id"])]]
        # look again as soon as a group raise is over (the keeping of its satellites waited for it)
        recheck = tuple(sorted({t + 60 * NS_PER_S for g, t in self._raise_until_ns.items()
                                if t > view.t_ns and raising[shells == g].any()}))
        return Plan(impulses=ImpulseTable.from_rows(rows + keep), recheck_ns=recheck)

    def _group_raise(self, view: FleetView, members: np.ndarray, group: str, da_m: float,
                     ref: np.ndarray) -> list[dict]:
        """Raise a shell's common mode by ``da_m``: one Hohmann pair per satellite, all starting together.

        Satellite k goes to ``a_c + da + da_k``: the raised common mode plus the relative semi-major axis
        :func:`policies.keeping.group_raise.raise_spacing_offset_m` chooses for its along-track deviation and
        differential drag (its spacing correction), so the raise and the spacing are one plan and nobody burns
        against the raise. A tangential pair acts on the phase as if the whole change were made at its midpoint
        (Clohessy-Wiltshire: the periodic terms of the two burns cancel), which all members share, so the
        configuration is kept through the transfer; the deviation is taken forward to that midpoint.
        """
        earth = view.earth
        mu = earth.mu_m3ps2
        mean, r = view.mean_nonsingular[members], ref[members]
        a_c = float(np.mean(mean[:, 0]))
        n_c = float(np.sqrt(mu / a_c**3))
        same_a = mean.copy()
        same_a[:, 0] = r[:, 0]  # the rate differences of the satellites' e and i alone (a is chosen here)
        d_udot, d_raandot = j2_rate_differences(same_a, r, earth)
        v_j2 = r[:, 0] * (d_udot + np.cos(r[:, 3]) * d_raandot)
        along = r[:, 0] * (wrap_pi(mean[:, 5] - r[:, 5]) + np.cos(r[:, 3]) * wrap_pi(mean[:, 4] - r[:, 4]))
        t_mid_s = RAISE_DELAY_S + 0.5 * np.pi / n_c
        along_mid = along + (v_j2 - 1.5 * n_c * (mean[:, 0] - r[:, 0])) * t_mid_s
        w = self.SAFETY * self.config.spacing_box_m  # the box the keeping plans aim at
        spacing = raise_spacing_offset_m(along_mid, self.reference.drag_t_mps2(view, members, mean), v_j2, n_c, w)
        target = r[:, 0] + da_m + spacing
        dv1, dv2 = hohmann_pair_dv_mps(mean[:, 0], target, mu)
        t0 = view.t_ns + int(RAISE_DELAY_S * NS_PER_S)
        rows = []
        half_ns = np.round(np.pi * np.sqrt((0.5 * (mean[:, 0] + target)) ** 3 / mu) * NS_PER_S).astype(np.int64)
        for j, k in enumerate(members):
            for t, dv in ((t0, dv1[j]), (t0 + int(half_ns[j]), dv2[j])):
                rows.append({"sat_id": view.ids[k], "t_ns": int(t), "dv_t_mps": float(dv), "kind": "group_raise",
                             "policy": self.name})
            self.planner.busy_until_ns[k] = t0 + 3 * int(half_ns[j])
        self._raise_until_ns[group] = t0 + 3 * int(half_ns.max())
        self.n_group_raises += 1
        self._raises[group] = self._raises.get(group, 0) + 1
        self.planner.events.append(("group_raise", f"relative: shell {group} raised by {da_m / 1e3:.2f} km "
                                                   f"({self.config.common_mode} common mode; spacing corrections "
                                                   f"{spacing.min():+.0f}..{spacing.max():+.0f} m)", ""))
        return rows

    def drain_events(self) -> list[tuple[str, str, str]]:
        return self.planner.drain_events()

    @property
    def n_fallbacks(self) -> int:
        """Plans that fell back to the safe pair (``n_fallback_plans`` in the summary)."""
        return self.planner.n_fallbacks

    # ------------------------------------------------------------------ summary
    def summary_extra(self, samples, manoeuvres, duration_s: float) -> dict:
        """``relative_common_mode``: per shell the common mean altitude at the first and last sample (mean over
        the satellites active at both), its change, the Δv worth of the change ``(n/2) da`` per satellite
        (negative: a decay that was not restored; Vallado eq. 9-24 with e = 0) and the group raises."""
        out = {}
        if samples is None or not len(samples) or "mean_a_m" not in samples:
            return {}
        act = samples[samples["status"] == "active"] if "status" in samples else samples
        act = act[np.isfinite(act["mean_a_m"].to_numpy())].sort_values(["sat_id", "t_ns"], kind="stable")
        grouped = act.groupby("sat_id", sort=False)
        first, last = grouped["mean_a_m"].first(), grouped["mean_a_m"].last()
        ids = np.array(self.context.ids)
        mu, re_m = self.context.earth.mu_m3ps2, self.context.earth.re_m
        for g, sel in self.reference.shell_masks:
            sats = [s for s in ids[sel] if s in first.index]
            if not sats:
                continue
            a0, a1 = first.loc[sats].to_numpy(), last.loc[sats].to_numpy()
            worth = 0.5 * np.sqrt(mu / a0**3) * (a1 - a0)
            change_km = float(np.mean(a1 - a0)) / 1e3
            entry = {"common_mode": self.config.common_mode, "satellites": len(sats),
                     "altitude_start_km": float(np.mean(a0) - re_m) / 1e3,
                     "altitude_end_km": float(np.mean(a1) - re_m) / 1e3, "altitude_change_km": change_km,
                     "dv_worth_of_change_per_sat_mps": float(np.mean(worth)),
                     "n_group_raises": self._raises.get(g, 0)}
            entry.update(band_cycles(manoeuvres, sats, duration_s))
            if self.config.common_mode == "none":
                entry["note"] = (f"the common mode was not restored: the shell decayed by {-change_km:.2f} km; "
                                 f"restoring it would cost {-float(np.mean(worth)):.2f} m/s per satellite "
                                 "(minus dv_orbit_change_mps, included in dv_corrected_mps)")
            out[g] = entry
        return {"relative_common_mode": out} if out else {}

    def get_state(self) -> dict:
        out = self.planner.get_state()
        out.update({"n_group_raises": self.n_group_raises, "raises": dict(self._raises),
                    "raise_until_ns": dict(self._raise_until_ns)})
        return out

    def set_state(self, state: dict) -> None:
        self.planner.set_state(state)
        self.n_group_raises = int(state.get("n_group_raises", 0))
        self._raises = {k: int(v) for k, v in state.get("raises", {}).items()}
        self._raise_until_ns = {k: int(v) for k, v in state.get("raise_until_ns", {}).items()}
