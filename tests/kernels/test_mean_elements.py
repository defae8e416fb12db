"""Osculating <-> mean elements (Eckstein–Hechler short-period terms) and the J2 secular rates.

The main check integrates the J2-only equations of motion numerically (scipy DOP853, rtol 1e-12; the
field of :func:`sim.forces.gravity.acceleration_eci_mps2`) for 7 days, converts every 60 s sample to
mean elements and compares with the theory.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sim.core.constants import DAY_S, SUN_MEAN_MOTION_RADPS, EarthModel
from sim.forces.gravity import acceleration_eci_mps2
from sim.kernels.elements import cartesian_to_nonsingular
from sim.kernels.mean_elements import (
    MAX_ECCENTRICITY,
    cartesian_to_mean,
    mean_to_cartesian,
    mean_to_osculating,
    mean_to_true_latitude_elements,
    osculating_to_mean,
    short_period_terms,
    true_to_mean_latitude_elements,
)
from sim.kernels.secular import secular_rates
from tests.tolerances import ONE_MM

EARTH = EarthModel()
EARTH_ZONALS = EarthModel().with_zonals(6)
RE = EARTH.re_m
MU = EARTH.mu_m3ps2
J2 = EARTH.j2
#: Round-trip tolerance (relative for a, absolute for ex, ey and angles in rad).
ROUND_TRIP = 1e-9
#: Brief's bound on the peak-to-peak of the mean semi-major axis over 7 days under J2.
MEAN_A_PP_MAX_M = 20.0
#: Brief's tolerance on the node rate against first-order theory.
NODE_RATE_REL = 2e-3


def _scale(a_m):
    return np.stack([a_m, np.ones_like(a_m), np.ones_like(a_m), np.ones_like(a_m), np.ones_like(a_m),
                     np.ones_like(a_m)], axis=-1)


def _angle_close(x, y):
    d = np.asarray(x) - np.asarray(y)
    d[..., 4:] = np.mod(d[..., 4:] + np.pi, 2 * np.pi) - np.pi
    return d


mean_elements = st.builds(
    lambda h, e, w, i, raan, alpha: np.array([RE + h, e * np.cos(w), e * np.sin(w), np.radians(i), raan,
                                              alpha]),
    st.floats(300e3, 2000e3), st.floats(0.0, 0.05), st.floats(0.0, 2 * np.pi), st.floats(10.0, 170.0),
    st.floats(0.0, 2 * np.pi), st.floats(0.0, 2 * np.pi))


@settings(max_examples=200, deadline=None)
@given(mean_elements)
def test_round_trip_mean_osc_mean_j2(mean):
    back = osculating_to_mean(mean_to_osculating(mean, EARTH), EARTH)
    err = _angle_close(back, mean) / _scale(mean[0])
    assert np.all(np.abs(err) < ROUND_TRIP), err


@settings(max_examples=100, deadline=None)
@given(mean_elements)
def test_round_trip_with_zonals_j3_to_j6(mean):
    s2 = np.sin(mean[3]) ** 2
    if abs(s2 - 0.8) < 0.02:  # EH zonal long-period terms are singular at the critical inclination
        return
    back = osculating_to_mean(mean_to_osculating(mean, EARTH_ZONALS), EARTH_ZONALS)
    err = _angle_close(back, mean) / _scale(mean[0])
    assert np.all(np.abs(err) < ROUND_TRIP), err


def test_batch_matches_single_rows_and_cartesian_round_trip():
    rng = np.random.default_rng(1)
    n = 50
    mean = np.column_stack([RE + rng.uniform(300e3, 2000e3, n), rng.uniform(-0.03, 0.03, n),
                            rng.uniform(-0.03, 0.03, n), np.radians(rng.uniform(10, 170, n)),
                            rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)])
    osc = mean_to_osculating(mean, EARTH)
    for k in (0, 17, 49):
        np.testing.assert_array_equal(mean_to_osculating(mean[k], EARTH), osc[k])
    state = mean_to_cartesian(mean, EARTH)
    assert state.shape == (n, 6)
    back = cartesian_to_mean(state, EARTH)
    err = _angle_close(back, mean) / _scale(mean[:, 0])
    assert np.all(np.abs(err) < ROUND_TRIP)
    assert cartesian_to_mean(state[3], EARTH).shape == (6,)


def test_true_and_mean_latitude_sets_are_inverse():
    ns = np.array([[7.0e6, 0.02, -0.01, 1.0, 2.0, 0.3], [7.1e6, 0.0, 0.0, 0.5, 1.0, 5.0]])
    alpha = true_to_mean_latitude_elements(ns)
    assert alpha[1, 5] == pytest.approx(5.0, abs=1e-15)  # circular: u = alpha
    np.testing.assert_allclose(mean_to_true_latitude_elements(alpha), ns, rtol=0, atol=1e-12)


def test_circular_semi_major_axis_short_period_term():
    """For e = 0 the energy integral gives delta_a = 2 a^2/mu (R - <R>) with the J2 disturbing
    function R = -(mu/r) J2 (Re/r)^2 P2(sin i sin u); at r = a its periodic part is
    (3/4) (mu/a) J2 (Re/a)^2 sin^2 i cos 2u, so delta_a = (3/2) J2 Re^2 / a sin^2 i cos 2u."""
    alpha = np.linspace(0, 2 * np.pi, 37)
    for h, inc in ((400e3, 30.0), (700e3, 98.19), (1500e3, 150.0)):
        a = RE + h
        mean = np.column_stack([np.full_like(alpha, a), 0 * alpha, 0 * alpha,
                                np.full_like(alpha, np.radians(inc)), 0 * alpha, alpha])
        delta_a = short_period_terms(mean, EARTH)[:, 0]
        amp = 1.5 * J2 * RE**2 / a * np.sin(np.radians(inc)) ** 2
        # The model keeps J2^2 refinements: agreement to a few J2 of the amplitude.
        np.testing.assert_allclose(delta_a, amp * np.cos(2 * alpha), rtol=0, atol=5 * J2 * amp)


def test_unwrapped_angles_keep_their_branch():
    mean = np.array([RE + 550e3, 1e-3, 2e-3, np.radians(53.0), -40.2, 1000.3])
    back = osculating_to_mean(mean_to_osculating(mean, EARTH), EARTH)
    assert np.all(np.abs(back - mean) / _scale(mean[0]) < ROUND_TRIP), back - mean


def test_non_converged_and_nan_rows_are_nan_not_errors():
    osc = mean_to_osculating(np.array([[7.0e6, 1e-3, 0.0, 1.0, 0.0, 0.0],
                                       [7.2e6, 0.0, 1e-3, 2.0, 1.0, 2.0]]), EARTH)
    osc = np.vstack([osc, np.full(6, np.nan)])
    out = osculating_to_mean(osc, EARTH)
    assert np.all(np.isfinite(out[:2])) and np.all(np.isnan(out[2]))
    assert np.all(np.isnan(osculating_to_mean(osc, EARTH, max_iter=1)))


@pytest.mark.parametrize("bad, field", [
    (np.array([7.0e6, 2 * MAX_ECCENTRICITY, 0.0, 1.0, 0.0, 0.0]), "eccentricity"),
    (np.array([6.0e6, 0.0, 0.0, 1.0, 0.0, 0.0]), "semi-major axis"),
    (np.zeros(5), "shape"),
])
def test_misuse_raises_with_field(bad, field):
    with pytest.raises(ValueError, match=field):
        mean_to_osculating(bad, EARTH)
    with pytest.raises(ValueError, match=field):
        osculating_to_mean(bad, EARTH)


def test_secular_rates_first_order_and_frozen_point():
    a, e, inc = RE + 700e3, 0.02, np.radians(70.0)
    rates = secular_rates(np.array([a, e, 0.0, inc, 0.0, 0.0]), EARTH)
    n = np.sqrt(MU / a**3)
    p = a * (1 - e * e)
    node1 = -1.5 * n * J2 * (RE / p) ** 2 * np.cos(inc)
    argp1 = 0.75 * n * J2 * (RE / p) ** 2 * (5 * np.cos(inc) ** 2 - 1)
    assert rates[4] == pytest.approx(node1, rel=3 * J2)
    assert rates[2] / e == pytest.approx(argp1, rel=3 * J2)  # d ey/dt = argp_dot ex at argp = 0
    assert rates[0] == 0 and rates[3] == 0
    # With J3, the eccentricity vector has the frozen point ex = 0, ey = -J3/(2 J2) (Re/a) sin i.
    earth_j3 = EarthModel().with_zonals(3)
    ey_frozen = -earth_j3.zonals[3] / (2 * J2) * RE / a * np.sin(inc)
    frozen = secular_rates(np.array([a, 0.0, ey_frozen, inc, 0.0, 0.0]), earth_j3)
    assert abs(frozen[1]) < 10 * J2 * abs(argp1 * ey_frozen)
    assert abs(frozen[2]) == 0.0
    # Regular at the critical inclination (the mean-element rates have no 1/(4 - 5 sin^2 i)).
    crit = secular_rates(np.array([a, 1e-3, 0.0, np.arcsin(np.sqrt(0.8)), 0.0, 0.0]), EARTH_ZONALS)
    assert np.all(np.isfinite(crit))


# --- numerical J2-only reference -----------------------------------------------------------------

CASES = {"sso700": 700e3, "leo550": 550e3}
SAMPLE_S = 60.0
SPAN_S = 7 * DAY_S
MEAN_E0 = 1e-3


def _sso_inclination(a, e):
    n = np.sqrt(MU / a**3)
    return np.arccos(-SUN_MEAN_MOTION_RADPS / (1.5 * n * J2 * (RE / (a * (1 - e * e))) ** 2))


def _j2_acceleration(r):
    """Point mass + J2 in closed form (Vallado eq. 8-31), r of shape (n, 3); the same field as
    :func:`sim.forces.gravity.acceleration_eci_mps2` (checked along the whole trajectory below) at a
    fraction of its per-call cost, which matters for ~80,000 right-hand-side calls."""
    r2 = np.einsum("ij,ij->i", r, r)[:, None]
    rn = np.sqrt(r2)
    k = 1.5 * J2 * MU * RE**2 / (r2 * r2 * rn)
    s = 5.0 * r[:, 2:3] ** 2 / r2
    acc = -MU / (r2 * rn) * r + k * r * (s - 1.0)
    acc[:, 2:3] -= 2.0 * k * r[:, 2:3]
    return acc


@pytest.fixture(scope="module")
def j2_runs():
    """Both satellites integrated together (12 states) with DOP853, samples every 60 s."""
    a_sso, a_leo = RE + CASES["sso700"], RE + CASES["leo550"]
    mean0 = np.array([[a_sso, MEAN_E0, 0.0, _sso_inclination(a_sso, MEAN_E0), 0.5, 0.2],
                      [a_leo, 0.0, MEAN_E0, np.radians(53.0), 2.0, 1.0]])
    x0 = mean_to_cartesian(mean0, EARTH).reshape(-1)

    def rhs(_t, y):
        s = y.reshape(2, 6)
        return np.concatenate([s[:, 3:], _j2_acceleration(s[:, :3])], axis=1).reshape(-1)

    t = np.arange(0.0, SPAN_S + 1.0, SAMPLE_S)
    sol = solve_ivp(rhs, (0.0, t[-1]), x0, method="DOP853", rtol=1e-12, atol=1e-6, t_eval=t)
    assert sol.success
    states = sol.y.T.reshape(t.size, 2, 6).transpose(1, 0, 2)
    r_all = states[:, :, :3].reshape(-1, 3)
    ref = acceleration_eci_mps2(r_all, MU, RE, J2)
    np.testing.assert_allclose(_j2_acceleration(r_all), ref, rtol=1e-13, atol=1e-15)
    out = {}
    for k, name in enumerate(CASES):
        osc_u = cartesian_to_nonsingular(states[k], MU)
        mean = cartesian_to_mean(states[k], EARTH)
        out[name] = dict(t=t, mean0=mean0[k], mean=mean, osc=true_to_mean_latitude_elements(osc_u),
                         u=osc_u[:, 5])
    return out


def _rate(t, angle):
    return np.polyfit(t, np.unwrap(angle), 1)[0]


@pytest.mark.parametrize("case", list(CASES))
def test_mean_elements_are_steady_where_osculating_ones_oscillate(j2_runs, case):
    run = j2_runs[case]
    mean, osc = run["mean"], run["osc"]
    assert np.all(np.isfinite(mean))
    assert np.ptp(mean[:, 0]) < MEAN_A_PP_MAX_M
    assert np.ptp(osc[:, 0]) > 10e3  # osculating a swings by kilometres
    e_mean, e_osc = np.hypot(mean[:, 1], mean[:, 2]), np.hypot(osc[:, 1], osc[:, 2])
    assert np.ptp(e_mean) < 0.05 * np.ptp(e_osc)
    assert np.ptp(mean[:, 3]) < 0.01 * np.ptp(osc[:, 3])
    # Mean elements at t = 0 reproduce the ones the state was built from.
    np.testing.assert_allclose(mean[0, 0], run["mean0"][0], rtol=0, atol=ONE_MM)


@pytest.mark.parametrize("case", list(CASES))
def test_short_period_a_amplitude_matches_numerical_orbit(j2_runs, case):
    run = j2_runs[case]
    a, inc = run["mean0"][0], run["mean0"][3]
    u = run["u"]
    resid = run["osc"][:, 0] - run["mean"][:, 0]
    design = np.column_stack([np.cos(2 * u), np.sin(2 * u), np.ones_like(u)])
    (c2, s2, _), *_ = np.linalg.lstsq(design, resid, rcond=None)
    amp = 1.5 * J2 * RE**2 / a * np.sin(inc) ** 2
    assert np.hypot(c2, s2) == pytest.approx(amp, rel=1e-2)


@pytest.mark.parametrize("case", list(CASES))
def test_node_rate_matches_first_order_j2(j2_runs, case):
    run = j2_runs[case]
    a, ex, ey, inc = run["mean0"][:4]
    n = np.sqrt(MU / a**3)
    p = a * (1 - ex * ex - ey * ey)
    first_order = -1.5 * n * J2 * (RE / p) ** 2 * np.cos(inc)
    measured = _rate(run["t"], run["mean"][:, 4])
    assert measured == pytest.approx(first_order, rel=NODE_RATE_REL)
    # With the J2^2 terms the agreement is much closer (measured ~2e-6 relative).
    assert measured == pytest.approx(secular_rates(run["mean0"], EARTH)[4], rel=2e-5)
    if case == "sso700":
        sun_deg_per_day = np.degrees(SUN_MEAN_MOTION_RADPS) * DAY_S
        assert np.degrees(measured) * DAY_S == pytest.approx(sun_deg_per_day, rel=NODE_RATE_REL)
        assert sun_deg_per_day == pytest.approx(0.9856, abs=1e-4)


@pytest.mark.parametrize("case", list(CASES))
def test_perigee_and_latitude_rates_match_theory(j2_runs, case):
    """First-order theory leaves O(J2^2 (Re/a)^4) relative errors in the rates: for argp ~1e-3 relative
    to the rate (the J2^2 term over the J2 term is J2 (Re/a)^2 times a coefficient <~ 3 for these
    inclinations), for alpha a few (J2 (Re/a)^2)^2 times n (EH J2^2 coefficients <= 20)."""
    run = j2_runs[case]
    t, mean, m0 = run["t"], run["mean"], run["mean0"]
    a, inc = m0[0], m0[3]
    n = np.sqrt(MU / a**3)
    eps = J2 * (RE / a) ** 2
    s2 = np.sin(inc) ** 2
    argp_first = 0.75 * n * eps * (4 - 5 * s2)
    argp_meas = _rate(t, np.arctan2(mean[:, 2], mean[:, 1]))
    assert argp_meas == pytest.approx(argp_first, rel=3 * eps)
    full = secular_rates(m0, EARTH)
    argp_full = full[2] / m0[1] if m0[1] != 0 else -full[1] / m0[2]
    assert argp_meas == pytest.approx(argp_full, rel=eps)
    alpha_first = n * (1 + 1.5 * eps * (3 - 4 * s2))
    alpha_meas = _rate(t, mean[:, 5])
    assert abs(alpha_meas - alpha_first) < 5 * eps**2 * n
    # The EH J2^2 term brings it to the level of the neglected second-order short-period terms.
    assert abs(alpha_meas - full[5]) < 0.1 * eps**2 * n

