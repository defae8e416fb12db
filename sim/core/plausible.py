"""The plausible range of every physical input, one table for every reader.

The scenario loader (:mod:`sim.io.schema.fields`), the ``propagate`` JSON (:mod:`sim.io.propagate_input`), the
revisit case (:mod:`sim.jobs.revisit`) and the atmosphere specs (:mod:`sim.forces.atmosphere.factory`) all take
their bounds of these quantities from :data:`PLAUSIBLE`, so one value is accepted or refused the same way
everywhere. A value outside its range is refused with the range and the reason, because there it is far more
likely a unit mistake (mu in km^3/s^2, Re in km, the Earth's rotation in deg/s, an altitude in metres under a
``_km`` key, an area in cm^2) than an Earth satellite keepsim can model.

Each range is inclusive, in SI, and wide enough for every Earth-orbiting spacecraft flown or planned; the reason
quotes the reference value it is built around:

- mu: 3.986004418e14 m^3/s^2 (WGS-84 / EGM96, :mod:`sim.core.constants`); the range is +-2 %, well outside every
  published value (JGM-3, EGM2008, IERS 2010 agree to 1e-8) and 1e9 away from a value in km^3/s^2.
- Re: 6378137 m (WGS-84 equatorial; polar 6356752 m, mean 6371009 m); 1e3 away from a value in km.
- Earth rotation: 7.292115e-5 rad/s (0 allowed: a non-rotating atmosphere); 4.18e-3 is the value in deg/s.
- Zonals: Earth's J2 is 1.0826e-3, |J3..J6| <= 2.6e-6 (EGM96).
- Altitude: up to 1e8 m (100,000 km, beyond GEO at 35,786 km and a quarter of the way to the Moon); 550 km
  written in metres under a ``_km`` key is 550,000 km.
- Areas: up to 1e4 m^2 (the ISS's solar arrays are about 2,500 m^2); an area in cm^2 is 1e4 times too large.
- Mass: 1 g (chipsats weigh a few grams; below about 1e-160 kg the mass flow of a burn underflows) to 1e6 kg
  (the ISS is 4.2e5 kg).
- Thrust: up to 1e6 N (the largest upper-stage engines give about 1e5 N), and thrust / mass up to 100 m/s^2
  (10 g, beyond any satellite thruster: a 1e12 N burn lasts microseconds, shorter than the float resolution of a
  burn time hours into a run, and the integrator then stalls); Isp up to 1e5 s (beyond any electric thruster flown
  or planned).
- Exponential atmosphere: base altitude up to 2,000 km, scale height 1 to 2,000 km (8 km at sea level, about
  270 km at 1,000 km in Vallado's table 8-4); the base density is checked against the table at that altitude
  (:func:`sim.forces.atmosphere.exponential.implausible_density`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Plausible:
    """An inclusive range in SI (``None``: unbounded on that side) and the reason, for messages."""

    lo: float | None
    hi: float | None
    why: str

    def admits(self, x_si: float) -> bool:
        return (self.lo is None or x_si >= self.lo) and (self.hi is None or x_si <= self.hi)

    def bounds(self, to_si: float = 1.0) -> dict:
        """``{"ge": lo, "le": hi, "why": why}`` in a unit of factor ``to_si`` to SI, for a
        :class:`sim.io.schema.types.Field` declaration."""
        out = {"why": self.why}
        if self.lo is not None:
            out["ge"] = self.lo / to_si
        if self.hi is not None:
            out["le"] = self.hi / to_si
        return out


#: Lowest altitude (perigee) accepted for a satellite that is to be kept, m.
MIN_ALTITUDE_M = 150e3
#: The re-entry altitude, m: the lowest altitude of any object state given as input (a state below it cannot be an
#: orbiting object, and is most likely a position in km), and where ``propagate`` stops a falling satellite.
MIN_OBJECT_ALTITUDE_M = 100e3
#: Lowest speed of an orbiting object's state, m/s (circular speed at 100,000 km is 1.9 km/s; a LEO velocity
#: written in km/s is 7.6).
MIN_OBJECT_SPEED_MPS = 100.0
#: Highest altitude accepted, m.
MAX_ALTITUDE_M = 1e8

PLAUSIBLE: dict[str, Plausible] = {
    "mu_m3ps2": Plausible(3.9e14, 4.07e14, "Earth's GM is 3.986004418e14 m^3/s^2; in km^3/s^2 it is 398600.4"),
    "re_m": Plausible(6.3e6, 6.4e6, "Earth's equatorial radius is 6378137 m; in km it is 6378.137"),
    "earth_rotation_radps": Plausible(0.0, 1e-4, "Earth's rotation is 7.292115e-5 rad/s; in deg/s it is 4.178e-3"),
    "j2": Plausible(0.0, 0.01, "Earth's J2 is 1.0826e-3"),
    "zonal": Plausible(-1e-4, 1e-4, "Earth's |J3|..|J6| are at most 2.6e-6"),
    "altitude_m": Plausible(MIN_ALTITUDE_M, MAX_ALTITUDE_M,
                            "an Earth satellite from 150 km to 100,000 km; 550 km written in metres is 550,000 km"),
    "area_m2": Plausible(0.0, 1e4, "the ISS's solar arrays are about 2,500 m^2; an area in cm^2 is 1e4 times larger"),
    "mass_kg": Plausible(1e-3, 1e6, "chipsats weigh a few grams, the ISS 4.2e5 kg"),
    "thrust_n": Plausible(None, 1e6, "the largest upper-stage engines give about 1e5 N"),
    "thrust_acceleration_mps2": Plausible(None, 100.0, "10 g, beyond any satellite thruster; a shorter burn than "
                                                       "keepsim's clock and integrator can resolve"),
    "isp_s": Plausible(None, 1e5, "beyond any electric thruster flown or planned"),
    "atmosphere_h0_m": Plausible(0.0, 2e6, "a base altitude of an exponential atmosphere up to 2,000 km; "
                                           "500 km written in metres is 500,000 km"),
    "scale_height_m": Plausible(1e3, 2e6, "Earth's scale height is 8 km at sea level and about 270 km at 1,000 km; "
                                          "60 km written in metres is 60,000 km"),
}


def implausible(name: str, x_si: float) -> str | None:
    """``None`` if ``x_si`` is within ``PLAUSIBLE[name]``, else the end of a message: ``"... (why)"``."""
    p = PLAUSIBLE[name]
    if p.admits(x_si):
        return None
    lo = "-inf" if p.lo is None else f"{p.lo:g}"
    hi = "inf" if p.hi is None else f"{p.hi:g}"
    shown = f"{x_si:.6g}" if math.isfinite(x_si) and abs(x_si) < 1e300 else repr(x_si)
    return f"must be in the plausible range [{lo}, {hi}] (SI), got {shown} ({p.why})"
