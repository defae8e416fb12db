"""Solar radiation pressure: cannonball magnitude, the Earth's shadow, and the secular eccentricity drift."""

from __future__ import annotations

import numpy as np
import pytest

from sim.core.constants import EarthModel
from sim.forces import srp
from sim.forces import third_body as tb
from sim.propagation.fleet import ForceModel, propagate_states

EARTH = EarthModel()
RE_M = EARTH.re_m
EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")
DAY_S = 86400.0
#: Montenbruck & Gill's P_sun = 4.56e-6 N/m^2 comes from 1367 W/m^2; keepsim uses the IAU 2015 1361 W/m^2,
#: 0.44 % less.
MG_P_SUN_NPM2 = 4.56e-6
IRRADIANCE_REVISION = 0.005
#: numpy and heyoka evaluate the same expressions: agreement to rounding.
RELATIVE_ROUNDING = 1e-12
#: Secular eccentricity drift against the averaged (Milankovitch) rate: the short-period terms cancel at whole
#: periods, what remains is second order in the force (measured 0.02 %).
ONE_PERCENT = 0.01


def sun_at(t_s=0.0):
    return tb.position_m("sun", EPOCH, t_s)


def shadow_crossing(r_m=7.0e6, k=20_001, half_width_rad=0.05):
    """Positions at radius ``r_m`` crossing the shadow's edge in the plane of the Sun and inertial z, from the
    umbra outward: angle ``psi`` from the anti-Sun direction around ``asin(Re / r)``."""
    sun = sun_at()
    s_hat = sun / np.linalg.norm(sun)
    perp = np.cross(s_hat, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    edge = np.arcsin(RE_M / r_m)
    psi = np.linspace(edge - half_width_rad, edge + half_width_rad, k)
    return sun, psi, r_m * (-np.cos(psi)[:, None] * s_hat + np.sin(psi)[:, None] * perp)


def test_full_sunlight_acceleration_is_the_cannonball_value():
    sun = sun_at()
    s_hat = sun / np.linalg.norm(sun)
    r = 7.0e6 * np.cross(s_hat, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(s_hat, [0.0, 0.0, 1.0]))  # terminator
    coef = 0.02  # C_R A/m, m^2/kg
    a = srp.acceleration_mps2(r, sun, coef, RE_M)
    d = np.linalg.norm(sun - r)
    p_at_1au = np.linalg.norm(a) / coef * (d / tb.AU_M) ** 2
    assert abs(p_at_1au / MG_P_SUN_NPM2 - 1.0) < IRRADIANCE_REVISION
    assert (a @ (r - sun)) / (np.linalg.norm(a) * d) > 1.0 - 1e-12  # straight away from the Sun
    # and it scales with C_R A/m and broadcasts over satellites
    many = srp.acceleration_mps2(np.stack([r, r]), sun, np.array([coef, 2 * coef]), RE_M)
    assert many.shape == (2, 3) and np.allclose(many[1], 2 * many[0], rtol=RELATIVE_ROUNDING, atol=0.0)


def test_zero_in_the_umbra():
    sun = sun_at()
    s_hat = sun / np.linalg.norm(sun)
    for alt_m in (300e3, 700e3, 20_000e3):
        anti = -(RE_M + alt_m) * s_hat
        assert srp.shadow_factor(anti, sun, RE_M) < 1e-12
        assert srp.conical_shadow_factor(anti, sun, RE_M) == 0.0
        assert np.linalg.norm(srp.acceleration_mps2(anti, sun, 0.02, RE_M)) < 1e-12 * 0.02 * srp.P_SUN_NPM2


def test_shadow_is_monotone_through_the_penumbra_and_matches_the_conical_model_outside_it():
    sun, psi, r = shadow_crossing()
    nu = srp.shadow_factor(r, sun, RE_M)
    cone = srp.conical_shadow_factor(r, sun, RE_M)
    assert np.all(np.diff(nu) >= 0.0) and np.all(np.diff(cone) >= 0.0)
    assert nu[0] < 1e-6 and nu[-1] > 1.0 - 1e-6
    a_sun = np.arcsin(srp.SUN_RADIUS_M / np.linalg.norm(sun))
    penumbra = (cone > 0.0) & (cone < 1.0)
    span = psi[penumbra].max() - psi[penumbra].min()
    assert abs(span / (2.0 * a_sun) - 1.0) < 0.02  # the conical penumbra is the Sun's apparent diameter wide
    assert psi[penumbra].min() < psi[np.argmin(np.abs(nu - 0.5))] < psi[penumbra].max()
    far = np.abs(psi - np.arcsin(RE_M / 7.0e6)) > 4.0 * a_sun  # beyond four apparent radii from the limb
    assert np.abs(nu - cone)[far].max() < 1e-4
    # the smooth edge removes the same radiation over a crossing as the conical one
    dpsi = psi[1] - psi[0]
    assert abs(np.sum(nu - cone) * dpsi) < 1e-3 * 2.0 * a_sun


def test_numpy_and_heyoka_are_the_same_mathematics():
    import heyoka as hy

    x, y, z, sx, sy, sz, k = hy.make_vars("x", "y", "z", "sx", "sy", "sz", "k")
    acc = srp.acceleration_expr(x, y, z, (sx, sy, sz), k, RE_M)
    cf = hy.cfunc([srp.shadow_factor_expr(x, y, z, (sx, sy, sz), RE_M), *acc], [x, y, z, sx, sy, sz, k])
    sun, _, edge = shadow_crossing(k=41, half_width_rad=0.01)
    rng = np.random.default_rng(3)
    others = rng.normal(size=(40, 3))
    others *= (RE_M + rng.uniform(200e3, 36_000e3, 40))[:, None] / np.linalg.norm(others, axis=1, keepdims=True)
    r = np.concatenate([edge, others])
    s = np.broadcast_to(sun, r.shape) * rng.uniform(0.98, 1.02, (r.shape[0], 1))
    coef = rng.uniform(0.001, 0.1, r.shape[0])
    out = np.asarray(cf(np.ascontiguousarray(np.column_stack([r, s, coef]).T)))
    nu = srp.shadow_factor(r, s, RE_M)
    a = srp.acceleration_mps2(r, s, coef, RE_M)
    assert np.any((nu > 0.01) & (nu < 0.99))  # points in the penumbra are compared too
    assert np.allclose(out[0], nu, rtol=RELATIVE_ROUNDING, atol=1e-15)
    scale = np.linalg.norm(a, axis=1).max()
    assert np.abs(out[1:].T - a).max() < RELATIVE_ROUNDING * scale


@pytest.mark.parametrize("beta_deg", [75.0, -80.0])
def test_eccentricity_drift_of_a_sunlit_circular_orbit_follows_milankovitch(beta_deg):
    """de/dt = -(3 / (2 n a)) (h_hat x f) for a constant force f on a circular orbit (Gauss's equations
    averaged over the orbit); f is the Sun's radiation pressure, the orbit never enters the shadow."""
    earth = EarthModel(j2=0.0)  # nothing else turns the eccentricity vector
    a_m = RE_M + 700e3
    sun = sun_at()
    s_hat = sun / np.linalg.norm(sun)
    side = np.cross(s_hat, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    tilt = np.radians(90.0 - beta_deg)
    h_hat = np.cos(tilt) * s_hat + np.sin(tilt) * side  # the Sun beta_deg above the orbit plane
    p_hat = np.cross(h_hat, [0.0, 0.0, 1.0])
    p_hat /= np.linalg.norm(p_hat)
    q_hat = np.cross(h_hat, p_hat)
    mu = earth.mu_m3ps2
    n = np.sqrt(mu / a_m**3)
    s0 = np.concatenate([a_m * p_hat, n * a_m * q_hat])
    period = 2 * np.pi / n
    t = period * np.arange(0, 45, 5)  # whole orbits over ~3 days
    mass, cr_area = 20.0, 1.0  # C_R A/m = 0.05 m^2/kg
    force = ForceModel(earth, None, srp=True, epoch=EPOCH)
    st = propagate_states(force, s0[None], t, mass, cr_area_m2=cr_area).state_eci[0]
    r, v = st[:, :3], st[:, 3:]
    rn = np.linalg.norm(r, axis=1, keepdims=True)
    e_vec = ((np.sum(v * v, axis=1, keepdims=True) - mu / rn) * r - np.sum(r * v, axis=1, keepdims=True) * v) / mu
    fine = np.linspace(0.0, t[-1], 2001)
    s = sun_at(fine)
    u = np.linspace(0.0, 2 * np.pi, 721)[:, None]
    ring = a_m * (np.cos(u) * p_hat + np.sin(u) * q_hat)
    assert min(srp.shadow_factor(ring, s[0], RE_M).min(), srp.shadow_factor(ring, s[-1], RE_M).min()) > 1.0 - 1e-9
    f = srp.P_SUN_NPM2 * (tb.AU_M / np.linalg.norm(s, axis=1, keepdims=True)) ** 2 * (cr_area / mass) * (
        -s / np.linalg.norm(s, axis=1, keepdims=True))
    rate = -1.5 / (n * a_m) * np.cross(h_hat, f)
    predicted = np.trapezoid(rate, fine, axis=0)
    measured = e_vec[-1] - e_vec[0]
    assert np.linalg.norm(measured - predicted) < ONE_PERCENT * np.linalg.norm(predicted)
    assert np.linalg.norm(predicted) > 1e-6  # a drift well above the short-period wobble (~3e-8)


def sso_like(raan_deg, u_deg=0.0, alt_m=700e3, inc_deg=98.19):
    from sim.kernels.elements import keplerian_to_cartesian

    kep = np.array([RE_M + alt_m, 0.001, np.radians(inc_deg), np.radians(raan_deg), 0.0, np.radians(u_deg)])
    return keplerian_to_cartesian(kep, EARTH.mu_m3ps2)


def test_integration_through_the_shadow_edges_matches_an_independent_dop853_run():
    """The smoothed edge lasts ~40 s; a Taylor step of ~500 s would pass over it (heyoka's step control weighs
    the SRP acceleration against the 7e6 m positions): the edge monitor and the step-cutting events must make
    the integrator resolve it. Reference: scipy DOP853 on the numpy accelerations with 4 s steps at most."""
    from scipy.integrate import solve_ivp

    from sim.forces.gravity import acceleration_eci_mps2

    sun = sun_at()
    raan = np.degrees(np.arctan2(sun[1], sun[0]))  # noon-midnight orbit: the longest eclipses
    s0 = sso_like(raan)
    coef = 0.05  # C_R A/m, m^2/kg
    t = np.linspace(0.0, 3 * 3600.0, 7)  # four shadow crossings

    def rhs(t_s, y):
        r = y[:3]
        a = (acceleration_eci_mps2(r, EARTH.mu_m3ps2, RE_M, EARTH.j2)
             + srp.acceleration_mps2(r, sun_at(t_s), coef, RE_M))
        return np.concatenate([y[3:], a])

    ref = solve_ivp(rhs, (0.0, t[-1]), s0, method="DOP853", rtol=1e-13, atol=1e-9, max_step=4.0, t_eval=t).y.T
    force = ForceModel(EARTH, None, srp=True, epoch=EPOCH)
    got = propagate_states(force, s0[None], t, 100.0, cr_area_m2=100.0 * coef).state_eci[0]
    assert np.linalg.norm(got[:, :3] - ref[:, :3], axis=1).max() < 1e-3  # 1 mm
    no_srp = propagate_states(ForceModel(EARTH, None), s0[None], t).state_eci[0]
    assert np.linalg.norm(no_srp[-1, :3] - ref[-1, :3]) > 1.0  # SRP moved it by metres


def test_lanes_cut_their_own_steps_at_their_own_shadow_edges():
    sun = sun_at()
    raan = np.degrees(np.arctan2(sun[1], sun[0]))
    s0 = np.stack([sso_like(raan + d, u) for d, u in ((0.0, 0.0), (20.0, 90.0), (45.0, 200.0), (90.0, 10.0),
                                                       (10.0, 300.0))])
    force = ForceModel(EARTH, None, srp=True, epoch=EPOCH)
    t = np.array([0.0, 0.5 * DAY_S])
    cr_area = np.array([5.0, 2.0, 0.0, 5.0, 8.0])
    fleet = propagate_states(force, s0, t, 100.0, cr_area_m2=cr_area).state_eci[:, -1]
    for k in range(s0.shape[0]):
        alone = propagate_states(force, s0[k:k + 1], t, 100.0, cr_area_m2=cr_area[k]).state_eci[0, -1]
        assert np.linalg.norm(fleet[k, :3] - alone[:3]) < 1e-3
