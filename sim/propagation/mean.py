"""Semi-analytic mean-element propagation of many satellites at once (J2 secular + drag decay).

The state of each satellite is its mean near-circular element set ``(a_m, ex, ey, i_rad, raan_rad,
alpha_rad)`` (:mod:`sim.mean_elements`; alpha = argp + M). Its rate is

- the zonal secular rates of :func:`sim.mean_elements.secular_rates` (first-order J2 exact in e, the
  J2^2 terms for raan, the eccentricity-vector rotation and alpha, and the Eckstein–Hechler J3..J6
  terms if ``earth.zonals`` is set); plus
- the orbit-averaged drag rates of :func:`drag_rates`: the Gauss variational equations
  (Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., ch. 9, Gaussian form of the
  variation of parameters, written in the nonsingular elements) averaged over one orbit in time.

Orbit average
-------------
The drag average (trapezoidal rule in the eccentric argument of latitude, J2 short-period radius and
semi-major axis, mean-not-osculating correction, automatic node count, its error bound and references) is
derived in the docstring of :mod:`sim.propagation.averaged_rates`, which holds the rate kernels; the
stepping state of a run is :mod:`sim.propagation.mean_run`, the Lawson step's frame and dense output
:mod:`sim.propagation.lawson`.

Integration
-----------
Lawson's integrating-factor RK4 (J. D. Lawson, *Generalized Runge–Kutta processes for stable systems
with large Lipschitz constants*, SIAM J. Numer. Anal. 4, 1967): per step the eccentricity vector is
integrated in a frame rotating with the J2 apsidal rate ``w0`` about the point ``E* = E0 - E0'/(i w0)``
(complex ``E = ex + i ey``; with J3 this is the frozen eccentricity), so the rotation — the only fast
motion — is exact whatever the step, and the rest (a, i, raan, alpha and the slow remainder of E) is
smooth on the scale of weeks. Steps are equal, at most ``step_s`` (default 10 days; 1 day for a density
that changes with time, whose day-to-day and UT variations longer steps would alias), independent of the
output times; outputs come from the cubic Hermite interpolant of each step in the rotating frame
(E. Hairer, S. P. Nørsett & G. Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., sec. II.6),
rotated back. The right-hand side at each step's end is the next step's first stage (4 evaluations per
step). With drag the atmosphere is used through its local log-density fit (``local_fit``, refreshed when
a satellite leaves its altitude range or the fit's validity time passes; exact for the exponential
model), so the density is sampled at the RK4 stage times.

A satellite whose ``|da|`` over a step would exceed ``MAX_DA_PER_STEP_M`` (near reentry) takes that step
in equal sub-steps on its own. A satellite whose mean perigee altitude ``a (1 - e) - re`` falls below
``floor_altitude_m`` is flagged ``STATUS_DECAYED`` (the crossing located on the step's interpolant) and
is NaN afterwards; one whose state turns non-finite is flagged ``STATUS_NONFINITE``. The others are
unaffected.

Cost and accuracy (``python benchmarks/propagation.py --skip throughput,accuracy``: 500 satellites,
500-600 km, 40-98 deg, e = 0.001, exponential atmosphere, 1 year, daily output): 37 steps of 4 right-hand
sides with 8 nodes, 75-100 ms of CPU against 11-15 s for the numerical J2 + drag run (140-260x in wall
time on a loaded 2-core machine); 1-year mean-a decay within 0.03 % and node drift within 1e-5 of the
numerical run converted to mean elements. Against 0.25-day steps, the 10-day steps change a by < 3 cm,
the e-vector by < 3e-7 and alpha by < 1e-4 rad over that year.

Example
-------
>>> import numpy as np
>>> from sim.constants import EarthModel
>>> from sim.forces.atmosphere import ExponentialAtmosphere
>>> from sim.propagation.mean import propagate_mean
>>> atm = ExponentialAtmosphere(3.614e-13, 700e3, 88667.0)
>>> m0 = np.array([[6378137.0 + 550e3, 0.0, 0.0, np.radians(53.0), 0.0, 0.0]])
>>> traj = propagate_mean(m0, np.array([0.0, 86400.0]), EarthModel(), np.array([0.022]), atm)
>>> traj.elements.shape, int(traj.status[0])
((1, 2, 6), 0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.constants import DAY_S, EarthModel
from sim.mean_elements import MAX_ECCENTRICITY
from sim.propagation.averaged_rates import (
    DEFAULT_NODES,
    MAX_NODES,
    MIN_NODES,
    QUADRATURE_TOL,
    _as2d,
    drag_rates,
    mean_rates,
)
from sim.propagation.averaged_rates import _j2_secular as _j2_secular
from sim.propagation.mean_run import (
    FIT_MARGIN_M,
    MAX_DA_PER_STEP_M,
    MIN_ROTATION_RAD,
    MIN_STEP_S,
    STATUS_DECAYED,
    STATUS_NONFINITE,
    STATUS_OK,
    _Run,
)

__all__ = [
    "DEFAULT_FLOOR_M",
    "DEFAULT_NODES",
    "DEFAULT_STEP_S",
    "FIT_MARGIN_M",
    "MAX_DA_PER_STEP_M",
    "MAX_NODES",
    "MIN_NODES",
    "MIN_ROTATION_RAD",
    "MIN_STEP_S",
    "QUADRATURE_TOL",
    "STATUS_DECAYED",
    "STATUS_NONFINITE",
    "STATUS_OK",
    "TIME_VARYING_STEP_S",
    "MeanTrajectory",
    "drag_rates",
    "mean_rates",
    "propagate_mean",
]

#: Default step for a time-independent density (or none), s.
DEFAULT_STEP_S = 10.0 * DAY_S
#: Default step when the density model changes with time (its fits expire), s: RK4 samples the density at
#: the stage times, and longer steps alias the day-to-day and UT variations (NRLMSIS, 60 days at 400-600 km:
#: +0.4 % of decay with 10-day steps, <= 0.05 % with 1-day steps, against 1-hour steps).
TIME_VARYING_STEP_S = DAY_S
DEFAULT_FLOOR_M = 100e3


@dataclass(frozen=True)
class MeanTrajectory:
    """Result of :func:`propagate_mean`.

    Attributes
    ----------
    t_s : (k,) output times, s since the scenario epoch.
    elements : (n, k, 6) mean elements (raan and alpha continuous, not wrapped); NaN after a
        satellite's status left ``STATUS_OK``.
    status : (n,) ``STATUS_OK``, ``STATUS_DECAYED`` or ``STATUS_NONFINITE``.
    t_stop_s : (n,) time the status changed (NaN while OK), s.
    """

    t_s: np.ndarray
    elements: np.ndarray
    status: np.ndarray
    t_stop_s: np.ndarray


def _validate(m, t_out, b, earth, step_s, floor_m, t0_s, n_nodes, atmosphere):
    n = m.shape[0]
    if t_out.ndim != 1 or t_out.size == 0:
        raise ValueError(f"t_out_s: expected a non-empty 1-D array, got shape {t_out.shape}")
    if np.any(~np.isfinite(t_out)) or np.any(np.diff(t_out) < 0) or t_out[0] < t0_s:
        raise ValueError(f"t_out_s: must be finite, non-decreasing and >= t0_s = {t0_s} s")
    if b.shape != (n,):
        raise ValueError(f"ballistic_m2pkg: expected shape ({n},) or a scalar, got {b.shape}")
    if np.any(~np.isfinite(b)) or np.any(b < 0):
        raise ValueError(f"ballistic_m2pkg: must be finite and >= 0 m^2/kg, got min {b.min()}")
    if step_s is not None and not step_s > 0:
        raise ValueError(f"step_s: must be > 0 s or None, got {step_s}")
    if not 0 <= floor_m:
        raise ValueError(f"floor_altitude_m: must be >= 0 m, got {floor_m}")
    if n_nodes is not None and n_nodes < MIN_NODES:
        raise ValueError(f"n_nodes: must be >= {MIN_NODES} or None, got {n_nodes}")
    if atmosphere is not None and not hasattr(atmosphere, "density_kgpm3"):
        raise ValueError("atmosphere: must provide density_kgpm3(altitude_m, t_s) or be None")
    finite = np.all(np.isfinite(m), axis=1)
    e = np.hypot(m[finite, 1], m[finite, 2])
    if np.any(e >= MAX_ECCENTRICITY):
        raise ValueError(f"mean_ns0: eccentricity must be < {MAX_ECCENTRICITY}, got max {e.max()}")
    if np.any(m[finite, 0] <= earth.re_m):
        raise ValueError(f"mean_ns0: semi-major axis must exceed Re = {earth.re_m} m")


def propagate_mean(mean_ns0: np.ndarray, t_out_s: np.ndarray, earth: EarthModel, ballistic_m2pkg=0.0,
                   atmosphere=None, step_s: float | None = None,
                   floor_altitude_m: float = DEFAULT_FLOOR_M, t0_s: float = 0.0,
                   n_nodes: int | None = DEFAULT_NODES) -> MeanTrajectory:
    """Propagate mean elements of a fleet (Lawson RK4 on :func:`mean_rates`, Hermite dense output).

    Parameters
    ----------
    mean_ns0 : (n, 6) or (6,) mean elements at ``t0_s`` (m, -, -, rad, rad, rad), e < 0.1.
    t_out_s : (k,) non-decreasing output times >= ``t0_s``, s.
    earth : Earth constants (zonals in ``earth.zonals`` switch on the J3..J6 secular terms).
    ballistic_m2pkg : (n,) or scalar ``C_D A / m``, m^2/kg (ignored when ``atmosphere`` is None).
    atmosphere : atmosphere model or None (no drag); its ``local_fit`` is used when it has one.
    step_s : longest step, s (the span to ``t_out_s[-1]`` is cut in equal steps), or None:
        ``DEFAULT_STEP_S`` (10 days) for a time-independent density and ``TIME_VARYING_STEP_S`` (1 day) for a
        model whose fits expire (solar activity, NRLMSIS); a model without ``local_fit`` counts as static.
    floor_altitude_m : mean perigee altitude below which a satellite is flagged decayed, m.
    t0_s : epoch of ``mean_ns0``, s since the scenario epoch.
    n_nodes : nodes of the drag orbit average (>= 4), or None (automatic, see :mod:`sim.propagation.averaged_rates`).

    Returns
    -------
    :class:`MeanTrajectory` with ``elements`` of shape (n, k, 6) (a (6,) input still gives n = 1).
    """
    m0, _ = _as2d(mean_ns0, "mean_ns0")
    t_out = np.asarray(t_out_s, dtype=float)
    n = m0.shape[0]
    b = np.asarray(ballistic_m2pkg, dtype=float)
    if b.ndim == 0:
        b = np.full(n, float(b))
    _validate(m0, t_out, b, earth, step_s, floor_altitude_m, t0_s, n_nodes, atmosphere)
    run = _Run(m0, t_out, earth, b, atmosphere, float(floor_altitude_m), n_nodes, float(t0_s))
    if step_s is None:
        step_s = TIME_VARYING_STEP_S if run.fits is not None and run.fits.time_varying else DEFAULT_STEP_S
    span = float(t_out[-1]) - float(t0_s)
    n_steps = max(1, int(np.ceil(span / step_s - 1e-9))) if span > 0 else 0
    bounds = float(t0_s) + span * np.arange(n_steps + 1) / max(n_steps, 1)
    if n_steps:
        bounds[-1] = float(t_out[-1])
    for k in range(n_steps):
        idx = np.flatnonzero(run.status == STATUS_OK)
        if idx.size == 0:
            break
        run.advance(idx, bounds[k], bounds[k + 1])
    # Outputs are written time-major (each step's block is contiguous); elements is the (n, k, 6) view.
    return MeanTrajectory(t_s=t_out.copy(), elements=run.out.transpose(1, 0, 2), status=run.status,
                          t_stop_s=run.t_stop)
