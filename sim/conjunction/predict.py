"""Predicted trajectories for screening, and the screener that ties the fleet and a catalogue together.

- :func:`predict_fleet`: the fleet on a time grid with the numerical propagator
  (:func:`sim.propagation.fleet.propagate_states`, the run's force model), impulses applied where planned.
- :func:`pending_impulses`: the impulses already scheduled in an engine queue (so a screening sees the
  trajectories the satellites will fly). Finite burns count as one impulse at mid-burn, a burn "at argument
  of latitude u" at the first crossing of u predicted with the mean motion.
- :class:`CatalogueGrid`: SGP4 states of a TLE/OMM catalogue on absolute grids (:mod:`sim.io.tle`), with the
  apogee/perigee pre-filter and a small cache so that a screening task and a plan check at the same time
  propagate the catalogue once.
- :class:`Screener`: one screening of primaries (satellites) against the rest of the fleet and the
  catalogue over a horizon: predict, screen (:func:`sim.conjunction.screen.screen_grid`), assess Pc
  (:mod:`sim.conjunction.assess`).

Times: ``t0_s`` is seconds since the scenario epoch; grids are ``t0_s + k step_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.conjunction.assess import encounter_pc, needs_action, rtn_covariance_m2
from sim.conjunction.screen import Encounters, ScreeningVolume, band_overlap, screen_grid
from sim.core.time import NS_PER_S
from sim.engine import apply_impulse
from sim.io.tle import Catalogue, propagate_catalogue
from sim.kernels.elements import cartesian_to_nonsingular
from sim.propagation.fleet import propagate_states

#: Margin of the catalogue pre-filter on SGP4 mean perigee/apogee (short-period terms, decay), m.
BAND_MARGIN_M = 30_000.0


@dataclass(frozen=True)
class ScreeningConfig:
    """Screening and avoidance settings in SI (from the scenario's ``[screening]`` section)."""

    volume: ScreeningVolume = field(default_factory=ScreeningVolume)
    step_s: float = 60.0
    horizon_s: float = 1.5 * 86400.0
    interval_s: float = 86400.0
    pc_threshold: float = 1e-4
    miss_limit_m: float | None = None
    hbr_m: float = 5.0
    sigma_rtn_m: tuple = (100.0, 300.0, 100.0)
    sigma_growth_rtn_mps: tuple = (0.0, 0.0, 0.0)
    catalog_sigma_rtn_m: tuple | None = None
    avoidance: bool = True
    screen_plans: bool = True
    avoidance_lead_orbits: float = 0.5
    avoidance_window_orbits: float = 2.0
    max_avoidance_dv_mps: float = 1.0

    @staticmethod
    def from_scenario(screening) -> ScreeningConfig:
        """Build from the scenario's ``Screening`` record (SI keys)."""
        g = lambda k, d=None: getattr(screening, k, d) if getattr(screening, k, None) is not None else d  # noqa: E731
        if g("sphere_radius_m") is not None:
            vol = ScreeningVolume(sphere_radius_m=g("sphere_radius_m"))
        else:
            vol = ScreeningVolume(semi_axes_rtn_m=tuple(g("volume_rtn_m", (500.0, 17e3, 20e3))))
        return ScreeningConfig(
            volume=vol, step_s=g("step_s", 60.0), horizon_s=g("horizon_s", 1.5 * 86400.0),
            interval_s=g("interval_s", 86400.0), pc_threshold=g("pc_threshold", 1e-4),
            miss_limit_m=g("miss_limit_m"), hbr_m=g("hbr_m", 5.0),
            sigma_rtn_m=tuple(g("sigma_rtn_m", (100.0, 300.0, 100.0))),
            sigma_growth_rtn_mps=tuple(g("sigma_growth_rtn_mps", (0.0, 0.0, 0.0))),
            catalog_sigma_rtn_m=tuple(g("catalog_sigma_rtn_m")) if g("catalog_sigma_rtn_m") is not None else None,
            avoidance=bool(g("avoidance", True)), screen_plans=bool(g("screen_plans", True)),
            avoidance_lead_orbits=g("avoidance_lead_orbits", 0.5),
            avoidance_window_orbits=g("avoidance_window_orbits", 2.0),
            max_avoidance_dv_mps=g("max_avoidance_dv_mps", 1.0))


def grid_times(step_s: float, horizon_s: float) -> np.ndarray:
    """Relative grid ``0, h, ..., >= horizon`` (s), at least two samples."""
    m = max(2, int(np.ceil(horizon_s / step_s - 1e-9)) + 1)
    return step_s * np.arange(m)


def sampled_band_m(states: np.ndarray, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Radial band ``(r_min, r_max)`` (n,) of sampled trajectories ``(n, m, 6)``, widened by the largest dip
    between samples, ``h^2 / 8 |r''|`` with ``|r''| <= 10 m/s^2`` (m). NaN samples are ignored."""
    rad = np.linalg.norm(states[..., :3], axis=-1)
    dip = step_s**2 / 8.0 * 10.0
    return np.nanmin(rad, axis=1, initial=np.inf) - dip, np.nanmax(rad, axis=1, initial=-np.inf) + dip


def predict_fleet(force, state_eci: np.ndarray, mass_kg, cd_area_m2, t0_s: float, t_rel_s: np.ndarray,
                  impulses=(), cr_area_m2=0.0) -> np.ndarray:
    """States ``(n, m, 6)`` of satellites on the grid ``t_rel_s`` (s after ``t0_s``; ``t_rel_s[0] = 0`` is the
    time of ``state_eci`` (n, 6)), with impulses ``(index, t_rel_s, dv_rtn_mps)`` applied (an impulse at a
    grid time is seen by that sample). Satellites that fail to propagate give NaN rows. ``t0_s`` is seconds
    since the force model's epoch (the Sun's and Moon's time too); ``cr_area_m2`` (n,) or scalar is C_R times
    the sunlit area, m^2 (used when the force model has SRP).
    """
    s0 = np.atleast_2d(np.asarray(state_eci, dtype=float))
    n = s0.shape[0]
    t = np.asarray(t_rel_s, dtype=float)
    mass = np.broadcast_to(np.asarray(mass_kg, dtype=float), (n,))
    cda = np.broadcast_to(np.asarray(cd_area_m2, dtype=float), (n,))
    cra = np.broadcast_to(np.asarray(cr_area_m2, dtype=float), (n,))
    out = np.full((n, t.size, 6), np.nan)
    by_sat: dict[int, list] = {}
    for k, ti, dv in impulses:
        if t[0] <= ti < t[-1]:
            by_sat.setdefault(int(k), []).append((float(ti), np.asarray(dv, dtype=float)))
    plain = np.array([k for k in range(n) if k not in by_sat and np.all(np.isfinite(s0[k]))], dtype=int)
    if plain.size:
        out[plain] = propagate_states(force, s0[plain], t, mass[plain], cda[plain], t0_s=t0_s,
                                      cr_area_m2=cra[plain]).state_eci
    for k, imps in by_sat.items():
        imps.sort(key=lambda x: x[0])
        s, tc = s0[k].copy(), t[0]
        for ti, dv in imps + [(t[-1] + 1.0, None)]:
            idx = np.flatnonzero((t >= tc) & (t < ti))
            stop = min(ti, t[-1])
            times = np.unique(np.r_[tc, t[idx], stop])
            if times.size > 1:
                traj = propagate_states(force, s[None], times, mass[k], cda[k], t0_s=t0_s + tc,
                                        cr_area_m2=cra[k]).state_eci[0]
            else:
                traj = s[None]
            out[k, idx] = traj[np.searchsorted(times, t[idx])]
            s = traj[-1]
            if dv is None or not np.all(np.isfinite(s)):
                break
            s = apply_impulse(s, dv)
            tc = ti
    return out


def pending_impulses(queue_items: list[dict], index: dict[str, int], state_eci: np.ndarray, mass_kg,
                     t_now_ns: int, mu_m3ps2: float) -> list[tuple[int, float, np.ndarray]]:
    """Impulses ``(index, t_rel_s, dv_rtn_mps)`` scheduled in an engine queue snapshot
    (:meth:`sim.engine.events.EventQueue.snapshot`), times relative to ``t_now_ns``."""
    out = []
    for e in queue_items:
        d = e.get("data", {})
        if d.get("sat_id") not in index:
            continue
        k = index[d["sat_id"]]
        t_rel = (int(e["t_ns"]) - int(t_now_ns)) / NS_PER_S
        if e["kind"] == "manoeuvre":
            out.append((k, t_rel, np.asarray(d["dv_rtn_mps"], dtype=float)))
        elif e["kind"] == "resolve_latitude":
            el = cartesian_to_nonsingular(state_eci[k], mu_m3ps2)
            n = np.sqrt(mu_m3ps2 / el[0] ** 3)
            u_then = el[5] + n * t_rel
            out.append((k, t_rel + np.mod(d["u_rad"] - u_then, 2 * np.pi) / n,
                        np.asarray(d["dv_rtn_mps"], dtype=float)))
        elif e["kind"] == "burn_start" and d.get("attitude") == "rtn":
            dv = d["thrust_n"] * d["duration_s"] / float(np.asarray(mass_kg)[k])
            out.append((k, t_rel + 0.5 * d["duration_s"], dv * np.asarray(d["dir"], dtype=float)))
    return out


class CatalogueGrid:
    """SGP4 states of a catalogue on absolute grids, with the apogee/perigee pre-filter and a cache.

    ``catalogue`` is a :class:`sim.io.tle.Catalogue`, ``epoch`` the scenario epoch (``datetime64``).
    """

    def __init__(self, catalogue, epoch, cache_size: int = 2) -> None:
        self.catalogue = catalogue
        self.epoch = epoch
        self.ids = tuple(nm if nm and nid in nm else f"{nid} {nm}".strip() for nid, nm in
                         zip(catalogue.norad_ids, catalogue.names, strict=True))  # names carry the NORAD id
        re = np.array([s.radiusearthkm for s in catalogue.satrecs]) * 1e3
        self.rp_m = (1.0 + np.array([s.altp for s in catalogue.satrecs])) * re
        self.ra_m = (1.0 + np.array([s.alta for s in catalogue.satrecs])) * re
        self._cache: dict = {}
        self._cache_size = cache_size

    def __len__(self) -> int:
        return len(self.catalogue)

    def reaching(self, r_min_m: float, r_max_m: float, pad_m: float) -> np.ndarray:
        """Indices of objects whose SGP4 mean perigee/apogee band comes within ``pad_m + BAND_MARGIN_M`` of
        the radial band ``[r_min_m, r_max_m]`` (the apogee/perigee filter, before any propagation)."""
        return np.flatnonzero(band_overlap(self.rp_m, self.ra_m, r_min_m, r_max_m, pad_m + BAND_MARGIN_M))

    def states(self, subset: np.ndarray, t_abs_s: np.ndarray) -> np.ndarray:
        """States ``(len(subset), m, 6)`` at scenario times ``t_abs_s`` (NaN where SGP4 fails)."""

        t_abs_s = np.asarray(t_abs_s, dtype=float)
        step = float(t_abs_s[1] - t_abs_s[0]) if t_abs_s.size > 1 else 0.0
        key = (tuple(np.asarray(subset).tolist()), float(t_abs_s[0]), step)
        hit = self._cache.get(key)
        if hit is not None and hit.shape[1] >= t_abs_s.size:  # same grid, at least as long: a slice of it
            return hit[:, : t_abs_s.size]
        sub = Catalogue(tuple(self.catalogue.names[i] for i in subset),
                        tuple(self.catalogue.norad_ids[i] for i in subset),
                        tuple(self.catalogue.intl_designators[i] for i in subset),
                        tuple(self.catalogue.satrecs[i] for i in subset), self.catalogue.epochs_utc[subset],
                        self.catalogue.source)
        st = propagate_catalogue(sub, self.epoch, t_abs_s).state_teme_m_mps if len(subset) else \
            np.zeros((0, len(t_abs_s), 6))
        if len(self._cache) >= self._cache_size:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = st
        return st


@dataclass(frozen=True, eq=False)
class ScreeningResult:
    """One screening: ``encounters`` (indices into ``names``), ``pc``/``pc_status``/``action`` per encounter,
    the covariances used (n, 3, 3 RTN), the grid (``t0_s``, ``t_rel_s``) and ``states`` (n_obj, m, 6) of every
    object screened (fleet rows first, in ``fleet_rows`` order; then catalogue rows ``catalogue_rows``)."""

    encounters: Encounters
    pc: np.ndarray
    pc_status: np.ndarray
    action: np.ndarray
    cov1_rtn_m2: np.ndarray
    cov2_rtn_m2: np.ndarray
    names: list
    n_fleet: int
    fleet_rows: np.ndarray
    catalogue_rows: np.ndarray
    t0_s: float
    t_rel_s: np.ndarray
    states: np.ndarray


class Screener:
    """Screens satellites of a fleet against the other satellites and a catalogue (see the module docstring)."""

    def __init__(self, config: ScreeningConfig, force, ids: tuple[str, ...], catalogue: CatalogueGrid | None = None,
                 exclude_pairs=(), cr_area_m2=None) -> None:
        self.config = config
        self.force = force
        self.ids = tuple(ids)
        #: (n_fleet,) C_R times the sunlit area of each satellite, m^2 (the fleet's ``cr_area_m2``); needed for
        #: the predictions when the force model has SRP (None: no radiation pressure in the predictions)
        self.cr_area_m2 = None if cr_area_m2 is None else np.asarray(cr_area_m2, dtype=float)
        self.catalogue = catalogue
        self.exclude_ids = {frozenset(p) for p in exclude_pairs}

    def screen(self, t0_s: float, state_eci: np.ndarray, mass_kg, cd_area_m2, active: np.ndarray,
               impulses=(), primaries=None, horizon_s: float | None = None, states=None) -> ScreeningResult:
        """Predict and screen over ``[t0_s, t0_s + horizon]``.

        ``primaries`` (fleet indices) are screened against every other active satellite and the catalogue
        (default: every active satellite, all fleet pairs). ``states`` (n_fleet, m, 6) skips the fleet
        prediction (already on this grid).
        """
        c = self.config
        t = grid_times(c.step_s, c.horizon_s if horizon_s is None else horizon_s)
        act = np.flatnonzero(active)
        prim = act if primaries is None else np.array([k for k in primaries if active[k]], dtype=int)
        rest = np.array([k for k in act if k not in set(prim.tolist())], dtype=int)
        rows = np.r_[prim, rest].astype(int)
        if states is None:
            cra = 0.0 if self.cr_area_m2 is None else self.cr_area_m2
            states = predict_fleet(self.force, state_eci, mass_kg, cd_area_m2, t0_s, t, impulses, cr_area_m2=cra)
        fl = states[rows]
        rp, ra = sampled_band_m(fl, c.step_s)
        cat_rows = np.zeros(0, dtype=int)
        cat = np.zeros((0, t.size, 6))
        if self.catalogue is not None and prim.size and np.any(np.isfinite(rp[:prim.size])):
            cat_rows = self.catalogue.reaching(np.nanmin(rp[:prim.size]), np.nanmax(ra[:prim.size]),
                                               c.volume.bounding_radius_m)
            cat = self.catalogue.states(cat_rows, t0_s + t)
        allst = np.concatenate([fl, cat], axis=0)
        names = [self.ids[k] for k in rows] + ([self.catalogue.ids[k] for k in cat_rows] if cat_rows.size else [])
        band = sampled_band_m(allst, c.step_s)
        pos = {nm: q for q, nm in enumerate(names)}
        exclude = [(pos[a], pos[b]) for a, b in (tuple(p) for p in self.exclude_ids) if a in pos and b in pos]
        n_primary = prim.size  # primaries against everything else (never catalogue vs catalogue)
        enc = screen_grid(allst[..., :3], allst[..., 3:], t, c.volume, n_primary=n_primary, band_m=band,
                          exclude=exclude, mu_m3ps2=self.force.earth.mu_m3ps2)
        n_fleet = rows.size
        sig_cat = c.catalog_sigma_rtn_m if c.catalog_sigma_rtn_m is not None else c.sigma_rtn_m
        sig1 = np.where((enc.i < n_fleet)[:, None], np.asarray(c.sigma_rtn_m), np.asarray(sig_cat))
        sig2 = np.where((enc.j < n_fleet)[:, None], np.asarray(c.sigma_rtn_m), np.asarray(sig_cat))
        cov1 = rtn_covariance_m2(sig1, c.sigma_growth_rtn_mps, enc.tca_s)
        cov2 = rtn_covariance_m2(sig2, c.sigma_growth_rtn_mps, enc.tca_s)
        pc, status = encounter_pc(enc, cov1, cov2, c.hbr_m)
        action = needs_action(pc, enc.miss_m, c.pc_threshold, c.miss_limit_m)
        return ScreeningResult(enc, pc, status, action, cov1, cov2, names, n_fleet, rows, cat_rows, t0_s, t, allst)
