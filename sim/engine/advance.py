"""Advancing satellites to a time: batch propagation of groups of satellites between events.

The engine's clocks, density fits and burns in progress meet the propagators here. Satellites of one
burn state are propagated together from their own clocks (``t_sat_ns``) in steps limited by the
density fit's altitude span and validity and by ``MAX_STEP_S`` (:mod:`sim.propagation.numerical`, or
the mean-element fast path); satellites near the reentry floor are propagated one at a time with
dense output and the crossing of the floor is root-found.

:class:`FleetPropagator` is a component of :class:`sim.engine.simulation.Simulation`: it acts on the
run's :class:`sim.engine.state.EngineState` (fleet, clocks, fits, burns in progress) and retires the
satellites that reenter or whose propagation fails (an event each).
"""

from __future__ import annotations

import numpy as np

from sim.core.time import NS_PER_S as NS
from sim.engine.events import locate_roots
from sim.engine.fleet import ACTIVE, FAILED, REENTERED
from sim.engine.recorders import Recorders
from sim.engine.row_memo import RowMemo
from sim.engine.state import EngineState
from sim.kernels.elements import cartesian_to_nonsingular
from sim.kernels.frames import geodetic_lat_lon_height
from sim.kernels.mean_elements import mean_to_cartesian
from sim.propagation.fleet import FIT_MARGIN_M, ForceModel, altitude_span_m, pack_ephemeris_pars
from sim.propagation.mean import osculating_a_offset_m, propagate_mean
from sim.propagation.numerical import STATUS_OK, propagate_fleet

#: Longest single propagation call, s (keeps density fits and dense output local).
MAX_STEP_S = 86400.0
#: Smallest group sharing one clock and one span that the mean-element fast path takes; smaller groups
#: (a satellite catching up after its own burn, say) go through the numerical integrator's lanes, which
#: is cheaper for them: the mean path's cost per call (osculating -> mean iteration, set-up) does not
#: shrink with the group. Measured by ``benchmarks/keeping.py --fidelity mean``, see DESIGN.md.
MEAN_MIN_GROUP = 16


class FleetPropagator:
    """Propagation of the fleet's satellites to event times, acting on ``state``.

    Parameters
    ----------
    state : the run's state (fleet, clocks, density fits, burns in progress).
    force : force model (Earth, atmosphere, third bodies, tolerance).
    config : :class:`sim.engine.simulation.EngineConfig` (reentry floor, detector, fidelity).
    theory_mean : memo of the mean elements of the engine's own theory (the fast path's conversions).
    recorders : where the retirement events go.
    """

    def __init__(self, state: EngineState, force: ForceModel, config, theory_mean: RowMemo,
                 recorders: Recorders) -> None:
        self.state = state
        self.force = force
        self.config = config
        self.theory_mean = theory_mean
        self.recorders = recorders

    def retire(self, k: int, status: int, t_ns: int, kind: str, message: str) -> None:
        """Take satellite ``k`` out of the run at ``t_ns`` (``status`` REENTERED or FAILED), with an event."""
        f = self.state.fleet
        f.status[k] = status
        f.retired_ns[k] = t_ns
        self.state.burns.burning[k] = False
        self.recorders.event(t_ns, f.ids[k], kind, message, np.linalg.norm(f.state_eci[k, :3]) - self.force.earth.re_m)

    def advance_to(self, t_ns: int, idx: np.ndarray | None = None) -> None:
        """Bring satellites ``idx`` (default: every active one) to ``t_ns``.

        Each satellite has its own clock (``t_sat_ns``): an event that concerns one satellite (a burn)
        advances only that one; fleet-wide events (samples, policy checks) synchronise everybody.
        Satellites with different clocks still share SIMD batches (one span per lane).
        """
        f = self.state.fleet
        if idx is None:
            idx = np.flatnonzero(f.status == ACTIVE)
        self.advance_each(idx, np.full(idx.size, t_ns, dtype=np.int64))
        self.state.t_ns = max(self.state.t_ns, t_ns)

    def advance_each(self, idx: np.ndarray, t_ns: np.ndarray) -> None:
        """Bring each satellite ``idx[j]`` to its own time ``t_ns[j]`` (in shared batches); the engine's
        clock is left alone (the scheduler uses this to bring satellites to their next burns at once)."""
        f = self.state.fleet
        t_ns = np.asarray(t_ns, dtype=np.int64)
        keep = (f.status[idx] == ACTIVE) & (self.state.t_sat_ns[idx] < t_ns)
        idx, t_ns = idx[keep], t_ns[keep]
        for thrust in (False, True):
            sel = self.state.burns.burning[idx] == thrust
            if np.any(sel):
                self._advance_group(idx[sel], t_ns[sel])

    def _advance_group(self, g: np.ndarray, t_end: np.ndarray) -> None:
        """Propagate satellites of one burn state from their own clocks to their times ``t_end`` (n,) (steps
        limited per satellite by the density fit's span and validity and by ``MAX_STEP_S``)."""
        f = self.state.fleet
        thrust = bool(self.state.burns.burning[g[0]])
        while g.size:
            t0 = self.state.t_sat_ns[g]
            lo, hi = altitude_span_m(f.state_eci[g], self.force.earth)
            self._refresh_fits(g, lo, hi, t0)
            remaining = (t_end - t0) / NS
            step = np.minimum(np.minimum(remaining, MAX_STEP_S), self._fit_limited_span_s(g, lo, t0))
            t_stop = np.where(step >= remaining, t_end, t0 + np.maximum(1, (step * NS).astype(np.int64)))
            dt_s = (t_stop - t0) / NS
            near = lo < self.config.reentry_floor_m + 2e3
            if np.any(~near):
                self._propagate_group(g[~near], dt_s[~near], thrust, t0[~near])
            for j in np.flatnonzero(near):  # rare: one at a time, with dense output and root finding
                self._propagate_watching_floor(g[j:j + 1], float(dt_s[j]), thrust, int(t0[j]))
            self.state.t_sat_ns[g] = np.where(f.status[g] == ACTIVE, t_stop, self.state.t_sat_ns[g])
            going = (f.status[g] == ACTIVE) & (self.state.t_sat_ns[g] < t_end)
            g, t_end = g[going], t_end[going]

    def _dynamics(self, thrust: bool):
        return self.force.dynamics(thrust=thrust, drag_dv=True)

    def _initial_vector(self, sel: np.ndarray, thrust: bool, t0_ns) -> tuple[np.ndarray, np.ndarray | None]:
        """Initial states and runtime parameters of satellites ``sel`` whose clocks read ``t0_ns`` ((n,) or
        scalar, ns since the epoch: the ephemerides' time at the integrator's local time 0)."""
        f = self.state.fleet
        dyn = self._dynamics(thrust)
        cols = [f.state_eci[sel]]
        if thrust:
            cols.append(f.mass_kg[sel, None])
        if dyn.drag_dv:
            cols.append(np.zeros((sel.size, 1)))
        if dyn.srp:  # the shadow-edge monitor (steers the step size only)
            cols.append(np.zeros((sel.size, 1)))
        y0 = np.concatenate(cols, axis=1)
        parts = []
        if self.force.drag:
            coef = f.cd_area_m2[sel] if thrust else f.cd_area_m2[sel] / f.mass_kg[sel]
            fits = self.state.fits
            parts.append(np.stack([coef, fits.h_ref_m[sel], fits.c0[sel], fits.c1_per_m[sel], fits.c2_per_m2[sel]],
                                  axis=1))
        if thrust:
            b = self.state.burns
            parts.append(np.stack([b.thrust_r_n[sel], b.thrust_t_n[sel], b.thrust_n_n[sel], b.thrust_x_n[sel],
                                   b.thrust_y_n[sel], b.thrust_z_n[sel], b.mdot_kgps[sel]], axis=1))
        if self.force.ephemeris:
            srp_coef = f.cr_area_m2[sel] if thrust else f.cr_area_m2[sel] / f.mass_kg[sel]
            t0_s = np.broadcast_to(np.asarray(t0_ns, dtype=np.int64), sel.shape) / NS
            parts.append(pack_ephemeris_pars(self.force, t0_s, srp_coef))
        pars = np.concatenate(parts, axis=1) if parts else None
        return y0, pars

    def _propagate_group(self, sel: np.ndarray, dt_s: np.ndarray, thrust: bool, t0_ns: np.ndarray) -> None:
        """Propagate satellites ``sel`` by their spans ``dt_s`` (n,) from their clocks ``t0_ns`` (n,)."""
        if self.config.fidelity == "mean" and not thrust:
            numerical = np.zeros(sel.size, dtype=bool)
            for t in np.unique(t0_ns):
                same = t0_ns == t
                for d in np.unique(dt_s[same]):
                    part = same & (dt_s == d)
                    if np.count_nonzero(part) >= MEAN_MIN_GROUP:
                        self._propagate_group_mean(sel[part], float(d), int(t))
                    else:
                        numerical |= part
            if not numerical.any():
                return
            sel, dt_s, t0_ns = sel[numerical], dt_s[numerical], t0_ns[numerical]
        f = self.state.fleet
        dyn = self._dynamics(thrust)
        y0, pars = self._initial_vector(sel, thrust, t0_ns)
        res = propagate_fleet(dyn, y0, pars, dt_s, tol=self.force.tol)
        ok = res.status == STATUS_OK
        names = dyn.state_names
        f.state_eci[sel[ok]] = res.y_end[ok, :6]
        if thrust:
            f.mass_kg[sel[ok]] = res.y_end[ok, names.index("mass_kg")]
        if dyn.drag_dv:
            f.drag_dv_mps[sel[ok]] += res.y_end[ok, names.index("drag_dv_mps")]
        for j in np.flatnonzero(~ok):
            self.retire(sel[j], FAILED, int(t0_ns[j]), "numerical_failure",
                        "non-finite state or integrator failure; satellite retired")

    def _propagate_group_mean(self, sel: np.ndarray, dt_s: float, t0_ns: int) -> None:
        """The fast path: osculating -> mean elements, semi-analytic mean propagation, back to osculating.

        The along-track drag impulse is taken as ``n |da| / 2`` (near-circular decay). With third bodies or
        SRP the mean state also sheds (on the way in) and regains (on the way out) their short-period part of
        the semi-major axis (:func:`sim.propagation.mean.osculating_a_offset_m`, ~1 m: ~12 km of along-track
        drift in 90 days if left out).
        """

        f = self.state.fleet
        force = self.force
        earth = force.earth
        mean0 = self.theory_mean(sel, f.state_eci[sel])
        ok0 = np.all(np.isfinite(mean0), axis=1)
        for k in sel[~ok0]:
            self.retire(k, FAILED, t0_ns, "numerical_failure", "mean elements undefined (e >= 0.1?); retired")
        sel, mean0 = sel[ok0], mean0[ok0]
        if sel.size == 0:
            return
        t0_s = t0_ns / NS
        srp = f.cr_area_m2[sel] / f.mass_kg[sel] if force.srp else None
        extra = {"third_body": force.third_body, "epoch": force.epoch, "cr_area_over_mass_m2pkg": srp}
        if force.ephemeris:
            mean0 = mean0.copy()
            mean0[:, 0] -= osculating_a_offset_m(f.state_eci[sel, :3], mean0, t0_s, earth, **extra)
        traj = propagate_mean(mean0, np.array([t0_s, t0_s + dt_s]), earth,
                              ballistic_m2pkg=f.cd_area_m2[sel] / f.mass_kg[sel], atmosphere=force.atmosphere,
                              t0_s=t0_s, floor_altitude_m=self.config.reentry_floor_m, **extra)
        mean1 = traj.elements[:, -1]
        good = (traj.status == 0) & np.all(np.isfinite(mean1), axis=1)
        n = np.sqrt(earth.mu_m3ps2 / mean0[:, 0] ** 3)
        f.drag_dv_mps[sel[good]] += 0.5 * n[good] * np.abs(mean0[good, 0] - mean1[good, 0])
        x1 = mean_to_cartesian(mean1[good], earth)
        if force.ephemeris and np.any(good):
            m1 = mean1[good].copy()
            out_extra = dict(extra, cr_area_over_mass_m2pkg=None if srp is None else srp[good])
            m1[:, 0] += osculating_a_offset_m(x1[:, :3], mean1[good], t0_s + dt_s, earth, **out_extra)
            x1 = mean_to_cartesian(m1, earth)
        f.state_eci[sel[good]] = x1
        for j in np.flatnonzero(~good):
            t_stop = getattr(traj, "t_stop_s", np.full(len(sel), t0_s + dt_s))[j]
            t_stop = t0_s + dt_s if not np.isfinite(t_stop) else t_stop
            self.retire(sel[j], REENTERED, int(round(t_stop * NS)), "reentry",
                        "mean perigee below the floor (mean-element fast path); satellite retired")

    def _refresh_fits(self, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray, t_ns) -> None:
        """Redo the density fit of satellites that left their fit's altitude span or validity time."""
        if not self.force.drag:
            return
        fits = self.state.fits
        t_s = np.broadcast_to(np.asarray(t_ns) / NS, idx.shape)
        stale = ((lo < fits.valid_lo_m[idx]) | (hi > fits.valid_hi_m[idx]) | (t_s >= fits.valid_until_s[idx])
                 | ~np.isfinite(fits.valid_lo_m[idx]))
        k, t_k = idx[stale], t_s[stale]
        lo_k, hi_k = lo[stale] - 2 * FIT_MARGIN_M, hi[stale] + FIT_MARGIN_M
        while k.size:
            # one fit from the earliest clock; satellites whose clocks are already past its validity
            # (clocks differ between fleet-wide events) get the next fit from theirs
            t_fit = float(np.min(t_k))
            fit = self.force.atmosphere.local_fit(lo_k, hi_k, t_fit)
            done = (t_k < fit.valid_until_s) | (t_k <= t_fit)
            kd = k[done]
            fits.h_ref_m[kd] = fit.h_ref_m[done]
            fits.c0[kd] = fit.c0[done]
            fits.c1_per_m[kd] = fit.c1_per_m[done]
            fits.c2_per_m2[kd] = fit.c2_per_m2[done]
            fits.valid_lo_m[kd] = np.maximum(fit.valid_lo_m, lo_k)[done]
            fits.valid_hi_m[kd] = np.minimum(fit.valid_hi_m, hi_k)[done]
            fits.valid_until_s[kd] = np.broadcast_to(fit.valid_until_s, done.shape)[done]
            k, t_k, lo_k, hi_k = k[~done], t_k[~done], lo_k[~done], hi_k[~done]

    def _fit_limited_span_s(self, idx: np.ndarray, lo: np.ndarray, t_ns) -> np.ndarray:
        """Longest step (n,) before a satellite's fit expires or it decays out of its fit's span."""
        if not self.force.drag:
            return np.full(idx.size, np.inf)
        f = self.state.fleet
        fits = self.state.fits
        t_s = np.asarray(t_ns) / NS
        until = fits.valid_until_s[idx] - t_s
        r = np.linalg.norm(f.state_eci[idx, :3], axis=1)
        dh = r - self.force.earth.re_m - fits.h_ref_m[idx]
        rho = np.exp(fits.c0[idx] + dh * (fits.c1_per_m[idx] + dh * fits.c2_per_m2[idx]))
        rate = rho * f.cd_area_m2[idx] / f.mass_kg[idx] * np.sqrt(self.force.earth.mu_m3ps2 * r)
        room = np.maximum(lo - fits.valid_lo_m[idx], 100.0)
        with np.errstate(divide="ignore"):
            decay_span = np.where(rate > 0, 0.5 * room / np.where(rate > 0, rate, 1.0), np.inf)
        return np.maximum(np.minimum(until, decay_span), 1.0)

    def _propagate_watching_floor(self, sel: np.ndarray, dt_s: float, thrust: bool, t0_ns: int) -> None:
        """Propagate satellites near the reentry floor with dense output and locate ``h(t) = floor``.

        The g-function is the altitude above the floor; its first decreasing root within the step is
        found to ``detector.threshold_s`` and the satellite is retired there (state at the crossing).
        """
        f = self.state.fleet
        earth = self.force.earth
        dyn = self._dynamics(thrust)
        y0, pars = self._initial_vector(sel, thrust, t0_ns)
        res = propagate_fleet(dyn, y0, pars, dt_s, tol=self.force.tol, dense=True)
        names = dyn.state_names
        floor = self.config.reentry_floor_m
        for j, k in enumerate(sel):
            if res.status[j] != STATUS_OK:
                self.retire(k, FAILED, t0_ns, "numerical_failure",
                            "non-finite state or integrator failure; satellite retired")
                continue

            def g(t, j=j):
                y = res.dense(t)[j]
                return _altitude_m(y[:3], earth) - floor

            roots = locate_roots(g, 0.0, dt_s, self.config.detector, direction=-1, first_only=True)
            t_c = roots[0] if roots else dt_s
            y = res.dense(t_c)[j] if roots else res.y_end[j]
            f.state_eci[k] = y[:6]
            if thrust:
                f.mass_kg[k] = y[names.index("mass_kg")]
            if dyn.drag_dv:
                f.drag_dv_mps[k] += y[names.index("drag_dv_mps")]
            if roots:
                self.retire(k, REENTERED, t0_ns + int(round(t_c * NS)), "reentry",
                            f"altitude fell below {floor / 1e3:.0f} km; satellite retired")

    def orbit_period_s(self, k: int) -> float:
        """Keplerian period of satellite ``k``'s osculating orbit now, s."""
        a = cartesian_to_nonsingular(self.state.fleet.state_eci[k], self.force.earth.mu_m3ps2)[0]
        return 2 * np.pi * np.sqrt(abs(a) ** 3 / self.force.earth.mu_m3ps2)

    def dense_single(self, k: int, dt_s: float):
        """Dense output of satellite ``k`` over ``dt_s`` from its own clock (not advancing it)."""
        thrust = bool(self.state.burns.burning[k])
        y0, pars = self._initial_vector(np.array([k]), thrust, self.state.t_sat_ns[k])
        return propagate_fleet(self._dynamics(thrust), y0, pars, dt_s, tol=self.force.tol, dense=True)


def _altitude_m(r_eci_m: np.ndarray, earth) -> float:
    """Altitude of the shape the run uses (sphere: |r| - Re; ellipsoid: geodetic height)."""
    if earth.earth_shape == "ellipsoid":
        return float(geodetic_lat_lon_height(r_eci_m, earth.re_m, earth.flattening)[2])
    return float(np.linalg.norm(r_eci_m) - earth.re_m)
