"""NRLMSIS 2.1 (through ``pymsis``) as a cached horizontal-mean density profile.

The integrator needs one smooth ln(rho)(h) per satellite (see :mod:`sim.forces.atmosphere.base`),
for thousands of satellites at once, so the 3-D model is reduced to a 1-D profile:

1. Time is cut into refresh intervals of ``refresh_s`` (default 3 h) aligned to 00:00 UTC; the
   solar inputs (F10.7 of the previous day, F10.7A and Ap of the day; Emmert et al., 2021,
   "NRLMSIS 2.0: a whole-atmosphere empirical model of temperature and neutral species
   densities", *Earth and Space Science* 8, e2020EA001321) are constant within an interval.
2. For each interval NRLMSIS is evaluated on an altitude grid (5 km steps 80-200 km, 10 km up to
   1500 km) times a horizontal grid, at ``ut_samples`` instants spread over the interval
   (default one, its midpoint), and the density is averaged horizontally:

   - ``band_inclination_rad=None`` (default): the global mean over the sphere,
     ``<rho>(h) = 1/(4 pi) int rho cos(lat) dlat dlon``, by Gauss-Legendre quadrature in
     ``sin(lat)`` (which carries the cos(lat) weight) and uniform longitudes. At a fixed UTC the
     longitudes sweep every local solar time, so the diurnal bulge is averaged out.
   - ``band_inclination_rad=i``: the mean seen along a circular orbit of inclination i, averaged
     over its argument of latitude u (latitude ``asin(sin i sin u)``, which gives the dwell-time
     weight ``cos(lat) / sqrt(sin^2 i - sin^2 lat)``) and over all longitudes.

   The profile stores ln<rho> on the grid; ``density_kgpm3`` interpolates it with a cubic
   spline (linear in ln(rho) outside the grid) and ``local_fit`` is the shared quadratic fit
   (:func:`sim.forces.atmosphere.base.fit_log_density`) on that spline, valid until the end of
   the interval (``LocalFit.valid_until_s``).

Accuracy (measured with pymsis 0.13, NRLMSIS 2.1, on 1 Mar, 21 Jun, 23 Sep and 21 Dec 2026,
F10.7 = 70/150/250 sfu, every 90 min of the day; ``tests/forces/test_atmosphere.py`` checks 2 %):

- fit vs the direct horizontal mean at the same instant, 100 km shells 350-1050 km: <= 1.2 %
  (profile alone: <= 1.05 %); 200-250 km: <= 0.3 %. A 300-800 km span: 6.8 % (one quadratic
  cannot follow 500 km of profile). With ``refresh_s=86400, ut_samples=4``: <= 2.8 %.
- where that comes from: the global mean changes with UTC by 2-6 % peak to peak over a day (the
  model's UT/longitude terms), and the profile is taken at the interval midpoint. The grid and
  spline add <= 5e-6 above 150 km (7e-4 at 100-150 km, 5e-3 at 80-100 km); the 12 x 8
  quadrature <= 1.2e-4 (vs a 72 x 36 grid; <= 4e-4 for an orbit band); the quadratic fit vs the
  profile <= 0.003 % for 20 km spans, <= 0.04 % for 50 km, <= 0.35 % for 100 km above 300 km
  (0.3 % / 3.7 % for 50 / 100 km spans centred at 200-300 km).
- a single point differs from the horizontal mean by a factor 0.24-2.7 (diurnal bulge, winter
  helium bulge), most at 600-1000 km and high activity: the horizontal mean is the drag seen
  *on average* along an orbit that samples all local times, not the instantaneous drag, and is
  biased for sun-synchronous orbits that keep one local time.
- the orbit-band mean differs from the global mean by up to ~16 % (i = 30 deg, 700-800 km,
  solstice, low activity), ~12 % for sun-synchronous inclinations, <= 3 % at 53 deg.

Cost: one profile is ~10 ms (12 x 8 x 155 pymsis points), i.e. ~0.08 s per simulated day with
3 h intervals; a fit for 10 000 satellites is ~30 ms.

Altitudes are treated as geodetic heights (pymsis' convention) whatever Earth shape the run uses.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from sim.core.constants import DAY_S
from sim.forces.atmosphere.base import LocalFit, fit_log_density
from sim.forces.solar_activity import SolarActivitySource, next_change_s

#: Default altitude grid of the profile, m: fine where the scale height is small.
DEFAULT_ALTITUDE_GRID_M = np.concatenate([np.arange(80e3, 200e3, 5e3), np.arange(200e3, 1500e3 + 1.0, 10e3)])
#: Tolerance on interval edges when checking source change times, s.
_EDGE_S = 1e-3
MSIS_VERSIONS = {2.1: "nrlmsis2.1", 2.0: "nrlmsis2.0", 0.0: "nrlmsise00"}


# --------------------------------------------------------------------------------------------------
# Kernels (numpy only).
# --------------------------------------------------------------------------------------------------
def horizontal_nodes(n_lon: int, n_lat: int, band_inclination_rad: float | None = None):
    """Longitude and latitude nodes (deg) and latitude weights (summing to 1) of the mean.

    Global mean: Gauss-Legendre nodes ``mu_k`` in ``mu = sin(lat)`` on [-1, 1], weights
    ``w_k / 2``. Orbit band: Gauss-Legendre nodes in the argument of latitude u on
    [-pi/2, pi/2], ``lat = asin(sin i sin u)``, weights ``w_k / 2``. Longitudes are uniform,
    ``360 j / n_lon`` deg, equal weight.

    Returns
    -------
    lon_deg : (n_lon,); lat_deg : (n_lat,); w_lat : (n_lat,).
    """
    x, w = np.polynomial.legendre.leggauss(n_lat)
    if band_inclination_rad is None:
        lat = np.arcsin(x)
    else:
        lat = np.arcsin(abs(math.sin(band_inclination_rad)) * np.sin(0.5 * np.pi * x))
    lon = 360.0 * np.arange(n_lon) / n_lon
    return lon, np.degrees(lat), 0.5 * w


def horizontal_mean(rho_grid: np.ndarray, w_lat: np.ndarray) -> np.ndarray:
    """Mean of densities ``(n_ut, n_lon, n_lat, n_alt)`` over UT, longitude and latitude -> ``(n_alt,)``."""
    return np.einsum("tijk,j->k", rho_grid, w_lat) / (rho_grid.shape[0] * rho_grid.shape[1])


def horizontal_mean_profile_kgpm3(dates, altitude_m, f107_sfu: float, f107a_sfu: float, ap: float, *,
                                  n_lon: int = 12, n_lat: int = 8, band_inclination_rad: float | None = None,
                                  version: float = 2.1) -> np.ndarray:
    """Horizontal-mean NRLMSIS density (kg/m^3) at altitudes (k,) m, averaged over the UTC ``dates``.

    ``f107_sfu`` is the previous day's F10.7 (the NRLMSIS convention), ``f107a_sfu`` the 81-day
    mean centred on the day, ``ap`` the daily Ap (daily-Ap mode of the model).
    """
    from pymsis import msis

    d = np.atleast_1d(np.asarray(dates, dtype="datetime64[ns]"))
    lon, lat, w_lat = horizontal_nodes(n_lon, n_lat, band_inclination_rad)
    m = d.size
    out = msis.calculate(d, lon, lat, np.asarray(altitude_m, dtype=float) / 1e3,
                         f107s=np.full(m, float(f107_sfu)), f107as=np.full(m, float(f107a_sfu)),
                         aps=np.full((m, 7), float(ap)), version=version)
    return horizontal_mean(out[..., 0].reshape(m, lon.size, lat.size, -1), w_lat)


# --------------------------------------------------------------------------------------------------
# Profile and model objects.
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MsisProfile:
    """Horizontal-mean ln(rho) on an altitude grid, valid for ``t_start_s <= t < t_end_s``.

    Attributes
    ----------
    t_start_s, t_end_s : validity interval, s since the epoch.
    altitude_m : (k,) grid, m.  ln_rho : (k,) ln of density in kg/m^3.
    f107_sfu, f107a_sfu, ap : the model inputs used (F10.7 of the previous day).
    """

    t_start_s: float
    t_end_s: float
    altitude_m: np.ndarray
    ln_rho: np.ndarray
    f107_sfu: float
    f107a_sfu: float
    ap: float

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline  # imported here: it costs ~0.2 s of start-up

        object.__setattr__(self, "_spline", CubicSpline(self.altitude_m, self.ln_rho))

    def ln_density(self, altitude_m) -> np.ndarray:
        """ln(rho) at altitudes of any shape: cubic spline inside the grid, linear outside."""
        h = np.asarray(altitude_m, dtype=float)
        spl = self._spline
        lo, hi = self.altitude_m[0], self.altitude_m[-1]
        y = spl(np.clip(h, lo, hi))
        below, above = h < lo, h > hi
        if np.any(below) or np.any(above):
            y = np.where(below, self.ln_rho[0] + spl(lo, 1) * (h - lo), y)
            y = np.where(above, self.ln_rho[-1] + spl(hi, 1) * (h - hi), y)
        return np.where(np.isnan(h), np.nan, y)

    def density_kgpm3(self, altitude_m) -> np.ndarray:
        return np.exp(self.ln_density(altitude_m))


class NrlmsisAtmosphere:
    """NRLMSIS horizontal-mean atmosphere, cached per refresh interval (see the module docstring).

    Parameters
    ----------
    epoch : scenario epoch, UTC ``numpy.datetime64``; ``t_s`` counts from it.
    solar_activity : a :class:`sim.forces.solar_activity.SolarActivitySource`.
    band_inclination_rad : ``None`` for the global mean, else the inclination (rad) of the orbit
        band to average over.
    refresh_s : profile interval, s; must divide a day (default 10800 s = 3 h).
    ut_samples : UTC instants averaged per interval (default 1, the midpoint).
    altitude_grid_m : (k,) increasing grid, m (default 80-1500 km, 5/10 km steps).
    n_lon, n_lat : horizontal quadrature size (default 12 x 8).
    version : NRLMSIS version for pymsis: 2.1 (default), 2.0 or 0 (NRLMSISE-00).
    f107_previous_day : use the previous day's F10.7 as NRLMSIS expects (default True).
    cache_size : profiles kept (default 8).
    n_nodes : nodes of the local fit.

    Example
    -------
    >>> from sim.forces.solar_activity import ConstantSolarActivity
    >>> atm = NrlmsisAtmosphere(np.datetime64("2026-01-01T00:00:00"), ConstantSolarActivity(150, 150, 15))
    >>> fit = atm.local_fit(np.array([540e3]), np.array([560e3]), t_s=0.0)
    >>> fit.valid_until_s
    10800.0
    """

    def __init__(self, epoch: np.datetime64, solar_activity: SolarActivitySource, *,
                 band_inclination_rad: float | None = None, refresh_s: float = 10800.0,
                 ut_samples: int = 1, altitude_grid_m=None, n_lon: int = 12, n_lat: int = 8,
                 version: float = 2.1, f107_previous_day: bool = True, cache_size: int = 8,
                 n_nodes: int = 9) -> None:
        if not isinstance(solar_activity, SolarActivitySource):
            raise ValueError(f"solar_activity: expected a solar-activity source with at() and "
                             f"change_times_s(), got {type(solar_activity).__name__}")
        src_epoch = getattr(solar_activity, "epoch", None)
        if src_epoch is not None and np.datetime64(src_epoch, "ns") != np.datetime64(epoch, "ns"):
            raise ValueError(f"solar_activity: its epoch {src_epoch} differs from the atmosphere epoch {epoch}; "
                             f"both count t_s from the scenario epoch")
        refresh = float(refresh_s)
        if not (math.isfinite(refresh) and 60.0 <= refresh <= DAY_S
                and abs(DAY_S / refresh - round(DAY_S / refresh)) < 1e-9):
            raise ValueError(f"refresh_s: must divide a day (86400 s) and be >= 60 s, got {refresh_s!r}")
        if band_inclination_rad is not None:
            inc = float(band_inclination_rad)
            if not (math.isfinite(inc) and 0.0 <= inc <= math.pi):
                raise ValueError(f"band_inclination_rad: must be in [0, pi] rad, got {band_inclination_rad!r}")
            band_inclination_rad = inc
        grid = DEFAULT_ALTITUDE_GRID_M if altitude_grid_m is None else np.asarray(altitude_grid_m, float)
        if grid.ndim != 1 or grid.size < 4 or np.any(np.diff(grid) <= 0) or grid[0] < 0.0:
            raise ValueError("altitude_grid_m: must be >= 4 strictly increasing altitudes >= 0 m")
        for name, val, low in (("ut_samples", ut_samples, 1), ("n_lon", n_lon, 1), ("n_lat", n_lat, 2),
                               ("cache_size", cache_size, 1), ("n_nodes", n_nodes, 3)):
            if not (isinstance(val, int | np.integer) and val >= low):
                raise ValueError(f"{name}: must be an integer >= {low}, got {val!r}")
        if float(version) not in MSIS_VERSIONS:
            raise ValueError(f"version: must be one of 2.1, 2.0, 0 (NRLMSIS versions), got {version!r}")
        self.epoch = np.datetime64(epoch, "ns")
        self.solar_activity = solar_activity
        self.band_inclination_rad = band_inclination_rad
        self.refresh_s = refresh
        self.ut_samples = int(ut_samples)
        self.altitude_grid_m = grid
        self.n_lon, self.n_lat = int(n_lon), int(n_lat)
        self.version = float(version)
        self.name = MSIS_VERSIONS[self.version]
        self.f107_previous_day = bool(f107_previous_day)
        self.cache_size = int(cache_size)
        self.n_nodes = int(n_nodes)
        day = self.epoch.astype("datetime64[D]")
        self._offset_s = float((self.epoch - day.astype("datetime64[ns]")) / np.timedelta64(1, "ns")) / 1e9
        self._cache: OrderedDict[int, MsisProfile] = OrderedDict()
        self.profiles_computed = 0

    def __repr__(self) -> str:
        band = "global" if self.band_inclination_rad is None else \
            f"band i={math.degrees(self.band_inclination_rad):.2f} deg"
        return f"NrlmsisAtmosphere({self.name}, {band}, refresh_s={self.refresh_s:g})"

    # -- intervals -------------------------------------------------------------------------------
    def _interval(self, t_s: float) -> int:
        return int(math.floor((self._offset_s + float(t_s)) / self.refresh_s))

    def _inputs(self, t_mid_s: float) -> tuple[float, float, float]:
        lag = DAY_S if self.f107_previous_day else 0.0
        try:
            f107 = float(self.solar_activity.at(t_mid_s - lag)[0])
        except ValueError as exc:
            note = " (NRLMSIS uses the previous day's F10.7)" if lag else ""
            raise ValueError(f"{exc}{note}") from None
        _, f107a, ap = self.solar_activity.at(t_mid_s)
        return f107, float(f107a), float(ap)

    def profile(self, t_s: float = 0.0) -> MsisProfile:
        """The horizontal-mean profile of the refresh interval holding ``t_s`` (computed once, cached)."""
        k = self._interval(t_s)
        prof = self._cache.get(k)
        if prof is not None:
            self._cache.move_to_end(k)
            return prof
        t0 = k * self.refresh_s - self._offset_s
        t_mid = t0 + 0.5 * self.refresh_s
        f107, f107a, ap = self._inputs(t_mid)
        t_end = t0 + self.refresh_s
        t_change = next_change_s(self.solar_activity, t0 + _EDGE_S, self.refresh_s - 2.0 * _EDGE_S)
        if t_change < t_end - _EDGE_S:
            raise ValueError(f"solar_activity: inputs change at t = {t_change:.3f} s, inside the profile "
                             f"interval [{t0:.3f}, {t_end:.3f}) s; NRLMSIS profiles need sources that "
                             f"change only at 00:00 UTC")
        ut = t0 + (np.arange(self.ut_samples) + 0.5) * self.refresh_s / self.ut_samples
        dates = self.epoch + np.round(ut * 1e9).astype("timedelta64[ns]")
        rho = horizontal_mean_profile_kgpm3(dates, self.altitude_grid_m, f107, f107a, ap, n_lon=self.n_lon,
                                            n_lat=self.n_lat, band_inclination_rad=self.band_inclination_rad,
                                            version=self.version)
        prof = MsisProfile(t0, t_end, self.altitude_grid_m, np.log(rho), f107, f107a, ap)
        self.profiles_computed += 1
        self._cache[k] = prof
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return prof

    # -- Atmosphere protocol ---------------------------------------------------------------------
    def density_kgpm3(self, altitude_m, t_s: float = 0.0) -> np.ndarray:
        """Horizontal-mean density (kg/m^3) at altitudes of any shape (m) at time ``t_s`` (s)."""
        return self.profile(t_s).density_kgpm3(altitude_m)

    def local_fit(self, h_lo_m, h_hi_m, t_s: float = 0.0) -> LocalFit:
        """Quadratic ln(rho) fit over ``[h_lo_m, h_hi_m]`` ((n,) m) on the profile of ``t_s``.

        ``valid_until_s`` is the end of the refresh interval (or the next input change).
        """
        prof = self.profile(t_s)
        return fit_log_density(prof.density_kgpm3, h_lo_m, h_hi_m, n_nodes=self.n_nodes,
                               valid_until_s=float(prof.t_end_s))
