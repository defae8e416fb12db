"""The formation table of a run: relative motion of each chief/deputy pair at every sample.

Computed from the run's ``samples`` table alone (osculating inertial states ``x_m..vz_mps`` and the mean
nonsingular elements ``mean_*`` of each satellite at each sample time), so it can be rebuilt for any run
directory after the fact (``keepsim replay``) and does not depend on any planner's model.

Columns (one row per pair and sample time, long format; the first eleven are
:data:`sim.record.rerun.FORMATION_COLUMNS`)
-------------------------------------------------------------------------------------------------------
==================================  ==========================================================================
``t_ns``, ``chief``, ``deputy``     sample time (ns since the epoch) and the pair
``r_rtn_r_m, r_rtn_t_m, r_rtn_n_m`` deputy position in the chief's RTN frame, from the osculating states
                                    (:func:`sim.kernels.frames.relative_rtn`), m
``de_x_m, de_y_m, di_x_m, di_y_m``  ``a_c`` times the mean relative e and i vectors
                                    (:func:`sim.kernels.roe.roe_from_mean`)
``rn_sep_m``                        minimum radial-normal separation over the next orbit, m: the linear
                                    relative orbit (:func:`sim.kernels.roe.rtn_matrix`) through the osculating
                                    relative state, ``da`` included (:func:`orbit_min_rn_separation_m`)
``rn_limit_m``                      the separation limit, m (only when one is given)
``rn_now_m``                        instantaneous ``hypot(R, N)`` of the osculating relative position, m
``distance_m``                      instantaneous 3-D separation, m
``da_m``, ``dlambda_m``             ``a_c da`` and ``a_c dlambda`` from the mean elements, m
``ei_angle_deg``                    angle between the mean relative e and i vectors, deg
``rn_sep_mean_m``                   :func:`sim.kernels.roe.min_rn_separation_m` of the mean ROE (``da`` ignored), m
``target_*_m`` (optional)           ``target_r_m, target_t_m, target_n_m``: the relative RTN position that the
                                    pair's target ROE imply at the chief's mean argument of latitude
                                    (:func:`sim.kernels.roe.rtn_from_roe`), m
==================================  ==========================================================================

Examples
--------
>>> import numpy as np, pandas as pd
>>> from sim.core.constants import DEFAULT_EARTH
>>> from sim.kernels.mean_elements import mean_to_cartesian
>>> chief = np.array([6892945.0, 0.0, 0.0, np.deg2rad(97.44), 0.0, 0.0])
>>> deputy = chief + np.array([0.0, 0.0, 300.0 / chief[0], 0.0, 0.0, 0.0])
>>> rows = []
>>> for sid, m in (("C", chief), ("D", deputy)):
...     s = mean_to_cartesian(m, DEFAULT_EARTH)
...     rows.append({"t_ns": 0, "sat_id": sid, **dict(zip(STATE_COLUMNS, s)), **dict(zip(MEAN_COLUMNS, m))})
>>> table = formation_table(pd.DataFrame(rows), [("C", "D")], DEFAULT_EARTH, limit_m=150.0)
>>> round(float(table["de_y_m"].iloc[0]), 6), round(float(table["rn_limit_m"].iloc[0]), 1)
(300.0, 150.0)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from sim.core.constants import DEFAULT_EARTH, EarthModel
from sim.kernels.elements import cartesian_to_nonsingular
from sim.kernels.frames import relative_rtn
from sim.kernels.mean_elements import cartesian_to_mean
from sim.kernels.roe import ei_angle_rad, min_rn_separation_m, roe_from_mean, roe_from_rtn, rtn_from_roe

__all__ = ["MEAN_COLUMNS", "STATE_COLUMNS", "formation_table", "orbit_min_rn_separation_m", "pairs_from_scenario"]

STATE_COLUMNS = ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")
MEAN_COLUMNS = ("mean_a_m", "mean_ex", "mean_ey", "mean_i_rad", "mean_raan_rad", "mean_alpha_rad")
#: Points per orbit of the grid on which the orbit-minimum separation is searched (then refined).
RN_GRID_POINTS = 360


def orbit_min_rn_separation_m(roe: np.ndarray, a_m, n_grid: int = RN_GRID_POINTS) -> np.ndarray:
    """Minimum over one orbit of the radial-normal separation of the linear relative orbit, m: (...,).

    With the rows of :func:`sim.kernels.roe.rtn_matrix` (chief argument of latitude ``u``)::

        R(u) / a = da - dex cos u - dey sin u,     N(u) / a = dix sin u - diy cos u

    ``min_u hypot(R, N)`` is searched on ``n_grid`` points, then on a 32 times finer grid around the best
    one, and refined by a parabola there (error < 1 mm for 1 km amplitudes, zero crossings included).
    Unlike :func:`sim.kernels.roe.min_rn_separation_m` it keeps ``da`` (a radial offset that shrinks the
    separation on one side); for ``da = 0`` the two agree (checked in the tests).

    Parameters
    ----------
    roe : (..., 6) ROE ``(da, dlambda, dex, dey, dix, diy)``, dimensionless. a_m : chief semi-major
        axis, m, broadcastable to ``roe[..., 0]``.
    n_grid : points of the search grid (>= 8).
    """
    r = np.asarray(roe, dtype=float)
    if r.ndim < 1 or r.shape[-1] != 6:
        raise ValueError(f"roe: expected shape (..., 6), got {r.shape}")
    if int(n_grid) < 8:
        raise ValueError(f"n_grid: must be an integer >= 8 points, got {n_grid}")
    h = 2 * np.pi / int(n_grid)
    u0 = np.arange(int(n_grid)) * h
    k = np.argmin(_rn_squared(r, u0), axis=-1)
    # second pass: 65 points over the two grid cells around the best point, then a parabola through the
    # best of those and its neighbours (cell h / 32: the error left is ~ amplitude x (h / 32)^2 / 4)
    fine = u0[k][..., None] + np.linspace(-h, h, 65)
    d2 = _rn_squared(r, fine)
    j = np.clip(np.argmin(d2, axis=-1), 1, 63)
    take = lambda q: np.take_along_axis(d2, q[..., None], axis=-1)[..., 0]  # noqa: E731
    f0, fm, fp = take(j), take(j - 1), take(j + 1)
    curv = fm - 2.0 * f0 + fp
    with np.errstate(invalid="ignore", divide="ignore"):
        refined = np.where(curv > 0, f0 - 0.125 * (fp - fm) ** 2 / np.where(curv > 0, curv, 1.0), f0)
    return np.asarray(a_m, dtype=float) * np.sqrt(np.clip(np.minimum(refined, f0), 0.0, None))


def _rn_squared(r: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``(R^2 + N^2) / a^2`` of ROE ``r`` (..., 6) at chief latitudes ``u`` (m,) or (..., m): (..., m)."""
    cu, su = np.cos(u), np.sin(u)
    rr = r[..., 0:1] - r[..., 2:3] * cu - r[..., 3:4] * su
    nn = r[..., 4:5] * su - r[..., 5:6] * cu
    return rr * rr + nn * nn


def _pairs(pairs) -> list[tuple[str, str]]:
    out = []
    for p in pairs:
        if isinstance(p, Mapping):
            p = (p.get("chief"), p.get("deputy"))
        if not (isinstance(p, tuple | list) and len(p) == 2 and all(isinstance(s, str) and s for s in p)):
            raise ValueError(f"pairs: each pair must be (chief, deputy) satellite ids, got {p!r}")
        if p[0] == p[1]:
            raise ValueError(f"pairs: chief and deputy must differ, got {p!r}")
        out.append((str(p[0]), str(p[1])))
    return out


def _one_satellite(samples: pd.DataFrame, sat_id: str) -> pd.DataFrame:
    g = samples[samples["sat_id"].astype(str) == sat_id]
    if g.empty:
        raise ValueError(f"pairs: satellite {sat_id!r} has no rows in the samples table")
    return g.drop_duplicates("t_ns", keep="last").set_index("t_ns").sort_index()


def formation_table(samples: pd.DataFrame, pairs: Iterable, earth: EarthModel = DEFAULT_EARTH,
                    limit_m: float | None = None, targets: Mapping | None = None) -> pd.DataFrame:
    """The formation table (module docstring) of the chief/deputy ``pairs`` from a run's samples.

    Parameters
    ----------
    samples : the run's samples (``t_ns``, ``sat_id``, :data:`STATE_COLUMNS`; :data:`MEAN_COLUMNS` if
        present, else the mean elements are computed from the states with
        :func:`sim.kernels.mean_elements.cartesian_to_mean`).
    pairs : ``(chief, deputy)`` id pairs (or mappings with those keys).
    earth : the run's Earth model (``mu`` for the RTN scaling; the mean theory when mean columns are absent).
    limit_m : radial-normal separation limit, m: adds a constant ``rn_limit_m`` column.
    targets : optional ``{(chief, deputy): roe}`` target ROE ``(6,)`` (dimensionless, :mod:`sim.kernels.roe` order):
        adds ``target_r_m, target_t_m, target_n_m``.

    Returns
    -------
    DataFrame sorted by pair then time; times where either satellite is missing are dropped, rows where
    a state is not finite (e.g. after a reentry) carry NaN.
    """
    if not isinstance(samples, pd.DataFrame):
        raise ValueError(f"samples: expected a pandas DataFrame, got {type(samples).__name__}")
    missing = [c for c in ("t_ns", "sat_id", *STATE_COLUMNS) if c not in samples.columns]
    if missing:
        raise ValueError(f"samples: missing columns {missing}")
    if limit_m is not None and not (np.isfinite(limit_m) and limit_m > 0):
        raise ValueError(f"limit_m: must be a separation > 0 m or None, got {limit_m}")
    has_mean = all(c in samples.columns for c in MEAN_COLUMNS)
    frames = []
    for chief, deputy in _pairs(pairs):
        c, d = _one_satellite(samples, chief), _one_satellite(samples, deputy)
        t = c.index.intersection(d.index)
        sc, sd = c.loc[t, list(STATE_COLUMNS)].to_numpy(float), d.loc[t, list(STATE_COLUMNS)].to_numpy(float)
        if has_mean:
            mc, md = c.loc[t, list(MEAN_COLUMNS)].to_numpy(float), d.loc[t, list(MEAN_COLUMNS)].to_numpy(float)
        else:
            mc, md = cartesian_to_mean(sc, earth), cartesian_to_mean(sd, earth)
        frames.append(_pair_frame(np.asarray(t, dtype=np.int64), chief, deputy, sc, sd, mc, md, earth, limit_m,
                                  None if targets is None else targets.get((chief, deputy))))
    if not frames:
        raise ValueError("pairs: no pair given")
    return pd.concat(frames, ignore_index=True)


def _pair_frame(t_ns, chief, deputy, sc, sd, mc, md, earth, limit_m, target) -> pd.DataFrame:
    n = len(t_ns)
    ok = np.all(np.isfinite(sc), axis=1) & np.all(np.isfinite(sd), axis=1)
    ok &= np.all(np.isfinite(mc), axis=1) & np.all(np.isfinite(md), axis=1) & (mc[:, 0] > 0)
    rel = np.full((n, 6), np.nan)
    roe = np.full((n, 6), np.nan)
    roe_osc = np.full((n, 6), np.nan)
    a_c = np.where(ok, mc[:, 0], np.nan)
    if np.any(ok):
        rel[ok] = relative_rtn(sc[ok], sd[ok])
        roe[ok] = roe_from_mean(mc[ok], md[ok])
        r_c = np.linalg.norm(sc[ok, :3], axis=1)
        u_osc = cartesian_to_nonsingular(sc[ok], earth.mu_m3ps2)[:, 5]
        roe_osc[ok] = roe_from_rtn(rel[ok], r_c, u_osc, earth.mu_m3ps2)
    r_osc = np.linalg.norm(sc[:, :3], axis=1)
    out = {
        "t_ns": t_ns, "chief": np.full(n, chief, dtype=object), "deputy": np.full(n, deputy, dtype=object),
        "r_rtn_r_m": rel[:, 0], "r_rtn_t_m": rel[:, 1], "r_rtn_n_m": rel[:, 2],
        "de_x_m": a_c * roe[:, 2], "de_y_m": a_c * roe[:, 3], "di_x_m": a_c * roe[:, 4], "di_y_m": a_c * roe[:, 5],
        "rn_sep_m": orbit_min_rn_separation_m(roe_osc, r_osc),
    }
    if limit_m is not None:
        out["rn_limit_m"] = np.full(n, float(limit_m))
    out.update({
        "rn_now_m": np.hypot(rel[:, 0], rel[:, 2]), "distance_m": np.linalg.norm(rel[:, :3], axis=1),
        "da_m": a_c * roe[:, 0], "dlambda_m": a_c * roe[:, 1], "ei_angle_deg": np.rad2deg(ei_angle_rad(roe)),
        "rn_sep_mean_m": min_rn_separation_m(roe, a_c),
    })
    if target is not None:
        tgt = np.asarray(target, dtype=float)
        if tgt.shape != (6,) or not np.all(np.isfinite(tgt)):
            raise ValueError(f"targets[({chief!r}, {deputy!r})]: expected 6 finite ROE, got {target!r}")
        x = rtn_from_roe(tgt, a_c, mc[:, 5], earth.mu_m3ps2)
        out.update({"target_r_m": x[:, 0], "target_t_m": x[:, 1], "target_n_m": x[:, 2]})
    return pd.DataFrame(out)


def pairs_from_scenario(scenario) -> list[dict]:
    """The formation pairs of a loaded scenario: ``[{"chief", "deputy", "limit_m"}]`` (empty without a
    ``[formation]`` section; ``limit_m`` None when ``min_rn_separation_m`` is 0)."""
    f = getattr(scenario, "formation", None)
    if f is None:
        return []
    limit = f.min_rn_separation_m if f.min_rn_separation_m else None
    return [{"chief": f.chief, "deputy": f.deputy, "limit_m": limit}]
