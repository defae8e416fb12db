"""Exponential atmosphere ``rho = rho0 exp(-(h - h0)/H)`` (Vallado, 4th ed., eq. 8-33), and the plausibility of
its base density."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.forces.atmosphere.base import LocalFit
from sim.forces.atmosphere.vallado import piecewise_density_kgpm3

#: Largest factor between an exponential model's base density and Vallado's table 8-4 at its base altitude. The
#: table is a mean atmosphere; NRLMSIS from solar minimum (F10.7 = 70) to a strong maximum (250) stays within
#: a factor 10 of it up to 1,000 km, so 100 leaves a factor 10 of margin either way and still refuses a density
#: written in g/cm^3 (1e-3 of the value) or 1000 times too large.
MAX_DENSITY_FACTOR = 100.0


def implausible_density(rho0_kgpm3: float, h0_m: float, h0_written: str | None = None) -> str | None:
    """``None`` if ``rho0`` is within :data:`MAX_DENSITY_FACTOR` of table 8-4 at ``h0``, else the message tail;
    ``h0_written`` quotes the base altitude as the input gave it (``"h0_km = 500"``; default: in km)."""
    ref = float(piecewise_density_kgpm3(h0_m))
    if ref > 0 and math.isfinite(ref) and 1.0 / MAX_DENSITY_FACTOR <= rho0_kgpm3 / ref <= MAX_DENSITY_FACTOR:
        return None
    where = h0_written if h0_written is not None else f"{h0_m / 1e3:g} km"
    return (f"must be within a factor {MAX_DENSITY_FACTOR:g} of the mean atmosphere at the base altitude "
            f"({where}: {ref:.4g} kg/m^3, Vallado table 8-4), got {rho0_kgpm3:.6g} kg/m^3 "
            "(a unit mistake in the density or the base altitude?)")


@dataclass(frozen=True)
class ExponentialAtmosphere:
    """Single-band exponential model; its local fit is exact (``c2 = 0``).

    Attributes
    ----------
    rho0_kgpm3 : density at the base altitude, kg/m^3 (> 0).
    h0_m : base altitude, m.
    scale_height_m : scale height H, m (> 0).
    """

    rho0_kgpm3: float
    h0_m: float
    scale_height_m: float
    name: str = "exponential"

    def __post_init__(self) -> None:
        if not self.rho0_kgpm3 > 0:
            raise ValueError(f"rho0_kgpm3: must be > 0 kg/m^3, got {self.rho0_kgpm3}")
        if not self.scale_height_m > 0:
            raise ValueError(f"scale_height_m: must be > 0 m, got {self.scale_height_m}")

    def density_kgpm3(self, altitude_m, t_s: float = 0.0) -> np.ndarray:
        h = np.asarray(altitude_m, dtype=float)
        return self.rho0_kgpm3 * np.exp(-(h - self.h0_m) / self.scale_height_m)

    def local_fit(self, h_lo_m, h_hi_m, t_s: float = 0.0) -> LocalFit:
        lo = np.atleast_1d(np.asarray(h_lo_m, dtype=float))
        n = lo.shape[0]
        h_ref = np.full(n, self.h0_m)
        return LocalFit(h_ref_m=h_ref, c0=np.full(n, np.log(self.rho0_kgpm3)),
                        c1_per_m=np.full(n, -1.0 / self.scale_height_m), c2_per_m2=np.zeros(n),
                        valid_lo_m=np.full(n, -np.inf), valid_hi_m=np.full(n, np.inf))
