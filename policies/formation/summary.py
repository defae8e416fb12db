"""Headline figures of a chief/deputy pair after a run (the formation policy's ``summary_extra``)."""

from __future__ import annotations

import numpy as np

from sim.core.constants import JULIAN_YEAR_S
from sim.kernels.roe import ei_angle_rad, roe_stm_j2
from sim.record.formation import formation_table


def formation_summary(samples, manoeuvres, duration_s: float, chief: str, deputy: str, earth, limit_m: float,
                      target_roe: np.ndarray, breakup_t_ns: int | None = None) -> dict:
    """Headline figures of one pair, from the samples (osculating states) and the executed manoeuvres.

    ``min_rn_separation_m`` is the smallest orbit-minimum radial-normal separation over the samples while
    the formation is kept (before a break-up), ``min_rn_instant_m`` the smallest instantaneous one and
    ``min_distance_m`` the smallest 3-D distance over the whole run. The RMS errors compare the relative
    RTN position with the one the target ROE imply at the chief's mean argument of latitude (kept period).
    ``dv_per_year_mps`` and ``n_manoeuvres`` are the deputy's (all its burns); the chief's and the
    deputy's formation-only share are given too, with ``de_keeping_estimate_mps_per_day`` =
    ``n |a de| |kappa Q| / 2``, the cost of holding de against its J2 rotation with tangential pairs.
    """
    table = formation_table(samples, [(chief, deputy)], earth, limit_m, {(chief, deputy): target_roe})
    kept = table if breakup_t_ns is None else table[table["t_ns"] < breakup_t_ns]
    years = duration_s / JULIAN_YEAR_S if duration_s > 0 else np.nan
    ex = manoeuvres[manoeuvres["status"] == "executed"] if len(manoeuvres) else manoeuvres

    def dv_of(sat: str, kinds=None) -> tuple[float, int]:
        if not len(ex):
            return 0.0, 0
        sel = ex[ex["sat_id"] == sat]
        if kinds is not None:
            sel = sel[sel["kind"].isin(kinds)]
        return float(sel["dv_mps"].sum()), int(len(sel))

    dv_d, n_d = dv_of(deputy)
    dv_c, n_c = dv_of(chief)
    dv_f, n_f = dv_of(deputy, ("formation",))
    rms = lambda x: float(np.sqrt(np.nanmean(np.square(x)))) if len(x) else None  # noqa: E731
    chief_rows = samples[samples["sat_id"] == chief]
    a_c, i_c = (float(np.nanmean(chief_rows[k])) for k in ("mean_a_m", "mean_i_rad"))
    rate = abs(roe_stm_j2(np.array([a_c, 0.0, 0.0, i_c, 0.0, 0.0]), [1.0], earth)[0, 3, 2])
    n = np.sqrt(earth.mu_m3ps2 / a_c**3)
    nan_none = lambda v: None if v is None or not np.isfinite(v) else float(v)  # noqa: E731
    return {
        "chief": chief, "deputy": deputy, "limit_m": float(limit_m),
        "min_rn_separation_m": nan_none(float(np.nanmin(kept["rn_sep_m"])) if len(kept) else None),
        "min_rn_instant_m": nan_none(float(np.nanmin(kept["rn_now_m"])) if len(kept) else None),
        "min_distance_m": nan_none(float(np.nanmin(table["distance_m"])) if len(table) else None),
        "rms_cross_track_error_m": rms(kept["r_rtn_n_m"] - kept["target_n_m"]),
        "rms_along_track_error_m": rms(kept["r_rtn_t_m"] - kept["target_t_m"]),
        "rms_radial_error_m": rms(kept["r_rtn_r_m"] - kept["target_r_m"]),
        "max_ei_angle_deg": nan_none(float(np.nanmax(kept["ei_angle_deg"])) if len(kept) else None),
        "dv_per_year_mps": dv_d / years, "n_manoeuvres": n_d,
        "formation_dv_per_year_mps": dv_f / years, "n_formation_manoeuvres": n_f,
        "chief_dv_per_year_mps": dv_c / years, "chief_n_manoeuvres": n_c,
        "de_keeping_estimate_mps_per_day": float(n * np.hypot(*target_roe[2:4]) * a_c * rate * 86400.0 / 2.0),
        "breakup_t_ns": None if breakup_t_ns is None else int(breakup_t_ns),
        "ei_angle_at_end_deg": nan_none(float(np.rad2deg(ei_angle_rad(
            np.r_[0, 0, table[["de_x_m", "de_y_m", "di_x_m", "di_y_m"]].to_numpy()[-1]])))) if len(table) else None,
    }
