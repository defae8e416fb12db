"""Orbit-averaged solar-radiation-pressure rates of the mean elements (Gauss's equations by quadrature).

The acceleration is the numerical model's own, :func:`sim.forces.srp.acceleration_mps2` (cannonball,
smoothed conical shadow :func:`sim.forces.srp.shadow_factor`), evaluated on the mean Kepler ellipse
(moved by the J2 short-period radius, below) with the Sun held fixed over the orbit, resolved in RTN and
put into Gauss's variational equations in the nonsingular elements (Vallado, *Fundamentals of
Astrodynamics and Applications*, 4th ed., ch. 9, Gaussian form of the variation of parameters, with ``u``
the true argument of latitude, ``p = a (1 - e^2)``, ``h = sqrt(mu p)``, ``eta = sqrt(1 - e^2)``)::

    da/dt     = 2 a^2 / mu (v_r R + v_t T)
    dex/dt    = [p sin u R + ((p + r) cos u + r ex) T] / h + r ey sin u cot i N / h
    dey/dt    = [-p cos u R + ((p + r) sin u + r ey) T] / h - r ex sin u cot i N / h
    di/dt     = r cos u N / h,        draan/dt = r sin u N / (h sin i)
    dalpha/dt = -2 eta r R / h - [p (ex cos u + ey sin u) R - (p + r)(ex sin u - ey cos u) T] / ((1 + eta) h)
                - r sin u cot i N / h

(the last is ``dM/dt + domega/dt`` without the Kepler mean motion; its ``1/e`` terms cancel), averaged in
time. Without shadow and for a circular orbit this is ``de/dt = -(3 / (2 n a)) h_hat x f`` for the
constant acceleration ``f``, and ``a``, ``i``, ``raan`` do not move; the shadow makes all of them move.

Quadrature
----------
The time average is taken in the eccentric argument of latitude ``F = argp + E`` with the weight
``r / a = dM/dE``. Away from the shadow the integrand is a trigonometric polynomial of low degree in F,
but the shadow edge is a step ~20 s wide (the smoothed penumbra of :mod:`sim.forces.srp`) against a
100-min orbit, across which a periodic trapezoidal rule converges only like ``1 / N`` (measured, against
a 32,768-node rule, in units of ``f / (n a)``: 4e-2 with 32 nodes, 2e-2 with 64, 3e-3 with 256) and
whose position relative to the nodes makes the rates jitter as the orbit turns. So the rule is built
around the edges instead:

- :data:`SRP_CELLS` equal cells, the first starting at the anti-Sun point of the orbit (the middle of
  any shadow, so that even a grazing one reaches a cell boundary), each with :data:`GAUSS_ORDER`
  Gauss-Legendre points;
- a cell whose end points' shadow factors differ by more than :data:`EDGE_TOL` holds an edge: the points
  where the factor has gone 1 % and 99 % (:data:`EDGE_LEVELS`) of the way across are found by
  :data:`BISECTION_STEPS` bisections and a last secant step (which keeps the cuts, hence the rates,
  continuous in the orbit and the Sun), and the cell is integrated as its two plateaus
  (:data:`GAUSS_ORDER` points each) and the transition (:data:`EDGE_GAUSS_ORDER` points).

Measured against a 32,768-node rule over Sun elevations -75..75 deg (700 km / 98 deg, 550 km / 53 deg,
1200 km / 87 deg, e = 0.001): <= 1.1e-5 of ``f / (n a)`` (rates of ex, ey, i, raan, alpha; ``da/dt / a``),
with 24 points for an orbit without shadow and 48 (+ 32 shadow-only evaluations) with one; 4e-5 for
``e = 0.05``. That is ~40 us per satellite (1,584 satellites, all in eclipse season: ~60 ms) on the
project's machine, so the mean propagator evaluates it once per step (:mod:`sim.propagation.mean`).

The SRP part of the osculating-minus-mean semi-major axis, :func:`srp_a_offset_m`, uses the same rule cut
at the satellite's place (see its docstring).

Orbit points: the force and the shadow are evaluated on the mean ellipse moved radially by the J2
short-period radius (first order in J2, zeroth in e, as in :mod:`sim.propagation.averaged_rates`; up to
~8 km, with a ~1.5 km cos 2u term): the eclipse-asymmetry part of ``da/dt`` is a small difference of the
shadow's two edges, and this term moves them unevenly (without it the SRP-only along-track drift of a 700 km
noon SSO over 90 days came out 12 % low against the numerical run, with it 2.4 %). Neglected: the Sun's
motion over one orbit, the J2 short-period along-track and cross-track displacements (~3 km), the
short-period terms of the mean-osculating map in the Gauss equations (O(J2) relative), and the Earth's
oblateness in the shadow (the numerical model's own choice).
"""

from __future__ import annotations

import functools

import numpy as np

from sim.core.constants import EarthModel
from sim.forces.srp import acceleration_mps2, shadow_factor
from sim.kernels.shapes import as_rows, like_input

__all__ = ["BISECTION_STEPS", "EDGE_GAUSS_ORDER", "EDGE_LEVELS", "EDGE_TOL", "GAUSS_ORDER", "SRP_CELLS",
           "srp_a_offset_m", "srp_rates"]

#: Cells of the orbit average (equal in the eccentric argument of latitude, the first starting at the
#: anti-Sun point so that any shadow, however short, reaches a cell boundary).
SRP_CELLS = 8
#: A cell is refined when its end nodes' shadow factors differ by more than this.
EDGE_TOL = 1e-9
#: Bisection steps locating the transition levels inside an edge cell (then one secant step).
BISECTION_STEPS = 8
#: Gauss-Legendre points across a shadow transition.
EDGE_GAUSS_ORDER = 6
#: An edge cell is cut where the shadow factor has gone these fractions of its change across the cell.
EDGE_LEVELS = (0.01, 0.99)
#: Gauss-Legendre points per cell.
GAUSS_ORDER = 3
#: Below this ``|sin i|`` the node is undefined: the raan rate and its cot i terms are set to 0.
MIN_SIN_I = 1e-12


def _frame(el):
    """Node-frame unit vectors ``(n_hat, m_hat, h_hat)``, (m, 3) each, of orbits ``el``."""
    ci, si, co, so = np.cos(el["inc"]), np.sin(el["inc"]), np.cos(el["raan"]), np.sin(el["raan"])
    return (np.stack([co, so, np.zeros_like(co)], axis=-1), np.stack([-ci * so, ci * co, si], axis=-1),
            np.stack([si * so, -si * co, ci], axis=-1))


def _in_plane(f_rad, el):
    """``r / a``, ``(r / a) cos u``, ``(r / a) sin u`` and ``e sin E`` at eccentric arguments of latitude
    ``f_rad`` (k, m) on the mean ellipses ``el``."""
    ex, ey = el["ex"], el["ey"]
    one_eta = 1.0 + np.sqrt(1.0 - ex * ex - ey * ey)
    cf, sf = np.cos(f_rad), np.sin(f_rad)
    esin = ex * sf - ey * cf
    return 1.0 - ex * cf - ey * sf, cf - ex + ey * esin / one_eta, sf - ey - ex * esin / one_eta, esin


def _positions(f_rad, el, frame):
    """Inertial positions (k, m, 3), m, at ``f_rad`` (k, m)."""
    wgt, xo, yo, _ = _in_plane(f_rad, el)
    n_hat, m_hat, _ = frame
    cu, su = xo / wgt, yo / wgt
    r = _radius_m(el, wgt, cu, su)
    return (r * cu)[..., None] * n_hat + (r * su)[..., None] * m_hat


def _radius_m(el, wgt, cu, su):
    """Radius of the orbit points, m: the mean ellipse's plus the J2 short-period radial offset (first order in
    J2, zeroth in e; as in :mod:`sim.propagation.averaged_rates`), which moves the shadow's edges."""
    a = el["a"]
    s2 = np.sin(el["inc"]) ** 2
    return a * wgt - el["j2re2"] / a * (1.5 - 2.25 * s2 - 0.25 * s2 * (cu - su) * (cu + su))


def _geometry(f_rad, el, frame):
    """Orbit points at ``f_rad`` (k, m): ``(r_m (k, m, 3), (r_hat, t_hat, h_hat), r/a, r, cos u, sin u, v_r)``."""
    wgt, xo, yo, esin = _in_plane(f_rad, el)
    a = el["a"]
    r = a * wgt
    cu, su = xo / wgt, yo / wgt
    vr = np.sqrt(el["mu"] / a) * esin / wgt
    n_hat, m_hat, h_hat = frame
    r_hat = cu[..., None] * n_hat + su[..., None] * m_hat  # (k, m, 3)
    t_hat = -su[..., None] * n_hat + cu[..., None] * m_hat
    return _radius_m(el, wgt, cu, su)[..., None] * r_hat, (r_hat, t_hat, h_hat), wgt, r, cu, su, vr


def _gauss(acc, rtn, wgt, r, cu, su, vr, el):
    """Gauss's rates (k, m, 6) at the nodes, times the time weight ``r / a``."""
    a, ex, ey, inc, mu = el["a"], el["ex"], el["ey"], el["inc"], el["mu"]
    r_hat, t_hat, h_hat = rtn
    acc_r, acc_t = np.einsum("kmi,kmi->km", acc, r_hat), np.einsum("kmi,kmi->km", acc, t_hat)
    acc_n = np.einsum("kmi,mi->km", acc, h_hat)
    e2 = ex * ex + ey * ey
    eta = np.sqrt(1.0 - e2)
    p = a * (1.0 - e2)
    h = np.sqrt(mu * p)
    si = np.sin(inc)
    big = np.abs(si) > MIN_SIN_I
    cot = np.divide(np.cos(inc), si, out=np.zeros_like(si), where=big)
    inv_si = np.divide(1.0, si, out=np.zeros_like(si), where=big)
    rn = r * acc_n / h
    g = np.empty(acc_r.shape + (6,))
    g[..., 0] = 2.0 * a * a / mu * (vr * acc_r + h / r * acc_t)
    g[..., 1] = (p * su * acc_r + ((p + r) * cu + r * ex) * acc_t) / h + ey * cot * su * rn
    g[..., 2] = (-p * cu * acc_r + ((p + r) * su + r * ey) * acc_t) / h - ex * cot * su * rn
    g[..., 3] = cu * rn
    g[..., 4] = inv_si * su * rn
    g[..., 5] = (-2.0 * eta * r * acc_r / h
                 - (p * (ex * cu + ey * su) * acc_r - (p + r) * (ex * su - ey * cu) * acc_t) / ((1.0 + eta) * h)
                 - cot * su * rn)
    g *= wgt[..., None]
    return g


def _points(f_rad, el, frame, sun_m, re_m):
    """Weighted Gauss rates (k, m, 6) at ``f_rad`` (k, m) for a unit C_R A/m."""

    r_m, rtn, wgt, r, cu, su, vr = _geometry(f_rad, el, frame)
    acc = np.asarray(acceleration_mps2(r_m, sun_m, 1.0, re_m), dtype=float)
    return _gauss(acc, rtn, wgt, r, cu, su, vr, el)


def _take(el, frame, idx):
    return {k: (v[idx] if isinstance(v, np.ndarray) else v) for k, v in el.items()}, tuple(u[idx] for u in frame)


def srp_rates(mean_nonsingular: np.ndarray, sun_position_m: np.ndarray, cr_area_over_mass_m2pkg, earth: EarthModel,
              n_cells: int = SRP_CELLS, order: int = GAUSS_ORDER, edge_order: int = EDGE_GAUSS_ORDER) -> np.ndarray:
    """Orbit-averaged SRP rates of the mean elements (see the module docstring).

    Parameters
    ----------
    mean_nonsingular : (6,) or (n, 6) mean ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)`` in keepsim's inertial frame.
    sun_position_m : (3,) or (n, 3) geocentric inertial position of the Sun, m, held fixed over the orbit.
    cr_area_over_mass_m2pkg : (n,) or scalar ``C_R A / m``, m^2/kg.
    earth : Earth constants (``mu_m3ps2``; ``re_m`` for the shadow; ``j2`` for the orbit's short-period radius).
    n_cells, order, edge_order : the quadrature (cells per orbit, Gauss-Legendre points per cell and across
        a shadow transition); the defaults are the measured choice of the module docstring.

    Returns
    -------
    (6,) or (n, 6) ``(da/dt m/s, dex/dt 1/s, dey/dt 1/s, di/dt rad/s, draan/dt rad/s, dalpha/dt rad/s)``
    (``dalpha/dt`` without the Kepler mean motion).

    Example
    -------
    >>> import numpy as np
    >>> from sim.core.constants import EarthModel
    >>> m = np.array([6378137.0 + 700e3, 0.0, 0.0, np.radians(98.0), 0.0, 0.0])
    >>> rates = srp_rates(m, np.array([1.496e11, 0.0, 0.0]), 0.02, EarthModel())  # the Sun over the node line
    >>> rates.shape, bool(abs(rates[2]) > abs(rates[1]))
    ((6,), True)
    """
    m, single = as_rows(mean_nonsingular, "mean_nonsingular")
    n = m.shape[0]
    for name, val, least in (("n_cells", n_cells, 2), ("order", order, 1), ("edge_order", edge_order, 1)):
        if int(val) < least:
            raise ValueError(f"{name}: must be >= {least}, got {val}")
    cr = np.broadcast_to(np.asarray(cr_area_over_mass_m2pkg, dtype=float), (n,))
    if cr.size and (not np.all(np.isfinite(cr)) or np.any(cr < 0)):
        raise ValueError(f"cr_area_over_mass_m2pkg: must be finite and >= 0 m^2/kg, got min {cr.min()}")
    sun = np.broadcast_to(np.asarray(sun_position_m, dtype=float), (n, 3))
    out = np.zeros((n, 6))
    live = np.flatnonzero(cr != 0.0)
    if live.size:
        out[live] = _average(m[live], sun[live], earth, int(n_cells), int(order), int(edge_order)) * cr[live, None]
    return like_input(out, single)


def _anti_sun_latitude(m, sun):
    """Argument of latitude (m,) of the orbit point nearest the anti-Sun direction (deepest shadow), rad."""
    inc, raan = m[:, 3], m[:, 4]
    ci, si, co, so = np.cos(inc), np.sin(inc), np.cos(raan), np.sin(raan)
    sx = sun[:, 0] * co + sun[:, 1] * so
    sy = -sun[:, 0] * ci * so + sun[:, 1] * ci * co + sun[:, 2] * si
    return np.arctan2(-sy, -sx)


def _level_points(lo, hi, nu_lo, nu_hi, el, frame, sun, re_m, n_iter):
    """Bisection, in edge cells ``[lo, hi]`` (P,), for the points where the shadow factor has gone the
    fractions :data:`EDGE_LEVELS` of the way from its value at ``lo`` to its value at ``hi``; (3, P)."""

    q = np.asarray(EDGE_LEVELS)[:, None]
    level = nu_lo + q * (nu_hi - nu_lo)  # (3, P)
    rising = np.broadcast_to(nu_hi > nu_lo, level.shape)
    a, b = np.broadcast_to(lo, level.shape).copy(), np.broadcast_to(hi, level.shape).copy()
    nu_a, nu_b = np.broadcast_to(nu_lo, level.shape).copy(), np.broadcast_to(nu_hi, level.shape).copy()
    k = len(EDGE_LEVELS)
    el_k, frame_k = ({key: (np.tile(v, k) if isinstance(v, np.ndarray) else v) for key, v in el.items()},
                     tuple(np.tile(u, (k, 1)) for u in frame))
    sun_k = np.tile(sun, (k, 1))[None]
    for _ in range(n_iter):
        mid = 0.5 * (a + b)
        nu = np.asarray(shadow_factor(_positions(mid.reshape(1, -1), el_k, frame_k), sun_k, re_m), dtype=float)
        nu = nu.reshape(level.shape)
        before = (nu < level) == rising  # the level is crossed after mid
        a, nu_a = np.where(before, mid, a), np.where(before, nu, nu_a)
        b, nu_b = np.where(before, b, mid), np.where(before, nu_b, nu)
    # A last secant step makes the cut a continuous function of the orbit and the Sun (no bisection jitter).
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.clip((level - nu_a) / (nu_b - nu_a), 0.0, 1.0)
    return a + np.where(np.isfinite(frac), frac, 0.5) * (b - a)


def _pieces(m, sun, earth, el, frame, n_cells, order, edge_order, n_iter, cut=None):
    """The quadrature of one orbit per row, as pieces of the eccentric argument of latitude.

    Returns a list of ``(sat (P,), lo (P,), hi (P,), order)`` groups: the ``n_cells`` equal cells starting
    at the anti-Sun point, each edge cell replaced by its two plateaus and its transition (where the shadow
    factor has gone :data:`EDGE_LEVELS` of its change across the cell), and, if ``cut`` ((n,) rad) is given,
    the piece containing ``cut`` split there. Every F is in ``[start, start + 2 pi)``.
    """

    step = 2.0 * np.pi / n_cells
    start = _anti_sun_latitude(m, sun)
    bounds = start[None, :] + step * np.arange(n_cells + 1)[:, None]  # (n_cells + 1, n)
    nu_b = np.asarray(shadow_factor(_positions(bounds[:-1], el, frame), sun[None], earth.re_m), dtype=float)
    nu_b = np.concatenate([nu_b, nu_b[:1]], axis=0)
    edge = np.abs(nu_b[1:] - nu_b[:-1]) > EDGE_TOL  # (n_cells, n): cell k spans [bounds_k, bounds_k+1]
    cell, sat = np.nonzero(~edge)
    groups = [(sat, bounds[cell, sat], bounds[cell + 1, sat], order)]
    cell, sat = np.nonzero(edge)
    if cell.size:
        el_e, frame_e = _take(el, frame, sat)
        lo, hi = bounds[cell, sat], bounds[cell + 1, sat]
        x01, x99 = _level_points(lo, hi, nu_b[cell, sat], nu_b[cell + 1, sat], el_e, frame_e, sun[sat],
                                 earth.re_m, n_iter)
        groups.append((np.concatenate([sat, sat]), np.concatenate([lo, x99]), np.concatenate([x01, hi]), order))
        groups.append((sat, x01, x99, edge_order))
    if cut is not None:
        c = start + np.mod(cut - start, 2.0 * np.pi)
        split = []
        for g_sat, lo, hi, k in groups:
            inside = (lo < c[g_sat]) & (c[g_sat] < hi)
            if np.any(inside):
                ci = c[g_sat[inside]]
                g_sat = np.concatenate([g_sat[~inside], g_sat[inside], g_sat[inside]])
                lo, hi = (np.concatenate([lo[~inside], lo[inside], ci]), np.concatenate([hi[~inside], ci, hi[inside]]))
            split.append((g_sat, lo, hi, k))
        groups = split
    return groups


@functools.lru_cache(maxsize=32)
def _gauss_legendre(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights of order ``k`` on [-1, 1] (read-only, computed once per order)."""
    x, w = np.polynomial.legendre.leggauss(k)
    x.flags.writeable = False
    w.flags.writeable = False
    return x, w


def _nodes(lo, hi, k):
    """Gauss-Legendre nodes (k, P) on pieces ``[lo, hi]`` and their weights (k, P) for an orbit average."""
    x, w = _gauss_legendre(int(k))
    half = 0.5 * (hi - lo)
    return (0.5 * (lo + hi))[None, :] + half[None, :] * x[:, None], w[:, None] * half[None, :] / (2.0 * np.pi)


def _orbit_set(m, earth):
    el = {"a": m[:, 0], "ex": m[:, 1], "ey": m[:, 2], "inc": m[:, 3], "raan": m[:, 4], "mu": earth.mu_m3ps2,
          "j2re2": earth.j2 * earth.re_m**2}
    return el, _frame(el)


def _average(m, sun, earth, n_cells, order, edge_order, n_iter=BISECTION_STEPS):
    """Unit-C_R A/m averaged rates (m, 6) of rows ``m`` with the Sun at ``sun`` (m, 3) (rule of :func:`_pieces`)."""
    el, frame = _orbit_set(m, earth)
    total = np.zeros((m.shape[0], 6))
    for sat, lo, hi, k in _pieces(m, sun, earth, el, frame, n_cells, order, edge_order, n_iter):
        if sat.size == 0:
            continue
        f, w = _nodes(lo, hi, k)
        el_p, frame_p = _take(el, frame, sat)
        g = _points(f, el_p, frame_p, sun[sat][None], earth.re_m)
        total += _sum_by(sat, np.einsum("jp,jpc->pc", w, g), m.shape[0])
    return total


def _sum_by(idx, values, n):
    """Sums (n, c) of the rows of ``values`` (P, c) by ``idx`` (P,)."""
    return np.stack([np.bincount(idx, weights=values[:, c], minlength=n) for c in range(values.shape[1])], axis=1)


def _power(f_rad, el, frame, sun_m, re_m):
    """SRP power per unit mass ``f . v`` (k, P) for a unit C_R A/m, times the time weight ``r / a``."""

    r_m, (r_hat, t_hat, _), wgt, r, _, _, vr = _geometry(f_rad, el, frame)
    acc = np.asarray(acceleration_mps2(r_m, sun_m, 1.0, re_m), dtype=float)
    h = np.sqrt(el["mu"] * el["a"] * (1.0 - el["ex"] ** 2 - el["ey"] ** 2))
    return (vr * np.einsum("kmi,kmi->km", acc, r_hat) + h / r * np.einsum("kmi,kmi->km", acc, t_hat)) * wgt


def srp_a_offset_m(mean_nonsingular: np.ndarray, sun_position_m: np.ndarray, cr_area_over_mass_m2pkg, earth: EarthModel,
                   n_cells: int = SRP_CELLS, order: int = GAUSS_ORDER,
                   edge_order: int = EDGE_GAUSS_ORDER) -> np.ndarray:
    """Osculating minus mean semi-major axis caused by SRP at the satellite's place on its orbit, m.

    ``da/dt = (2 a^2 / mu) P`` with the power ``P = f . v``; the short-period part of ``a`` is the integral of
    ``P - <P>`` with zero orbit mean, which at the satellite (time 0, the orbit's time running to ``T``)
    is ``a_osc - a_mean = (2 a^2 / mu) (<t P> - (T / 2) <P>)`` (integration by parts of the mean of
    ``int_0^t (P - <P>) dt'``), both averages by the quadrature of :func:`srp_rates` cut at the satellite.
    Without shadow this is the potential term ``(2 a^2 / mu) (f . r - <f . r>)``, ~``2 f / n^2``: 0.16 m at
    700 km for ``C_R A / m = 0.02 m^2/kg``, i.e. ~100 m of along-track drift in 10 days if a mean state is made
    from an osculating one without it.

    Parameters
    ----------
    mean_nonsingular : (6,) or (n, 6) mean elements; the satellite is at the mean argument of latitude ``alpha``.
    sun_position_m, cr_area_over_mass_m2pkg, earth, n_cells, order, edge_order : as :func:`srp_rates`.

    Returns
    -------
    () or (n,) ``a_osc - a_mean``, m.
    """
    m, single = as_rows(mean_nonsingular, "mean_nonsingular")
    n = m.shape[0]
    cr = np.broadcast_to(np.asarray(cr_area_over_mass_m2pkg, dtype=float), (n,))
    sun = np.broadcast_to(np.asarray(sun_position_m, dtype=float), (n, 3))
    out = np.zeros(n)
    live = np.flatnonzero(cr != 0.0)
    if live.size:
        ml, sl = m[live], sun[live]
        el, frame = _orbit_set(ml, earth)
        ex, ey = el["ex"], el["ey"]
        f0 = ml[:, 5].copy()  # eccentric argument of latitude at alpha: F - (ex sin F - ey cos F) = alpha
        for _ in range(6):
            f0 -= (f0 - (ex * np.sin(f0) - ey * np.cos(f0)) - ml[:, 5]) / (1.0 - ex * np.cos(f0) - ey * np.sin(f0))
        mean_motion = np.sqrt(earth.mu_m3ps2 / ml[:, 0] ** 3)
        p_mean, tp_mean = np.zeros(live.size), np.zeros(live.size)
        for sat, lo, hi, k in _pieces(ml, sl, earth, el, frame, int(n_cells), int(order), int(edge_order),
                                      BISECTION_STEPS, cut=f0):
            if sat.size == 0:
                continue
            f, w = _nodes(lo, hi, k)
            el_p, frame_p = _take(el, frame, sat)
            pw = _power(f, el_p, frame_p, sl[sat][None], earth.re_m) * w
            # Time since the satellite, in [0, T): the mean argument of latitude travelled from f0.
            df = np.mod(f - f0[sat], 2.0 * np.pi)
            esin = el_p["ex"] * np.sin(f) - el_p["ey"] * np.cos(f)
            esin0 = ex[sat] * np.sin(f0[sat]) - ey[sat] * np.cos(f0[sat])
            t_since = (df - (esin - esin0)) / mean_motion[sat]
            p_mean += np.bincount(sat, weights=pw.sum(axis=0), minlength=live.size)
            tp_mean += np.bincount(sat, weights=(t_since * pw).sum(axis=0), minlength=live.size)
        out[live] = 2.0 * ml[:, 0] ** 2 / earth.mu_m3ps2 * (tp_mean - np.pi / mean_motion * p_mean) * cr[live]
    return like_input(out, single)
