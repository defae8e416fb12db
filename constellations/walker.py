"""Walker delta and star constellations ``i:T/P/F`` as tables of mean nonsingular elements.

Convention (Walker, "Some circular orbit patterns providing continuous whole Earth coverage",
JBIS 24, 1971; Walker, "Satellite constellations", JBIS 37, 1984): ``T`` satellites in ``P`` planes of
``S = T/P`` satellites, all on circular orbits of the same radius and inclination ``i``. Plane ``p``
(0-based) has::

    raan_p = raan0 + p * span / P        span = 2 pi (delta) or pi (star)

and satellite ``k`` (0-based) of plane ``p`` has the mean argument of latitude::

    alpha_pk = alpha0 + 2 pi k / S + 2 pi F p / T

so that when a satellite of plane ``p`` is at its ascending node, the corresponding satellite of
the next plane *east* (larger RAAN) is ``F`` "pattern units" of ``2 pi / T`` past its own node
(Walker's phasing, F in 0..P-1). The same phase unit is used for star patterns (as in CNES
CelestLab's ``CL_csl_defWalker`` with a RAAN span of pi).

Identifiers are ``"P{p+1}-S{k+1}"`` with the plane number zero-padded to the width of ``P`` and
the slot to at least two digits: ``"P1-S01"`` ... ``"P3-S08"`` for 24/3/1, ``"P01-S01"`` ...
``"P72-S22"`` for 1584/72/F. An optional ``id_prefix`` ("S1-") keeps several shells apart.

Examples
--------
>>> import numpy as np
>>> c = walker_delta(np.deg2rad(56.0), 24, 3, 1, altitude_m=23_222e3)
>>> c.ids[:2], c.elements_mean.shape
(('P1-S01', 'P1-S02'), (24, 6))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.core.constants import DEFAULT_EARTH, EarthModel

__all__ = ["MIN_ALTITUDE_M", "WalkerConstellation", "combine", "walker", "walker_delta", "walker_star"]

#: Lowest altitude a Walker shell may be built at (m); below it drag decays an orbit in days.
MIN_ALTITUDE_M = 150e3


@dataclass(frozen=True)
class WalkerConstellation:
    """A Walker pattern (or a concatenation of shells) as read-only arrays.

    Attributes
    ----------
    ids : tuple of str, length n (see the module docstring for the format).
    plane : (n,) int, 0-based plane index within its shell.
    slot : (n,) int, 0-based slot index within its plane.
    elements_mean : (n, 6) mean nonsingular elements ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``,
        angles wrapped to [0, 2 pi).
    pattern : ``"delta"``, ``"star"`` or ``"mixed"`` (after :func:`combine`).
    total, planes, phasing : T, P and F (for a combination: totals, and F of -1).
    """

    ids: tuple[str, ...]
    plane: np.ndarray
    slot: np.ndarray
    elements_mean: np.ndarray
    pattern: str
    total: int
    planes: int
    phasing: int

    def __post_init__(self) -> None:
        for name in ("plane", "slot", "elements_mean"):
            getattr(self, name).setflags(write=False)

    def __len__(self) -> int:
        return len(self.ids)


def _check_int(name: str, value, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or int(value) != value:
        raise ValueError(f"{name}: must be an integer, got {value!r}")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise ValueError(f"{name}: must be {rng}, got {v}")
    return v


def walker(inclination_rad: float, total: int, planes: int, phasing: int, altitude_m: float,
           pattern: str = "delta", raan0_rad: float = 0.0, alpha0_rad: float = 0.0,
           e_vector: tuple[float, float] = (0.0, 0.0), id_prefix: str = "",
           earth: EarthModel = DEFAULT_EARTH) -> WalkerConstellation:
    """Build a Walker ``i:T/P/F`` pattern (see the module docstring for the convention).

    Parameters
    ----------
    inclination_rad : i in [0, pi], rad.
    total, planes, phasing : T >= 1, P >= 1 dividing T, F in 0..P-1.
    altitude_m : h > 150 km; the mean semi-major axis is ``a = Re + h`` (``earth.re_m``).
    pattern : ``"delta"`` (RAAN over 2 pi) or ``"star"`` (RAAN over pi).
    raan0_rad, alpha0_rad : RAAN of plane 0 and mean argument of latitude of its slot 0, rad.
    e_vector : mean ``(ex, ey)`` given to every satellite (``(0, 0)``: circular, Walker's case; a
        frozen vector from :func:`constellations.sso.frozen_eccentricity` also fits).
    id_prefix : prepended to every id.

    Returns
    -------
    :class:`WalkerConstellation` with satellites ordered plane by plane.
    """
    t = _check_int("total", total, 1)
    p = _check_int("planes", planes, 1, t)
    if t % p:
        raise ValueError(f"total: must be divisible by planes, got T = {t}, P = {p} (T/P = {t / p:.3f})")
    f = _check_int("phasing", phasing, 0, p - 1)
    if not (np.isfinite(inclination_rad) and 0.0 <= inclination_rad <= np.pi):
        raise ValueError(f"inclination_rad: must be in [0, pi] rad, got {inclination_rad}")
    if not (np.isfinite(altitude_m) and altitude_m > MIN_ALTITUDE_M):
        raise ValueError(f"altitude_m: must be > {MIN_ALTITUDE_M:.0f} m (150 km), got {altitude_m} m")
    if pattern not in ("delta", "star"):
        raise ValueError(f"pattern: must be 'delta' or 'star', got {pattern!r}")
    ex, ey = (float(v) for v in e_vector)
    if not np.hypot(ex, ey) < 1.0:
        raise ValueError(f"e_vector: |e| must be < 1, got {np.hypot(ex, ey)}")
    s = t // p
    span = 2.0 * np.pi if pattern == "delta" else np.pi
    plane = np.repeat(np.arange(p), s)
    slot = np.tile(np.arange(s), p)
    el = np.empty((t, 6))
    el[:, 0] = earth.re_m + altitude_m
    el[:, 1] = ex
    el[:, 2] = ey
    el[:, 3] = inclination_rad
    el[:, 4] = np.mod(raan0_rad + plane * span / p, 2.0 * np.pi)
    el[:, 5] = np.mod(alpha0_rad + 2.0 * np.pi * slot / s + 2.0 * np.pi * f * plane / t, 2.0 * np.pi)
    wp, ws = len(str(p)), max(2, len(str(s)))
    ids = tuple(f"{id_prefix}P{pi + 1:0{wp}d}-S{ki + 1:0{ws}d}" for pi, ki in zip(plane, slot, strict=True))
    return WalkerConstellation(ids, plane, slot, el, pattern, t, p, f)


def walker_delta(inclination_rad: float, total: int, planes: int, phasing: int, altitude_m: float,
                 **kwargs) -> WalkerConstellation:
    """Walker delta pattern (RAAN spread over 360 deg); keywords as :func:`walker`."""
    return walker(inclination_rad, total, planes, phasing, altitude_m, pattern="delta", **kwargs)


def walker_star(inclination_rad: float, total: int, planes: int, phasing: int, altitude_m: float,
                **kwargs) -> WalkerConstellation:
    """Walker star pattern (RAAN spread over 180 deg, near-polar); keywords as :func:`walker`."""
    return walker(inclination_rad, total, planes, phasing, altitude_m, pattern="star", **kwargs)


def combine(*shells: WalkerConstellation) -> WalkerConstellation:
    """Concatenate shells into one table; ids must be unique (give each shell an ``id_prefix``)."""
    if not shells:
        raise ValueError("shells: need at least one WalkerConstellation")
    ids = tuple(i for s in shells for i in s.ids)
    if len(set(ids)) != len(ids):
        raise ValueError("shells: satellite ids collide; build the shells with distinct id_prefix values")
    patterns = {s.pattern for s in shells}
    return WalkerConstellation(
        ids,
        np.concatenate([s.plane for s in shells]),
        np.concatenate([s.slot for s in shells]),
        np.concatenate([s.elements_mean for s in shells]),
        patterns.pop() if len(patterns) == 1 else "mixed",
        sum(s.total for s in shells),
        sum(s.planes for s in shells),
        shells[0].phasing if len(shells) == 1 else -1,
    )
