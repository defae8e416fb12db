"""Third-body gravity of the Sun and the Moon: analytic ephemerides and the point-mass perturbation.

Ephemerides
-----------
The positions come from the analytic theories heyoka ships as expressions (:mod:`heyoka.model`):

- Sun: VSOP2013 (G. Francou & J.-L. Simon, *VSOP2013*, IMCCE 2013), the heliocentric Earth–Moon
  barycentre in the ICRF, negated; the geocentric Sun differs from it by the Earth's offset from the
  barycentre, ``mu_moon / (mu_earth + mu_moon) r_moon`` (4,700 km, 3e-5 of the distance), which is left
  out (it is below the truncation error of the series, next).
- Moon: ELP2000-82B (M. Chapront-Touzé & J. Chapront, *Astron. Astrophys.* 190, 1988), geocentric, in
  the FK5 mean equator and equinox of J2000.

Both series are truncated by a threshold on their terms' amplitudes (:data:`VSOP_THRESHOLD`,
:data:`ELP_THRESHOLD`; measured errors and costs are in their docs). The same expressions run inside
the Taylor integrator (:func:`position_expr`) and, compiled once per process as heyoka ``cfunc``, in
numpy (:func:`position_m`), so the mean-element path and the tests see exactly the ephemeris the
numerical path integrates.

Frames and time
---------------
keepsim's inertial frame is TEME of the run's epoch (true equator, mean equinox; see
:mod:`sim.jobs.export.job`), held fixed over the run like the J2 axis (the pole's precession, 0.006 deg a year,
is neglected). ICRF and FK5 J2000 coincide with EME2000 to 0.02 arcsec; they are rotated into TEME by the
constant matrix :func:`sim.kernels.rotations.eme2000_to_teme_matrix` at the epoch. The series' time is TDB; keepsim
uses TT (TDB - TT < 1.7 ms), from UTC by the leap-second table of :func:`sim.core.time.tt_minus_utc_s`.

Perturbation
------------
``a = mu_b [(s - r) / |s - r|^3 - s / |s|^3]`` for a body at ``s`` from the Earth's centre: the direct
attraction minus the indirect term (the acceleration the body gives the Earth); Montenbruck & Gill,
*Satellite Orbits*, 2000, eq. 3.37. In double precision the difference keeps ~11 significant digits for
the Moon at LEO (the terms differ by r/s ~ 2 %).

Constants: ``GM_sun = 1.32712440041e20`` m^3/s^2 (DE440; IAU 2015 nominal 1.3271244e20),
``GM_moon = 4.9028000e12`` m^3/s^2 (DE430/DE440), ``au = 149597870700`` m (IAU 2012 B2).
"""

from __future__ import annotations

import functools

import numpy as np

from sim.core.time import j2000_tt_s
from sim.kernels.rotations import eme2000_to_teme_matrix

__all__ = ["BODIES", "MU_M3PS2", "AU_M", "VSOP_THRESHOLD", "ELP_THRESHOLD", "ROTATION_PARS", "acceleration_mps2",
           "acceleration_expr", "position_expr", "position_eme2000_m", "position_m", "inertial_rotation",
           "check_bodies"]

#: Bodies keepsim can switch on, in the order they appear in parameters and tables.
BODIES = ("sun", "moon")
MU_M3PS2 = {"sun": 1.32712440041e20, "moon": 4.9028000e12}
AU_M = 149_597_870_700.0
#: Truncation threshold of VSOP2013 (heyoka's ``thresh``, on the amplitudes of the series in au). Measured
#: over 2020-2035 against thresh = 1e-9: 5.1e-5 relative position error at 1e-5, 9.8e-6 at 1e-6; against 1e-8,
#: 1.4e-4 at 1e-4 (0.008 deg in direction). Chosen with :data:`ELP_THRESHOLD` by ``benchmarks/third_body.py``:
#: the cheapest threshold whose one-year mean-inclination drift of a 700 km sun-synchronous orbit (LTAN 10:30,
#: J2 + Sun + Moon, no drag) is within 0.5 % of the finest pair's (VSOP 1e-6, ELP 1e-5: -0.036560 deg/yr). At
#: ELP 1e-5 the drift is -0.036563 deg/yr at VSOP 1e-4 (+0.009 %), -0.036560 at 1e-5 and 1e-6; the Sun alone
#: runs 3922, 3095 and 1775 satellite-days per CPU second at 1e-4, 1e-5, 1e-6 (one core, a 4-lane batch; J2
#: alone 12229).
VSOP_THRESHOLD = 1e-4
#: Truncation threshold of ELP2000 (heyoka's ``thresh``). Measured over 2020-2035 against thresh = 1e-6:
#: relative position error 6.0e-3 at 1e-3, 8.0e-4 at 1e-4, 8.9e-5 at 1e-5 (in 2024 against 1e-6: up to
#: 1,060 km in distance and 0.27 deg in direction at 1e-3, 190 km and 0.04 deg at 1e-4). Chosen as
#: :data:`VSOP_THRESHOLD` (same orbit, VSOP 1e-6): drift -0.036560 deg/yr at 1e-3 (+0.002 % of the finest),
#: -0.036557 at 1e-4 (-0.008 %), -0.036560 at 1e-5; the Moon alone runs 2459, 1595 and 545 satellite-days/s.
#: The drift does not tell the thresholds apart; positions do a little: 1.5 m from the finest pair after 7
#: days at 1e-3, 0.4 m at 1e-4. The chosen pair (VSOP 1e-4, ELP 1e-3) runs 1557 satellite-days/s, 7.7x the
#: J2-only cost and 5.1x faster than the finest pair, with the same drift (+0.011 %).
ELP_THRESHOLD = 1e-3
#: Names of the runtime parameters that carry the EME2000 -> inertial rotation (row-major).
ROTATION_PARS = tuple(f"eph_rot_{i}{j}_" for i in range(3) for j in range(3))
_DAYS_PER_MILLENNIUM = 365_250.0
_DAYS_PER_CENTURY = 36_525.0


def check_bodies(bodies, where: str = "third_body") -> tuple[str, ...]:
    """Validate a list of body names; returns them in :data:`BODIES` order (ValueError naming the key)."""
    if isinstance(bodies, str) or not isinstance(bodies, (list, tuple)):
        raise ValueError(f"{where}: expected a list of body names (any of {', '.join(map(repr, BODIES))}), "
                         f"got {bodies!r}")
    out = []
    for b in bodies:
        if not isinstance(b, str) or b.strip().lower() not in BODIES:
            raise ValueError(f"{where}: unknown body {b!r}; known bodies: {', '.join(map(repr, BODIES))}")
        name = b.strip().lower()
        if name in out:
            raise ValueError(f"{where}: body {name!r} given twice")
        out.append(name)
    return tuple(b for b in BODIES if b in out)


def _series(body: str, t_tt_s):
    """The truncated series of ``body`` as heyoka expressions of ``t_tt_s`` (seconds of TT from J2000),
    position in EME2000 in metres."""
    import heyoka as hy

    if body == "sun":
        emb = hy.model.vsop2013_cartesian_icrf(3, t_tt_s * (1.0 / (86400.0 * _DAYS_PER_MILLENNIUM)),
                                               thresh=VSOP_THRESHOLD)
        return [-AU_M * c for c in emb[:3]]
    if body == "moon":
        moon = hy.model.elp2000_cartesian_fk5(t_tt_s * (1.0 / (86400.0 * _DAYS_PER_CENTURY)), thresh=ELP_THRESHOLD)
        return [1e3 * c for c in moon]
    raise ValueError(f"third_body: unknown body {body!r}")


def position_expr(body: str, t_tt_s, rotation):
    """Geocentric position of ``body`` in keepsim's inertial frame as heyoka expressions (m).

    ``t_tt_s``: expression of the time in seconds of TT since J2000 (JD 2451545.0 TT); ``rotation``: nine
    expressions or numbers, the EME2000 -> inertial matrix row-major (:func:`inertial_rotation`).
    """
    p = _series(body, t_tt_s)
    m = list(rotation)
    return [m[3 * i] * p[0] + m[3 * i + 1] * p[1] + m[3 * i + 2] * p[2] for i in range(3)]


def acceleration_expr(x, y, z, positions):
    """Third-body acceleration (ax, ay, az) as heyoka expressions for bodies at ``positions``
    (``[(mu, (sx, sy, sz)), ...]``, expressions in m) and the satellite at ``(x, y, z)``."""
    import heyoka as hy

    ax = ay = az = 0.0
    for mu, (sx, sy, sz) in positions:
        dx, dy, dz = sx - x, sy - y, sz - z
        d2 = dx * dx + dy * dy + dz * dz
        kd = mu / (d2 * hy.sqrt(d2))
        s2 = sx * sx + sy * sy + sz * sz
        ks = mu / (s2 * hy.sqrt(s2))
        ax = ax + kd * dx - ks * sx
        ay = ay + kd * dy - ks * sy
        az = az + kd * dz - ks * sz
    return ax, ay, az


@functools.lru_cache(maxsize=8)
def _cfunc(body: str, vsop_threshold: float, elp_threshold: float):
    import heyoka as hy

    t = hy.make_vars("t_tt_s")
    return hy.cfunc(_series(body, t), [t])


def position_eme2000_m(body: str, t_tt_s) -> np.ndarray:
    """Geocentric position of ``body`` in EME2000, m: shape (..., 3) for times ``t_tt_s`` (TT seconds from
    J2000), from the same truncated series the integrator uses."""
    t = np.asarray(t_tt_s, dtype=float)
    flat = np.ascontiguousarray(t.reshape(1, -1))
    out = np.asarray(_cfunc(body, VSOP_THRESHOLD, ELP_THRESHOLD)(flat))  # (3, k); the series as truncated now
    return out.T.reshape(t.shape + (3,))


@functools.lru_cache(maxsize=64)
def _rotation_cached(epoch_ns: int) -> np.ndarray:
    m = np.asarray(eme2000_to_teme_matrix(np.datetime64(epoch_ns, "ns")), dtype=float)
    m.flags.writeable = False
    return m


def inertial_rotation(epoch) -> np.ndarray:
    """EME2000 -> keepsim inertial (TEME of ``epoch``) rotation, (3, 3) (``r_inertial = M @ r_eme2000``)."""
    return _rotation_cached(int(np.datetime64(epoch, "ns").astype(np.int64)))


def position_m(body: str, epoch, t_s) -> np.ndarray:
    """Geocentric position of ``body`` in keepsim's inertial frame of ``epoch``, m, at ``t_s`` seconds after
    ``epoch`` (UTC); shape ``t_s.shape + (3,)``. Scalar times are memoised (the mean-element path asks for the
    same instants at a hand-over's both sides and at each step's first stage)."""
    t_s = np.asarray(t_s, dtype=float)
    epoch_ns = int(np.datetime64(epoch, "ns").astype(np.int64))
    if t_s.ndim == 0:
        return _position_scalar(body, epoch_ns, float(t_s), VSOP_THRESHOLD, ELP_THRESHOLD).copy()
    return _position(body, epoch_ns, t_s)


def _position(body: str, epoch_ns: int, t_s: np.ndarray) -> np.ndarray:
    epoch = np.datetime64(epoch_ns, "ns")
    return position_eme2000_m(body, j2000_tt_s(epoch) + t_s) @ inertial_rotation(epoch).T


@functools.lru_cache(maxsize=4096)
def _position_scalar(body: str, epoch_ns: int, t_s: float, vsop_threshold: float, elp_threshold: float) -> np.ndarray:
    """One position, memoised per body, epoch, time and the series' truncation (the thresholds key the cache)."""
    out = _position(body, epoch_ns, np.asarray(t_s))
    out.flags.writeable = False
    return out


def acceleration_mps2(r_m: np.ndarray, body_positions_m: dict[str, np.ndarray]) -> np.ndarray:
    """Third-body acceleration at inertial positions ``r_m`` (..., 3) from bodies at ``body_positions_m``
    (``{name: (..., 3)}``, broadcast with ``r_m``), m/s^2 (direct minus indirect term)."""
    r = np.asarray(r_m, dtype=float)
    acc = np.zeros(np.broadcast_shapes(r.shape, *(np.shape(s) for s in body_positions_m.values())))
    for name, s in body_positions_m.items():
        s = np.asarray(s, dtype=float)
        d = s - r
        acc = acc + MU_M3PS2[name] * (d / np.linalg.norm(d, axis=-1, keepdims=True) ** 3
                                      - s / np.linalg.norm(s, axis=-1, keepdims=True) ** 3)
    return acc
