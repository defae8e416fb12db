"""Energy-honest Δv accounting: the Δv worth of an orbit change, and a drag floor at the nominal orbit.

A run's raw Δv depends on where its window ends: a burn just before the end is paid for but its benefit
(a higher orbit, a smaller deviation) is still stored in the final state. The summary therefore also
reports the Δv worth of the change of the mean elements between a satellite's first and last sample,
to first order in the eccentricity, for a near-circular orbit of mean motion ``n = sqrt(mu / a^3)`` and
speed ``v = sqrt(mu / a)`` (both at the first sample's mean ``a``):

- semi-major axis (energy), from Gauss's equation ``da/dt = 2 a_t / n`` (Vallado, *Fundamentals of
  Astrodynamics*, 4th ed., sec. 9.3, eq. 9-24 with e = 0)::

      dv_a = (n / 2) (a_end - a_start)

- eccentricity vector (only when the policy tracks it): a tangential pair half an orbit apart changes
  ``|e|`` by ``2 dv / v`` (Gauss's equation for e, same reference; Vallado sec. 6.3.4)::

      dv_e = (v / 2) (|de_start| - |de_end|)

- orbit plane (only the parts the policy tracks): one normal burn at the right argument of latitude
  rotates the plane by ``dv / v`` (Vallado eq. 6-25 for a combined change of i and the node)::

      dv_plane = v (|dp_start| - |dp_end|),   |dp| = sqrt(di^2 + (sin i dRAAN)^2)

The sum is positive when the run left the orbit higher and nearer its targets than it found it (that
was paid for in advance) and negative when it leaves a debt; ``dv_total - dv_orbit_change`` is then a
budget that does not depend on where the run stops.

The nominal drag floor is the along-track drag impulse of a satellite flying its nominal circular orbit
(King-Hele, *Satellite Orbits in an Atmosphere*, 1987, ch. 5: the decay of a circular orbit in a
rotating atmosphere, eq. 5.9 with the wind factor of sec. 5.2)::

    dv_floor = integral of 1/2 rho(h(u), t) B v^2 F dt,   B = C_D A / m,   F = (1 - w_E a cos i / v)^2

with the density averaged over the argument of latitude ``u`` at the height above the ellipsoid of the
circular orbit (``h(u) = a - R(phi)``, ``sin phi = sin i sin u``: King-Hele's atmospheric oblateness,
ch. 6). For a spherical Earth it reduces to ``rho(a - R_e)``.
"""

from __future__ import annotations

import numpy as np

from sim.core.constants import DAY_S

#: node angle per second of local time of the ascending node (rad/s)
LTAN_TO_NODE_RADPS = 2.0 * np.pi / DAY_S
#: points of argument of latitude in the orbit average of the density
N_U = 48


def dv_semi_major_axis_mps(a_start_m, a_end_m, mu_m3ps2: float) -> np.ndarray:
    """Δv worth of a change of mean semi-major axis, ``(n/2)(a_end - a_start)`` (m/s).

    Parameters
    ----------
    a_start_m, a_end_m : (n,) mean semi-major axis at the first and the last sample, m.
    mu_m3ps2 : gravitational parameter, m^3/s^2.

    Returns
    -------
    (n,) signed Δv, m/s; positive when the orbit ends higher (Vallado eq. 9-24, e = 0).
    """
    a0 = np.asarray(a_start_m, dtype=float)
    n_radps = np.sqrt(mu_m3ps2 / a0**3)
    return 0.5 * n_radps * (np.asarray(a_end_m, dtype=float) - a0)


def dv_eccentricity_mps(a_start_m, de_start, de_end, mu_m3ps2: float) -> np.ndarray:
    """Δv worth of a change of the eccentricity-vector deviation, ``(v/2)(|de_start| - |de_end|)`` (m/s).

    Parameters
    ----------
    a_start_m : (n,) mean semi-major axis at the first sample, m.
    de_start, de_end : (n, 2) deviation of (ex, ey) from its target at the first and the last sample.
    mu_m3ps2 : gravitational parameter, m^3/s^2.
    """
    v_mps = np.sqrt(mu_m3ps2 / np.asarray(a_start_m, dtype=float))
    return 0.5 * v_mps * (np.hypot(*np.asarray(de_start, float).T) - np.hypot(*np.asarray(de_end, float).T))


def plane_deviation_rad(di_rad, draan_rad, i_rad) -> np.ndarray:
    """Angle between an orbit plane and its target, ``sqrt(di^2 + (sin i dRAAN)^2)`` (rad), shape of inputs."""
    return np.hypot(np.asarray(di_rad, float), np.sin(np.asarray(i_rad, float)) * np.asarray(draan_rad, float))


def dv_plane_mps(a_start_m, dp_start_rad, dp_end_rad, mu_m3ps2: float) -> np.ndarray:
    """Δv worth of a change of the plane deviation, ``v (|dp_start| - |dp_end|)`` (m/s), (n,) arrays."""
    v_mps = np.sqrt(mu_m3ps2 / np.asarray(a_start_m, dtype=float))
    return v_mps * (np.asarray(dp_start_rad, float) - np.asarray(dp_end_rad, float))


def orbit_average_density_kgpm3(density_fn, a_m, i_rad, t_s: float, re_m: float, flattening: float = 0.0):
    """Density averaged over the argument of latitude of circular orbits, at their height above the ellipsoid.

    Parameters
    ----------
    density_fn : ``density_fn(altitude_m, t_s)`` of an atmosphere (kg/m^3), vectorised over altitude.
    a_m, i_rad : (n,) orbit radius (m) and inclination (rad).
    t_s : time since the epoch, s.
    re_m, flattening : equatorial radius (m) and flattening of the reference ellipsoid.

    Returns
    -------
    (n,) mean density, kg/m^3 (King-Hele 1987, ch. 6: ``h(u) = a - R(phi)``, ``sin phi = sin i sin u``).
    """
    a = np.asarray(a_m, dtype=float)[:, None]
    u = (np.arange(N_U) + 0.5) * (2.0 * np.pi / N_U)
    sin_phi = np.sin(np.asarray(i_rad, dtype=float))[:, None] * np.sin(u)[None, :]
    e2 = flattening * (2.0 - flattening)
    r_surface_m = re_m * (1.0 - flattening) / np.sqrt(1.0 - e2 * (1.0 - sin_phi**2))
    # many satellites share a slot height and the grid is symmetric in u: ask the model once per height (mm)
    h_mm, inverse = np.unique(np.round((a - r_surface_m).ravel() * 1e3), return_inverse=True)
    rho_unique = np.asarray(density_fn(h_mm * 1e-3, t_s), dtype=float)
    rho = np.broadcast_to(rho_unique, h_mm.shape)[inverse].reshape(a.shape[0], N_U)
    return rho.mean(axis=1)


def drag_floor_nominal_mps(a_m, i_rad, b_m2pkg, duration_s, density_fn, *, mu_m3ps2: float, re_m: float,
                           flattening: float = 0.0, rotation_radps: float = 0.0,
                           step_s: float = DAY_S, max_steps: int = 366) -> np.ndarray:
    """Along-track drag impulse of circular orbits held at their nominal radius (m/s).

    ``integral_0^T 1/2 rho(t) B v^2 F dt`` with ``v = sqrt(mu/a)``, ``F = (1 - w_E a cos i / v)^2``
    (King-Hele 1987, eq. 5.9 and sec. 5.2), the density orbit-averaged by :func:`orbit_average_density_kgpm3`
    and the time integral taken by the trapezoidal rule on ``step_s`` samples (exact for a static model),
    at most ``max_steps`` of them (a long run is sampled more coarsely: one density profile of a physical
    model costs tens of ms).

    Parameters
    ----------
    a_m, i_rad : (n,) nominal mean semi-major axis (m) and inclination (rad).
    b_m2pkg : (n,) ballistic coefficient ``C_D A / m``, m^2/kg.
    duration_s : (n,) or scalar integration span per satellite, s.
    density_fn : ``density_fn(altitude_m, t_s)``, kg/m^3.

    Examples
    --------
    >>> rho = lambda h, t: 1e-12 + 0 * h
    >>> round(float(drag_floor_nominal_mps([7e6], [0.0], [0.01], 86400.0, rho, mu_m3ps2=3.986e14, re_m=6.378e6)[0]), 4)
    0.0246
    """
    a = np.asarray(a_m, dtype=float)
    i = np.asarray(i_rad, dtype=float)
    span_s = np.broadcast_to(np.asarray(duration_s, dtype=float), a.shape)
    v_mps = np.sqrt(mu_m3ps2 / a)
    wind = (1.0 - rotation_radps * a * np.cos(i) / v_mps) ** 2
    t_end = float(np.max(span_s)) if a.size else 0.0
    n_steps = min(max(int(np.ceil(t_end / step_s)), 1), max_steps)
    t_grid = np.linspace(0.0, t_end, n_steps + 1)
    rate = np.array([0.5 * orbit_average_density_kgpm3(density_fn, a, i, t, re_m, flattening)
                     * np.asarray(b_m2pkg, float) * v_mps**2 * wind for t in t_grid])  # (n_t, n), m/s^2
    out = np.zeros(a.shape)
    for k in range(a.size):
        t_k = np.append(t_grid[t_grid < span_s[k]], span_s[k])
        r_k = np.interp(t_k, t_grid, rate[:, k])
        out[k] = np.trapezoid(r_k, t_k) if t_k.size > 1 else 0.0
    return out
