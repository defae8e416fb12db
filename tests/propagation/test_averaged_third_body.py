"""Orbit-averaged lunisolar and SRP rates of the mean elements, and the mean path with them.

References used here, independent of the code under test:
- Gauss's variational equations (Vallado, *Fundamentals of Astrodynamics*, 4th ed., ch. 9) with the
  exact accelerations (:func:`sim.forces.third_body.acceleration_mps2`, :func:`sim.forces.srp.acceleration_mps2`)
  averaged by brute force (thousands of nodes uniform in time on the Kepler orbit);
- the classical first-order lunisolar inclination rate of a circular orbit, ``di/dt = (3 mu_b / (2 n d^3))
  (h_hat . s_hat)(n_hat . s_hat)`` (Allan & Cook 1964), averaged over a year for a sun-synchronous node;
- a circular orbit under a constant force: ``de/dt = -(3 / (2 n a)) h_hat x f``;
- energy conservation with a fixed body (osculating ``a`` follows the disturbing function);
- the numerical heyoka propagator with J2 + Sun + Moon, converted to mean elements.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from sim.core.constants import DAY_S, JULIAN_YEAR_S, SUN_MEAN_MOTION_RADPS, EarthModel
from sim.core.time import j2000_tt_s
from sim.forces import srp as srp_model
from sim.forces.third_body import MU_M3PS2, acceleration_mps2, position_m
from sim.kernels.elements import (
    cartesian_to_nonsingular,
    mean_to_true_latitude,
    nonsingular_to_cartesian,
    true_to_mean_latitude,
)
from sim.kernels.mean_elements import cartesian_to_mean, mean_to_cartesian, mean_to_true_latitude_elements
from sim.kernels.secular import secular_rates
from sim.propagation.averaged_srp import srp_a_offset_m, srp_rates
from sim.propagation.averaged_third_body import third_body_rates, tidal_a_offset_m
from sim.propagation.mean import propagate_mean
from tests.tolerances import ONE_PERCENT

EARTH = EarthModel()
KEPLER = replace(EARTH, j2=0.0)
RE, MU = EARTH.re_m, EARTH.mu_m3ps2
EPOCH = np.datetime64("2026-03-01T00:00:00", "ns")
#: Mean Earth-Moon and Earth-Sun distances (m) and the Sun's orbit: IAU/Astronomical Almanac values.
MOON_DISTANCE_M = 3.844e8
AU_M = 1.495978707e11
SUN_ECCENTRICITY = 0.0167
OBLIQUITY_RAD = np.radians(23.439)
#: Quadrupole + octupole against the exact tide, relative: the degree-4 terms, (a/d)^2 ~ 3.4e-4 for the
#: Moon at 700 km (measured 3.1e-4 in i, 3.1e-4 in raan, 6.6e-4 in alpha).
TIDE_REL = 1e-3
#: The e-vector rate at small e is the octupole's; the degree-5 residual (measured 2.8e-3).
TIDE_E_REL = 1e-2
#: Yearly SSO inclination drift against the closed form, as a fraction of its peak (9 h) value: the
#: closed form holds the node's hour angle fixed; the real one moves with the equation of time and with the
#: J2 node rate as i drifts (measured 1.4 % at 6 h / 18 h, <= 0.5 % elsewhere).
SSO_DRIFT_OF_PEAK = 0.03
#: SRP rates against a 16,384-node brute-force average, as a fraction of f / (n a) (measured 4e-5).
SRP_QUADRATURE_OF_SCALE = 2e-4
#: The osculating-minus-mean a of the tide and of SRP against energy/work along an integrated orbit.
ONE_CM = 1e-2


def _orbit_nodes(mean_nonsingular, n_nodes):
    """Osculating Kepler states (N, 6) at N times uniform over one orbit of the (mean) elements."""
    a, ex, ey, inc, raan, alpha0 = mean_nonsingular
    alpha = alpha0 + 2 * np.pi * np.arange(n_nodes) / n_nodes
    u = mean_to_true_latitude(alpha, ex, ey)
    el = np.stack([np.full(n_nodes, a), np.full(n_nodes, ex), np.full(n_nodes, ey), np.full(n_nodes, inc),
                   np.full(n_nodes, raan), u], axis=1)
    return nonsingular_to_cartesian(el, MU), u


def _gauss_average(mean_nonsingular, accel, n_nodes=4096, absolute=False):
    """Time average of Gauss's equations (a, ex, ey, i, raan, alpha without n) with ``accel(r)`` (N, 3)."""
    a, ex, ey, inc = mean_nonsingular[:4]
    x, u = _orbit_nodes(mean_nonsingular, n_nodes)
    r, v = x[:, :3], x[:, 3:]
    acc = accel(r)
    rn = np.linalg.norm(r, axis=1)
    r_hat = r / rn[:, None]
    h_vec = np.cross(r, v)
    h_hat = h_vec / np.linalg.norm(h_vec, axis=1)[:, None]
    t_hat = np.cross(h_hat, r_hat)
    fr, ft, fn = (np.einsum("ij,ij->i", acc, w) for w in (r_hat, t_hat, h_hat))
    e2 = ex * ex + ey * ey
    eta, p = np.sqrt(1 - e2), a * (1 - e2)
    h = np.sqrt(MU * p)
    cu, su, ci, si = np.cos(u), np.sin(u), np.cos(inc), np.sin(inc)
    vr = np.einsum("ij,ij->i", v, r_hat)
    rates = np.stack([
        2 * a * a / MU * (vr * fr + h / rn * ft),
        (p * su * fr + ((p + rn) * cu + rn * ex) * ft) / h + rn * ey * su * ci / si * fn / h,
        (-p * cu * fr + ((p + rn) * su + rn * ey) * ft) / h - rn * ex * su * ci / si * fn / h,
        rn * cu * fn / h,
        rn * su * fn / (h * si),
        # dM/dt + domega/dt - n (Gauss's form, Vallado ch. 9), the 1/e terms combined.
        (-2 * eta * rn * fr / h - (p * (ex * cu + ey * su) * fr - (p + rn) * (ex * su - ey * cu) * ft)
         / ((1 + eta) * h) - rn * ci / si * su * fn / h),
    ], axis=1)
    return np.abs(rates).mean(axis=0) if absolute else rates.mean(axis=0)


def _direction(beta_rad, phi_rad, inc, raan):
    """Unit vector at angle beta above the orbit plane and phi from the node (inertial frame)."""
    n_hat = np.array([np.cos(raan), np.sin(raan), 0.0])
    m_hat = np.array([-np.cos(inc) * np.sin(raan), np.cos(inc) * np.cos(raan), np.sin(inc)])
    h_hat = np.cross(n_hat, m_hat)
    return np.cos(beta_rad) * (np.cos(phi_rad) * n_hat + np.sin(phi_rad) * m_hat) + np.sin(beta_rad) * h_hat


# --- third bodies: rates ------------------------------------------------------------------------------


@pytest.mark.parametrize("body, distance_m", [("moon", MOON_DISTANCE_M), ("sun", AU_M)])
@pytest.mark.parametrize("alt_m, e, inc_deg", [(700e3, 0.0, 98.2), (700e3, 1e-3, 53.0), (1200e3, 0.02, 87.0)])
def test_tidal_rates_equal_averaged_gauss_equations_with_the_exact_tide(body, distance_m, alt_m, e, inc_deg):
    rng = np.random.default_rng(int(alt_m) + int(1e6 * e))
    s = rng.normal(size=3)
    s *= distance_m / np.linalg.norm(s)
    m = np.array([RE + alt_m, 0.6 * e, 0.8 * e, np.radians(inc_deg), 0.7, 0.3])
    ref = _gauss_average(m, lambda r: acceleration_mps2(r, {body: s}))
    got = third_body_rates(m, {body: s}, EARTH)
    n = np.sqrt(MU / m[0] ** 3)
    # Scale of the tide: 3 mu_b / (2 n d^3), rad/s.
    scale = 1.5 * MU_M3PS2[body] / (n * distance_m**3)
    assert got[0] == 0.0 and abs(ref[0]) < 1e-9 * scale * m[0]
    node_ref = np.hypot(ref[3], np.sin(m[3]) * ref[4])  # |dh_hat/dt|
    assert node_ref > 0.1 * scale
    np.testing.assert_allclose(got[3:6], ref[3:6], rtol=0, atol=TIDE_REL * np.abs(ref[3:6]).max())
    e_ref = np.hypot(ref[1], ref[2])
    assert np.hypot(got[1] - ref[1], got[2] - ref[2]) < TIDE_E_REL * e_ref + 1e-9 * scale


def test_third_body_rates_single_and_batch_agree_and_bodies_add():
    m = np.array([[RE + 700e3, 1e-3, 0.0, np.radians(98.2), 0.3, 0.0], [RE + 550e3, 0.0, 2e-3, 0.9, 2.0, 1.0]])
    sun = np.array([1.4e11, 4e10, 2e10])
    moon = np.array([[1e8, -3.4e8, -1.7e8], [-2e8, 3e8, 1e8]])
    both = third_body_rates(m, {"sun": sun, "moon": moon}, EARTH)
    single = third_body_rates(m[1], {"sun": sun, "moon": moon[1]}, EARTH)
    np.testing.assert_allclose(single, both[1], rtol=1e-14)
    apart = third_body_rates(m, {"sun": sun}, EARTH) + third_body_rates(m, {"moon": moon}, EARTH)
    np.testing.assert_allclose(both, apart, rtol=1e-14)
    with pytest.raises(ValueError, match="body_positions_m"):
        third_body_rates(m, {"mars": sun}, EARTH)


def _mean_sun_ra_rad(epoch):
    """Right ascension of the mean Sun (= its mean longitude), Astronomical Almanac low-precision formula."""
    d = j2000_tt_s(epoch) / DAY_S
    return np.radians(280.460 + 0.9856474 * d)


def _sso_inclination(a_m):
    return brentq(lambda i: secular_rates(np.array([a_m, 0, 0, i, 0, 0]), EARTH)[4] - SUN_MEAN_MOTION_RADPS,
                  np.radians(90.0), np.radians(110.0))


def test_yearly_inclination_drift_of_sun_synchronous_orbits_follows_the_closed_form():
    """Circular SSO, node locked to the Sun at hour angle H = 15 deg (LTAN - 12 h): averaging
    ``di/dt = (3 mu_s / (2 n d^3)) cos(delta) cos(H) [sin i cos(delta) sin H + cos i sin(delta)]`` over a year
    (``<cos^2 delta> = 1 - sin^2(eps)/2``, ``<d^-3> = a_s^-3 (1 - e_s^2)^-3/2``, the sin(delta) term averages
    out) gives ``di/dt = (3 mu_s / (4 n a_s^3)) (1 - e_s^2)^-3/2 (1 - sin^2(eps) / 2) sin i sin 2H``: zero at
    6 h, 12 h and 18 h, extreme at 3/9/15/21 h."""
    a = RE + 700e3
    inc = _sso_inclination(a)
    ltan_h = np.array([3.0, 6.0, 9.0, 10.5, 12.0, 13.5, 15.0, 18.0, 21.0])
    hour_angle = np.radians(15.0 * (ltan_h - 12.0))
    m0 = np.zeros((ltan_h.size, 6))
    m0[:, 0], m0[:, 3], m0[:, 4] = a, inc, _mean_sun_ra_rad(EPOCH) + hour_angle
    traj = propagate_mean(m0, np.array([0.0, JULIAN_YEAR_S]), EARTH, third_body=("sun",), epoch=EPOCH)
    drift = traj.elements[:, -1, 3] - m0[:, 3]
    n = np.sqrt(MU / a**3)
    peak = (3 * MU_M3PS2["sun"] / (4 * n * AU_M**3) * (1 - SUN_ECCENTRICITY**2) ** -1.5
            * (1 - 0.5 * np.sin(OBLIQUITY_RAD) ** 2) * np.sin(inc) * JULIAN_YEAR_S)
    expected = peak * np.sin(2 * hour_angle)
    np.testing.assert_allclose(drift, expected, rtol=0, atol=SSO_DRIFT_OF_PEAK * peak)
    # Signs and extremes: 9 h and 21 h lose inclination, 3 h and 15 h gain it; 6, 12, 18 h hardly move.
    by_ltan = dict(zip(ltan_h.tolist(), drift, strict=True))
    assert by_ltan[9.0] < -0.9 * peak and by_ltan[21.0] < -0.9 * peak
    assert by_ltan[3.0] > 0.9 * peak and by_ltan[15.0] > 0.9 * peak
    assert max(abs(by_ltan[h]) for h in (6.0, 12.0, 18.0)) < SSO_DRIFT_OF_PEAK * peak


def test_tidal_a_offset_follows_the_energy_along_an_integrated_orbit():
    """Kepler orbit + fixed Moon and Sun (no J2): the energy integral makes ``a_osc - (2 a^2/mu)(R(r) - Rbar)``
    constant, which is what the mean a must be."""
    bodies = {"moon": np.array([1.2e8, -3.4e8, -1.8e8]), "sun": np.array([1.4e11, 4.7e10, 2.0e10])}
    m = np.array([RE + 700e3, 0.0, 1e-3, np.radians(98.2), 1.0, 0.0])
    x0 = nonsingular_to_cartesian(mean_to_true_latitude_elements(m), MU)
    period = 2 * np.pi * np.sqrt(m[0] ** 3 / MU)
    t = np.linspace(0.0, 2 * period, 201)

    def rhs(_t, y):
        return np.concatenate([y[3:], -MU * y[:3] / np.linalg.norm(y[:3]) ** 3 + acceleration_mps2(y[:3], bodies)])

    sol = solve_ivp(rhs, (0.0, t[-1]), x0, method="DOP853", rtol=1e-12, atol=1e-7, t_eval=t)
    osc = cartesian_to_nonsingular(sol.y.T, MU)
    mean = osc.copy()
    mean[:, 5] = true_to_mean_latitude(osc[:, 5], osc[:, 1], osc[:, 2])
    offset = tidal_a_offset_m(sol.y.T[:, :3], mean, bodies, KEPLER)
    assert np.ptp(osc[:, 0]) > 1.0  # the tide moves the osculating a by metres
    assert np.ptp(osc[:, 0] - offset) < ONE_CM
    assert abs(np.mean(offset)) < 0.1 * np.ptp(offset)  # zero orbit mean


# --- SRP -----------------------------------------------------------------------------------------------


def _unshadowed_srp(sun, cr_am):
    """Cannonball SRP without shadow: P (au / |r - s|)^2 (C_R A/m) (r - s)/|r - s|, P = 1361 W/m^2 / c."""
    pressure = 1361.0 / 299_792_458.0

    def accel(r):
        d = r - sun
        dn = np.linalg.norm(d, axis=1, keepdims=True)
        return pressure * (AU_M / dn) ** 2 * cr_am * d / dn
    return accel


def test_srp_without_shadow_turns_the_eccentricity_vector_as_a_constant_force():
    a, inc, raan, cr_am = RE + 700e3, np.radians(98.2), 0.4, 0.02
    n = np.sqrt(MU / a**3)
    m = np.array([a, 0.0, 0.0, inc, raan, 0.0])
    for beta_deg, phi_deg in ((70.0, 30.0), (-75.0, 200.0), (80.0, 100.0)):  # beyond the shadow (> 64 deg)
        s_hat = _direction(np.radians(beta_deg), np.radians(phi_deg), inc, raan)
        sun = AU_M * s_hat
        f = -1361.0 / 299_792_458.0 * cr_am * s_hat  # the constant force at 1 au
        h_hat = np.array([np.sin(inc) * np.sin(raan), -np.sin(inc) * np.cos(raan), np.cos(inc)])
        de = -1.5 / (n * a) * np.cross(h_hat, f)
        n_hat = np.array([np.cos(raan), np.sin(raan), 0.0])
        m_hat = np.cross(h_hat, n_hat)
        got = srp_rates(m, sun, cr_am, EARTH)
        assert got[1] == pytest.approx(de @ n_hat, rel=ONE_PERCENT)
        assert got[2] == pytest.approx(de @ m_hat, rel=ONE_PERCENT)
        # a, i and raan move only through the force's variation over the orbit, O(a / au) = 5e-5.
        scale = np.linalg.norm(f) / (n * a)
        assert abs(got[0]) < 1e-4 * scale * a and np.all(np.abs(got[3:5]) < 1e-4 * scale)


def test_srp_rates_with_shadow_match_brute_force_are_continuous_and_bounded():
    """Sweep of the Sun's elevation over the orbit plane through the eclipse seasons (finer across the onset
    near 64 deg at 700 km): the rates follow a 16,384-node brute-force average of the same shadowed force,
    so they are as continuous as it; and no rate exceeds the mean of |Gauss integrand| without shadow (J2-free
    Earth: the rule then puts its nodes on the Kepler ellipse, like the reference)."""
    a, inc, raan, cr_am = RE + 700e3, np.radians(98.2), 0.4, 1.0
    n = np.sqrt(MU / a**3)
    m = np.array([a, 6e-4, 8e-4, inc, raan, 0.0])
    scale = 1361.0 / 299_792_458.0 * cr_am / (n * a)
    betas = np.radians(np.concatenate([np.arange(-80.0, 60.0, 5.0), np.arange(60.0, 68.0, 0.5)]))
    suns = np.array([AU_M * _direction(b, 0.3, inc, raan) for b in betas])
    got = srp_rates(np.repeat(m[None], betas.size, axis=0), suns, cr_am, KEPLER)
    units = np.array([a, 1, 1, 1, 1, 1])
    for k, sun in enumerate(suns):
        ref = _gauss_average(m, lambda r, sun=sun: srp_model.acceleration_mps2(r, sun, cr_am, RE), n_nodes=16384)
        bound = _gauss_average(m, _unshadowed_srp(sun, cr_am), n_nodes=1024, absolute=True)
        err = np.abs(got[k] - ref) / units
        assert np.all(err < SRP_QUADRATURE_OF_SCALE * scale), (np.degrees(betas[k]), err / scale)
        assert np.all(np.abs(got[k]) <= bound * (1 + 1e-6)), np.degrees(betas[k])
    shadowed = np.abs(np.degrees(betas)) < 60.0
    assert np.all(np.abs(got[shadowed, 0]) > 0) and np.any(np.abs(got[shadowed, 3]) > 1e-3 * scale)


def test_srp_a_offset_follows_the_work_along_an_integrated_orbit():
    """Kepler orbit + SRP with the shadow, the Sun fixed: ``a_osc - srp_a_offset_m`` moves only by the
    secular rate ``srp_rates[0] t``."""
    sun = position_m("sun", EPOCH, 0.0)
    cr_am = 0.02
    for raan_deg in (340.0, 60.0):  # long eclipses, short ones
        m = np.array([RE + 700e3, 0.0, 1e-3, np.radians(98.2), np.radians(raan_deg), 0.0])
        x0 = nonsingular_to_cartesian(mean_to_true_latitude_elements(m), MU)
        period = 2 * np.pi * np.sqrt(m[0] ** 3 / MU)
        t = np.linspace(0.0, 2 * period, 201)

        def rhs(_t, y):
            return np.concatenate([y[3:], -MU * y[:3] / np.linalg.norm(y[:3]) ** 3
                                   + srp_model.acceleration_mps2(y[:3], sun, cr_am, RE)])

        sol = solve_ivp(rhs, (0.0, t[-1]), x0, method="DOP853", rtol=1e-12, atol=1e-7, t_eval=t, max_step=10.0)
        osc = cartesian_to_nonsingular(sol.y.T, MU)
        mean = osc.copy()
        mean[:, 5] = true_to_mean_latitude(osc[:, 5], osc[:, 1], osc[:, 2])
        offset = srp_a_offset_m(mean, sun, cr_am, KEPLER)
        rate = srp_rates(mean[0], sun, cr_am, KEPLER)[0]
        assert np.ptp(osc[:, 0]) > 0.05
        assert np.ptp(osc[:, 0] - offset - rate * t) < 1e-3 * np.ptp(osc[:, 0]) + 1e-4


# --- the mean path ---------------------------------------------------------------------------------------


def test_mean_path_follows_numerical_j2_sun_moon_srp_over_ninety_days():
    """700 km SSO near noon/midnight (long eclipses), J2 + Sun + Moon + SRP (heyoka), 90 days, 6-hourly samples
    converted to mean elements (J2 theory, then the tidal and SRP a offsets): the lunisolar + SRP effect (the
    run minus a J2-only run from the same state) on i, raan, the e-vector and the along-track phase is the
    mean path's."""
    from sim.propagation.fleet import ForceModel, propagate_states
    from sim.propagation.mean import osculating_a_offset_m

    bodies, mass_kg, cr_area_m2 = ("sun", "moon"), 100.0, 1.3
    a = RE + 700e3
    m0 = np.array([[a, 0.0, 1e-3, _sso_inclination(a), np.radians(340.0), 0.0]])
    t = np.arange(0.0, 90.0 + 1e-9, 0.25) * DAY_S
    x0 = mean_to_cartesian(m0, EARTH)
    extra = dict(third_body=bodies, epoch=EPOCH, cr_area_over_mass_m2pkg=cr_area_m2 / mass_kg)
    effect = {}
    for label, force, kw in (("j2", ForceModel(EARTH), {}),
                             ("full", ForceModel(EARTH, third_body=bodies, srp=True, epoch=EPOCH), extra)):
        num = propagate_states(force, x0, t, mass_kg, 0.0, cr_area_m2=cr_area_m2).state_eci[0]
        mean_num = cartesian_to_mean(num, EARTH)
        if kw:
            mean_num[:, 0] -= [osculating_a_offset_m(x[:3], m, tk, EARTH, **kw)
                               for x, m, tk in zip(num, mean_num, t, strict=True)]
        effect[label] = (mean_num, propagate_mean(mean_num[0], t, EARTH, **kw).elements[0])
    (n0, s0), (n1, s1) = effect["j2"], effect["full"]

    def wrap(x):
        return np.mod(x + np.pi, 2 * np.pi) - np.pi

    di_num, di_sa = n1[-1, 3] - n0[-1, 3], s1[-1, 3] - s0[-1, 3]
    dnode_num, dnode_sa = wrap(n1[-1, 4] - n0[-1, 4]), s1[-1, 4] - s0[-1, 4]
    assert abs(di_num) > 1e-5 and abs(dnode_num) > 1e-4  # 0.001 deg and 0.007 deg
    assert di_sa == pytest.approx(di_num, rel=ONE_PERCENT)  # measured 0.02 %
    assert dnode_sa == pytest.approx(dnode_num, rel=ONE_PERCENT)  # measured 0.2 %
    along_num, along_sa = wrap(n1[:, 5] - n0[:, 5]) * a, (s1[:, 5] - s0[:, 5]) * a
    assert abs(along_num[-1]) > 5e3  # 9.9 km of phase drift
    assert np.abs(along_sa - along_num).max() < ONE_PERCENT * abs(along_num[-1])  # measured 10 m
    de_num = (n1[:, 1] - n0[:, 1]) + 1j * (n1[:, 2] - n0[:, 2])
    de_sa = (s1[:, 1] - s0[:, 1]) + 1j * (s1[:, 2] - s0[:, 2])
    # The e-vector's SRP + lunisolar part (2.3e-5) against the J2 theory's conversion noise (measured 5.7e-7).
    assert np.abs(de_sa - de_num).max() < 0.1 * np.abs(de_num).max()
