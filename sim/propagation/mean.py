"""Semi-analytic mean-element propagation of many satellites at once (zonal secular rates, drag, lunisolar, SRP).

The state of each satellite is its mean near-circular element set ``(a_m, ex, ey, i_rad, raan_rad,
alpha_rad)`` (:mod:`sim.kernels.mean_elements`; alpha = argp + M). Its rate is

- the zonal secular rates of :func:`sim.kernels.secular.secular_rates` (first-order J2 exact in e, the
  J2^2 terms for raan, the eccentricity-vector rotation and alpha, and the Eckstein–Hechler J3..J6
  terms if ``earth.zonals`` is set); plus
- the orbit-averaged drag rates of :func:`drag_rates`: the Gauss variational equations
  (Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., ch. 9, Gaussian form of the
  variation of parameters, written in the nonsingular elements) averaged over one orbit in time; plus
- with ``third_body``, the Sun's and the Moon's tidal rates averaged over the orbit with the body fixed
  (quadrupole and octupole, Milankovitch's vector form: :mod:`sim.propagation.averaged_third_body`); plus
- with ``cr_area_over_mass_m2pkg``, the SRP rates: Gauss's equations with the numerical model's
  cannonball force and smoothed conical shadow, averaged by an edge-aware quadrature
  (:mod:`sim.propagation.averaged_srp`).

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

Third bodies and SRP
--------------------
The bodies' positions (:func:`sim.forces.third_body.position_m`, the numerical path's series) are taken at
the stage times (one ephemeris call per run for all step bounds and midpoints), and the tidal rates are
evaluated at every stage like the zonal ones (~1.3 us per satellite). The SRP rates cost ~40 us per satellite,
~15x the J2 + drag rates (1,584 satellites in eclipse season: 64 ms against 3.6 ms and 2 ms lunisolar), so
they are evaluated once per step, at its midpoint (time ``t + h/2``, state ``y0 + h/2 f0``), and held over
the step: the SRP part of the step is second order. Both are added to the rates that the Lawson frame
sees, so the e-vector is still integrated in the frame turning with the J2 apsidal rate about the
(now lunisolar- and SRP-forced) centre. The Moon moves 13 deg/day, so its semi-monthly terms need short
steps; against 0.1-day steps over one year (700 km / 98 deg, 550 km / 53 deg, 1,200 km / 87 deg, e <= 0.0014;
the lunisolar effect is up to 61 km along-track, 0.4 deg in raan, 0.018 deg in i):

- Moon: 1-day steps 0.24 m along-track, 5e-8 deg in i, 5e-7 deg in raan (2 days: 4.8 m; 5 days: 0.6 km;
  10 days: 40 km) -> :data:`MOON_STEP_S` = 1 day;
- Sun alone: 5-day steps 1.7 m, 1e-6 deg in i (10 days: 25 m) -> :data:`SUN_STEP_S` = 5 days;
- SRP (``C_R A / m = 0.02 m^2/kg``, 5-10 km along-track and 5e-5 in e a year): 2-day steps 86 m along-track,
  8e-8 in e, 2e-5 deg in raan; 1-day steps 104 m (the eclipse seasons switch on with a kink, so the error
  does not fall with the step until ~0.5 day: 16 m) -> :data:`SRP_STEP_S` = 2 days: ~1 % of the SRP
  effect, far below the drag and lunisolar terms on keeping budgets;
- all three, 1-day steps: ~90 m, 3e-6 deg in i, 5e-5 deg in raan, 1.4e-8 in e.

Mean and osculating elements differ by the tide's and SRP's short-period terms too: the osculating ``a``
swings by ~1 m with the tide and ~0.2 m with SRP (:func:`osculating_a_offset_m`), and 1 m of mean ``a``
is 12 km of along-track drift in 90 days. A mean state made from an osculating one (and back) must carry
that offset. With it, against the numerical heyoka run (700 km SSO near noon, J2 + Sun + Moon + SRP at
0.013 m^2/kg, converted to mean elements every 6 h): the 90-day effect of those forces on the phase (9.9
km) is followed within 10 m, on i within 0.02 %, on raan within 0.2 %, on the e-vector (2.3e-5) within
the J2 theory's conversion noise (6e-7) (``tests/propagation/test_averaged_third_body.py``); over one year (35.4 km of
phase) within 0.4 km, i 0.13 %, raan 0.7 %. Without SRP the 1-year phase effect (40.6 km) is within 40 m.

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
>>> from sim.core.constants import EarthModel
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

from sim.core.constants import DAY_S, EarthModel
from sim.forces.third_body import check_bodies, position_m
from sim.kernels.mean_elements import MAX_ECCENTRICITY
from sim.kernels.shapes import as_rows
from sim.propagation.averaged_rates import (
    DEFAULT_NODES,
    MAX_NODES,
    MIN_NODES,
    QUADRATURE_TOL,
    drag_rates,
    mean_rates,
)
from sim.propagation.averaged_srp import srp_a_offset_m
from sim.propagation.averaged_third_body import tidal_a_offset_m
from sim.propagation.mean_run import (
    FIT_MARGIN_M,
    MAX_DA_PER_STEP_M,
    MIN_ROTATION_RAD,
    MIN_STEP_S,
    STATUS_DECAYED,
    STATUS_NONFINITE,
    STATUS_OK,
    Run,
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
    "MOON_STEP_S",
    "SRP_STEP_S",
    "SUN_STEP_S",
    "TIME_VARYING_STEP_S",
    "MeanTrajectory",
    "drag_rates",
    "mean_rates",
    "osculating_a_offset_m",
    "propagate_mean",
]

#: Default step for a time-independent density (or none), s.
DEFAULT_STEP_S = 10.0 * DAY_S
#: Default step when the density model changes with time (its fits expire), s: RK4 samples the density at
#: the stage times, and longer steps alias the day-to-day and UT variations (NRLMSIS, 60 days at 400-600 km:
#: +0.4 % of decay with 10-day steps, <= 0.05 % with 1-day steps, against 1-hour steps).
TIME_VARYING_STEP_S = DAY_S
#: Default step with the Moon's gravity, s (see "Third bodies and SRP" in the module docstring).
MOON_STEP_S = DAY_S
#: Default step with the Sun's gravity and no Moon, s.
SUN_STEP_S = 5.0 * DAY_S
#: Default step with solar radiation pressure, s.
SRP_STEP_S = 2.0 * DAY_S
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


def _validate_extra(n, third_body, epoch, cr_area_over_mass_m2pkg):
    """Third bodies (checked names, in :data:`sim.forces.third_body.BODIES` order) and C_R A/m ((n,) or None)."""

    bodies = check_bodies(third_body)
    cr = None
    if cr_area_over_mass_m2pkg is not None:
        cr = np.asarray(cr_area_over_mass_m2pkg, dtype=float)
        if cr.ndim == 0:
            cr = np.full(n, float(cr))
        if cr.shape != (n,):
            raise ValueError(f"cr_area_over_mass_m2pkg: expected shape ({n},) or a scalar, got {cr.shape}")
        if np.any(~np.isfinite(cr)) or np.any(cr < 0):
            raise ValueError(f"cr_area_over_mass_m2pkg: must be finite and >= 0 m^2/kg, got min {cr.min()}")
    if (bodies or cr is not None) and epoch is None:
        raise ValueError("epoch: third bodies or SRP need the UTC epoch (datetime64) of t = 0 s")
    if epoch is not None:
        try:
            epoch = np.datetime64(epoch, "ns")
        except (TypeError, ValueError):
            raise ValueError(f"epoch: expected a UTC datetime64, got {epoch!r}") from None
        if np.isnat(epoch):
            raise ValueError("epoch: expected a UTC datetime64, got NaT")
    return bodies, epoch, cr


def _default_step_s(run) -> float:
    """The longest step the run's forces allow (the smallest of the per-force defaults)."""
    steps = [DEFAULT_STEP_S]
    if run.fits is not None and run.fits.time_varying:
        steps.append(TIME_VARYING_STEP_S)
    if "moon" in run.bodies:
        steps.append(MOON_STEP_S)
    if "sun" in run.bodies:
        steps.append(SUN_STEP_S)
    if run.cr is not None:
        steps.append(SRP_STEP_S)
    return min(steps)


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
        raise ValueError(f"mean_nonsingular0: eccentricity must be < {MAX_ECCENTRICITY}, got max {e.max()}")
    if np.any(m[finite, 0] <= earth.re_m):
        raise ValueError(f"mean_nonsingular0: semi-major axis must exceed Re = {earth.re_m} m")


def osculating_a_offset_m(r_m: np.ndarray, mean_nonsingular: np.ndarray, t_s: float, earth: EarthModel,
                          third_body: tuple[str, ...] = (), epoch=None, cr_area_over_mass_m2pkg=None) -> np.ndarray:
    """Osculating minus mean semi-major axis from the third bodies and SRP (the J2 part is the mean-element
    theory's), m: :func:`sim.propagation.averaged_third_body.tidal_a_offset_m` plus
    :func:`sim.propagation.averaged_srp.srp_a_offset_m`.

    A mean state made from an osculating one must subtract it (and add it back on the way out), or its
    mean a is off by up to ~1 m (tide) and ~0.2 m (SRP at 0.02 m^2/kg), i.e. ~12 km and ~1 km of
    along-track drift in 90 days against the numerical path.

    Parameters
    ----------
    r_m : (n, 3) or (3,) inertial positions, m, of the osculating states that ``mean_nonsingular`` (same shape
        (n, 6) or (6,)) were made from, at ``t_s`` seconds after ``epoch``.
    earth, third_body, epoch, cr_area_over_mass_m2pkg : as :func:`propagate_mean`.

    Returns
    -------
    (n,) or () ``a_osc - a_mean``, m (zeros without third bodies and SRP).
    """
    m = np.asarray(mean_nonsingular, dtype=float)
    n = np.atleast_2d(m).shape[0]
    bodies, epoch, cr = _validate_extra(n, third_body, epoch, cr_area_over_mass_m2pkg)
    out = np.zeros(m.shape[:-1])
    needed = set(bodies) | ({"sun"} if cr is not None else set())
    if not needed:
        return out

    pos = {b: position_m(b, epoch, float(t_s)) for b in needed}
    if bodies:
        out = out + tidal_a_offset_m(r_m, m, {b: pos[b] for b in bodies}, earth)
    if cr is not None:
        out = out + srp_a_offset_m(m, pos["sun"], cr if m.ndim == 2 else cr[0], earth)
    return out


def propagate_mean(mean_nonsingular0: np.ndarray, t_out_s: np.ndarray, earth: EarthModel, ballistic_m2pkg=0.0,
                   atmosphere=None, step_s: float | None = None,
                   floor_altitude_m: float = DEFAULT_FLOOR_M, t0_s: float = 0.0,
                   n_nodes: int | None = DEFAULT_NODES, third_body: tuple[str, ...] = (), epoch=None,
                   cr_area_over_mass_m2pkg=None) -> MeanTrajectory:
    """Propagate mean elements of a fleet (Lawson RK4 on :func:`mean_rates`, Hermite dense output).

    Parameters
    ----------
    mean_nonsingular0 : (n, 6) or (6,) mean elements at ``t0_s`` (m, -, -, rad, rad, rad), e < 0.1.
    t_out_s : (k,) non-decreasing output times >= ``t0_s``, s.
    earth : Earth constants (zonals in ``earth.zonals`` switch on the J3..J6 secular terms).
    ballistic_m2pkg : (n,) or scalar ``C_D A / m``, m^2/kg (ignored when ``atmosphere`` is None).
    atmosphere : atmosphere model or None (no drag); its ``local_fit`` is used when it has one.
    step_s : longest step, s (the span to ``t_out_s[-1]`` is cut in equal steps), or None: the smallest
        default of the forces on: ``DEFAULT_STEP_S`` (10 days) for J2 and a time-independent density,
        ``TIME_VARYING_STEP_S`` (1 day) for a model whose fits expire (solar activity, NRLMSIS; a model without
        ``local_fit`` counts as static), ``MOON_STEP_S``, ``SUN_STEP_S``, ``SRP_STEP_S``.
    floor_altitude_m : mean perigee altitude below which a satellite is flagged decayed, m.
    t0_s : epoch of ``mean_nonsingular0``, s since the scenario epoch.
    n_nodes : nodes of the drag orbit average (>= 4), or None (automatic, see :mod:`sim.propagation.averaged_rates`).
    third_body : bodies whose averaged tidal rates are added, any of :data:`sim.forces.third_body.BODIES`
        (:func:`sim.propagation.averaged_third_body.third_body_rates`).
    epoch : UTC ``datetime64`` of t = 0 s (the time origin of ``t_out_s`` and ``t0_s``); required with
        third bodies or SRP.
    cr_area_over_mass_m2pkg : (n,) or scalar ``C_R A / m``, m^2/kg, or None (no SRP): enables the averaged
        SRP rates (:func:`sim.propagation.averaged_srp.srp_rates`).

    Returns
    -------
    :class:`MeanTrajectory` with ``elements`` of shape (n, k, 6) (a (6,) input still gives n = 1).
    """
    m0, _ = as_rows(mean_nonsingular0, "mean_nonsingular0")
    t_out = np.asarray(t_out_s, dtype=float)
    n = m0.shape[0]
    b = np.asarray(ballistic_m2pkg, dtype=float)
    if b.ndim == 0:
        b = np.full(n, float(b))
    _validate(m0, t_out, b, earth, step_s, floor_altitude_m, t0_s, n_nodes, atmosphere)
    bodies, epoch, cr = _validate_extra(n, third_body, epoch, cr_area_over_mass_m2pkg)
    run = Run(m0, t_out, earth, b, atmosphere, float(floor_altitude_m), n_nodes, float(t0_s), bodies, epoch, cr)
    if step_s is None:
        step_s = _default_step_s(run)
    span = float(t_out[-1]) - float(t0_s)
    n_steps = max(1, int(np.ceil(span / step_s - 1e-9))) if span > 0 else 0
    bounds = float(t0_s) + span * np.arange(n_steps + 1) / max(n_steps, 1)
    if n_steps:
        bounds[-1] = float(t_out[-1])
    if run.eph is not None and n_steps:
        run.eph.prefetch(np.concatenate([bounds, 0.5 * (bounds[:-1] + bounds[1:])]))
    for k in range(n_steps):
        idx = np.flatnonzero(run.status == STATUS_OK)
        if idx.size == 0:
            break
        run.advance(idx, bounds[k], bounds[k + 1])
    # Outputs are written time-major (each step's block is contiguous); elements is the (n, k, 6) view.
    return MeanTrajectory(t_s=t_out.copy(), elements=run.out.transpose(1, 0, 2), status=run.status,
                          t_stop_s=run.t_stop)
