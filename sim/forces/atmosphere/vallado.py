"""Piecewise-exponential static atmosphere, 0-1000 km (Vallado, 4th ed., table 8-4).

Within band i (``h0_i <= h < h0_{i+1}``) the density is ``rho = rho0_i exp(-(h - h0_i) / H_i)``
(Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., 2013, eq. 8-33 with the
base altitudes, nominal densities and scale heights of table 8-4, which Vallado builds from the
U.S. Standard Atmosphere 1976 and CIRA-72 for moderate activity). Above 1000 km the last band
(h0 = 1000 km, H = 268 km) is extrapolated; below 0 km the first band is.

Provenance and check of the table: the values below were transcribed from table 8-4 and checked
against four independent published transcriptions of it, and against the table's own
consistency: each band's nominal density matches the previous band extrapolated to its base
within 1e-4 relative (0.14 % at 25 km). That check is what pins, for example, the 700 km density
at 3.614e-14 kg/m^3 (1.454e-13 exp(-100/71.835) = 3.6140e-14); 3.614e-13 would be a tenfold jump.
``tests/forces/test_atmosphere.py`` repeats the check.

The local fit is the shared least-squares quadratic in ln(rho)
(:func:`sim.forces.atmosphere.base.fit_log_density`). Inside one band ln(rho) is linear, so the
fit is exact (to rounding, 1e-12 relative). Across a band boundary ln(rho) has a kink (the scale
height jumps) which no quadratic follows; the worst density error of the fit over a span centred
on a boundary (boundary altitudes in km) is (measured in ``tests/forces/test_atmosphere.py``)

    ============  ===============  ================  ===============
    span          boundary >= 300  boundary 180-250  boundary <= 150
    ============  ===============  ================  ===============
    20 km         0.32 %           1.04 %            3.2 %
    50 km         0.80 %           2.3 %             15.5 %
    100 km        1.6 %            12.0 %            71 %
    ============  ===============  ================  ===============

This is an artefact of the table's kinks, not of the atmosphere; keep fit spans narrow at low
altitude (the engine refits when a satellite leaves its span).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.forces.atmosphere.base import LocalFit, fit_log_density

#: Table 8-4 of Vallado (4th ed.): base altitude h0 (km), nominal density rho0 (kg/m^3), scale
#: height H (km). One row per band; the band runs from its h0 to the next row's h0.
VALLADO_TABLE_8_4 = np.array([
    # h0_km   rho0_kgpm3   H_km
    [0.0,     1.225,       7.249],
    [25.0,    3.899e-2,    6.349],
    [30.0,    1.774e-2,    6.682],
    [40.0,    3.972e-3,    7.554],
    [50.0,    1.057e-3,    8.382],
    [60.0,    3.206e-4,    7.714],
    [70.0,    8.770e-5,    6.549],
    [80.0,    1.905e-5,    5.799],
    [90.0,    3.396e-6,    5.382],
    [100.0,   5.297e-7,    5.877],
    [110.0,   9.661e-8,    7.263],
    [120.0,   2.438e-8,    9.473],
    [130.0,   8.484e-9,    12.636],
    [140.0,   3.845e-9,    16.149],
    [150.0,   2.070e-9,    22.523],
    [180.0,   5.464e-10,   29.740],
    [200.0,   2.789e-10,   37.105],
    [250.0,   7.248e-11,   45.546],
    [300.0,   2.418e-11,   53.628],
    [350.0,   9.518e-12,   53.298],
    [400.0,   3.725e-12,   58.515],
    [450.0,   1.585e-12,   60.828],
    [500.0,   6.967e-13,   63.822],
    [600.0,   1.454e-13,   71.835],
    [700.0,   3.614e-14,   88.667],
    [800.0,   1.170e-14,   124.64],
    [900.0,   5.245e-15,   181.05],
    [1000.0,  3.019e-15,   268.00],
])

BAND_BASE_M = VALLADO_TABLE_8_4[:, 0] * 1e3
BAND_RHO0_KGPM3 = VALLADO_TABLE_8_4[:, 1].copy()
BAND_SCALE_HEIGHT_M = VALLADO_TABLE_8_4[:, 2] * 1e3


def band_index(altitude_m) -> np.ndarray:
    """Index of the table band holding each altitude (0 below 0 km, last band above 1000 km)."""
    h = np.asarray(altitude_m, dtype=float)
    idx = np.searchsorted(BAND_BASE_M, h, side="right") - 1
    return np.clip(idx, 0, BAND_BASE_M.size - 1)


def piecewise_density_kgpm3(altitude_m) -> np.ndarray:
    """Density of table 8-4 at altitudes of any shape, kg/m^3 (NaN in, NaN out).

    ``rho = rho0_i exp(-(h - h0_i) / H_i)`` with i = :func:`band_index` (Vallado eq. 8-33).
    """
    h = np.asarray(altitude_m, dtype=float)
    i = band_index(np.nan_to_num(h, nan=0.0))
    rho = BAND_RHO0_KGPM3[i] * np.exp(-(h - BAND_BASE_M[i]) / BAND_SCALE_HEIGHT_M[i])
    return rho


@dataclass(frozen=True)
class ValladoAtmosphere:
    """Static piecewise-exponential atmosphere of Vallado table 8-4 (no time dependence).

    Example
    -------
    >>> atm = ValladoAtmosphere()
    >>> float(atm.density_kgpm3(700e3))
    3.614e-14
    >>> fit = atm.local_fit([540e3], [560e3])
    >>> bool(abs(fit.density_kgpm3([550e3])[0] / atm.density_kgpm3(550e3) - 1) < 1e-12)
    True
    """

    name: str = "vallado"
    n_nodes: int = 9

    def density_kgpm3(self, altitude_m, t_s: float = 0.0) -> np.ndarray:
        """Density at altitudes of any shape, kg/m^3; ``t_s`` is ignored (static model)."""
        return piecewise_density_kgpm3(altitude_m)

    def local_fit(self, h_lo_m, h_hi_m, t_s: float = 0.0) -> LocalFit:
        """Quadratic fit of ln(rho) over ``[h_lo_m, h_hi_m]`` per satellite ((n,) arrays, m).

        Valid for all time (``valid_until_s = inf``): the model is static.
        """
        return fit_log_density(piecewise_density_kgpm3, h_lo_m, h_hi_m, n_nodes=self.n_nodes)
