"""Whole-fleet numerical propagation with heyoka's batch-mode Taylor integrator.

Why heyoka: measured on this project's reference machine for J2 + exponential drag, 10,000 satellites
x 1 day at ~0.6 m error, heyoka's batch Taylor integrator ran ~4x faster than fixed-step RK8 in numba or
numpy and ~6x faster than scipy's DOP853 (see ``DESIGN.md``). It is also exact to its tolerance over
years, has zero-cost dense output, and one compiled integrator serves every satellite because all
per-satellite quantities (C_D A, density fit, thrust) are runtime parameters.

One call advances every satellite: states ``(n, n_state)`` in, ``(n, n_state)`` out (optionally also
on an output grid ``(n, k, n_state)`` and as dense output). Satellites are packed into SIMD batches
of ``batch_size`` (4 doubles on AVX2); an incomplete last batch is padded with copies.

Per-satellite numerical trouble (a non-finite state, a satellite falling through the Earth) never
aborts the fleet: the satellite gets a status code and NaN rows, the rest of its batch is re-run.

With SRP the integrator also carries terminal events at the Earth's shadow edges whose callbacks let the
integration go on: they only end a step there, each lane at its own edges
(:meth:`sim.propagation.dynamics.Dynamics.step_events`, :func:`sim.forces.srp.edge_monitor_expr`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.propagation.dynamics import Dynamics

#: Default relative/absolute tolerance of the Taylor integrator. Chosen by measurement: 30 days at
#: 400 km under strong drag, 0.23 m maximum position error against a 1e-16 run (1e-11 gives 0.93 m).
DEFAULT_TOL = 1e-12
#: Tolerance for spans up to :data:`SHORT_SPAN_S`: the error grows with the span, and for a week or less
#: 1e-11 keeps it well under a metre (measured: 7 days at 400 km under strong drag, see the tests).
SHORT_SPAN_TOL = 1e-11
SHORT_SPAN_S = 10 * 86400.0
BATCH_SIZE = 4


def default_tolerance(span_s: float) -> float:
    """The integrator tolerance that keeps the position error under ~1 m over a span of ``span_s``."""
    return SHORT_SPAN_TOL if span_s <= SHORT_SPAN_S else DEFAULT_TOL

STATUS_OK = 0
STATUS_NONFINITE = 1
#: Stopped below a floor altitude (:func:`sim.propagation.fleet.propagate_states` with ``floor_altitude_m``); the
#: same code as the mean-element propagator's ``STATUS_DECAYED``.
STATUS_REENTERED = 3

_CACHE: dict[tuple[str, float, int], object] = {}


def _continue(ta, d_sgn) -> bool:
    """Callback of a step-cutting event (scalar integrator): the step ends there, the integration goes on."""
    return True


def _continue_lane(ta, d_sgn, lane) -> bool:
    """Callback of a step-cutting event (batch integrator)."""
    return True


def integrator(dyn: Dynamics, tol: float = DEFAULT_TOL, batch_size: int = BATCH_SIZE):
    """The compiled batch integrator for ``dyn`` (compiled once per process and reused)."""
    key = (dyn.key(), float(tol), int(batch_size))
    ta = _CACHE.get(key)
    if ta is None:
        import heyoka as hy

        n_state = len(dyn.state_names)
        n_par = len(dyn.par_names)
        init = np.zeros((n_state, batch_size))
        init[0] = 7.0e6
        init[4] = 7.5e3
        if "mass_kg" in dyn.state_names:
            init[dyn.state_names.index("mass_kg")] = 1.0
        kwargs = {"tol": tol, "compact_mode": False}
        if n_par:
            kwargs["pars"] = np.zeros((n_par, batch_size))
        cuts = dyn.step_events()  # terminal events that only end a step (the shadow's edges): never stop
        if batch_size == 1:  # one satellite alone (a burn's own clock): the scalar integrator wastes no lanes
            if n_par:
                kwargs["pars"] = kwargs["pars"][:, 0]
            if cuts:
                kwargs["t_events"] = [hy.t_event(g, callback=_continue) for g in cuts]
            ta = hy.taylor_adaptive(dyn.system(), init[:, 0], **kwargs)
        else:
            if cuts:
                kwargs["t_events"] = [hy.t_event_batch(g, callback=_continue_lane) for g in cuts]
            ta = hy.taylor_adaptive_batch(dyn.system(), init, **kwargs)
        _CACHE[key] = ta
    return ta


@dataclass
class FleetResult:
    """Result of :func:`propagate_fleet`.

    Attributes
    ----------
    y_end : (n, n_state) states at the final time.
    y_grid : (n, k, n_state) states on the output grid, or None.
    status : (n,) int status codes (``STATUS_OK``, ``STATUS_NONFINITE``).
    dense : :class:`FleetDense` or None.
    """

    y_end: np.ndarray
    y_grid: np.ndarray | None
    status: np.ndarray
    dense: FleetDense | None = None


class FleetDense:
    """Dense output of one fleet propagation: ``dense(t_s) -> (n, n_state)`` for t in [0, t_end].

    Satellites that failed during the propagation evaluate to NaN.
    """

    def __init__(self, n: int, n_state: int, batch_size: int):
        self._parts: list[tuple[np.ndarray, object]] = []
        self.n = n
        self.n_state = n_state
        self.batch_size = batch_size

    def _add(self, lanes: np.ndarray, c_out) -> None:
        self._parts.append((lanes, c_out))

    def __call__(self, t_s: float) -> np.ndarray:
        out = np.full((self.n, self.n_state), np.nan)
        tt = np.full(self.batch_size, float(t_s))
        for lanes, c_out in self._parts:
            out[lanes] = np.asarray(c_out(tt)).T[: lanes.size]
        return out


def propagate_fleet(dyn: Dynamics, y0: np.ndarray, pars: np.ndarray | None, duration_s,
                    t_grid_s: np.ndarray | None = None, tol: float = DEFAULT_TOL, dense: bool = False,
                    batch_size: int = BATCH_SIZE) -> FleetResult:
    """Advance every satellite by ``duration_s``.

    Parameters
    ----------
    dyn : the equations of motion.
    y0 : (n, n_state) initial states (``dyn.state_names`` order), at local time 0.
    pars : (n, n_par) runtime parameters (``dyn.par_names`` order); None if the system has none.
    duration_s : propagation span, s (>= 0; the ODE is autonomous, so only the span matters); a scalar, or
        (n,) one span per satellite (then without ``t_grid_s`` or ``dense``).
    t_grid_s : optional (k,) increasing output times in [0, duration_s].
    tol : integrator tolerance.
    dense : also return dense output over [0, duration_s].
    """
    y0 = np.ascontiguousarray(y0, dtype=float)
    n, n_state = y0.shape
    if n_state != len(dyn.state_names):
        raise ValueError(f"y0: expected {len(dyn.state_names)} state columns, got {n_state}")
    n_par = len(dyn.par_names)
    if n_par:
        pars = np.ascontiguousarray(pars, dtype=float)
        if pars.shape != (n, n_par):
            raise ValueError(f"pars: expected shape ({n}, {n_par}), got {pars.shape}")
    per_sat = np.ndim(duration_s) == 1
    if per_sat:
        duration_s = np.asarray(duration_s, dtype=float)
        if duration_s.shape != (n,) or t_grid_s is not None or dense:
            raise ValueError("duration_s: an (n,) array of spans needs no t_grid_s and no dense output")
        if np.any(~(duration_s >= 0)):
            raise ValueError("duration_s: spans must be >= 0 s")
    elif not duration_s >= 0:
        raise ValueError(f"duration_s: must be >= 0 s, got {duration_s}")
    grid = None if t_grid_s is None else np.asarray(t_grid_s, dtype=float)
    if grid is not None and (np.any(np.diff(grid) < 0) or grid[0] < 0 or grid[-1] > duration_s * (1 + 1e-15)):
        raise ValueError("t_grid_s: must be increasing within [0, duration_s]")
    if n == 1 and grid is None and not dense:
        return _run_single(dyn, y0, pars, duration_s, tol)
    ta = integrator(dyn, tol, batch_size)
    y_end = np.full((n, n_state), np.nan)
    y_grid = None if grid is None else np.full((n, grid.size, n_state), np.nan)
    status = np.zeros(n, dtype=np.int8)
    bad = ~np.all(np.isfinite(y0), axis=1)
    status[bad] = STATUS_NONFINITE
    fleet_dense = FleetDense(n, n_state, batch_size) if dense else None
    for start in range(0, n, batch_size):
        idx = np.arange(start, min(start + batch_size, n))
        _run_batch(ta, dyn, y0, pars, idx, duration_s, grid, dense, status, y_end, y_grid, fleet_dense,
                   batch_size)
    return FleetResult(y_end=y_end, y_grid=y_grid, status=status, dense=fleet_dense)


def _run_single(dyn: Dynamics, y0: np.ndarray, pars: np.ndarray | None, duration_s, tol: float) -> FleetResult:
    """One satellite with the scalar integrator (same equations and tolerance as the batch lanes)."""
    import heyoka as hy

    ta = integrator(dyn, tol, 1)
    status = np.zeros(1, dtype=np.int8)
    y_end = np.full_like(y0, np.nan)
    if not np.all(np.isfinite(y0[0])):
        status[0] = STATUS_NONFINITE
        return FleetResult(y_end=y_end, y_grid=None, status=status)
    ta.time = 0.0
    ta.state[:] = y0[0]
    if pars is not None and len(dyn.par_names):
        ta.pars[:] = pars[0]
    span = float(np.atleast_1d(duration_s)[0])
    outcome = ta.propagate_until(span)[0]
    final = np.array(ta.state, copy=True)
    if outcome not in (hy.taylor_outcome.time_limit, hy.taylor_outcome.success) or not np.all(np.isfinite(final)):
        status[0] = STATUS_NONFINITE
    else:
        y_end[0] = final
    return FleetResult(y_end=y_end, y_grid=None, status=status)


def _run_batch(ta, dyn, y0, pars, idx, duration_s, grid, dense, status, y_end, y_grid, fleet_dense,
               batch_size) -> None:
    import heyoka as hy

    ok_outcomes = (hy.taylor_outcome.time_limit, hy.taylor_outcome.success)
    n_par = len(dyn.par_names)
    for _attempt in range(batch_size + 1):
        live = idx[status[idx] == STATUS_OK]
        if live.size == 0:
            return
        # pad the batch with copies of a live member so every SIMD lane has a sane orbit
        lanes = np.concatenate([live, np.full(batch_size - live.size, live[0])])
        ta.set_time(0.0)
        ta.state[:] = y0[lanes].T
        if n_par:
            ta.pars[:] = pars[lanes].T
        c_out = None
        out = None
        if np.ndim(duration_s) == 1:  # one span per lane; padding lanes do not move
            span = np.zeros(batch_size)
            span[: live.size] = duration_s[live]
            ta.propagate_until(span)
        elif dense:
            c_out = ta.propagate_until(duration_s, c_output=True)[0]
            if grid is not None:
                out = np.stack([np.array(c_out(np.full(batch_size, t)), copy=True) for t in grid])
        elif grid is not None:
            lead = grid[0] > 0.0  # heyoka's grid must start at the current time
            g = np.concatenate([[0.0], grid]) if lead else grid
            tg = np.ascontiguousarray(np.repeat(g[:, None], batch_size, axis=1))
            out = np.asarray(ta.propagate_grid(tg)[-1])[1 if lead else 0:]  # (k, n_state, batch)
            if duration_s > grid[-1]:
                ta.propagate_until(duration_s)
        else:
            ta.propagate_until(duration_s)
        outcomes = [r[0] for r in ta.propagate_res]
        final = np.asarray(ta.state).T.copy()
        failed = [k for k, oc in enumerate(outcomes[: live.size])
                  if oc not in ok_outcomes or not np.all(np.isfinite(final[k]))]
        if not failed:
            y_end[live] = final[: live.size]
            if out is not None:
                y_grid[live] = np.transpose(out, (2, 0, 1))[: live.size]
            if fleet_dense is not None:
                fleet_dense._add(live, c_out)
            return
        for k in failed:
            status[live[k]] = STATUS_NONFINITE
    # unreachable in practice: every attempt removes at least one failing lane
