"""Dense positions for the viewer between the table's samples (numpy kernels, no rerun import).

The samples table is written every ``sample_step_s`` (an hour by default): straight chords between those
points cut through the globe. The viewer gets positions every ``step_s`` (240 s by default) made from the
osculating states at the two samples around each instant: each sample's state is turned into Keplerian
elements, moved with Keplerian motion plus the first-order J2 secular rates
(:func:`sim.kernels.secular.j2_secular_rates_radps`), forward from the sample before and backward from the
sample after; the two positions are blended with a smooth weight that is 1 at the
earlier sample and 0 at the later one. The dense track therefore passes exactly through every sample, and
a burn between two samples shows as a smooth bend instead of a jump.

Accuracy (measured against a Walker 24/3/1 run at 550 km sampled every 60 s, subsampled hourly): at most
9.4 km in the middle of an hour-long gap, from the short-period J2 terms that the secular model leaves
out (on motion that follows the model itself, ``tests/record/test_rerun.py`` bounds it at 1 m); nothing at the
samples. That is the viewer's need (a 3-D globe, a ground-track map), not a substitute for the tables.
The measurement: run ``walker_24_550.toml`` with ``sample_step_s = 60`` for 0.003 years, keep every 60th
sample, rebuild the rest with :func:`dense_track` and compare.

Step and size budget: the step (:data:`DEFAULT_DENSE_STEP_S`, 240 s) is the coarsest whole minute at which
the chord between two dense points stays within 1 % of the orbit radius from the arc for every orbit above
220 km (sagitta ``1 - cos(pi step / period)``, :func:`chord_sagitta`: 0.86 % at 550 km, 0.22 % at 120 s,
1.3 % at 300 s). A dense satellite-day is 360 points, each a 3-D marker and path segment and a
ground-track marker and segment with their times (:data:`BYTES_PER_POINT_BUDGET`, 150 bytes; the plots ride
along): :data:`BYTES_PER_SAT_DAY_BUDGET`, 54 kB per satellite-day. :func:`dense_plan` coarsens a finer step
in whole multiples up to :data:`MAX_DENSE_STEP_S`, then makes only the end of the run dense, so that a whole
recording stays within :data:`MAX_DENSE_POINTS` points (about 25 MB); before that span the viewer gets the
samples only, as markers without path segments (a segment is drawn only between points at most one
dense step apart: no chord cuts through the globe).
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import DEFAULT_EARTH, EarthModel
from sim.kernels.elements import cartesian_to_keplerian, keplerian_to_cartesian
from sim.kernels.secular import j2_secular_rates_radps

__all__ = ["BYTES_PER_POINT_BUDGET", "BYTES_PER_SAT_DAY_BUDGET", "DEFAULT_DENSE_STEP_S", "MAX_DENSE_POINTS",
           "MAX_DENSE_STEP_S", "chord_sagitta", "dense_plan", "dense_track", "lon_lat_deg"]

#: Spacing of the viewer's positions, s (module docstring: the chord's sagitta stays within 1 %).
DEFAULT_DENSE_STEP_S = 240.0
#: Dense points of a whole recording (all satellites; about 25 MB of .rrd, 120 bytes a point measured).
MAX_DENSE_POINTS = 200_000
#: The coarsest dense step, s: beyond it only the end of the run is dense (see :func:`dense_plan`).
MAX_DENSE_STEP_S = DEFAULT_DENSE_STEP_S
#: Stated budget of the .rrd per dense point and satellite (3-D marker and path segment, ground-track
#: marker and segment, their times; the plots ride along), bytes; measured by
#: ``tests/record/test_rerun.py::test_dense_size_budget`` on 24 satellites over a day.
BYTES_PER_POINT_BUDGET = 150
#: Stated budget of the .rrd per dense satellite-day at :data:`DEFAULT_DENSE_STEP_S`, bytes (54 kB).
BYTES_PER_SAT_DAY_BUDGET = BYTES_PER_POINT_BUDGET * 86400 // int(DEFAULT_DENSE_STEP_S)


def chord_sagitta(step_s: float, period_s: float) -> float:
    """Largest distance of the chord between two points ``step_s`` apart on a circular orbit of period
    ``period_s`` from its arc, as a fraction of the radius: ``1 - cos(pi step / period)``."""
    return float(1.0 - np.cos(np.pi * float(step_s) / float(period_s)))


def dense_plan(n_sats: int, duration_s: float, step_s: float = DEFAULT_DENSE_STEP_S,
               max_points: int = MAX_DENSE_POINTS) -> tuple[float, float]:
    """``(step_s, dense_span_s)`` for a run: ``step_s``, or its smallest whole multiple that keeps
    ``n_sats * duration_s / step`` within ``max_points``, but not coarser than :data:`MAX_DENSE_STEP_S`
    (or ``step_s`` if that is coarser); when even that is too many points, only the last
    ``dense_span_s`` of the run are dense (the rest keeps the samples' own spacing)."""
    if not (np.isfinite(step_s) and step_s > 0):
        raise ValueError(f"step_s: must be a finite step > 0 s, got {step_s}")
    n, span = max(int(n_sats), 1), max(float(duration_s), 0.0)
    factor = max(1, int(np.ceil(n * span / step_s / max_points)))
    step = min(step_s * factor, max(step_s, MAX_DENSE_STEP_S))
    return float(step), float(min(span, max_points * step / n))


def dense_track(t_ns: np.ndarray, state: np.ndarray, step_ns: int, earth: EarthModel = DEFAULT_EARTH,
                dense_from_ns: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions every ``step_ns`` between the samples of one satellite.

    Parameters
    ----------
    t_ns : (n,) sample times, int64 ns, increasing.
    state : (n, 6) osculating inertial states at those times, m and m/s (rows with NaN are kept as they
        are, and no point is made on either side of them).
    step_ns : spacing of the dense points, ns (> 0).
    earth : ``mu`` and J2 for the motion between samples.
    dense_from_ns : no dense points between samples before this time (None: everywhere).

    Returns
    -------
    ``(t_dense_ns (m,), state_dense (m, 6), k (m,))``: every sample time and the dense times between
    samples, the states (m, m/s; the samples' own states at their times), and for each dense point the
    index of the sample at or before it.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    s = np.asarray(state, dtype=float)
    if s.ndim != 2 or s.shape != (len(t), 6):
        raise ValueError(f"state: expected shape ({len(t)}, 6), got {s.shape}")
    if int(step_ns) <= 0:
        raise ValueError(f"step_ns: must be > 0 ns, got {step_ns}")
    n = len(t)
    if n == 0:
        return t.copy(), np.empty((0, 6)), np.empty(0, dtype=np.int64)
    if np.any(np.diff(t) <= 0):
        raise ValueError("t_ns: sample times must increase")
    finite = np.isfinite(s).all(axis=1)
    bound = np.linalg.norm(s[:, :3], axis=1) * np.linalg.norm(s[:, 3:], axis=1) ** 2 < 2.0 * earth.mu_m3ps2
    good = finite & bound
    gap = np.diff(t)
    span = good[:-1] & good[1:]
    if dense_from_ns is not None:
        span &= t[:-1] >= int(dense_from_ns)
    counts = np.ones(n, dtype=np.int64)
    counts[:-1] = np.where(span, -(-gap // int(step_ns)), 1)
    k = np.repeat(np.arange(n), counts)
    j = np.arange(len(k)) - np.repeat(np.cumsum(counts) - counts, counts)
    t_dense = t[k] + j * int(step_ns)
    r = np.full((len(k), 6), np.nan)
    inner = j > 0
    r[~inner] = s[k[~inner]]
    if not inner.any():
        return t_dense, r, k
    kep = np.full((n, 6), np.nan)
    kep[good] = cartesian_to_keplerian(s[good], earth.mu_m3ps2)
    rates = np.zeros((n, 3))
    with np.errstate(invalid="ignore"):
        rates[good] = np.stack(j2_secular_rates_radps(kep[good, 0], kep[good, 1], kep[good, 2], earth), axis=1)
    ki = k[inner]
    ti = t_dense[inner]
    fwd = _move(kep[ki], rates[ki], (ti - t[ki]) / 1e9, earth)
    bwd = _move(kep[ki + 1], rates[ki + 1], (ti - t[ki + 1]) / 1e9, earth)
    x = (ti - t[ki]) / gap[ki]
    w = 1.0 - x * x * (3.0 - 2.0 * x)                 # smoothstep: 1 at the earlier sample, 0 at the later
    r[inner] = w[:, None] * fwd + (1.0 - w)[:, None] * bwd
    return t_dense, r, k


def _move(kep: np.ndarray, rates: np.ndarray, dt_s: np.ndarray, earth: EarthModel) -> np.ndarray:
    """States (m, 6) after ``dt_s`` of Keplerian + J2 secular motion of ``kep`` (m, 6)."""
    moved = kep.copy()
    moved[:, 3] += rates[:, 0] * dt_s
    moved[:, 4] += rates[:, 1] * dt_s
    moved[:, 5] += rates[:, 2] * dt_s
    return keplerian_to_cartesian(moved, earth.mu_m3ps2)


def lon_lat_deg(r_eci_m: np.ndarray, theta_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Geocentric east longitude in [-180, 180) and latitude, deg, of inertial positions ``(m, 3)`` for
    Earth rotation angles ``theta_rad`` ``(m,)``."""
    r = np.asarray(r_eci_m, dtype=float)
    lon = np.arctan2(r[:, 1], r[:, 0]) - np.asarray(theta_rad, dtype=float)
    lat = np.arctan2(r[:, 2], np.hypot(r[:, 0], r[:, 1]))
    return (np.degrees(lon) + 180.0) % 360.0 - 180.0, np.degrees(lat)
