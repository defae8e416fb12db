"""Relative station keeping: only the configuration is held; the common mode is left alone.

Baranov (ch. 8.1): in relative keeping the satellites of a shell keep their *relative* positions —
phase spacing within and between planes, and RAAN spacing between planes — while what they do
together (the joint drag decay of a, the joint nodal drift) is not corrected. It is cheaper because
the part of the drag that acts on every satellite alike costs nothing; only the spread of ballistic
coefficients and the injection errors (differential effects) need burns.

The reference of satellite k is its nominal slot carried by the shell's *common mode*: mean
semi-major axis of the shell, and the shell-average phase and RAAN offsets from nominal
(:meth:`RelativePolicy.references`). Deviations from it are planned exactly like absolute keeping
(:class:`policies.absolute.AbsolutePolicy`), with the *differential* along-track drag
``T_k - mean(T)`` as the forcing.

The common mode is free inside an altitude band ``[h_min, h_max]`` (``altitude_band_km``). When the
shell's mean altitude reaches ``h_min`` the whole group is raised together by tangential pairs
(same dv for every satellite, so the configuration is kept):

- ``common_mode = "free"``: raised back to ``h_max`` (a sawtooth through the band);
- ``common_mode = "floor"``: raised just enough to stay at the floor (``floor_step_km`` above it),
  i.e. drag make-up at the floor altitude once it is reached.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.absolute import AbsolutePolicy, reference_mean, wrap
from policies.base import Param
from policies.burn_windows import check_stations
from policies.keeping import drag_along_track_mps2
from sim.fleet import FleetView
from sim.manoeuvres import ImpulseTable, Plan

NS = 1_000_000_000


@dataclass(frozen=True)
class RelativeConfig:
    spacing_box_m: float
    raan_box_rad: float | None
    common_mode: str
    altitude_band_m: tuple[float, float] | None
    floor_step_m: float
    slots_per_orbit: int
    window_orbits: int
    horizon_factor: float
    lead_orbits: float
    max_dv_per_burn_mps: float
    min_burn_spacing_s: float
    no_burn_in_eclipse: bool
    burn_mask_stations_rad: tuple[tuple[float, float, float], ...] | None

    def __post_init__(self) -> None:
        check_stations(self.burn_mask_stations_rad)

    # the names the shared planner reads
    @property
    def along_track_box_m(self) -> float:
        return self.spacing_box_m

    @property
    def raan_window_rad(self) -> float | None:
        return self.raan_box_rad

    sma_window_m = None
    ecc_window = None
    incl_window_rad = None
    ltan_window_s = None
    ground_track_tube_m = None


def _group_keys(nominal: np.ndarray) -> np.ndarray:
    """Shell label of each satellite: same nominal mean a (to 1 m) and inclination (to 1e-6 rad)."""
    return np.array([f"{round(a)}:{round(i, 6)}" for a, i in nominal[:, [0, 3]]])


class RelativePolicy(AbsolutePolicy):
    """Hold the configuration (phase and RAAN spacing) of each shell; let the common mode drift.

    ==============  =======================================================================
    Tracks          ``along_track_dev_m`` (phase relative to the configuration), ``raan_dev_rad``
                    (if ``raan_box_deg``), ``common_altitude_m`` (not boxed)
    Plans           differential tangential (and normal) impulses; group raises at the band floor
    ==============  =======================================================================
    """

    name = "relative"
    Config = RelativeConfig
    #: Wider margin than absolute keeping: every burn of a satellite also moves the common mode it is
    #: measured against (by 1/N of its own change).
    SAFETY = 0.95
    PARAMS = (
        Param("spacing_box_km", 10.0, "half-width on each satellite's phase relative to the configuration, km",
              lo=0.0, lo_open=True),
        Param("raan_box_deg", None, "half-width on each plane's RAAN relative to the configuration (optional), deg",
              lo=0.0, lo_open=True),
        Param("common_mode", "free", "'free': raise the group to the band top when it reaches the floor; "
                                     "'floor': hold the group at the floor", kind="str", choices=("free", "floor")),
        Param("altitude_band_km", None, "[h_min, h_max] band for the common mode (default: nominal -20/+10 km)",
              kind="floats", length=2, lo=150.0, hi=40000.0),
        Param("floor_step_km", 0.5, "raise above the floor per restore in 'floor' mode, km", lo=0.0, lo_open=True),
        *AbsolutePolicy.PARAMS[7:],
    )

    def __init__(self, config: RelativeConfig, context) -> None:
        if config.altitude_band_m is not None and not config.altitude_band_m[0] < config.altitude_band_m[1]:
            from sim.errors import ConfigError

            raise ConfigError("altitude_band_km", f"need h_min < h_max, got {config.altitude_band_m}")
        super().__init__(config, context)
        self.groups = _group_keys(context.nominal_mean)
        self.n_group_raises = 0
        self._raise_until_ns: dict[str, int] = {}

    # ------------------------------------------------------------------ configuration reference
    def references(self, view: FleetView) -> np.ndarray:
        """Nominal slots carried by each shell's common mode (mean a, mean phase and RAAN offsets)."""
        nominal = reference_mean(view.nominal_mean, view.t_s, view.earth)
        ref = nominal.copy()
        m = view.mean_ns
        ok = view.active & np.all(np.isfinite(m), axis=1)
        for g in np.unique(self.groups):
            members = (self.groups == g) & ok
            if not np.any(members):
                continue
            sel = self.groups == g
            d_alpha = wrap(m[members, 5] - nominal[members, 5])
            d_raan = wrap(m[members, 4] - nominal[members, 4])
            ref[sel, 0] = np.mean(m[members, 0])
            ref[sel, 4] = nominal[sel, 4] + _circular_mean(d_raan)
            ref[sel, 5] = nominal[sel, 5] + _circular_mean(d_alpha + np.cos(nominal[members, 3]) * d_raan) \
                - np.cos(nominal[sel, 3]) * _circular_mean(d_raan)
        return ref

    def tracked(self, view: FleetView) -> dict[str, np.ndarray]:
        out = super().tracked(view)
        ref = self.references(view)
        out["common_altitude_m"] = ref[:, 0] - view.earth.re_m
        return out

    def boxes(self) -> dict[str, float]:
        out = {"along_track_dev_m": self.config.spacing_box_m}
        if self.config.raan_box_rad is not None:
            out["raan_dev_rad"] = self.config.raan_box_rad
        return out

    def drag_accel(self, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """Differential along-track drag: each satellite's minus its shell's mean."""
        all_t = drag_along_track_mps2(np.where(np.isfinite(view.mean_ns), view.mean_ns, view.nominal_mean),
                                      view.cd_area_m2 / view.mass_kg, self.context.atmosphere, view.earth, view.t_s)
        means = {g: float(np.mean(all_t[(self.groups == g) & view.active])) for g in np.unique(self.groups[idx])}
        return all_t[idx] - np.array([means[g] for g in self.groups[idx]])

    def plane_drag_rates(self, view: FleetView, idx: np.ndarray, mean: np.ndarray):
        """Differential plane rates: the cross-wind turns every plane of a shell alike (common mode)."""
        d_i, d_raan = super().plane_drag_rates(view, idx, mean)
        out_i, out_raan = d_i.copy(), d_raan.copy()
        for g in np.unique(self.groups[idx]):
            sel = self.groups[idx] == g
            out_i[sel] -= np.mean(d_i[sel])
            out_raan[sel] -= np.mean(d_raan[sel])
        return out_i, out_raan

    # ------------------------------------------------------------------ planning
    def band(self, nominal_a_m: float, earth) -> tuple[float, float]:
        if self.config.altitude_band_m is not None:
            return self.config.altitude_band_m
        h = nominal_a_m - earth.re_m
        return h - 20e3, h + 10e3

    def check(self, view: FleetView) -> Plan:
        ref = self.references(view)
        rows = []
        raising = np.zeros(len(view.ids), dtype=bool)
        for g in np.unique(self.groups):
            members = np.flatnonzero((self.groups == g) & view.active)
            if members.size == 0 or self._raise_until_ns.get(g, -1) >= view.t_ns:
                raising[self.groups == g] = True
                continue
            h_min, h_max = self.band(float(view.nominal_mean[members[0], 0]), view.earth)
            h_common = float(ref[members[0], 0]) - view.earth.re_m
            if h_common <= h_min:
                target = h_max if self.config.common_mode == "free" else h_min + self.config.floor_step_m
                rows += self._group_raise(view, members, g, target - h_common)
                raising[self.groups == g] = True
        plan = super().check(view) if not raising.all() else Plan()
        keep = [r for r in plan.impulses.rows() if not raising[view.ids.index(r["sat_id"])]]
        # look again as soon as a group raise is over (the keeping of its satellites waited for it)
        recheck = tuple(sorted({t + 60 * NS for g, t in self._raise_until_ns.items()
                                if t > view.t_ns and raising[self.groups == g].any()}))
        return Plan(impulses=ImpulseTable.from_rows(rows + keep), recheck_ns=recheck)

    def _group_raise(self, view: FleetView, members: np.ndarray, group: str, da_m: float) -> list[dict]:
        """Raise every satellite of a group by ``da_m`` with a tangential pair (Hohmann; e unchanged)."""
        mu = view.earth.mu_m3ps2
        a = view.mean_ns[members, 0]
        n = np.sqrt(mu / a**3)
        t0 = view.t_ns + int(600 * NS)
        rows = []
        for j, k in enumerate(members):
            dv = 0.25 * n[j] * da_m
            half = int(round(np.pi / n[j] * NS))
            for t in (t0, t0 + half):
                rows.append({"sat_id": view.ids[k], "t_ns": t, "dv_t_mps": float(dv), "kind": "group_raise",
                             "policy": self.name})
            self._busy_until_ns[k] = t0 + 3 * half
        self._raise_until_ns[group] = t0 + 3 * int(round(np.pi / n.min() * NS))
        self.n_group_raises += 1
        self._events.append(("group_raise", f"relative: shell {group} raised by {da_m / 1e3:.2f} km "
                                            f"({self.config.common_mode} common mode)", ""))
        return rows

    def get_state(self) -> dict:
        out = super().get_state()
        out.update({"n_group_raises": self.n_group_raises, "raise_until_ns": dict(self._raise_until_ns)})
        return out

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.n_group_raises = int(state.get("n_group_raises", 0))
        self._raise_until_ns = {k: int(v) for k, v in state.get("raise_until_ns", {}).items()}


def _circular_mean(angles: np.ndarray) -> float:
    return float(np.arctan2(np.mean(np.sin(angles)), np.mean(np.cos(angles))))
