"""The stepping state of one :func:`sim.propagation.mean.propagate_mean` call.

:class:`Run` holds the fleet's mean elements, rates, status codes and outputs and advances them by
Lawson RK4 steps (:mod:`sim.propagation.lawson`), sub-stepping satellites that decay fast and flagging
reentry and non-finite states; :class:`_Fits` keeps each satellite's local log-density fit for the drag
average (:mod:`sim.propagation.averaged_rates`); :class:`_Ephemeris` the Sun and Moon positions at the
stage times (:mod:`sim.propagation.averaged_third_body`, :mod:`sim.propagation.averaged_srp`). See
"Integration" in :mod:`sim.propagation.mean`.
"""

from __future__ import annotations

import numpy as np

from sim.forces.third_body import position_m
from sim.kernels.mean_elements import has_zonals
from sim.kernels.secular import j2_secular_part, secular_rates
from sim.propagation.averaged_rates import (
    auto_nodes,
    excursions_m,
    nodes_from_profile,
    orbit_average,
)
from sim.propagation.averaged_srp import srp_rates
from sim.propagation.averaged_third_body import third_body_rates
from sim.propagation.lawson import Dense, Frame

STATUS_OK = 0
STATUS_NONFINITE = 1
#: Mean perigee altitude fell below the floor (reentry).
STATUS_DECAYED = 3
#: Largest change of mean semi-major axis in one RK4 step, m; faster-decaying satellites sub-step.
MAX_DA_PER_STEP_M = 5_000.0
MIN_STEP_S = 1.0
#: Extra altitude span of a density fit beyond the orbit's own, m (covers one step's decay).
FIT_MARGIN_M = MAX_DA_PER_STEP_M + 2_000.0
#: Below this rotation per step (rad) the eccentricity vector is integrated without the rotating frame.
MIN_ROTATION_RAD = 1e-3


def _plus(f, extra):
    return f if extra is None else f + extra


class Run:
    """Mutable state of one :func:`propagate_mean` call: elements, their rates, status, outputs, fits."""

    def __init__(self, m0, t_out, earth, b, atmosphere, floor_m, n_nodes, t0_s, third_body=(), epoch=None,
                 cr=None):
        n = m0.shape[0]
        self.earth, self.b, self.atm, self.floor_m, self.t_out = earth, b, atmosphere, floor_m, t_out
        self.bodies = tuple(third_body)
        self.cr = cr if cr is not None and bool(np.any(cr > 0)) else None
        needed = set(self.bodies) | ({"sun"} if self.cr is not None else set())
        self.eph = _Ephemeris(epoch, tuple(sorted(needed))) if needed else None
        self.fixed_nodes = n_nodes
        self.nodes = n_nodes or 6
        self.zonal = has_zonals(earth)
        self.drag = atmosphere is not None and bool(np.any(b > 0))
        self.fits = _Fits(atmosphere, b) if self.drag else None
        self.y = m0.copy()
        self.status = np.where(np.all(np.isfinite(m0), axis=1), STATUS_OK, STATUS_NONFINITE)
        self.t_stop = np.where(self.status == STATUS_OK, np.nan, t0_s)
        below = (self.status == STATUS_OK) & (self.perigee_m(m0) < floor_m)
        self.status[below] = STATUS_DECAYED
        self.t_stop[below] = t0_s
        self.out = np.full((t_out.size, n, 6), np.nan)  # time-major
        ok = np.flatnonzero(self.status == STATUS_OK)
        at0 = np.flatnonzero(t_out <= t0_s)
        self.out[at0[:, None], ok] = m0[ok][None, :, :]
        self.f = np.zeros((n, 6))
        self.w = np.zeros(n)
        if ok.size:
            self.choose_nodes(ok, t0_s)
            with np.errstate(all="ignore"):
                self.f[ok], self.w[ok] = self.rates(m0[ok], t0_s, ok)

    def perigee_m(self, y):
        return y[:, 0] * (1.0 - np.hypot(y[:, 1], y[:, 2])) - self.earth.re_m

    def span_m(self, y):
        """Lowest and highest altitude of the drag nodes of each row, m."""
        e = np.hypot(y[:, 1], y[:, 2])
        first, second = excursions_m(y[:, 0], e, y[:, 3], self.earth)
        mid = y[:, 0] * (1.0 - self.earth.j2 * (self.earth.re_m / y[:, 0]) ** 2 * 1.5) - self.earth.re_m
        j2 = 2.25 * self.earth.j2 * self.earth.re_m**2 / y[:, 0]
        return mid - first - 2.0 * second, mid + first + 2.0 * second + j2

    def choose_nodes(self, idx, t):
        if self.fixed_nodes is not None or not self.drag:
            return
        y = self.y[idx]
        a, e, inc = y[:, 0], np.hypot(y[:, 1], y[:, 2]), y[:, 3]
        if not self.fits.usable:
            self.nodes = nodes_from_profile(a, e, inc, self.earth, lambda alt: self.atm.density_kgpm3(alt, t))
            return
        h_ref, _, c1, c2 = self.fits.coefficients(idx, y, t, self.span_m)
        first, second = excursions_m(a, e, inc, self.earth)
        slope = np.abs(c1 + 2.0 * c2 * (a - self.earth.re_m - h_ref)) + 2.0 * np.abs(c2) * (first + second)
        with np.errstate(invalid="ignore"):
            self.nodes = auto_nodes(np.nanmax(first * slope, initial=0.0), np.nanmax(second * slope, initial=0.0))

    def rates(self, y, t, idx):
        """Rates (m, 6) of rows ``idx`` at states ``y`` (m, 6) and time ``t``, and their J2 apsidal rate (m,)."""
        a, ex, ey, inc = y[:, 0], y[:, 1], y[:, 2], y[:, 3]
        w, raan_dot, alpha_dot = j2_secular_part(a, ex * ex + ey * ey, inc, self.earth)
        if self.zonal:
            f = secular_rates(y, self.earth)
        else:
            f = np.empty_like(y)
            f[:, 0] = 0.0
            f[:, 1] = -w * ey
            f[:, 2] = w * ex
            f[:, 3] = 0.0
            f[:, 4] = raan_dot
            f[:, 5] = alpha_dot
        if self.drag:
            density, b = self.fits.density(idx, y, t, self.span_m)
            f[:, :5] += orbit_average(a, ex, ey, inc, b, self.earth, density, self.nodes)[:, :5]
        if self.bodies:
            pos = self.eph.at(t)
            f += third_body_rates(y, {k: pos[k] for k in self.bodies}, self.earth)
        return f, w

    def srp_forcing(self, idx, y0, f0, t, h):
        """SRP rates (m, 6) of rows ``idx`` held over the step ``[t, t + h]``: evaluated once, at the midpoint
        (time ``t + h/2``, state ``y0 + h/2 f0``), which makes the SRP part of the step second order."""
        ym = y0 + (0.5 * h) * f0
        return srp_rates(ym, self.eph.at(t + 0.5 * h)["sun"], self.cr[idx], self.earth)

    def advance(self, idx, t, t_end):
        """Advance rows ``idx`` (all OK) from ``t`` to ``t_end``, writing the outputs in ``(t, t_end]``.

        Rows whose ``|da|`` over the step would exceed ``MAX_DA_PER_STEP_M`` take it in equal sub-steps.
        """
        h = t_end - t
        self.choose_nodes(idx, t)
        fast = (np.abs(self.f[idx, 0]) * h > MAX_DA_PER_STEP_M) & (h > MIN_STEP_S)
        if not np.all(fast):
            self.lawson_step(idx[~fast], t, t_end)
        if np.any(fast):
            fidx = idx[fast]
            n_sub = int(np.ceil(np.max(np.abs(self.f[fidx, 0])) * h / MAX_DA_PER_STEP_M))
            n_sub = max(2, min(n_sub, int(np.ceil(h / MIN_STEP_S))))
            sub = t + h * np.arange(n_sub + 1) / n_sub
            sub[-1] = t_end
            for k in range(n_sub):
                live = fidx[self.status[fidx] == STATUS_OK]
                if live.size == 0:
                    break
                self.advance(live, sub[k], sub[k + 1])

    def lawson_step(self, idx, t, t_end):
        """One integrating-factor RK4 step of rows ``idx``, then outputs, decay and non-finite checks."""
        h = t_end - t
        y0, f0, w = self.y[idx], self.f[idx], self.w[idx].copy()
        with np.errstate(all="ignore"):
            extra = self.srp_forcing(idx, y0, f0, t, h) if self.cr is not None else None
            if extra is not None:
                f0 = f0 + extra
            rot = np.abs(w * h) >= MIN_ROTATION_RAD
            w[~rot] = 0.0
            inv_w = np.where(rot, 1.0 / np.where(rot, w, 1.0), 0.0)
            centre = np.stack([np.where(rot, y0[:, 1] - f0[:, 2] * inv_w, 0.0),
                               np.where(rot, y0[:, 2] + f0[:, 1] * inv_w, 0.0)], axis=1)
            frame = Frame(w, centre)
            half, full = frame.turn(0.5 * h), frame.turn(h)
            z0 = frame.to_rotating(y0, None)
            g1 = frame.derivative(y0, f0, None)
            ya = frame.to_inertial(z0 + 0.5 * h * g1, half)
            g2 = frame.derivative(ya, _plus(self.rates(ya, t + 0.5 * h, idx)[0], extra), half)
            yb = frame.to_inertial(z0 + 0.5 * h * g2, half)
            g3 = frame.derivative(yb, _plus(self.rates(yb, t + 0.5 * h, idx)[0], extra), half)
            yc = frame.to_inertial(z0 + h * g3, full)
            g4 = frame.derivative(yc, _plus(self.rates(yc, t_end, idx)[0], extra), full)
            z1 = z0 + h / 6.0 * (g1 + 2.0 * (g2 + g3) + g4)
            y1 = frame.to_inertial(z1, full)
            f1, w1 = self.rates(y1, t_end, idx)
            g5 = frame.derivative(y1, _plus(f1, extra), full)
        dense = Dense(frame, z0, z1, h * g1, h * g5, t, h)
        bad = ~np.isfinite(y1.sum(axis=1) + f1.sum(axis=1))
        with np.errstate(invalid="ignore"):
            low = ~bad & (self.perigee_m(y1) < self.floor_m)
        stop = np.full(idx.size, np.inf)
        stop[bad] = t_end
        if np.any(low):
            stop[low] = dense.crossing_s(np.flatnonzero(low), self.floor_m, self.earth.re_m)
        j0, j1 = np.searchsorted(self.t_out, [t, t_end], side="right")
        if j1 > j0:
            t_j = self.t_out[j0:j1]
            vals = dense.at(t_j)
            vals[t_j[:, None] >= stop[None, :]] = np.nan
            if idx.size == self.y.shape[0]:
                self.out[j0:j1] = vals
            else:
                self.out[j0:j1, idx] = vals
        gone = bad | low
        self.status[idx[bad]] = STATUS_NONFINITE
        self.status[idx[low]] = STATUS_DECAYED
        self.t_stop[idx[gone]] = stop[gone]
        y1[gone] = np.nan
        self.y[idx], self.f[idx], self.w[idx] = y1, f1, w1


class _Fits:
    """Per-satellite local log-density fits (``atmosphere.local_fit``), redone when a row's altitude span
    leaves the fit's range or its validity time passes; a model without ``local_fit`` is called directly."""

    def __init__(self, atmosphere, b):
        n = b.shape[0]
        self.atm, self.b = atmosphere, b
        self.usable = hasattr(atmosphere, "local_fit")
        self.arr = {k: np.full(n, np.nan) for k in ("h_ref", "c0", "c1", "c2")}
        self.lo, self.hi, self.until = np.full(n, np.inf), np.full(n, -np.inf), np.full(n, -np.inf)
        self.static = False
        self.time_varying = False
        self.cache = None

    def coefficients(self, idx, y, t, span_m):
        """``(h_ref, c0, c1, c2)`` (m,) each for rows ``idx`` at states ``y`` (m, 6) and time ``t``;
        ``span_m(y)`` gives the altitude range the fit must cover."""
        if not self.static:
            lo, hi = span_m(y)
            stale = (lo < self.lo[idx]) | (hi > self.hi[idx]) | (t >= self.until[idx])
            if np.any(stale):
                k = idx[stale]
                fit = self.atm.local_fit(lo[stale] - FIT_MARGIN_M, hi[stale] + FIT_MARGIN_M, t)
                for key, val in (("h_ref", fit.h_ref_m), ("c0", fit.c0), ("c1", fit.c1_per_m),
                                 ("c2", fit.c2_per_m2)):
                    self.arr[key][k] = val
                self.lo[k], self.hi[k] = fit.valid_lo_m, fit.valid_hi_m
                self.until[k] = fit.valid_until_s
                done = np.isfinite(self.arr["c0"])
                self.static = bool(np.all(np.isneginf(self.lo[done]) & np.isposinf(self.hi[done])
                                          & np.isposinf(self.until[done])))
                self.time_varying = self.time_varying or bool(np.any(np.isfinite(self.until[k])))
        return tuple(self.arr[k][idx] for k in ("h_ref", "c0", "c1", "c2"))

    def density(self, idx, y, t, span_m):
        """The density function of rows ``idx`` for :func:`orbit_average` (overwrites its argument) and
        their ballistic coefficients; reused while ``idx`` is the same array and the fits are static."""
        if self.cache is not None and self.cache[0] is idx:
            return self.cache[1]
        b = self.b[idx]
        if not self.usable:
            atm = self.atm

            def density(alt):
                return np.asarray(atm.density_kgpm3(alt, t), dtype=float)
            return density, b
        h_ref, c0, c1, c2 = self.coefficients(idx, y, t, span_m)
        if not np.any(c2):
            k0 = c0 - c1 * h_ref

            def density(alt):
                alt *= c1
                alt += k0
                return np.exp(alt, out=alt)
        else:
            def density(alt):
                alt -= h_ref
                return np.exp(c0 + alt * (c1 + c2 * alt), out=alt)
        self.cache = (idx, (density, b)) if self.static else None
        return density, b


class _Ephemeris:
    """Geocentric inertial positions of the bodies at the times the run asks for (m), from
    :func:`sim.forces.third_body.position_m`; :meth:`prefetch` computes many times in one call."""

    def __init__(self, epoch, bodies):
        self.epoch, self.bodies = epoch, bodies
        self.cache: dict[float, dict[str, np.ndarray]] = {}

    def prefetch(self, t_s):
        t = np.unique(np.asarray(t_s, dtype=float))
        t = t[[float(x) not in self.cache for x in t]]
        if t.size == 0:
            return
        pos = {b: position_m(b, self.epoch, t) for b in self.bodies}
        for k, x in enumerate(t):
            self.cache[float(x)] = {b: pos[b][k] for b in self.bodies}

    def at(self, t):
        t = float(t)
        if t not in self.cache:
            self.prefetch(np.array([t]))
        return self.cache[t]
