"""Right-hand side of the mean-element propagator: orbit-averaged drag rates, plus the zonal secular rates.

:func:`drag_rates` averages the Gauss variational equations over one orbit (kernel :func:`orbit_average`,
node count :func:`auto_nodes`); :func:`mean_rates` adds :func:`sim.kernels.secular.secular_rates`. The
propagator itself is :mod:`sim.propagation.mean`.

Orbit average
-------------
The average is a trapezoidal rule in the eccentric argument of latitude ``F = argp + E`` with the
weight ``dM/dE = 1 - ex cos F - ey sin F = r/a`` (a time average; the nodes ``F_k = 2 pi k / N`` are the
same for every satellite, so no Kepler equation is solved and no node trigonometry is repeated). On the
mean ellipse ``r = a (1 - ex cos F - ey sin F)``, ``e sin E = ex sin F - ey cos F``, and
``r cos u = a [cos F - ex + ey (ex sin F - ey cos F) / (1 + sqrt(1 - e^2))]`` (``sin u`` likewise).
The J2 short-period motion enters at first order in J2 and zeroth order in e, from the Eckstein–Hechler
terms of :mod:`sim.kernels.mean_elements` (checked against them in the tests):

- radius ``r = r_kepler - J2 Re^2 / a (3/2 - 9/4 sin^2 i - 1/4 sin^2 i cos 2u)`` (a constant shift of
  up to ~8 km and a cos 2u term, i.e. a few per cent of density);
- osculating ``a = a_m (1 + 3/2 J2 (Re/a)^2 sin^2 i cos 2u)`` in the energy factor ``2 a^2 / mu`` and
  the transverse speed ``v_t = sqrt(mu a (1 - e^2)) / r``.

The altitude is ``r - re`` for a sphere and ``r - b / sqrt(1 - e_E^2 cos^2 phi)`` (geocentric latitude
``sin phi = sin i sin u``) for ``earth.earth_shape == "ellipsoid"``. The drag acceleration is
``-1/2 rho B |v_rel| v_rel`` with ``v_rel = v - omega_E x r`` (RTN components ``(v_r, v_t - omega r cos i,
omega r sin i cos u)``), ``B = C_D A / m``.

Mean, not osculating, rates: with ``m = osc - delta(m)`` the first-order averaged rate is
``dm/dt = <(1 - d delta / dm) d osc/dt>``. For ``a`` the one term that survives the average is the
eccentricity part of ``delta_a = a J2 (Re/a)^2 [(1 - 3/2 sin^2 i) ((a/r)^3 - eta^-3) + ...]``: drag turns
the osculating e-vector at ``dE/dt ~ (cos u, sin u) (da/dt) / a`` around the orbit, which moves
``delta_a`` by ``-3 J2 (Re/a)^2 (1 - 3/2 sin^2 i) a <cos u dex/dt + sin u dey/dt>`` (``-3 J2 (Re/a)^2
(1 - 3/2 sin^2 i) da/dt``: -0.10 % at 40 deg, +0.13 % at 98 deg for 550 km). The other elements' corrections
are O(J2) of already small drag rates and are left out, as is drag's direct effect on alpha (O(e rho);
it enters through the mean motion). Against a brute-force first-order average (every Eckstein–Hechler
short-period term at 64 nodes uniform in time, the short-period Jacobian by finite differences) the
decay and e-vector rates agree within 3e-4 for e <= 0.005, i = 30-110 deg (the neglected radius terms
are O(J2^2) and O(J2 e), ~10-30 m). For a circular orbit the average reduces to King-Hele's
``da/dt = -rho B sqrt(mu a) F``, ``F = (1 - omega_E a cos i / v)^2``, and for a small eccentricity in a
non-rotating exponential atmosphere to his Bessel-function series (D. King-Hele, *Satellite Orbits in an
Atmosphere*, Blackie 1987; both checked in the tests).

The rule is spectrally accurate: for ``exp(k cos F)`` its relative error is ``2 I_N(k) / I_0(k)``
(L. N. Trefethen & J. A. C. Weideman, *The exponentially convergent trapezoidal rule*, SIAM Review 56,
2014, secs. 3-4: the aliasing sum). ``n_nodes=None`` picks the smallest even ``N >= 6`` with ``I_{N-2}(k1)/I_0(k1) +
I_{N/2}(k2)/I_0(k2) <= 1e-7``, where ``k1 = a e / H`` (eccentric excursion) and ``k2 = (J2 cos 2u
amplitude + polar flattening) / H`` over the local scale height H, the largest in the fleet (measured
error <= 2e-6 for e < 0.1, H = 5-150 km; 8 nodes for near-circular LEO).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.special import ive

from sim.core.constants import EarthModel
from sim.kernels.secular import secular_rates
from sim.kernels.shapes import as_rows, like_input

#: ``n_nodes=None``: choose the node count from the fleet's excursions (see the module docstring).
DEFAULT_NODES = None
MIN_NODES = 4
MAX_NODES = 256
#: Target of the automatic node count (Bessel-function estimate of the trapezoidal rule's error).
QUADRATURE_TOL = 1e-7


@functools.lru_cache(maxsize=64)
def _node_basis(n_nodes: int) -> np.ndarray:
    """(N, 3) read-only ``[cos F_k, sin F_k, 1]`` at ``F_k = 2 pi k / N``."""
    f = 2.0 * np.pi * np.arange(n_nodes) / n_nodes
    basis = np.stack([np.cos(f), np.sin(f), np.ones(n_nodes)], axis=1)
    basis.flags.writeable = False
    return basis


def excursions_m(a, e, inc, earth: EarthModel) -> tuple[np.ndarray, np.ndarray]:
    """Half-ranges of the node altitudes: eccentric (``a e``, harmonic 1) and 2u (J2 + flattening), m."""
    s2 = np.sin(inc) ** 2
    second = 0.25 * earth.j2 * earth.re_m**2 / a * s2
    if earth.earth_shape == "ellipsoid":
        second = second + 0.5 * earth.re_m * earth.flattening * s2
    return a * e, second


def auto_nodes(k1: float, k2: float) -> int:
    """Smallest even N >= 6 with ``I_{N-2}(k1)/I_0(k1) + I_{N/2}(k2)/I_0(k2) <= QUADRATURE_TOL``."""
    # Rounded up to 1/64 so that slowly drifting excursions reuse the cached answer.
    up = [np.ceil(64.0 * k) / 64.0 if np.isfinite(k) and k > 0 else 0.0 for k in (k1, k2)]
    return _nodes_for(*up)


def nodes_from_profile(a, e, inc, earth: EarthModel, density) -> int:
    """Automatic node count with the log-density slope from ``density`` at the mean altitude +- the
    excursion (at least 1 km)."""
    first, second = excursions_m(a, e, inc, earth)
    step = np.maximum(first + second, 1e3)
    with np.errstate(all="ignore"):
        mid = a - earth.re_m
        lo = np.maximum(np.asarray(density(mid - step), dtype=float), 1e-300)
        hi = np.maximum(np.asarray(density(mid + step), dtype=float), 1e-300)
        slope = np.abs(np.log(lo / hi)) / (2.0 * step)
        return auto_nodes(np.nanmax(first * slope, initial=0.0), np.nanmax(second * slope, initial=0.0))


@functools.lru_cache(maxsize=4096)
def _nodes_for(k1: float, k2: float) -> int:
    n = 6
    while n < MAX_NODES and ive(n - 2, k1) / ive(0, k1) + ive(n // 2, k2) / ive(0, k2) > QUADRATURE_TOL:
        n += 2
    return n


def orbit_average(a, ex, ey, inc, b, earth: EarthModel, density, n_nodes: int) -> np.ndarray:
    """Orbit-averaged drag rates (kernel of :func:`drag_rates`; see the module docstring).

    Parameters
    ----------
    a, ex, ey, inc : (n,) mean elements (m, -, -, rad).
    b : (n,) ballistic coefficients, m^2/kg.
    density : maps altitudes (N, n), m, to densities (N, n), kg/m^3 (nodes first, satellites last); it
        may overwrite its argument.
    n_nodes : N.

    Returns
    -------
    (n, 6) ``(da/dt m/s, dex/dt 1/s, dey/dt 1/s, di/dt rad/s, draan/dt rad/s, 0)``.
    """
    mu, w_e, n = earth.mu_m3ps2, earth.rotation_radps, a.shape[0]
    e2 = ex * ex + ey * ey
    one_beta = 1.0 + np.sqrt(1.0 - e2)
    gx, gy = ex / one_beta, ey / one_beta
    si, ci = np.sin(inc), np.cos(inc)
    s2 = si * si
    j2q2 = earth.j2 * (earth.re_m / a) ** 2
    v_a = np.sqrt(mu / a)
    h = v_a * a * np.sqrt(1.0 - e2)
    # Quantities linear in (cos F, sin F, 1), all nodes at once: r/a, v_r r/a, (r/a) cos u, (r/a) sin u and
    # the radius without its cos 2u term. In-place updates below keep the working set small.
    coef = np.empty((3, 5, n))
    for k, row in enumerate(((-ex, -ey, 1.0), (-ey * v_a, ex * v_a, 0.0), (1.0 - gy * ey, gy * ex, -ex),
                             (gx * ey, 1.0 - gx * ex, -ey), (-a * ex, -a * ey, a * (1.0 - j2q2 * (1.5 - 2.25 * s2))))):
        coef[0, k], coef[1, k], coef[2, k] = row
    lin = (_node_basis(n_nodes) @ coef.reshape(3, 5 * n)).reshape(n_nodes, 5, n)
    wgt, vr, cu, su, r = lin[:, 0], lin[:, 1], lin[:, 2], lin[:, 3], lin[:, 4]
    inv = 1.0 / wgt
    vr *= inv
    cu *= inv
    su *= inv
    c2u = cu - su
    tmp = cu + su
    c2u *= tmp
    np.multiply(c2u, 0.25 * a * j2q2 * s2, out=tmp)
    r += tmp
    if earth.earth_shape == "ellipsoid":
        f = earth.flattening
        ecc2 = f * (2.0 - f)
        np.multiply(su, su, out=tmp)
        tmp *= ecc2 * s2
        tmp += 1.0 - ecc2
        np.sqrt(tmp, out=tmp)
        np.divide(earth.re_m * (1.0 - f), tmp, out=tmp)
        np.subtract(r, tmp, out=tmp)
    else:
        np.subtract(r, earth.re_m, out=tmp)
    rho = density(tmp)
    da2 = 1.5 * j2q2 * s2
    osc = c2u * da2
    osc += 1.0
    vt = c2u * (0.5 * h * da2)
    vt += h
    vt /= r
    # Relative velocity (v_r, v_t - omega r cos i, omega r sin i cos u) and the accelerations.
    wt = r * (w_e * ci)
    np.subtract(vt, wt, out=wt)
    wn = r * (w_e * si)
    wn *= cu
    kk = vr * vr
    np.multiply(wt, wt, out=inv)
    kk += inv
    np.multiply(wn, wn, out=inv)
    kk += inv
    np.sqrt(kk, out=kk)
    kk *= rho
    kk *= wgt
    kk *= (-0.5 / n_nodes) * np.asarray(b, dtype=float)
    acc_r, acc_t, acc_n = np.multiply(kk, vr, out=c2u), np.multiply(kk, wt, out=wt), np.multiply(kk, wn, out=wn)
    np.multiply(vr, acc_r, out=kk)
    np.multiply(vt, acc_t, out=inv)
    kk += inv
    osc *= osc
    kk *= osc
    s_da = kk.sum(axis=0)
    rt, rn = np.multiply(r, acc_t, out=vt), np.multiply(r, acc_n, out=osc)

    def total(x, y):
        np.multiply(x, y, out=inv)
        return inv.sum(axis=0)

    s_sur, s_cur, s_cut, s_sut = total(su, acc_r), total(cu, acc_r), total(cu, acc_t), total(su, acc_t)
    s_rtcu, s_rtsu, s_rnsu, s_rncu = total(rt, cu), total(rt, su), total(rn, su), total(rn, cu)
    s_rt, s_t = rt.sum(axis=0), acc_t.sum(axis=0)
    big = np.abs(si) > 1e-12
    cot = np.divide(ci, si, out=np.zeros(n), where=big)
    inv_si = np.divide(1.0, si, out=np.zeros(n), where=big)
    p = a * (1.0 - e2)
    out = np.empty((n, 6))
    # Mean minus osculating a: the e-dependent short-period term moves with the drag-driven e-vector,
    # -<d delta_a / dE . dE/dt> = -3 J2 (Re/a)^2 (1 - 3/2 sin^2 i) a <cos u dex/dt + sin u dey/dt>.
    de_along = (p * s_t + s_rt + ex * s_rtcu + ey * s_rtsu) / h
    out[:, 0] = 2.0 * a * a / mu * s_da - 3.0 * j2q2 * (1.0 - 1.5 * s2) * a * de_along
    out[:, 1] = (p * (s_sur + s_cut) + s_rtcu + ex * s_rt + ey * cot * s_rnsu) / h
    out[:, 2] = (p * (s_sut - s_cur) + s_rtsu + ey * s_rt - ex * cot * s_rnsu) / h
    out[:, 3] = s_rncu / h
    out[:, 4] = s_rnsu * inv_si / h
    out[:, 5] = 0.0
    return out


def drag_rates(mean_nonsingular: np.ndarray, earth: EarthModel, ballistic_m2pkg, atmosphere, t_s: float = 0.0,
               n_nodes: int | None = DEFAULT_NODES) -> np.ndarray:
    """Orbit-averaged drag rates of the mean elements.

    Parameters
    ----------
    mean_nonsingular : (6,) or (n, 6) mean ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``.
    earth : Earth constants (``mu_m3ps2``, ``re_m``, ``j2``, ``rotation_radps``, shape).
    ballistic_m2pkg : (n,) or scalar ``B = C_D A / m``, m^2/kg.
    atmosphere : object with ``density_kgpm3(altitude_m, t_s)`` (:class:`sim.forces.atmosphere.Atmosphere`).
    t_s : time passed to the atmosphere, s since the scenario epoch.
    n_nodes : nodes of the orbit average (>= 4), or None to choose them from the orbits' excursions over
        the local scale height (estimated from the density at the mean altitude +- the excursion).

    Returns
    -------
    (6,) or (n, 6) ``(da/dt m/s, dex/dt 1/s, dey/dt 1/s, di/dt rad/s, draan/dt rad/s, 0)``.

    Equations (Gauss, nonsingular, with ``p = a (1 - e^2)``, ``h = sqrt(mu p)``, accelerations R, T, N)::

        da/dt  = 2 a^2 / mu (v_r R + v_t T)
        dex/dt = [p sin u R + ((p + r) cos u + r ex) T] / h + r ey sin u cot i N / h
        dey/dt = [-p cos u R + ((p + r) sin u + r ey) T] / h - r ex sin u cot i N / h
        di/dt  = r cos u N / h,     draan/dt = r sin u N / (h sin i)
    """
    m, single = as_rows(mean_nonsingular, "mean_nonsingular")
    n = m.shape[0]
    b = np.broadcast_to(np.asarray(ballistic_m2pkg, dtype=float), (n,))
    a, ex, ey, inc = m[:, 0], m[:, 1], m[:, 2], m[:, 3]

    def density(alt):
        return np.asarray(atmosphere.density_kgpm3(alt, t_s), dtype=float)

    if n_nodes is None:
        n_nodes = nodes_from_profile(a, np.hypot(ex, ey), inc, earth, density)
    elif int(n_nodes) < MIN_NODES:
        raise ValueError(f"n_nodes: must be >= {MIN_NODES}, got {n_nodes}")
    out = orbit_average(a, ex, ey, inc, b, earth, density, int(n_nodes))
    return like_input(out, single)


def mean_rates(mean_nonsingular: np.ndarray, earth: EarthModel, ballistic_m2pkg=0.0, atmosphere=None,
               t_s: float = 0.0, n_nodes: int | None = DEFAULT_NODES) -> np.ndarray:
    """Total mean-element rates: :func:`sim.kernels.secular.secular_rates` plus :func:`drag_rates`
    (skipped when ``atmosphere`` is None). Shapes and units as :func:`drag_rates`."""
    rates = secular_rates(mean_nonsingular, earth)
    if atmosphere is not None:
        rates = rates + drag_rates(mean_nonsingular, earth, ballistic_m2pkg, atmosphere, t_s, n_nodes)
    return rates
