"""Tests of sim.kernels.roe: definitions, the RTN map, J2 secular evolution and the e/i separation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from sim.core.constants import DAY_S, DEFAULT_EARTH, EarthModel
from sim.kernels.elements import mean_to_true_latitude, nonsingular_to_cartesian, wrap_pi
from sim.kernels.frames import relative_rtn
from sim.kernels.roe import (
    deputy_from_roe,
    ei_angle_rad,
    min_rn_separation_m,
    propagate_chief_secular_j2,
    propagate_roe_j2,
    roe_from_mean,
    roe_from_rtn,
    rtn_from_mean,
    rtn_from_roe,
)
from sim.kernels.secular import j2_secular_rates_radps
from tests.tolerances import ONE_CM, ONE_M, ONE_MM

MU = DEFAULT_EARTH.mu_m3ps2
A_TSX_M = 6892.945e3  # D'Amico & Montenbruck (2006) test-case semi-major axis
I_SSO = np.deg2rad(97.44)


def _chief(u=0.0, ex=0.0, ey=0.0, a=A_TSX_M, i=I_SSO, raan=0.4):
    return np.array([a, ex, ey, i, raan, u])


def _cartesian(mean_like: np.ndarray) -> np.ndarray:
    """Cartesian state treating the elements as osculating Keplerian ones (alpha -> true latitude)."""
    el = np.array(mean_like, dtype=float, copy=True)
    el[..., 5] = mean_to_true_latitude(el[..., 5], el[..., 1], el[..., 2])
    return nonsingular_to_cartesian(el, MU)


def _exact_rtn(chief, deputy):
    return relative_rtn(_cartesian(chief), _cartesian(deputy))


# ------------------------------------------------------------------------------------- definitions

element_st = st.tuples(
    st.floats(6.6e6, 4.2e7), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(0.05, np.pi - 0.05),
    st.floats(0, 2 * np.pi), st.floats(0, 2 * np.pi),
)
small_st = st.tuples(*[st.floats(-1e-3, 1e-3)] * 6)


@settings(max_examples=60, deadline=None)
@given(element_st, small_st)
def test_roe_round_trip(chief, d):
    c = np.array(chief)
    dep = c + np.array(d) * np.array([c[0], 1, 1, 1, 1, 1])
    back = deputy_from_roe(c, roe_from_mean(c, dep))
    assert abs(back[0] - dep[0]) < ONE_MM
    np.testing.assert_allclose(back[1:4], dep[1:4], atol=1e-13)
    np.testing.assert_allclose(wrap_pi(back[4:] - dep[4:]), 0.0, atol=1e-12)


def test_roe_definition_components():
    c = _chief(u=1.0)
    d = c + np.array([70.0, 1e-4, -2e-4, 3e-4, 5e-4, -6e-4])
    roe = roe_from_mean(c, d)
    assert roe[0] == pytest.approx(70.0 / c[0], rel=1e-12)
    assert roe[1] == pytest.approx(-6e-4 + 5e-4 * np.cos(c[3]), rel=1e-10)
    np.testing.assert_allclose(roe[2:4], [1e-4, -2e-4], rtol=1e-10)
    assert roe[4] == pytest.approx(3e-4, rel=1e-10)
    assert roe[5] == pytest.approx(5e-4 * np.sin(c[3]), rel=1e-10)


def test_shapes_and_broadcasting():
    c = _chief()
    deps = c + np.outer(np.arange(1, 5), [10.0, 1e-5, 0, 0, 1e-5, 1e-5])
    roe = roe_from_mean(c, deps)
    assert roe.shape == (4, 6)
    np.testing.assert_allclose(roe[2], roe_from_mean(c, deps[2]), atol=0)
    assert rtn_from_mean(c, deps).shape == (4, 6)
    assert propagate_roe_j2(roe, c, np.arange(7.0)).shape == (4, 7, 6)
    assert propagate_roe_j2(roe[0], c, np.arange(7.0)).shape == (7, 6)
    assert propagate_chief_secular_j2(c, np.arange(3.0)).shape == (3, 6)
    assert min_rn_separation_m(roe, c[0]).shape == (4,)


def test_misuse_raises():
    with pytest.raises(ValueError, match="chief_mean"):
        roe_from_mean(np.zeros(5), np.zeros(6))
    with pytest.raises(ValueError, match="i_rad"):
        roe_from_mean(_chief(i=0.0), _chief(i=0.0))
    with pytest.raises(ValueError, match="a_m"):
        roe_from_mean(_chief(a=-1.0), _chief())


# ----------------------------------------------------------------------------- ROE -> RTN (linear map)

def _random_roe(rng, scale):
    return rng.uniform(-1.0, 1.0, 6) * scale * np.array([0.3, 1, 1, 1, 1, 1])


@pytest.mark.parametrize("u", np.linspace(0.0, 2 * np.pi, 9)[:-1])
def test_rtn_map_matches_exact_cartesian_difference(u):
    """Circular chief: the first-order map errs by O(|rho|^2 / a) and the error shrinks quadratically."""
    rng = np.random.default_rng(7)
    roe = _random_roe(rng, 1.5e-4)  # ~1 km separations
    c = _chief(u=u)
    errs = []
    for k in (1.0, 0.25):
        lin = rtn_from_roe(k * roe, c[0], u, MU)
        exact = _exact_rtn(c, deputy_from_roe(c, k * roe))
        errs.append(np.abs(exact - lin))
    rho = np.linalg.norm(rtn_from_roe(roe, c[0], u, MU)[:3])
    assert np.max(errs[0][:3]) < 3.0 * rho**2 / c[0]  # ~0.5 m for 1 km
    assert np.max(errs[0][3:]) < 3.0 * rho**2 / c[0] * np.sqrt(MU / c[0] ** 3)
    # quadratic convergence: a quarter of the separation, ~1/16 of the error
    assert np.max(errs[1][:3]) < np.max(errs[0][:3]) / 10.0


def test_rtn_map_frozen_chief_error_is_first_order_in_e():
    """With a frozen chief (e ~ 1e-3) the near-circular map errs by ~ e_c |rho| (metres for 1 km)."""
    rng = np.random.default_rng(3)
    roe = _random_roe(rng, 1.5e-4)
    worst = 0.0
    for u in np.linspace(0, 2 * np.pi, 13):
        c = _chief(u=u, ey=1.07e-3)
        lin = rtn_from_roe(roe, c[0], u, MU)
        worst = max(worst, np.max(np.abs(_exact_rtn(c, deputy_from_roe(c, roe))[:3] - lin[:3])))
    rho = A_TSX_M * np.max(np.abs(roe)) * 3
    assert worst < 3 * 1.07e-3 * rho + 3 * rho**2 / A_TSX_M


def test_rtn_inverse():
    rng = np.random.default_rng(11)
    roe = rng.normal(size=(5, 6)) * 1e-4
    u = rng.uniform(0, 2 * np.pi, 5)
    back = roe_from_rtn(rtn_from_roe(roe, A_TSX_M, u, MU), A_TSX_M, u, MU)
    np.testing.assert_allclose(back, roe, atol=1e-17)


def test_keplerian_drift_over_one_orbit():
    """With J2 = 0 the STM carries the -3/2 n da t along-track drift; check it along one orbit against
    exact two-body propagation of both spacecraft."""
    kepler = EarthModel(j2=0.0)
    c0 = _chief(u=0.3)
    roe0 = np.array([1e-5, 2e-5, 5e-5, -3e-5, 4e-5, 6e-5])
    d0 = deputy_from_roe(c0, roe0)
    t = np.linspace(0, 2 * np.pi / np.sqrt(MU / c0[0] ** 3), 25)
    roe_t = propagate_roe_j2(roe0, c0, t, kepler)
    c_t = propagate_chief_secular_j2(c0, t, kepler)
    d_t = propagate_chief_secular_j2(d0, t, kepler)
    lin = rtn_from_roe(roe_t, c_t[:, 0], c_t[:, 5], MU)
    exact = _exact_rtn(c_t, d_t)
    drift_m = 1.5 * roe0[0] * 2 * np.pi * c0[0]  # along-track drift over the orbit, ~650 m
    assert abs(lin[-1, 1] - lin[0, 1] + drift_m) < ONE_M
    assert np.max(np.abs(exact[:, :3] - lin[:, :3])) < 0.5 * ONE_M


# --------------------------------------------------------------------------------- J2 secular evolution

def test_j2_rotation_rate_of_relative_eccentricity():
    """a = 6892.945 km, i = 97 deg: de rotates at about -3.5 deg/day (D'Amico & Montenbruck 2006)."""
    c = _chief(i=np.deg2rad(97.0))
    roe0 = np.array([0.0, 0.0, 300.0, 0.0, 0.0, 1000.0]) / c[0]
    roe1 = propagate_roe_j2(roe0, c, [DAY_S])[0]
    rate_deg_day = np.rad2deg(np.arctan2(roe1[3], roe1[2]))
    n = np.sqrt(MU / c[0] ** 3)
    expected = np.rad2deg(0.75 * n * DEFAULT_EARTH.j2 * (DEFAULT_EARTH.re_m / c[0]) ** 2
                          * (5 * np.cos(c[3]) ** 2 - 1)) * DAY_S
    assert rate_deg_day == pytest.approx(expected, rel=1e-9)
    assert -3.6 < rate_deg_day < -3.45
    assert np.linalg.norm(roe1[2:4]) == pytest.approx(np.linalg.norm(roe0[2:4]), rel=1e-12)


def test_ei_angle_reaches_90_deg_after_about_26_days():
    """Parallel e/i vectors (a de = 300 m, a di = 1000 m, phase 90 deg): the helix loses its safety
    (e/i perpendicular, zero radial-normal separation) after ~26 days of J2 drift."""
    c = _chief()
    phase = np.pi / 2
    roe0 = np.array([0, 0, 300 * np.cos(phase), 300 * np.sin(phase), 1000 * np.cos(phase),
                     1000 * np.sin(phase)]) / c[0]
    t = np.arange(0.0, 40.0, 0.01) * DAY_S
    roe = propagate_roe_j2(roe0, c, t)
    angle = ei_angle_rad(roe)
    t90 = t[np.argmax(angle >= np.pi / 2)] / DAY_S
    assert 24.0 < t90 < 27.0
    dmin = min_rn_separation_m(roe, c[0])
    assert dmin[0] == pytest.approx(300.0, rel=1e-9)
    assert dmin[np.argmax(angle >= np.pi / 2)] < 1.0
    # dix = 0: di does not drift
    np.testing.assert_allclose(roe[:, 4:], np.broadcast_to(roe0[4:], (t.size, 2)), atol=1e-15)


@pytest.mark.parametrize("ey_c, tol_m", [(0.0, 0.5), (1.07e-3, 5.0)])
def test_stm_matches_differenced_secular_propagation(ey_c, tol_m):
    """The linearised STM against the nonlinear difference of both spacecraft propagated with the
    same J2 secular rates, 30 days, separations of ~100 m to 1 km (errors O(roe^2) and O(e_c roe))."""
    c0 = _chief(ey=ey_c)
    roe0 = np.array([2e-6, 3e-5, 4e-5, -2e-5, 3e-5, 5e-5])
    d0 = deputy_from_roe(c0, roe0)
    t = np.linspace(0, 30 * DAY_S, 31)
    exact = roe_from_mean(propagate_chief_secular_j2(c0, t), propagate_chief_secular_j2(d0, t))
    stm = propagate_roe_j2(roe0, c0, t)
    assert np.max(np.abs(exact - stm)) * c0[0] < tol_m
    # and the drift is real: dlambda moves by km over 30 days
    assert abs(stm[-1, 1] - stm[0, 1]) * c0[0] > 1000.0


def test_secular_rates_reduce_to_keplerian_without_j2():
    draan, dargp, dm = j2_secular_rates_radps(A_TSX_M, 0.001, I_SSO, EarthModel(j2=0.0))
    assert draan == 0.0 and dargp == 0.0
    assert dm == pytest.approx(np.sqrt(MU / A_TSX_M**3), rel=1e-15)


# ------------------------------------------------------------------------------ minimum R-N separation

def _brute_force_min_rn(roe, a):
    """Minimise sqrt(dr_R^2 + dr_N^2) over u: a 0.5-deg grid, then a bounded scalar search."""
    flat = np.array([0.0, 0.0, *roe[2:]])

    def f(u):
        x = rtn_from_roe(flat, a, u, MU)
        return np.hypot(x[..., 0], x[..., 2])

    grid = np.linspace(0, 2 * np.pi, 721)
    vals = f(grid)
    k = int(np.argmin(vals))
    res = minimize_scalar(f, bounds=(grid[max(k - 1, 0)], grid[min(k + 1, 720)]), method="bounded",
                          options={"xatol": 1e-12})
    return min(float(res.fun), float(vals.min()))


@settings(max_examples=40, deadline=None)
@given(st.floats(0, 2e-4), st.floats(0, 2 * np.pi), st.floats(0, 2e-4), st.floats(0, 2 * np.pi))
def test_min_separation_formula_vs_brute_force(de, phi, di, theta):
    roe = np.array([0.0, 0.0, de * np.cos(phi), de * np.sin(phi), di * np.cos(theta), di * np.sin(theta)])
    assert min_rn_separation_m(roe, A_TSX_M) == pytest.approx(_brute_force_min_rn(roe, A_TSX_M),
                                                             abs=ONE_MM, rel=1e-7)


def test_min_separation_limits():
    a = A_TSX_M
    par = np.array([0, 0, 0, 300, 0, 1000.0]) / a
    perp = np.array([0, 0, 300, 0, 0, 1000.0]) / a
    assert min_rn_separation_m(par, a) == pytest.approx(300.0, rel=1e-12)
    assert min_rn_separation_m(perp, a) == pytest.approx(0.0, abs=ONE_MM)
    assert min_rn_separation_m(np.zeros(6), a) == 0.0
    assert ei_angle_rad(par) == pytest.approx(0.0, abs=1e-15)
    assert ei_angle_rad(perp) == pytest.approx(np.pi / 2, abs=1e-15)
    assert ei_angle_rad(-par * np.array([1, 1, 1, 1, -1, -1])) == pytest.approx(np.pi, abs=1e-15)


def test_linear_map_cm_level_for_tandem_formation_geometry():
    """The TanDEM-X helix (a de = 300 m, a di = 1000 m, circular chief) maps to RTN within ~ 10 cm."""
    a = A_TSX_M
    roe = np.array([0, 0, 0, 300, 0, 1000.0]) / a
    worst = max(np.max(np.abs(_exact_rtn(_chief(u=u), deputy_from_roe(_chief(u=u), roe))[:3]
                              - rtn_from_roe(roe, a, u, MU)[:3])) for u in np.linspace(0, 2 * np.pi, 17))
    assert worst < 10 * ONE_CM
