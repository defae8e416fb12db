"""Relative station keeping: only the configuration is held; the common mode is left alone.

Baranov (ch. 8.1): in relative keeping the satellites of a shell keep their *relative* positions —
phase spacing within and between planes, and RAAN spacing between planes — while what they do
together (the joint drag decay of a, a launch batch's common offset of a, e, i, node and phase, and
the secular drift all of that implies) is not corrected. Only differential motion costs Δv.

**The common mode** of a shell is the group mean of *all* its satellites' mean elements, taken as
deviations from the nominal slots (:func:`common_mode_deviation`)::

    D_a = <a - a_nom>,  D_e = <e - e_nom> (vector),  D_i = <i - i_nom>,  D_raan = circ<raan - raan_nom>,
    D_alpha,k = circ<(alpha - alpha_nom) + cos i_c (raan - raan_nom)> - cos i_c,k D_raan

(``< >`` the mean over the shell's active satellites, ``circ< >`` its circular mean; the phase term makes
the shell-mean along-track deviation ``a (d alpha + cos i d raan)`` zero). The reference of satellite k
is its nominal slot moved by the J2 rates plus that common deviation, ``ref_k = nom_k(t) + D``: the
nominal configuration offsets (each slot minus the shell's nominal mean) are the per-satellite part,
everything common is in ``D``. Because the reference carries the common a, e and i, the planner's
secular rates (``secular_rates(ref)``, the J2 rate differences ``rates(mean) - rates(ref)`` of
:func:`policies.keeping.model.j2_rate_differences`, the model-to-real time factor) are those of the common
mode itself: a shared inclination bias moves node and phase of every satellite alike and is seen as
zero differential drift (to first order in the spread, not in the bias).

**Differential drag, prograde only.** The forcing of a satellite's deviations is its along-track drag
minus a reference decay a little *below* the least drag of its shell, ``T_k - T_ref < 0`` with
``T_ref = T_max + m (T_max - <T>)`` (:func:`reference_drag_mps2`, :meth:`RelativePolicy.drag_accel`):
every satellite follows a decay slower than the shell's slowest, so every keeping plan raises (no
retrograde half that lowers a low-drag satellite towards the mean only for the group raise to lift it
again), and each plan is that satellite's share of the group's drag make-up plus its spacing
correction. On average every satellite, and so the mean, then decays at ``T_ref``, which is what the
forcing assumes (measured on the 24-satellite shell: the mean's decay rate within 2 % of ``2 T_ref / n``).
The margin ``m`` (:data:`REFERENCE_MARGIN`) gives the least-drag satellite a cycle of its own instead
of leaving it to float on the steps the others' burns make in the mean (with ``m = 0`` and a plan
safety factor of 0.95 it was pushed through the front of its box in a 24-satellite, half-year run). It
changes when the Δv is spent (what is stored in the common mode delays the next group raise), not the
corrected budget. The plane's cross-wind rates stay relative to the shell mean (they have both signs
whatever is done).

**The band.** The common mode is free inside an altitude band ``[h_min, h_max]``: by default centred on
the nominal altitude (``band_around_nominal_km``, ``-15/+15`` km), so the shell flies its nominal
altitude on average and pays the nominal drag; ``altitude_band_km`` gives the band in absolute
altitudes instead. When the shell's mean altitude reaches ``h_min`` the group is raised
(:meth:`RelativePolicy._group_raise`): one Hohmann pair per satellite, all starting at the same
instant (so the configuration stays coherent through the transfer), each taking its satellite to the
raised common mode *plus* the relative semi-major axis that starts its next spacing cycle
(:func:`raise_spacing_offset_m`) — one plan with the share of the raise and the spacing correction,
so no satellite burns against the raise:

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

from policies.base import Param
from policies.keeping.absolute import AbsolutePolicy, reference_mean, wrap
from policies.keeping.burn_windows import check_stations
from policies.keeping.model import drag_along_track_mps2, j2_rate_differences
from sim.core.constants import JULIAN_YEAR_S
from sim.core.errors import ConfigError
from sim.engine import FleetView, ImpulseTable, Plan

NS = 1_000_000_000
#: Delay from the check that decides a group raise to its first burn, s.
RAISE_DELAY_S = 600.0
#: How much less drag than the shell's least the common mode's reference decay has, as a fraction of the mean
#: differential drag ``T_max - <T>`` (:func:`reference_drag_mps2`).
REFERENCE_MARGIN = 1.0
#: The shared keeping planner's keys the relative policy takes over (by name, not by position).
PLANNER_KEYS = ("slots_per_orbit", "window_orbits", "horizon_factor", "lead_orbits", "max_dv_per_burn_mps",
                "min_burn_spacing_s", "no_burn_in_eclipse", "burn_mask_stations_deg")


@dataclass(frozen=True)
class RelativeConfig:
    spacing_box_m: float
    raan_box_rad: float | None
    common_mode: str
    altitude_band_m: tuple[float, float] | None
    band_around_nominal_m: tuple[float, float]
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


# ---------------------------------------------------------------------------------------------- kernels
def circular_mean(angles_rad: np.ndarray, axis: int = 0) -> np.ndarray:
    """Circular mean ``atan2(<sin>, <cos>)`` of angles (rad) along ``axis``."""
    a = np.asarray(angles_rad, dtype=float)
    return np.arctan2(np.mean(np.sin(a), axis=axis), np.mean(np.cos(a), axis=axis))


def common_mode_deviation(mean_nonsingular: np.ndarray, nominal_ns: np.ndarray) -> np.ndarray:
    """The common mode of a shell as a deviation from its nominal slots (6,), mean nonsingular elements.

    Parameters
    ----------
    mean_nonsingular : (k, 6) mean elements ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)`` of the shell's satellites now.
    nominal_ns : (k, 6) their nominal slots now (moved with the J2 rates).

    Returns
    -------
    (6,) ``D = (<da>, <dex>, <dey>, <di>, circ<draan>, circ<dalpha + cos i_c draan> - cos i_c circ<draan>)``,
    with ``i_c = <i>``: ``nominal + D`` is the configuration carried by the common mode (module docstring).
    The phase entry makes the mean along-track deviation ``a (d alpha + cos i_c d raan)`` from it zero.

    Examples
    --------
    >>> nom = np.array([[6.9e6, 0, 0, 0.9, 0.0, 0.0], [6.9e6, 0, 0, 0.9, 2.0, 1.0]])
    >>> d = common_mode_deviation(nom + [100.0, 1e-5, 0.0, 3e-4, 1e-3, -2e-3], nom)
    >>> [round(float(x), 9) for x in d]
    [100.0, 1e-05, 0.0, 0.0003, 0.001, -0.002]
    """
    m, nom = np.asarray(mean_nonsingular, dtype=float), np.asarray(nominal_ns, dtype=float)
    d = m - nom
    d_raan, d_alpha = wrap(d[:, 4]), wrap(d[:, 5])
    i_c = float(np.mean(m[:, 3]))
    raan_c = float(circular_mean(d_raan))
    along_c = float(circular_mean(d_alpha + np.cos(i_c) * d_raan))
    return np.array([np.mean(d[:, 0]), np.mean(d[:, 1]), np.mean(d[:, 2]), np.mean(d[:, 3]), raan_c,
                     along_c - np.cos(i_c) * raan_c])


def raise_spacing_offset_m(along_m, drag_t_mps2, rate_mps, n_radps: float, half_width_m: float) -> np.ndarray:
    """Relative semi-major axis (n,) a raise should leave each satellite with, m (the spacing correction).

    After the raise the along-track deviation from the raised common mode is (Baranov eq. 1-8: the
    Keplerian drift ``-(3/2) n da`` and the constant along-track forcing ``T``)::

        lambda(t) = lambda_0 + (v_J2 - 3/2 n da) t - 3/2 T t^2

    For ``T < 0`` (more drag than the reference) the parabola opens forwards; the longest cycle puts its
    vertex on the back edge ``-W``: ``v_0 = -2 sqrt(3/2 |T| (lambda_0 + W))``, i.e.
    ``da = (v_J2 - v_0) / (3/2 n)`` (the cycle :meth:`policies.keeping.absolute.AbsolutePolicy._cycle_horizon`
    plans). ``T > 0`` is the mirror image; ``T = 0`` stops the drift (``v_0 = 0``).

    Parameters
    ----------
    along_m : (n,) along-track deviation when the raise acts, m (clipped to ``[-W, W]``).
    drag_t_mps2 : (n,) along-track forcing ``T`` relative to the reference, m/s^2.
    rate_mps : (n,) ``v_J2 = r0 (d alpha_dot + cos i d raan_dot)`` of the non-Keplerian secular rate
        differences, m/s.
    n_radps : mean motion of the common mode, rad/s.
    half_width_m : ``W``, the half-width the cycle may use, m.

    Examples
    --------
    >>> float(raise_spacing_offset_m([0.0], [0.0], [0.0], 1.1e-3, 1e4)[0])
    0.0
    >>> bool(raise_spacing_offset_m([0.0], [-1e-8], [0.0], 1.1e-3, 1e4)[0] > 0)  # more drag: start high
    True
    """
    lam = np.clip(np.asarray(along_m, dtype=float), -half_width_m, half_width_m)
    t = np.asarray(drag_t_mps2, dtype=float)
    c = 1.5 * np.abs(t)
    v0 = np.where(t < 0, -2.0 * np.sqrt(c * (lam + half_width_m)), 2.0 * np.sqrt(c * (half_width_m - lam)))
    v0 = np.where(t == 0, 0.0, v0)
    return (np.asarray(rate_mps, dtype=float) - v0) / (1.5 * n_radps)


def reference_drag_mps2(drag_t_mps2: np.ndarray) -> float:
    """Along-track drag ``T_ref`` the common mode is taken to decay with, m/s^2 (``T`` < 0), from a shell's (k,).

    ``T_ref = T_max + REFERENCE_MARGIN (T_max - <T>)``: a little less drag than the shell's least (``T_max``).
    Against it every satellite decays, so every keeping plan is prograde, and every satellite, the least-drag
    one included, has a parabolic cycle of its own (curvature ``3 |T_k - T_ref| >= 3 REFERENCE_MARGIN
    (T_max - <T>)``) rather than floating on the fluctuations of the mean. Prograde burns are either drag
    make-up or energy stored in the common mode (which delays the next group raise), so the margin changes
    when the Δv is spent, not the corrected budget. ``nan`` for an empty shell.
    """
    t = np.asarray(drag_t_mps2, dtype=float)
    t = t[np.isfinite(t)]
    if t.size == 0:
        return float("nan")
    t_max = float(np.max(t))
    return t_max + REFERENCE_MARGIN * (t_max - float(np.mean(t)))


def hohmann_pair_dv_mps(r1_m, r2_m, mu_m3ps2: float) -> tuple[np.ndarray, np.ndarray]:
    """Tangential Δv (n,) of the two burns of a Hohmann transfer between circular radii, m/s (signed).

    ``dv_1 = v_1 (sqrt(2 r_2 / (r_1 + r_2)) - 1)``, ``dv_2 = v_2 (1 - sqrt(2 r_1 / (r_1 + r_2)))``
    (Vallado, *Fundamentals of Astrodynamics*, 4th ed., sec. 6.3.1, the Hohmann transfer); to first order in
    ``da = r_2 - r_1`` each is ``(n/4) da``.

    Examples
    --------
    >>> dv1, dv2 = hohmann_pair_dv_mps([6.9e6], [6.91e6], 3.986004418e14)
    >>> n = (3.986004418e14 / 6.905e6**3) ** 0.5
    >>> bool(abs(dv1[0] + dv2[0] - n / 2 * 1e4) < 1e-3)
    True
    """
    r1, r2 = np.asarray(r1_m, dtype=float), np.asarray(r2_m, dtype=float)
    s = r1 + r2
    dv1 = np.sqrt(mu_m3ps2 / r1) * (np.sqrt(2.0 * r2 / s) - 1.0)
    dv2 = np.sqrt(mu_m3ps2 / r2) * (1.0 - np.sqrt(2.0 * r1 / s))
    return dv1, dv2


def band_cycles(manoeuvres, sat_ids, duration_s: float) -> dict:
    """The long-run keeping rate of a shell measured over its whole band cycles.

    A band cycle runs from the start of one group raise to the start of the next (the shell descends through
    the whole band and is raised once); the Δv the shell's satellites spend in it, per satellite, divided by
    its length, is the rate of a policy with a band that does not depend on where the window ends (the
    cycle's start and end states are the same: the top of the band). Raises are the executed
    ``group_raise`` rows; burns closer than a day belong to one raise.

    Returns ``{"band_cycles_complete": k, "dv_per_band_cycle_per_sat_mps": [...], "band_cycle_days": [...],
    "dv_per_sat_per_year_over_band_cycles_mps": rate or None}`` (None with fewer than two raises).
    """

    empty = {"band_cycles_complete": 0, "dv_per_band_cycle_per_sat_mps": [], "band_cycle_days": [],
             "dv_per_sat_per_year_over_band_cycles_mps": None}
    if manoeuvres is None or not len(manoeuvres) or not len(sat_ids):
        return empty
    m = manoeuvres[manoeuvres["sat_id"].isin(list(sat_ids))]
    if "status" in m:
        m = m[m["status"] == "executed"]
    t_raise = np.sort(m.loc[m["kind"] == "group_raise", "t_ns"].to_numpy(dtype=np.int64))
    if t_raise.size == 0:
        return empty
    starts = t_raise[np.r_[True, np.diff(t_raise) > 86_400 * NS]]
    if starts.size < 2:
        return empty
    t = m["t_ns"].to_numpy(dtype=np.int64)
    dv = m["dv_mps"].to_numpy(dtype=float)
    per_cycle = [float(dv[(t >= t0) & (t < t1)].sum()) / len(sat_ids) for t0, t1 in zip(starts[:-1], starts[1:],
                                                                                         strict=True)]
    days = [float(t1 - t0) / NS / 86400.0 for t0, t1 in zip(starts[:-1], starts[1:], strict=True)]
    rate = sum(per_cycle) / (sum(days) * 86400.0 / JULIAN_YEAR_S)
    return {"band_cycles_complete": len(days), "dv_per_band_cycle_per_sat_mps": per_cycle, "band_cycle_days": days,
            "dv_per_sat_per_year_over_band_cycles_mps": rate}


def _group_keys(nominal: np.ndarray) -> np.ndarray:
    """Shell label of each satellite: same nominal mean a (to 1 m) and inclination (to 1e-6 rad)."""
    return np.array([f"{round(a)}:{round(i, 6)}" for a, i in nominal[:, [0, 3]]])


# ---------------------------------------------------------------------------------------------- policy
class RelativePolicy(AbsolutePolicy):
    """Hold the configuration (phase and RAAN spacing) of each shell; let the common mode drift.

    ==============  =======================================================================
    Tracks          ``along_track_dev_m`` (phase relative to the configuration), ``raan_dev_rad``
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
        Param("spacing_box_km", 10.0, "half-width on each satellite's phase relative to the configuration, km",
              lo=0.0, lo_open=True),
        Param("raan_box_deg", None, "half-width on each plane's RAAN relative to the configuration (optional), deg",
              lo=0.0, lo_open=True),
        Param("common_mode", "free", "'free': raise the group to the band top when it reaches the floor; "
                                     "'floor': hold the group at the floor; 'none': never raise it (the decay is "
                                     "reported)", kind="str", choices=("free", "floor", "none")),
        Param("altitude_band_km", None, "[h_min, h_max] band for the common mode in absolute altitudes (overrides "
              "band_around_nominal_km)", kind="floats", length=2, lo=150.0, hi=40000.0),
        Param("band_around_nominal_km", [-15.0, 15.0], "[below, above] the nominal altitude: the common mode's band "
              "(centred: the shell flies its nominal altitude on average)", kind="floats", length=2, lo=-1000.0,
              hi=1000.0),
        Param("floor_step_km", 0.5, "raise above the floor per restore in 'floor' mode, km", lo=0.0, lo_open=True),
        *(p for p in AbsolutePolicy.PARAMS if p.key in PLANNER_KEYS),
    )

    def __init__(self, config: RelativeConfig, context) -> None:
        if config.altitude_band_m is not None and not config.altitude_band_m[0] < config.altitude_band_m[1]:
            raise ConfigError("altitude_band_km", f"need h_min < h_max, got {config.altitude_band_m}")
        lo, hi = config.band_around_nominal_m
        if not lo < hi:
            raise ConfigError("band_around_nominal_km", f"need below < above, got {lo / 1e3:g}, {hi / 1e3:g} km")
        super().__init__(config, context)
        self.groups = _group_keys(np.asarray(context.nominal_mean, dtype=float))
        self._group_masks = [(g, self.groups == g) for g in dict.fromkeys(self.groups)]  # order of appearance
        self.n_group_raises = 0
        self._raises: dict[str, int] = {}  # group raises per shell
        self._raise_until_ns: dict[str, int] = {}

    # ------------------------------------------------------------------ configuration reference
    def references(self, view: FleetView) -> np.ndarray:
        """Nominal slots carried by each shell's common mode, ``nom_k(t) + D`` (:func:`common_mode_deviation`)."""
        nominal = reference_mean(view.nominal_mean, view.t_s, view.earth)
        ref = nominal.copy()
        m = view.mean_nonsingular
        ok = view.active & np.all(np.isfinite(m), axis=1)
        for _g, sel in self._group_masks:
            members = sel & ok
            if not np.any(members):
                continue
            d = common_mode_deviation(m[members], nominal[members])
            ref[sel] += d  # a shell's slots share a and i (:func:`_group_keys`): one cos i_c for all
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

    def _all_drag(self, view: FleetView) -> np.ndarray:
        """Along-track drag (n,) of every satellite at its mean elements (nominal where unknown), m/s^2."""
        mean = np.where(np.isfinite(view.mean_nonsingular), view.mean_nonsingular, view.nominal_mean)
        return drag_along_track_mps2(mean, view.cd_area_m2 / view.mass_kg, self.context.atmosphere, view.earth,
                                     view.t_s)

    def drag_accel(self, view: FleetView, idx: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """Differential along-track drag (n,) against the shell's reference decay, m/s^2 (all < 0 with a spread).

        ``T_k - T_ref`` with ``T_ref = T_max + REFERENCE_MARGIN (T_max - <T>)``, ``T_max`` the least drag of
        the shell (:func:`reference_drag_mps2`).
        """
        all_t = self._all_drag(view)
        ref = {g: reference_drag_mps2(all_t[sel & view.active]) for g, sel in self._group_masks}
        out = all_t[idx] - np.array([ref[g] for g in self.groups[idx]])
        return np.where(np.isfinite(out), np.minimum(out, 0.0), 0.0)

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
        """The common mode's altitude band ``(h_min, h_max)``, m."""
        if self.config.altitude_band_m is not None:
            return self.config.altitude_band_m
        h = nominal_a_m - earth.re_m
        below, above = self.config.band_around_nominal_m
        return h + below, h + above

    def check(self, view: FleetView) -> Plan:
        ref = self.references(view)
        rows = []
        raising = np.zeros(len(view.ids), dtype=bool)
        usable = view.active & (view.propellant_kg > 0) & np.all(np.isfinite(view.mean_nonsingular), axis=1)
        for g, sel in self._group_masks:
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
        plan = super().check(view) if not raising.all() else Plan()
        keep = [r for r in plan.impulses.rows() if not raising[view.ids.index(r["sat_id"])]]
        # look again as soon as a group raise is over (the keeping of its satellites waited for it)
        recheck = tuple(sorted({t + 60 * NS for g, t in self._raise_until_ns.items()
                                if t > view.t_ns and raising[self.groups == g].any()}))
        return Plan(impulses=ImpulseTable.from_rows(rows + keep), recheck_ns=recheck)

    def _group_raise(self, view: FleetView, members: np.ndarray, group: str, da_m: float,
                     ref: np.ndarray) -> list[dict]:
        """Raise a shell's common mode by ``da_m``: one Hohmann pair per satellite, all starting together.

        Satellite k goes to ``a_c + da + da_k``: the raised common mode plus the relative semi-major axis
        :func:`raise_spacing_offset_m` chooses for its along-track deviation and differential drag (its
        spacing correction), so the raise and the spacing are one plan and nobody burns against the raise.
        A tangential pair acts on the phase as if the whole change were made at its midpoint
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
        along = r[:, 0] * (wrap(mean[:, 5] - r[:, 5]) + np.cos(r[:, 3]) * wrap(mean[:, 4] - r[:, 4]))
        t_mid_s = RAISE_DELAY_S + 0.5 * np.pi / n_c
        along_mid = along + (v_j2 - 1.5 * n_c * (mean[:, 0] - r[:, 0])) * t_mid_s
        w = self.SAFETY * self.config.spacing_box_m  # the box the keeping plans aim at
        spacing = raise_spacing_offset_m(along_mid, self.drag_accel(view, members, mean), v_j2, n_c, w)
        target = r[:, 0] + da_m + spacing
        dv1, dv2 = hohmann_pair_dv_mps(mean[:, 0], target, mu)
        t0 = view.t_ns + int(RAISE_DELAY_S * NS)
        rows = []
        half_ns = np.round(np.pi * np.sqrt((0.5 * (mean[:, 0] + target)) ** 3 / mu) * NS).astype(np.int64)
        for j, k in enumerate(members):
            for t, dv in ((t0, dv1[j]), (t0 + int(half_ns[j]), dv2[j])):
                rows.append({"sat_id": view.ids[k], "t_ns": int(t), "dv_t_mps": float(dv), "kind": "group_raise",
                             "policy": self.name})
            self._busy_until_ns[k] = t0 + 3 * int(half_ns[j])
        self._raise_until_ns[group] = t0 + 3 * int(half_ns.max())
        self.n_group_raises += 1
        self._raises[group] = self._raises.get(group, 0) + 1
        self._events.append(("group_raise", f"relative: shell {group} raised by {da_m / 1e3:.2f} km "
                                            f"({self.config.common_mode} common mode; spacing corrections "
                                            f"{spacing.min():+.0f}..{spacing.max():+.0f} m)", ""))
        return rows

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
        for g, sel in self._group_masks:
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
        out = super().get_state()
        out.update({"n_group_raises": self.n_group_raises, "raises": dict(self._raises),
                    "raise_until_ns": dict(self._raise_until_ns)})
        return out

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.n_group_raises = int(state.get("n_group_raises", 0))
        self._raises = {k: int(v) for k, v in state.get("raises", {}).items()}
        self._raise_until_ns = {k: int(v) for k, v in state.get("raise_until_ns", {}).items()}
