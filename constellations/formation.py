"""TerraSAR-X / TanDEM-X style two-spacecraft formation: reference orbit plus a helix deputy.

The chief flies the TerraSAR-X reference orbit: sun-synchronous dusk-dawn (ascending node at 18:00
mean local time), 167 revolutions in 11 days (repeat ground track), frozen eccentricity. The deputy
sits on a *helix*: parallel relative eccentricity and inclination vectors, so the radial and normal
separations never vanish together (D'Amico & Montenbruck, "Proximity operations of formation-flying
spacecraft using an eccentricity/inclination vector separation", JGCD 29(3), 2006). Their test case,
the default here, is ``a |de| = 300 m``, ``a |di| = 1000 m``, common phase 90 deg (the e and i vectors
both along +y: the node separation is in RAAN and the perigees sit at the poles).

Spacecraft defaults: mass 1340 kg (TanDEM-X launch mass), drag coefficient 2.3 and a mean
cross-section of 3.5 m^2 (a 5 m x 2.4 m hexagonal bus seen along a mixture of attitudes), giving the
ballistic coefficient ``B = C_D A / m = 0.0060 m^2/kg`` (the value quoted for the pair).

Mean elements are first-order J2 mean elements (see :mod:`constellations.sso`): the 167/11 repeat gives
a mean ``a`` of 6883.5 km, whose osculating value at the ascending node is about 9.4 km higher
(``3/2 J2 Re^2 / a sin^2 i``), i.e. the 6892.9 km / "514 km altitude" found in mission descriptions.

Examples
--------
>>> f = tandem_formation()
>>> f.elements_mean.shape, f.ids
((2, 6), ('TSX', 'TDX'))
>>> import numpy as np
>>> from sim.kernels.roe import min_rn_separation_m
>>> round(float(min_rn_separation_m(f.roe, f.chief_mean[0])))
300
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from constellations.sso import frozen_eccentricity, sun_synchronous_repeat_ground_track
from sim.core.constants import DEFAULT_EARTH, EarthModel
from sim.core.time import parse_epoch_utc
from sim.kernels.roe import deputy_from_roe, roe_from_mean
from sim.kernels.sun import raan_for_ltan_rad

__all__ = ["TandemFormation", "helix_deputy", "helix_roe", "tandem_formation", "terrasar_x_reference_orbit"]

TSX_MASS_KG = 1340.0
TSX_DRAG_COEFFICIENT = 2.3
TSX_DRAG_AREA_M2 = 3.5


@dataclass(frozen=True)
class TandemFormation:
    """Chief and deputy of a helix formation with their spacecraft properties.

    Attributes
    ----------
    epoch : ``datetime64[ns]`` UTC epoch of the elements.
    ids : ``("TSX", "TDX")`` (chief first).
    elements_mean : (2, 6) mean nonsingular elements ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``.
    roe : (6,) ROE of the deputy w.r.t. the chief (:mod:`sim.kernels.roe` layout), dimensionless.
    mass_kg, drag_area_m2, drag_coefficient : (2,) spacecraft properties.
    ballistic_coefficient_m2pkg : (2,) ``C_D A / m``.
    revs, days, ltan_h : the reference-orbit design (repeat cycle, local time of the ascending node).
    """

    epoch: np.datetime64
    ids: tuple[str, str]
    elements_mean: np.ndarray
    roe: np.ndarray
    mass_kg: np.ndarray
    drag_area_m2: np.ndarray
    drag_coefficient: np.ndarray
    ballistic_coefficient_m2pkg: np.ndarray
    revs: int
    days: int
    ltan_h: float

    def __post_init__(self) -> None:
        for name in ("elements_mean", "roe", "mass_kg", "drag_area_m2", "drag_coefficient",
                     "ballistic_coefficient_m2pkg"):
            getattr(self, name).setflags(write=False)

    @property
    def chief_mean(self) -> np.ndarray:
        """(6,) chief mean elements."""
        return self.elements_mean[0]

    @property
    def deputy_mean(self) -> np.ndarray:
        """(6,) deputy mean elements."""
        return self.elements_mean[1]


def terrasar_x_reference_orbit(epoch="2026-01-01T00:00:00Z", revs: int = 167, days: int = 11,
                               ltan_h: float = 18.0, alpha0_rad: float = 0.0,
                               earth: EarthModel = DEFAULT_EARTH, rates=None) -> np.ndarray:
    """Mean elements (6,) of a sun-synchronous, repeat-ground-track, frozen-eccentricity orbit.

    ``(a, i)`` from :func:`constellations.sso.sun_synchronous_repeat_ground_track` (iterated once with
    the frozen eccentricity, whose effect through ``p = a(1-e^2)`` is ~1e-6), ``(ex, ey)`` from
    :func:`constellations.sso.frozen_eccentricity`, RAAN from the mean local time of the ascending
    node at ``epoch`` (:func:`sim.kernels.sun.raan_for_ltan_rad`), ``alpha = alpha0_rad``.
    ``rates`` optionally replaces the first-order J2 secular rates by a mean theory's
    (``sim.kernels.secular.secular_rates``: with J2^2 and J3..J6 it gives i = 97.439 deg).
    """
    ep = parse_epoch_utc(epoch) if isinstance(epoch, str) else np.datetime64(epoch, "ns")
    a, i = sun_synchronous_repeat_ground_track(revs, days, 0.0, earth, rates)
    ex, ey = frozen_eccentricity(a, i, earth)
    a, i = sun_synchronous_repeat_ground_track(revs, days, float(np.hypot(ex, ey)), earth, rates)
    ex, ey = frozen_eccentricity(a, i, earth)
    raan = float(raan_for_ltan_rad(ltan_h, ep))
    return np.array([a, ex, ey, i, raan, float(np.mod(alpha0_rad, 2 * np.pi))])


def helix_roe(a_m, a_de_m: float, a_di_m: float, phase_rad: float, along_track_m: float = 0.0) -> np.ndarray:
    """ROE (..., 6) of a helix: ``da = 0``, ``dlambda = along_track / a``, and parallel vectors
    ``de = (a_de / a)(cos phase, sin phase)``, ``di = (a_di / a)(cos phase, sin phase)``.

    ``a_m`` (chief semi-major axis, m) may be an array; the magnitudes are in metres."""
    for name, v in (("a_de_m", a_de_m), ("a_di_m", a_di_m)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name}: must be a finite separation >= 0 m, got {v}")
    if not np.isfinite(along_track_m):
        raise ValueError(f"along_track_m: must be finite (m), got {along_track_m}")
    a = np.asarray(a_m, dtype=float)
    limit = 0.01 * np.min(a)
    for name, v in (("a_de_m", a_de_m), ("a_di_m", a_di_m), ("along_track_m", abs(along_track_m))):
        if v > limit:
            raise ValueError(f"{name}: must be <= 1% of a ({limit:.0f} m) for the linear ROE model, got {v} m")
    c, s = np.cos(phase_rad), np.sin(phase_rad)
    z = np.zeros_like(a)
    return np.stack([z, along_track_m / a, a_de_m * c / a, a_de_m * s / a, a_di_m * c / a, a_di_m * s / a],
                    axis=-1)


def helix_deputy(chief_mean: np.ndarray, a_de_m: float = 300.0, a_di_m: float = 1000.0,
                 phase_rad: float = np.pi / 2, along_track_m: float = 0.0) -> np.ndarray:
    """Deputy mean elements (..., 6) on a helix about ``chief_mean`` (..., 6).

    The inverse of the ROE definition (:func:`sim.kernels.roe.deputy_from_roe`) applied to
    :func:`helix_roe`: same ``a``, ``e_d = e_c + de``, ``i_d = i_c + di_x``,
    ``raan_d = raan_c + di_y / sin i_c``, ``alpha_d = alpha_c + dlambda - (raan_d - raan_c) cos i_c``.

    Parameters
    ----------
    chief_mean : (..., 6) chief mean nonsingular elements.
    a_de_m, a_di_m : magnitudes of ``a de`` and ``a di``, m (defaults 300 m and 1000 m).
    phase_rad : common phase of the parallel e/i vectors, rad (default pi/2).
    along_track_m : mean along-track offset ``a dlambda``, m (default 0).
    """
    c = np.asarray(chief_mean, dtype=float)
    if c.ndim < 1 or c.shape[-1] != 6:
        raise ValueError(f"chief_mean: expected shape (..., 6), got {c.shape}")
    return deputy_from_roe(c, helix_roe(c[..., 0], a_de_m, a_di_m, phase_rad, along_track_m))


def tandem_formation(epoch="2026-01-01T00:00:00Z", a_de_m: float = 300.0, a_di_m: float = 1000.0,
                     phase_rad: float = np.pi / 2, along_track_m: float = 0.0, alpha0_rad: float = 0.0,
                     mass_kg: float = TSX_MASS_KG, drag_area_m2: float = TSX_DRAG_AREA_M2,
                     drag_coefficient: float = TSX_DRAG_COEFFICIENT,
                     earth: EarthModel = DEFAULT_EARTH, rates=None) -> TandemFormation:
    """TerraSAR-X reference orbit plus a TanDEM-X deputy on a helix (module docstring for defaults).

    Both spacecraft get the same mass, area and drag coefficient (the formation's differential drag
    then comes only from what a scenario changes). ``rates``: see :func:`terrasar_x_reference_orbit`.
    """
    for name, v in (("mass_kg", mass_kg), ("drag_area_m2", drag_area_m2), ("drag_coefficient", drag_coefficient)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: must be > 0, got {v}")
    ep = parse_epoch_utc(epoch) if isinstance(epoch, str) else np.datetime64(epoch, "ns")
    chief = terrasar_x_reference_orbit(ep, alpha0_rad=alpha0_rad, earth=earth, rates=rates)
    deputy = helix_deputy(chief, a_de_m, a_di_m, phase_rad, along_track_m)
    two = np.ones(2)
    return TandemFormation(
        epoch=ep, ids=("TSX", "TDX"), elements_mean=np.stack([chief, deputy]),
        roe=roe_from_mean(chief, deputy), mass_kg=mass_kg * two, drag_area_m2=drag_area_m2 * two,
        drag_coefficient=drag_coefficient * two,
        ballistic_coefficient_m2pkg=drag_coefficient * drag_area_m2 / mass_kg * two,
        revs=167, days=11, ltan_h=18.0,
    )
