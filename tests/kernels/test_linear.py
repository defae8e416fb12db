"""Tests of sim.kernels.linear: Baranov's linearised equations about a circular orbit.

Three kinds of evidence: (1) the printed coefficients (eqs. 1-8/1-9) satisfy the ODEs (1-5, 1-7) and
the initial conditions (complex-step derivative, matrix exponential, quadrature of eq. 1-8, direct
integration); (2) the conversions agree with exact geometry to first order; (3) against NONLINEAR
propagation (scipy DOP853, rtol 1e-13) of impulsed orbits at 400/700/1200 km the error is second
order in the impulse with point-mass gravity, and first order in J2 * impulse with J2 (which the
linear model omits).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad, solve_ivp

from sim.core.constants import EARTH_J2, EARTH_MU_M3PS2, EARTH_RE_M
from sim.forces.gravity import acceleration_eci_mps2
from sim.kernels import linear as L
from sim.kernels.elements import mean_to_true_latitude, nonsingular_to_cartesian
from sim.kernels.frames import relative_rtn
from tests.tolerances import ONE_MM, ONE_UM

MU = EARTH_MU_M3PS2
R0 = EARTH_RE_M + 700e3
V0 = np.sqrt(MU / R0)
LAM = V0 / R0
PERIOD = 2.0 * np.pi / LAM
REL_TIGHT = 1e-10


def dimensionless_system() -> np.ndarray:
    """A of eqs. 1-5/1-7 in the variables of eq. 1-9 and the time phi = lambda0 t."""
    a, _ = L.system_matrices(R0, MU)
    d = np.array([R0, V0, V0, 1.0, R0, V0])
    return (a * d[None, :] / d[:, None]) / LAM


# --- (1) the printed solution satisfies the ODEs --------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(st.floats(-60.0, 60.0))
def test_k_coefficients_satisfy_odes(phi):
    """dK/dphi = A~ K by complex step (exact to rounding), for all 6 x 6 coefficients of eq. 1-9."""
    h = 1e-30
    dk = np.imag(L.k_coefficients(phi + 1j * h)) / h
    k = L.k_coefficients(phi)
    np.testing.assert_allclose(dk, dimensionless_system() @ k, rtol=0, atol=1e-12 * (1 + abs(phi)))


def test_k_coefficients_initial_conditions():
    np.testing.assert_array_equal(L.k_coefficients(0.0), np.eye(6))


@pytest.mark.parametrize("dt_s", [-3000.0, 1.0, 500.0, 5000.0, 3.7 * PERIOD, 20 * PERIOD])
def test_state_transition_matches_matrix_exponential(dt_s):
    a, _ = L.system_matrices(R0, MU)
    expected = scipy.linalg.expm(a * dt_s)
    got = L.state_transition_matrix(R0, MU, dt_s)
    scale = np.abs(expected).max(axis=1, keepdims=True)
    np.testing.assert_allclose(got / scale, expected / scale, rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.floats(-2e4, 2e4), st.floats(-2e4, 2e4))
def test_state_transition_semigroup(t1, t2):
    lhs = L.state_transition_matrix(R0, MU, t1 + t2)
    rhs = L.state_transition_matrix(R0, MU, t1) @ L.state_transition_matrix(R0, MU, t2)
    scale = np.abs(lhs).max(axis=1, keepdims=True)
    np.testing.assert_allclose(lhs / scale, rhs / scale, rtol=0, atol=1e-10)


def eq_1_8_forced(acc, t):
    """The integral terms of eq. 1-8, transcribed literally, by quadrature (constant S, T, W)."""
    s_, t_, w_ = acc

    tol = 1e-13 * np.abs(acc).max() * t * (1.0 + LAM * t)  # integrals over whole revs can be ~0

    def integral(f):
        return quad(f, 0.0, t, limit=400, epsabs=tol, epsrel=1e-11)[0]

    def sn(x):
        return np.sin(LAM * (t - x))

    def cs(x):
        return np.cos(LAM * (t - x))

    return np.array([
        integral(lambda x: s_ * sn(x)) / LAM + 2.0 / LAM * integral(lambda x: t_ * (1 - cs(x))),
        integral(lambda x: s_ * cs(x)) + 2.0 * integral(lambda x: t_ * sn(x)),
        -integral(lambda x: s_ * sn(x)) - integral(lambda x: t_ * (1 - 2 * cs(x))),
        -2.0 / V0 * integral(lambda x: s_ * (1 - cs(x)))
        - 1.0 / V0 * integral(lambda x: t_ * (3 * LAM * (t - x) - 4 * sn(x))),
        integral(lambda x: w_ * sn(x)) / LAM,
        integral(lambda x: w_ * cs(x)),
    ])


ACCELS = [np.array([1e-6, 0, 0]), np.array([0, -2e-6, 0]), np.array([0, 0, 3e-6]),
          np.array([-4e-7, 8e-7, 5e-7])]


def forced_scale(acc, t):
    """Natural size of each forced-response field: |a|/lambda0^2 (m), |a|/lambda0 (m/s), grown by phi^2."""
    a = np.linalg.norm(acc) * (1.0 + (LAM * np.max(t)) ** 2)
    return a * np.array([1 / LAM**2, 1 / LAM, 1 / LAM, 1 / (LAM**2 * R0), 1 / LAM**2, 1 / LAM])


@pytest.mark.parametrize("acc", ACCELS)
def test_constant_acceleration_matches_eq_1_8(acc):
    times = np.array([300.0, 0.4 * PERIOD, 2.3 * PERIOD, 6.0 * PERIOD])
    got = L.constant_acceleration_response(R0, MU, acc, times)
    scale = forced_scale(acc, times)
    for row, t in zip(got, times, strict=True):
        np.testing.assert_allclose(row / scale, eq_1_8_forced(acc, t) / scale, rtol=0, atol=1e-10)


@pytest.mark.parametrize("acc", ACCELS)
def test_constant_acceleration_matches_ode_integration(acc):
    a, b = L.system_matrices(R0, MU)
    times = np.linspace(0.0, 5 * PERIOD, 11)
    sol = solve_ivp(lambda t, x: a @ x + b @ acc, (0, times[-1]), np.zeros(6), t_eval=times,
                    method="DOP853", rtol=1e-12, atol=1e-15)
    got = L.constant_acceleration_response(R0, MU, acc, times)
    scale = forced_scale(acc, times)
    np.testing.assert_allclose(got / scale, sol.y.T / scale, rtol=0, atol=1e-10)


def test_constant_drag_along_track_drift():
    """Drag T < 0: at first the satellite falls behind like a free particle (r0 du = T t^2 / 2), then,
    its orbit lowered, it drifts ahead as r0 du ~ -(3/2) T t^2."""
    drag = np.array([0.0, -1e-6, 0.0])
    short = L.constant_acceleration_response(R0, MU, drag, 10.0)
    assert R0 * short[3] == pytest.approx(0.5 * drag[1] * 10.0**2, rel=1e-4)
    t = np.array([10, 30, 100]) * PERIOD
    along = R0 * L.constant_acceleration_response(R0, MU, drag, t)[:, 3]
    leading = -1.5 * drag[1] * t**2
    assert np.all(along > 0)
    assert np.all(np.abs(along - leading) <= 8.0 * abs(drag[1]) / LAM**2 + ONE_UM)
    # mean radius decays by 2 T t / lambda0 (orbit lowering), no secular dvr
    dr = L.constant_acceleration_response(R0, MU, drag, t)[:, 0]
    np.testing.assert_allclose(dr, 2 * drag[1] * t / LAM, rtol=2 / (LAM * t[0]))


def test_constant_acceleration_is_zero_before_start_and_shapes():
    out = L.constant_acceleration_response(R0, MU, ACCELS[:2], [-5.0, 0.0, 100.0])
    assert out.shape == (2, 3, 6)
    np.testing.assert_array_equal(out[:, :2], 0.0)
    assert L.constant_acceleration_response(R0, MU, ACCELS[0], 10.0).shape == (6,)


# --- impulse response -------------------------------------------------------------------------------

def test_impulse_response_matches_velocity_jump_propagation():
    ti = np.array([0.0, 1200.0, 4000.0])
    tc = np.array([0.0, 1200.0, 3000.0, 9000.0, 30000.0])
    g = L.impulse_response_matrix(R0, MU, ti, tc, outputs=L.OUTPUT_FIELDS)
    assert g.shape == (5, 7, 3, 3)
    for j, t_i in enumerate(ti):
        for comp, field in enumerate((1, 2, 5)):
            x0 = np.zeros(6)
            x0[field] = 1.0
            free = L.propagate_free(R0, MU, x0, tc - t_i)
            expected = np.concatenate([free, R0 * free[:, 3:4]], axis=1)
            expected[tc < t_i] = 0.0
            np.testing.assert_allclose(g[:, :, j, comp], expected, rtol=1e-13, atol=1e-9)
    # a check at the impulse time sees the velocity jump but no position change
    np.testing.assert_allclose(g[1, [1, 2, 5], 1, :], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(g[1, [0, 3, 4, 6], 1, :], 0.0, atol=1e-15)


def test_impulse_response_default_outputs_and_errors():
    g = L.impulse_response_matrix(R0, MU, [0.0], [PERIOD])
    # along-track impulse: dr = 2 (1 - cos) / lam = 0 after a full rev, along = -3 * 2 pi r0 / V0 * 1 m/s
    assert g[0, 1, 0, 1] == pytest.approx(-6 * np.pi / LAM, rel=1e-12)
    with pytest.raises(ValueError, match="outputs"):
        L.impulse_response_matrix(R0, MU, [0.0], [1.0], outputs=("along_km",))
    with pytest.raises(ValueError, match="r0_m"):
        L.impulse_response_matrix(1e3, MU, [0.0], [1.0])
    with pytest.raises(ValueError, match="t_checks_s"):
        L.impulse_response_matrix(R0, MU, [0.0], [np.nan])


def test_piecewise_acceleration_matrix():
    edges = np.array([0.0, 600.0, 1800.0])
    tc = np.array([300.0, 1000.0, 5000.0])
    g = L.piecewise_acceleration_response_matrix(R0, MU, edges, tc, outputs=L.OUTPUT_FIELDS)
    acc = np.array([[1e-6, -2e-6, 3e-6], [0.0, 5e-7, 0.0]])
    y = np.einsum("mokc,kc->mo", g, acc)
    exp = (L.constant_acceleration_response(R0, MU, acc[0], tc)
           - L.constant_acceleration_response(R0, MU, acc[0], tc - 600.0)
           + L.constant_acceleration_response(R0, MU, acc[1], tc - 600.0)
           - L.constant_acceleration_response(R0, MU, acc[1], tc - 1800.0))
    np.testing.assert_allclose(y[:, :6], exp, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("burn_s", [20.0, 40.0])
def test_short_burn_approaches_impulse(burn_s):
    """A burn of duration tau at constant a equals the impulse a tau at its midpoint to O(tau^2)."""
    mid, tc = 1000.0, np.array([4000.0, 12000.0])
    g_burn = L.piecewise_acceleration_response_matrix(R0, MU, [mid - burn_s / 2, mid + burn_s / 2], tc)
    g_imp = L.impulse_response_matrix(R0, MU, [mid], tc) * burn_s
    err = np.abs(g_burn - g_imp).max()
    assert 0 < err <= (LAM * burn_s) ** 2 * np.abs(g_imp).max()


def test_propagate_free_shapes_and_per_satellite_radius():
    x = np.array([[10.0, 0.1, -0.05, 1e-6, 5.0, 0.02], [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]])
    r0 = np.array([R0, R0 + 300e3])
    out = L.propagate_free(r0, MU, x, [0.0, 100.0, 2000.0])
    assert out.shape == (2, 3, 6)
    np.testing.assert_allclose(out[:, 0], x)
    single = L.propagate_free(r0[1], MU, x[1], [100.0, 2000.0])
    np.testing.assert_allclose(out[1, 1:], single, rtol=1e-14)
    assert L.propagate_free(R0, MU, x[0], 50.0).shape == (6,)
    with pytest.raises(ValueError, match="state"):
        L.propagate_free(R0, MU, np.zeros(5), 1.0)


# --- (2) conversions ---------------------------------------------------------------------------------

def exact_deviations(ref: np.ndarray, dep: np.ndarray) -> np.ndarray:
    """Exact cylindrical deviations of ``dep`` from ``ref`` in the plane of ``ref`` (Baranov 1.1.1)."""
    h = np.cross(ref[..., :3], ref[..., 3:])
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)

    def cyl(s):
        r, v = s[..., :3], s[..., 3:]
        z, vz = np.sum(r * h, -1), np.sum(v * h, -1)
        rho, vp = r - z[..., None] * h, v - vz[..., None] * h
        rn = np.linalg.norm(rho, axis=-1)
        return rn, np.sum(rho * vp, -1) / rn, np.sum(np.cross(rho, vp) * h, -1) / rn, z, vz, rho

    rr, vrr, vtr, _, _, rho_r = cyl(ref)
    rd, vrd, vtd, zd, vzd, rho_d = cyl(dep)
    du = np.arctan2(np.sum(np.cross(rho_r, rho_d) * h, -1), np.sum(rho_r * rho_d, -1))
    return np.stack([rd - rr, vrd - vrr, vtd - vtr, du, zd, vzd], axis=-1)


def circular_state(r0, inc, raan, u):
    return nonsingular_to_cartesian(np.array([r0, 0.0, 0.0, inc, raan, u]), MU)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6))
def test_rtn_round_trip(vals):
    rel = np.array(vals) * np.array([100.0, 500.0, 50.0, 0.1, 0.2, 0.05])
    back = L.cylindrical_to_rtn(R0, MU, L.rtn_to_cylindrical(R0, MU, rel))
    np.testing.assert_allclose(back, rel, rtol=1e-12, atol=1e-12)


def test_rtn_conversion_first_order():
    ref = circular_state(R0, 0.9, 0.3, 1.1)
    for scale in (1e-6, 1e-5):
        dep = ref + scale * np.array([R0, -0.5 * R0, 0.7 * R0, V0, 0.3 * V0, -0.4 * V0])
        got = L.rtn_to_cylindrical(R0, MU, relative_rtn(ref, dep))
        exact = exact_deviations(ref, dep)
        d = np.array([R0, V0, V0, 1.0, R0, V0])
        assert np.abs((got - exact) / d).max() <= 5.0 * scale**2


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6), st.floats(0.1, 3.0), st.floats(0, 6.28),
       st.sampled_from(["true", "mean"]))
def test_element_differences_round_trip(vals, inc, u, latitude):
    scale = np.array([1000.0, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3])
    d_el = np.array(vals) * scale
    x = L.element_differences_to_cylindrical(R0, MU, d_el, inc, u, latitude=latitude)
    back = L.cylindrical_to_element_differences(R0, MU, x, inc, u, latitude=latitude)
    np.testing.assert_allclose(back / scale, d_el / scale, rtol=0, atol=1e-9)


@pytest.mark.parametrize("latitude", ["true", "mean"])
@pytest.mark.parametrize("inc,u", [(0.9, 0.0), (1.7, 2.0), (0.4, 4.5)])
def test_element_differences_first_order(inc, u, latitude):
    raan = 0.6
    ref_el = np.array([R0, 0.0, 0.0, inc, raan, u])
    d = np.array([R0, 1.0, -0.7, 0.5, -0.8, 0.9])
    for eps in (1e-6, 1e-5):
        dep_el = ref_el + eps * d
        if latitude == "mean":  # the deputy's elements hold a mean argument of latitude
            dep_el[5] = mean_to_true_latitude(dep_el[5], dep_el[1], dep_el[2])
        exact = exact_deviations(nonsingular_to_cartesian(ref_el, MU), nonsingular_to_cartesian(dep_el, MU))
        got = L.element_differences_to_cylindrical(R0, MU, eps * d, inc, u, latitude=latitude)
        scale = np.array([R0, V0, V0, 1.0, R0, V0])
        assert np.abs((got - exact) / scale).max() <= 10.0 * eps**2


@pytest.mark.parametrize("latitude", ["true", "mean"])
def test_free_motion_keeps_element_differences(latitude):
    """Eq. 1-9 leaves (da, ex, ey, di, draan) fixed; the mean latitude drifts at -3/2 lambda0 da / r0,
    the true one adds the equation of the centre 2 (ex sin u - ey cos u)."""
    inc, u0 = 1.2, 0.4
    d_el = np.array([150.0, 2e-5, -3e-5, 1e-5, -2e-5, 3e-5])
    x0 = L.element_differences_to_cylindrical(R0, MU, d_el, inc, u0, latitude=latitude)
    t = np.linspace(0.0, 7 * PERIOD, 15)
    u = u0 + LAM * t
    back = L.cylindrical_to_element_differences(R0, MU, L.propagate_free(R0, MU, x0, t), inc, u,
                                                latitude=latitude)
    expected = np.tile(d_el, (t.size, 1))
    expected[:, 5] += -1.5 * LAM * d_el[0] / R0 * t
    if latitude == "true":
        ex, ey = d_el[1:3]
        expected[:, 5] += 2 * (ex * np.sin(u) - ey * np.cos(u)) - 2 * (ex * np.sin(u0) - ey * np.cos(u0))
    np.testing.assert_allclose(back, expected, rtol=1e-9, atol=1e-14)


def test_equatorial_reference_has_no_node_difference():
    with pytest.raises(ValueError, match="i_ref_rad"):
        L.cylindrical_to_element_differences(R0, MU, np.zeros(6), 0.0, 0.0, latitude="mean")
    with pytest.raises(ValueError, match="latitude"):
        L.element_differences_to_cylindrical(R0, MU, np.zeros(6), 1.0, 0.0, latitude="eccentric")


def test_secular_drift_response():
    d_udot, d_raandot, inc = 2e-9, -3e-9, 1.0
    t = np.array([0.0, PERIOD, 10 * PERIOD])
    out = L.secular_drift_response(R0, MU, d_udot, d_raandot, inc, 0.0, t)
    np.testing.assert_allclose(R0 * out[:, 3], R0 * (d_udot + np.cos(inc) * d_raandot) * t, rtol=1e-12)
    # after whole revolutions u = 0: z = -r0 sin(i) draan
    np.testing.assert_allclose(out[:, 4], -R0 * np.sin(inc) * d_raandot * t, rtol=1e-9, atol=ONE_UM)


# --- (3) against nonlinear propagation ---------------------------------------------------------------

INC_NL = np.radians(51.6)
DVS_MPS = (0.01, 0.1, 1.0)
REVS = np.array([1, 5, 20])
ALTITUDES_KM = (400, 700, 1200)
#: Point mass: err <= C (dv/V0)^2 r0 N. Derived: an along-track impulse leaves n unchanged at second
#: order but gives e = 2x, and after N revs the equation of the centre 2 e sin(M) with M = -6 pi N x
#: gives 24 pi N x^2 of along-track error (radial/normal: dv^2 energy -> 3 pi N x^2). Measured:
#: 75.4 = 24 pi and 9.42 = 3 pi.
C_POINT_MASS = 80.0
#: With J2: err <= C_J2 J2 (Re/r0)^2 x r0 phi + the point-mass bound (measured max 8.6).
C_J2 = 12.0
NUMERICAL_FLOOR_M = 0.1 * ONE_MM


@functools.cache
def nonlinear_residuals(alt_km: int, with_j2: bool):
    """Residual (nonlinear - linear) of (dr, r0 du, z) per (axis, dv): dict -> (len(REVS), 3), in m."""
    r0 = EARTH_RE_M + alt_km * 1e3
    v0 = np.sqrt(MU / r0)
    period = 2 * np.pi * r0 / v0
    ref = circular_state(r0, INC_NL, 0.0, 0.0)
    basis = [ref[:3] / r0, ref[3:] / v0, np.cross(ref[:3], ref[3:]) / (r0 * v0)]
    labels = [(ax, dv) for ax in range(3) for dv in DVS_MPS]
    states = [ref] + [ref + np.r_[np.zeros(3), dv * basis[ax]] for ax, dv in labels]
    n = len(states)
    j2 = EARTH_J2 if with_j2 else 0.0

    def rhs(_, y):
        s = y.reshape(n, 6)
        return np.concatenate([s[:, 3:], acceleration_eci_mps2(s[:, :3], MU, EARTH_RE_M, j2)], 1).ravel()

    # one integration for reference and all impulsed orbits: common step sizes, so the differences
    # carry almost no integration error
    t = REVS * period
    sol = solve_ivp(rhs, (0.0, t[-1]), np.concatenate(states), method="DOP853", rtol=1e-13, atol=1e-6,
                    t_eval=t)
    y = sol.y.T.reshape(len(t), n, 6)
    g = L.impulse_response_matrix(r0, MU, [0.0], t, outputs=("dr_m", "along_m", "z_m"))[:, :, 0, :]
    out = {}
    for j, (ax, dv) in enumerate(labels):
        dev = exact_deviations(y[:, 0], y[:, j + 1])
        nl = np.stack([dev[:, 0], np.linalg.norm(y[:, 0, :3], axis=1) * dev[:, 3], dev[:, 4]], axis=1)
        out[(ax, dv)] = nl - g[:, :, ax] * dv
    return out


@pytest.mark.parametrize("alt_km", ALTITUDES_KM)
@pytest.mark.parametrize("axis", [0, 1, 2], ids=["radial", "along", "normal"])
def test_point_mass_error_is_second_order(alt_km, axis):
    res = nonlinear_residuals(alt_km, False)
    r0 = EARTH_RE_M + alt_km * 1e3
    v0 = np.sqrt(MU / r0)
    for dv in DVS_MPS:
        err = np.abs(res[(axis, dv)]).max(axis=1)
        bound = C_POINT_MASS * (dv / v0) ** 2 * r0 * REVS + NUMERICAL_FLOOR_M
        assert np.all(err <= bound), (dv, err, bound)
    exponent = np.log10(np.abs(res[(axis, 1.0)]).max(1) / np.abs(res[(axis, 0.1)]).max(1))
    np.testing.assert_allclose(exponent, 2.0, atol=0.05)


@pytest.mark.parametrize("alt_km", ALTITUDES_KM)
@pytest.mark.parametrize("axis", [0, 1, 2], ids=["radial", "along", "normal"])
def test_j2_error_is_first_order_in_j2_times_dv(alt_km, axis):
    """The linear model has no J2: the residual of J2-perturbed orbits (differenced against the J2
    reference) is O(J2 (Re/r0)^2 x r0 phi), i.e. exponent ~1 in dv, and stays below that bound."""
    res = nonlinear_residuals(alt_km, True)
    r0 = EARTH_RE_M + alt_km * 1e3
    v0 = np.sqrt(MU / r0)
    j2_term = EARTH_J2 * (EARTH_RE_M / r0) ** 2
    for dv in DVS_MPS:
        x = dv / v0
        err = np.abs(res[(axis, dv)]).max(axis=1)
        bound = C_J2 * j2_term * x * r0 * 2 * np.pi * REVS + C_POINT_MASS * x**2 * r0 * REVS
        assert np.all(err <= bound), (dv, err, bound)
    exponent = np.log10(np.abs(res[(axis, 1.0)]).max(1) / np.abs(res[(axis, 0.1)]).max(1))
    assert np.all((exponent > 0.7) & (exponent < 1.3)), exponent


def test_conversions_accept_batches():
    """(n, 6) inputs with per-satellite reference angles give the same rows as (6,) calls."""
    rng = np.random.default_rng(4)
    d_el = rng.normal(size=(5, 6)) * np.array([100.0, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])
    inc, u = rng.uniform(0.2, 2.5, 5), rng.uniform(0, 6.2, 5)
    batch = L.element_differences_to_cylindrical(R0, MU, d_el, inc, u, latitude="mean")
    rows = [L.element_differences_to_cylindrical(R0, MU, d_el[i], inc[i], u[i], latitude="mean")
            for i in range(5)]
    np.testing.assert_allclose(batch, rows, rtol=1e-15)
    back = L.cylindrical_to_element_differences(R0, MU, batch, inc, u, latitude="mean")
    np.testing.assert_allclose(back[2], L.cylindrical_to_element_differences(R0, MU, batch[2], inc[2], u[2],
                                                                             latitude="mean"), rtol=1e-15)
    rel = L.cylindrical_to_rtn(R0, MU, batch)
    np.testing.assert_allclose(rel[3], L.cylindrical_to_rtn(R0, MU, batch[3]), rtol=1e-15)
    r0s = R0 + np.array([0.0, 1e5, 3e5, 5e5, 7e5])
    acc = np.tile([1e-7, -2e-7, 3e-7], (5, 1))
    forced = L.constant_acceleration_response(r0s, MU, acc, [100.0, 4000.0])
    np.testing.assert_allclose(forced[4], L.constant_acceleration_response(r0s[4], MU, acc[4], [100.0, 4000.0]),
                               rtol=1e-15)
