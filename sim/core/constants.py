"""One set of Earth constants, named with their units.

Every physical constant keepsim uses lives here. Kernels take an :class:`EarthModel` (or its fields)
as arguments, so every constant can be overridden per run; nothing below is read from a global at
call time.

References
----------
- mu, Re, omega: WGS-84 (NIMA TR8350.2, 3rd ed.), mu = 3.986004418e14 m^3/s^2 (EGM96 value).
- J2: EGM2008 unnormalised C20 = -1.08262668e-3 (Vallado, *Fundamentals of Astrodynamics*, 4th ed.,
  table D-1 uses 1.0826267e-3).
- J3..J6: EGM96/EGM2008 unnormalised zonal coefficients (Vallado table D-1).
- Flattening: WGS-84, 1/298.257223563.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

EARTH_MU_M3PS2 = 3.986004418e14
EARTH_RE_M = 6378137.0
EARTH_J2 = 1.08262668e-3
EARTH_ROTATION_RADPS = 7.292115e-5
EARTH_FLATTENING = 1.0 / 298.257223563
#: Unnormalised zonal harmonics J3..J6 (J_n = -C_n0), Vallado table D-1 (EGM-96).
EARTH_J3 = -2.53265649e-6
EARTH_J4 = -1.61962159e-6
EARTH_J5 = -2.27296083e-7
EARTH_J6 = 5.40681239e-7

#: Radiation-pressure coefficient C_R of a spacecraft that gives none (cannonball; 1 absorbs, 2 mirrors).
DEFAULT_CR = 1.3
#: Standard gravity for Isp conversions (CGPM 1901), m/s^2.
G0_MPS2 = 9.80665
#: Mean solar day and sidereal quantities.
DAY_S = 86400.0
JULIAN_YEAR_S = 365.25 * DAY_S
#: Mean motion of the mean Sun along the equator of date (tropical year), rad/s.
SUN_MEAN_MOTION_RADPS = 2.0 * 3.141592653589793 / (365.2421897 * DAY_S)
#: Precession in right ascension of points on the equator, ``d(zeta_A + z_A)/dt`` = 4612.4362 arcsec per
#: Julian century (IAU 1976, Lieske et al., A&A 58, 1977; Vallado eq. 3-88), rad/s: the rate at which the
#: equinox of date moves away from the fixed equinox of keepsim's inertial frame (TEME of the run's epoch).
PRECESSION_RA_RADPS = 4612.4362 / 3600.0 * 3.141592653589793 / 180.0 / (36525.0 * DAY_S)
#: The mean Sun's motion in keepsim's inertial frame (equator and equinox of the epoch held fixed): the
#: sun-synchronous node rate, 0.9856123 deg/day (the tropical 0.9856474 less the precession, 3.5e-5 deg/day;
#: a node at the tropical rate would gain 3.4 s of local time a year on the Sun in this frame).
SUN_SYNCHRONOUS_RATE_RADPS = SUN_MEAN_MOTION_RADPS - PRECESSION_RA_RADPS


@dataclass(frozen=True)
class EarthModel:
    """Earth constants for one run.

    Attributes
    ----------
    mu_m3ps2 : gravitational parameter, m^3/s^2.
    re_m : equatorial radius used by the zonal harmonics and altitude, m.
    j2 : second zonal harmonic (unnormalised, positive for an oblate Earth).
    zonals : extra zonal harmonics as ``{n: J_n}`` for n in 3..6 (empty: J2 only).
    rotation_radps : Earth rotation rate about inertial +Z, rad/s (drag co-rotation, Earth-fixed frame).
    flattening : ellipsoid flattening, used when ``earth_shape == "ellipsoid"``.
    earth_shape : ``"sphere"`` (h = |r| - Re) or ``"ellipsoid"`` (height above the WGS-84 ellipsoid).
    """

    mu_m3ps2: float = EARTH_MU_M3PS2
    re_m: float = EARTH_RE_M
    j2: float = EARTH_J2
    zonals: dict[int, float] = field(default_factory=dict)
    rotation_radps: float = EARTH_ROTATION_RADPS
    flattening: float = EARTH_FLATTENING
    earth_shape: str = "sphere"

    def __post_init__(self) -> None:
        if not self.mu_m3ps2 > 0:
            raise ValueError(f"mu_m3ps2: must be > 0 m^3/s^2, got {self.mu_m3ps2}")
        if not self.re_m > 0:
            raise ValueError(f"re_m: must be > 0 m, got {self.re_m}")
        if not 0.0 <= self.j2 < 0.1:
            raise ValueError(f"j2: must be in [0, 0.1), got {self.j2}")
        if self.earth_shape not in ("sphere", "ellipsoid"):
            raise ValueError(f"earth_shape: must be 'sphere' or 'ellipsoid', got {self.earth_shape!r}")
        if not 0.0 <= self.flattening < 0.1:
            raise ValueError(f"flattening: must be in [0, 0.1), got {self.flattening}")
        for n in self.zonals:
            if n not in (3, 4, 5, 6):
                raise ValueError(f"zonals: degree must be 3..6, got {n}")

    def with_zonals(self, up_to: int) -> EarthModel:
        """Return a copy with the default J3..J``up_to`` zonals switched on."""
        table = {3: EARTH_J3, 4: EARTH_J4, 5: EARTH_J5, 6: EARTH_J6}
        return replace(self, zonals={n: table[n] for n in range(3, up_to + 1)})


DEFAULT_EARTH = EarthModel()
