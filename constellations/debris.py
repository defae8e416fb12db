"""Synthetic debris catalogues for screening and avoidance studies: random shell crossers and planted encounters.

- :func:`crossing_population`: seeded objects on orbits whose perigee is below and apogee above a shell's
  altitude (random inclination, node, perigee and phase), as SGP4 satellites (``sgp4.api.Satrec``).
- :func:`plant_encounter`: an object that passes a given inertial state at a given time with a chosen miss
  vector and crossing angle. Its SGP4 elements, with their epoch at the encounter, are fitted by Newton
  iterations (finite-difference Jacobian of the SGP4 state with respect to the six mean elements) from the
  osculating elements of the wanted state.
- :func:`tle_text`: the objects as TLE lines (``sgp4.exporter.export_tle``, checksums included), readable by
  :func:`sim.io.tle.parse_tle`.

The catalogue of a built scenario (random crossers plus encounters planted on its satellites' trajectories,
the bundled ``debris_550.tle``) is written by the job :mod:`sim.jobs.debris_catalogue`.

SGP4 uses WGS-72 constants and TEME, keepsim's inertial frame for catalogue objects (:mod:`sim.io.tle`).
"""

from __future__ import annotations

import numpy as np
from sgp4.api import WGS72, Satrec
from sgp4.exporter import export_tle

from sim.kernels.frames import rtn_basis

_WGS72_MU_KM3PS2 = 398600.8
_WGS72_RE_KM = 6378.135
_EPOCH0 = np.datetime64("1949-12-31T00:00:00", "ns")


def _sgp4_epoch_days(epoch) -> float:
    return float((np.datetime64(epoch, "ns") - _EPOCH0) / np.timedelta64(1, "ns")) / 86400e9


def satrec_from_mean(satnum: int, epoch, a_m: float, e: float, i_rad: float, raan_rad: float, argp_rad: float,
                     mean_anomaly_rad: float, bstar: float = 0.0) -> Satrec:
    """An SGP4 satellite from mean elements at ``epoch`` (``a_m`` gives the Kozai mean motion by Kepler's law)."""
    a_km = a_m / 1e3
    no_kozai = np.sqrt(_WGS72_MU_KM3PS2 / a_km**3) * 60.0  # rad/min
    sat = Satrec()
    sat.sgp4init(WGS72, "i", int(satnum), _sgp4_epoch_days(epoch), float(bstar), 0.0, 0.0, float(e),
                 float(np.mod(argp_rad, 2 * np.pi)), float(i_rad), float(np.mod(mean_anomaly_rad, 2 * np.pi)),
                 float(no_kozai), float(np.mod(raan_rad, 2 * np.pi)))
    return sat


def crossing_population(n: int, seed: int, epoch, shell_altitude_m: float = 550e3, perigee_below_m=(5e3, 60e3),
                        apogee_above_m=(5e3, 80e3), inclination_deg=(20.0, 110.0), first_satnum: int = 80000):
    """``n`` seeded objects whose radial band straddles the shell altitude (list of ``Satrec``).

    Perigee altitude ``h - U(perigee_below_m)``, apogee altitude ``h + U(apogee_above_m)``, inclination uniform
    in ``inclination_deg``, node, argument of perigee and mean anomaly uniform; no drag (BSTAR 0).
    """
    rng = np.random.default_rng(seed)
    re = _WGS72_RE_KM * 1e3
    out = []
    for k in range(int(n)):
        rp = re + shell_altitude_m - rng.uniform(*perigee_below_m)
        ra = re + shell_altitude_m + rng.uniform(*apogee_above_m)
        a, e = 0.5 * (rp + ra), (ra - rp) / (ra + rp)
        inc = np.radians(rng.uniform(*inclination_deg))
        out.append(satrec_from_mean(first_satnum + k, epoch, a, e, inc, *rng.uniform(0, 2 * np.pi, 3)))
    return out


def _kepler_elements(state_km):
    """Osculating (a km, e, i, raan, argp, M) of a TEME state (km, km/s)."""
    r, v = state_km[:3], state_km[3:]
    mu = _WGS72_MU_KM3PS2
    h = np.cross(r, v)
    rn = np.linalg.norm(r)
    a = 1.0 / (2.0 / rn - v @ v / mu)
    ev = np.cross(v, h) / mu - r / rn
    e = np.linalg.norm(ev)
    i = np.arccos(h[2] / np.linalg.norm(h))
    node = np.cross([0.0, 0.0, 1.0], h)
    raan = np.arctan2(node[1], node[0])
    nn = node / np.linalg.norm(node)
    argp = np.arctan2(np.cross(nn, ev) @ h / np.linalg.norm(h), nn @ ev)
    nu = np.arctan2(np.cross(ev, r) @ h / np.linalg.norm(h), ev @ r)
    ea = 2.0 * np.arctan(np.sqrt((1 - e) / (1 + e)) * np.tan(nu / 2))
    return a, e, i, raan, argp, ea - e * np.sin(ea)


def _sgp4_state_km(x, satnum, epoch, jd, fr):
    sat = satrec_from_mean(satnum, epoch, x[0] * 1e3, x[1], x[2], x[3], x[4], x[5])
    err, r, v = sat.sgp4(jd, fr)
    return np.r_[r, v] if err == 0 else np.full(6, np.nan)


def plant_encounter(target_state_eci, t_s: float, epoch, satnum: int, *, miss_rtn_m=(0.0, 0.0, 0.0),
                    crossing_angle_rad: float = np.radians(60.0), flight_path_rad: float = 0.0,
                    speed_factor: float = 1.002, iterations: int = 12) -> Satrec:
    """An SGP4 object at ``target + miss`` at ``epoch + t_s`` (TEME).

    Its velocity is the target's direction turned by ``crossing_angle_rad`` about the target's radial
    direction, tilted by ``flight_path_rad`` out of the horizontal plane and scaled to ``speed_factor`` times
    the circular speed (1.002: e ~ 0.004, which keeps the element fit well conditioned).
    ``target_state_eci`` (6,) m and m/s; ``miss_rtn_m`` in the target's RTN frame. The element epoch is the
    encounter time; the fit matches the SGP4 state there to ~1 mm and ~1e-6 m/s (TLE rounding of the angles
    to 1e-4 deg adds up to ~10 m).
    """

    s = np.asarray(target_state_eci, dtype=float)
    basis = rtn_basis(s)
    r_d = s[:3] + basis.T @ np.asarray(miss_rtn_m, dtype=float)
    rh, th, nh = basis
    c, sn = np.cos(crossing_angle_rad), np.sin(crossing_angle_rad)
    horiz = c * th + sn * nh
    speed = speed_factor * np.sqrt(_WGS72_MU_KM3PS2 * 1e9 / np.linalg.norm(r_d))
    v_d = speed * (np.cos(flight_path_rad) * horiz + np.sin(flight_path_rad) * rh)
    goal = np.r_[r_d / 1e3, v_d / 1e3]
    el_epoch = np.datetime64(epoch, "ns") + np.timedelta64(int(round(t_s * 1e9)), "ns")
    x = np.array(_kepler_elements(goal))
    x[1] = max(x[1], 1e-4)
    days = float((el_epoch - np.datetime64("1970-01-01T00:00:00", "ns")) / np.timedelta64(1, "ns")) / 86400e9
    jd, fr = 2440587.5 + np.floor(days), days - np.floor(days)
    scale = np.array([1.0, 1.0, 1.0, 1e3, 1e3, 1e3])  # km vs km/s residuals on a comparable footing
    steps = np.array([1e-4, 1e-7, 1e-8, 1e-8, 1e-8, 1e-8])
    for _ in range(iterations):
        f0 = _sgp4_state_km(x, satnum, el_epoch, jd, fr)
        res = (f0 - goal) * scale
        if np.max(np.abs(res)) < 1e-6:
            break
        jac = np.empty((6, 6))
        for q in range(6):
            xq = x.copy()
            xq[q] += steps[q]
            jac[:, q] = (_sgp4_state_km(xq, satnum, el_epoch, jd, fr) - f0) * scale / steps[q]
        x = x + np.linalg.solve(jac, -res)
        x[1] = abs(x[1])
    else:
        raise ValueError(f"plant_encounter: SGP4 element fit did not converge (residual {np.max(np.abs(res)):.3g} "
                         "km, km/s x 1e3); try another crossing angle or speed_factor")
    return satrec_from_mean(satnum, el_epoch, x[0] * 1e3, x[1], x[2], x[3], x[4], x[5])


def tle_text(satrecs, names=None) -> str:
    """3LE text of the objects (name line, then the two element lines with checksums)."""
    lines = []
    for k, sat in enumerate(satrecs):
        l1, l2 = export_tle(sat)
        lines += [names[k] if names is not None else f"DEBRIS {sat.satnum}", l1, l2]
    return "\n".join(lines) + "\n"
