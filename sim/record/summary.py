"""``summary.json``: the headline numbers of a run, from the fleet's final state and the tables.

Per satellite: total dv, manoeuvre count, the along-track drag impulse it experienced
(``drag_dv_mps`` = integral of ``|a_drag . t_hat| dt``, the physical floor of drag make-up), propellant
used, the largest along-track deviation after acquisition and the fraction of samples after acquisition
with every tracked deviation inside its box. *Acquisition* is the first sample at which all tracked
deviations of that satellite are inside their boxes.

Its life (:func:`satellite_life`): how long it was alive in the run (``alive_days``: until it re-entered or
failed, else the whole run), whether and when it re-entered (``reentered``, ``reentered_day``) and ran out
of propellant (``propellant_exhausted``, ``propellant_exhausted_day``: :mod:`sim.engine.burns` says when a
satellite runs dry) and for how long it then drifted freely (``free_drift_days``). The box statistics count
only the samples taken while it was alive, and a satellite that re-entered left its box by falling: every
sample time of the run after its reentry (at least one) counts as outside the box, so its
``time_in_box_fraction`` is over the run from its acquisition, never 1 (its ``max_abs_<dev>`` are over the
samples of its life; the fall after the last one is not in them). Times are days since the epoch.

Energy-honest accounting (:mod:`sim.record.accounting` has the equations and references): per satellite
``dv_orbit_change_mps`` is the Δv worth of the change of the mean elements between its first and last
active sample, ``(n/2)(a_end - a_start)`` plus, for what the policy tracks, ``(v/2)(|de_start| - |de_end|)``
and ``v (|dp_start| - |dp_end|)``; ``dv_corrected_mps = dv_total_mps - dv_orbit_change_mps`` does not
depend on where the run stops. ``drag_floor_nominal_mps`` is King-Hele's drag impulse of the nominal
circular orbit (slot's mean a and i, initial mass), independent of the flown trajectory.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from sim.core.constants import DAY_S, JULIAN_YEAR_S, EarthModel
from sim.core.time import NS_PER_S as NS
from sim.engine import REENTERED
from sim.record import accounting as acc


def box_statistics(samples: pd.DataFrame, boxes: dict[str, float], reentered=frozenset()) -> pd.DataFrame:
    """Per satellite: ``acquired_t_ns``, ``time_in_box_fraction`` and ``max_abs_<dev>`` after acquisition, over
    its active samples; for the satellites in ``reentered`` (ids) every sample after the reentry (at least one)
    counts as outside the box (in the fraction, not in the maxima).

    Vectorised over the whole table (one pass, rows grouped by satellite in time order): a per-satellite loop
    cost about 1 ms a satellite, 12 s for a 10,000-satellite run.
    """
    cols = [f"dev_{k}" for k in boxes if f"dev_{k}" in samples]
    if not len(samples):
        return pd.DataFrame()
    codes, ids = pd.factorize(samples["sat_id"], sort=False)  # ids in order of first appearance
    n = len(ids)
    status = samples["status"].to_numpy() if "status" in samples else None
    active = np.ones(len(samples), dtype=bool) if status is None else status == "active"
    fallen = np.ones(n, dtype=np.int64)
    if status is not None:
        fallen = np.maximum(np.bincount(codes[status == "reentered"], minlength=n), 1)
    order = np.flatnonzero(active)
    order = order[np.argsort(codes[order], kind="stable")]  # active rows, by satellite, in time order
    code = codes[order]
    n_active = np.bincount(code, minlength=n)
    start = np.concatenate([[0], np.cumsum(n_active)[:-1]])
    pos = np.arange(order.size) - start[code]  # index of each row within its satellite's active rows
    inside = np.ones(order.size, dtype=bool)
    dev = {}
    for c in cols:
        dev[c] = np.abs(samples[c].to_numpy(dtype=float)[order])
        with np.errstate(invalid="ignore"):
            inside &= dev[c] <= boxes[c[4:]] * (1 + 1e-9)
    first = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(first, code[inside], pos[inside])
    acquired = first < np.iinfo(np.int64).max
    after = pos >= np.where(acquired, first, 0)[code]  # from acquisition on (every row if never acquired)
    peak = {}
    for c in cols:
        peak[c] = np.full(n, np.nan)
        np.fmax.at(peak[c], code[after], dev[c][after])
    extra = np.where(np.isin(ids, list(reentered)), fallen, 0)
    tib = np.bincount(code[inside], minlength=n) / np.maximum(n_active - np.where(acquired, first, 0) + extra, 1)
    t_first = samples["t_ns"].to_numpy()[order][np.minimum(start + np.where(acquired, first, 0), order.size - 1)]
    rows = []
    for k, sid in enumerate(ids):
        row = {"sat_id": sid}
        if not cols or n_active[k] == 0:
            row.update({"acquired_t_ns": None, "time_in_box_fraction": None})
            row.update({"max_abs_" + c: None for c in cols})
        else:
            row.update({"acquired_t_ns": int(t_first[k]) if acquired[k] else None,
                        "time_in_box_fraction": float(tib[k]) if acquired[k] else 0.0})
            row.update({"max_abs_" + c: float(peak[c][k]) for c in cols})
        rows.append(row)
    return pd.DataFrame(rows)


def orbit_change(samples: pd.DataFrame, ids, earth: EarthModel) -> pd.DataFrame:
    """Per satellite (index ``sat_id``, rows in ``ids`` order) from its first and last active sample.

    Columns: ``dv_a_mps``, ``dv_e_mps``, ``dv_plane_mps``, ``dv_orbit_change_mps`` (their sum, signed, m/s),
    ``mean_altitude_end_km`` and ``mean_altitude_avg_km`` (mean a - R_e at the last sample and its average
    over the active samples, km). The eccentricity term needs ``dev_ex``/``dev_ey``; the plane term
    uses ``dev_i_rad``, ``dev_raan_rad`` or ``dev_ltan_s`` (node angle ``2 pi / 86400`` rad/s),
    whichever the policy tracks. A satellite without active samples gets zeros and NaN altitudes.
    """
    cols = ("dv_a_mps", "dv_e_mps", "dv_plane_mps", "dv_orbit_change_mps", "mean_altitude_end_km",
            "mean_altitude_avg_km")
    out = pd.DataFrame(0.0, index=pd.Index(list(ids), name="sat_id"), columns=list(cols))
    out[["mean_altitude_end_km", "mean_altitude_avg_km"]] = np.nan
    if not len(samples) or "mean_a_m" not in samples:
        return out
    act = samples[samples["status"] == "active"] if "status" in samples else samples
    act = act[np.isfinite(act["mean_a_m"].to_numpy())].sort_values(["sat_id", "t_ns"], kind="stable")
    if act.empty:
        return out
    grouped = act.groupby("sat_id", sort=False)
    first, last = grouped.head(1).set_index("sat_id"), grouped.tail(1).set_index("sat_id")
    sids = [s for s in out.index if s in first.index]
    first, last = first.loc[sids], last.loc[sids]
    mu = earth.mu_m3ps2
    a0 = first["mean_a_m"].to_numpy()
    dv_a = acc.dv_semi_major_axis_mps(a0, last["mean_a_m"].to_numpy(), mu)
    dv_e = np.zeros(len(sids))
    if "dev_ex" in act and "dev_ey" in act:
        de = [np.nan_to_num(t[["dev_ex", "dev_ey"]].to_numpy()) for t in (first, last)]
        dv_e = acc.dv_eccentricity_mps(a0, de[0], de[1], mu)
    dv_p = np.zeros(len(sids))
    has_i, has_node = "dev_i_rad" in act, ("dev_raan_rad" in act or "dev_ltan_s" in act)
    if has_i or has_node:
        dp = []
        for t in (first, last):
            di = np.nan_to_num(t["dev_i_rad"].to_numpy()) if has_i else np.zeros(len(sids))
            if "dev_raan_rad" in act:
                dn = np.nan_to_num(t["dev_raan_rad"].to_numpy())
            elif "dev_ltan_s" in act:
                dn = np.nan_to_num(t["dev_ltan_s"].to_numpy()) * acc.LTAN_TO_NODE_RADPS
            else:
                dn = np.zeros(len(sids))
            dp.append(acc.plane_deviation_rad(di, dn, t["mean_i_rad"].to_numpy()))
        dv_p = acc.dv_plane_mps(a0, dp[0], dp[1], mu)
    out.loc[sids, "dv_a_mps"] = dv_a
    out.loc[sids, "dv_e_mps"] = dv_e
    out.loc[sids, "dv_plane_mps"] = dv_p
    out.loc[sids, "dv_orbit_change_mps"] = dv_a + dv_e + dv_p
    out.loc[sids, "mean_altitude_end_km"] = (last["mean_a_m"].to_numpy() - earth.re_m) / 1e3
    avg = _time_average(grouped, "mean_a_m")
    out.loc[sids, "mean_altitude_avg_km"] = (avg.loc[sids].to_numpy() - earth.re_m) / 1e3
    return out


def _time_average(grouped, col: str) -> pd.Series:
    """Trapezoidal time average of ``col`` per group (the plain value for a single sample)."""
    def one(g: pd.DataFrame) -> float:
        t, y = g["t_ns"].to_numpy(dtype=float), g[col].to_numpy(dtype=float)
        return float(y[0]) if len(t) < 2 or t[-1] == t[0] else float(np.trapezoid(y, t) / (t[-1] - t[0]))
    return pd.Series({sid: one(g) for sid, g in grouped})


def nominal_drag_floor(fleet, initial_mass_kg: np.ndarray, atmosphere, earth: EarthModel,
                       duration_s: float) -> np.ndarray:
    """(n,) drag floor at each slot's nominal mean a and i with the initial mass (m/s; zeros without drag).

    See :func:`sim.record.accounting.drag_floor_nominal_mps`; the span is the run's duration, the height is
    taken above the sphere or the ellipsoid as ``earth.earth_shape`` says (as in the flown dynamics).
    """
    n = len(fleet.ids)
    if atmosphere is None or n == 0 or duration_s <= 0:
        return np.zeros(n)
    nom = np.asarray(fleet.nominal_mean, dtype=float)
    b = np.asarray(fleet.cd_area_m2, dtype=float) / np.asarray(initial_mass_kg, dtype=float)
    flattening = earth.flattening if earth.earth_shape == "ellipsoid" else 0.0  # the height the dynamics use
    return acc.drag_floor_nominal_mps(nom[:, 0], nom[:, 3], b, duration_s, atmosphere.density_kgpm3,
                                      mu_m3ps2=earth.mu_m3ps2, re_m=earth.re_m, flattening=flattening,
                                      rotation_radps=earth.rotation_radps)


def satellite_life(fleet, k: int, duration_s: float) -> dict:
    """Satellite ``k``'s life in the run (module docstring): ``alive_days``, ``reentered``, ``reentered_day``,
    ``propellant_exhausted``, ``propellant_exhausted_day``, ``free_drift_days`` (days; None: did not happen)."""
    retired = int(fleet.retired_ns[k])
    end_s = retired / NS if retired >= 0 else duration_s
    reentered = bool(fleet.status[k] == REENTERED)
    dry_ns = int(fleet.exhausted_ns[k])
    dry_s = dry_ns / NS if dry_ns >= 0 else None
    return {"reentered": reentered, "reentered_day": end_s / DAY_S if reentered else None,
            "propellant_exhausted": dry_s is not None,
            "propellant_exhausted_day": None if dry_s is None else dry_s / DAY_S,
            "alive_days": end_s / DAY_S,
            "free_drift_days": 0.0 if dry_s is None else max(end_s - dry_s, 0.0) / DAY_S}


def build_summary(*, scenario_name: str, policy_name: str, seed: int, duration_s: float, wall_time_s: float,
                  fleet, initial_mass_kg: np.ndarray, samples: pd.DataFrame, manoeuvres: pd.DataFrame,
                  boxes: dict[str, float], extra: dict | None = None, earth: EarthModel | None = None,
                  atmosphere=None, n_fallback_plans: int = 0) -> dict:
    """Assemble the ``summary.json`` document.

    ``earth`` (default: WGS-84 constants) and ``atmosphere`` (None: no drag) feed the orbit-change
    accounting and the nominal drag floor; ``n_fallback_plans`` is the policy's count of fallback plans.
    """
    earth = earth if earth is not None else EarthModel()
    change = orbit_change(samples, fleet.ids, earth)
    floor = nominal_drag_floor(fleet, initial_mass_kg, atmosphere, earth, duration_s)
    fell = {sid for k, sid in enumerate(fleet.ids) if fleet.status[k] == REENTERED}
    stats = box_statistics(samples, boxes, fell) if len(samples) else pd.DataFrame({"sat_id": list(fleet.ids)})
    stats = stats.set_index("sat_id") if "sat_id" in stats else stats
    executed = manoeuvres[manoeuvres["status"] == "executed"] if len(manoeuvres) else manoeuvres
    sats = []
    for k, sid in enumerate(fleet.ids):
        st = stats.loc[sid] if sid in stats.index else {}
        along = st.get("max_abs_dev_along_track_m") if hasattr(st, "get") else None
        tib = st.get("time_in_box_fraction") if hasattr(st, "get") else None
        sats.append({
            "id": sid,
            "dv_total_mps": float(fleet.dv_cum_mps[k]),
            "n_manoeuvres": int(fleet.n_manoeuvres[k]),
            "drag_dv_mps": float(fleet.drag_dv_mps[k]),
            "propellant_used_kg": float(initial_mass_kg[k] - fleet.mass_kg[k]),
            **satellite_life(fleet, k, duration_s),
            "max_abs_dev_along_track_m": None if along is None or pd.isna(along) else float(along),
            "time_in_box_fraction": None if tib is None or pd.isna(tib) else float(tib),
            "dv_orbit_change_mps": float(change.at[sid, "dv_orbit_change_mps"]),
            "dv_corrected_mps": float(fleet.dv_cum_mps[k] - change.at[sid, "dv_orbit_change_mps"]),
            "mean_altitude_end_km": _opt(change.at[sid, "mean_altitude_end_km"]),
            "mean_altitude_avg_km": _opt(change.at[sid, "mean_altitude_avg_km"]),
            "drag_floor_nominal_mps": float(floor[k]),
        })
        for col in (stats.columns if hasattr(stats, "columns") else []):
            if col.startswith("max_abs_") and col != "max_abs_dev_along_track_m":
                v = st.get(col)
                sats[-1][col] = None if v is None or pd.isna(v) else float(v)
    n = len(fleet.ids)
    years = duration_s / JULIAN_YEAR_S
    total_dv = float(np.sum(fleet.dv_cum_mps))
    corrected = float(np.sum([s["dv_corrected_mps"] for s in sats]))
    doc = {
        "scenario": scenario_name, "policy": policy_name, "seed": int(seed), "boxes": dict(boxes),
        "duration_days": duration_s / 86400.0, "wall_time_s": float(wall_time_s), "satellites": sats,
        "totals": {"dv_total_mps": total_dv,
                   "dv_per_sat_per_year_mps": total_dv / n / years if n and years > 0 else 0.0,
                   "dv_corrected_per_sat_per_year_mps": corrected / n / years if n and years > 0 else 0.0,
                   "n_manoeuvres": int(np.sum(fleet.n_manoeuvres)),
                   "drag_dv_mps": float(np.sum(fleet.drag_dv_mps)),
                   "n_reentered": int(np.sum(fleet.status == REENTERED)),
                   "n_propellant_exhausted": int(np.sum(fleet.exhausted_ns >= 0)),
                   "n_refused": int((manoeuvres["status"] != "executed").sum()) if len(manoeuvres) else 0,
                   "n_executed": int(len(executed)),
                   "n_fallback_plans": int(n_fallback_plans)},
    }
    if extra:
        doc.update(extra)
    return doc


def _opt(x) -> float | None:
    return None if x is None or pd.isna(x) else float(x)


def summary_json(doc: dict) -> str:
    """``summary.json``'s text: strict JSON (a non-finite number, which JSON cannot hold, is written as
    ``null``; NumPy scalars and arrays as plain numbers and lists)."""
    import json
    import math

    def clean(x):
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        if isinstance(x, np.ndarray):
            return clean(x.tolist())
        if isinstance(x, np.generic):
            x = x.item()
        if isinstance(x, float) and not math.isfinite(x):
            return None
        return x

    return json.dumps(clean(doc), indent=2, allow_nan=False)
