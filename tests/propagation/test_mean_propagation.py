"""Semi-analytic mean-element propagation: secular drift, drag decay, reentry flagging.

The 30-day check integrates J2 + drag numerically (scipy DOP853) and converts the samples to mean
elements with :func:`sim.kernels.mean_elements.cartesian_to_mean`; the 1-year check (slow) does the same with the
project's numerical fleet propagator. The drag average is checked against a brute-force first-order
average built from :func:`sim.kernels.mean_elements.short_period_terms` at every node.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import iv

from sim.core.constants import DAY_S, JULIAN_YEAR_S, EarthModel
from sim.forces.atmosphere import ExponentialAtmosphere, ValladoAtmosphere
from sim.forces.gravity import acceleration_eci_mps2
from sim.kernels.elements import keplerian_to_cartesian, mean_to_true_latitude
from sim.kernels.mean_elements import cartesian_to_mean, mean_to_cartesian, short_period_terms
from sim.kernels.secular import secular_rates
from sim.propagation.mean import (
    STATUS_DECAYED,
    STATUS_NONFINITE,
    STATUS_OK,
    drag_rates,
    mean_rates,
    propagate_mean,
)
from tests.tolerances import ONE_MM

EARTH = EarthModel()
RE = EARTH.re_m
MU = EARTH.mu_m3ps2
J2 = EARTH.j2
W_E = EARTH.rotation_radps
#: Vallado table 8-4 band used by the brief: rho0 at 700 km, scale height 88.667 km.
ATM = ExponentialAtmosphere(3.614e-13, 700e3, 88667.0)
B_M2PKG = 0.022
#: Integration error of RK4 on the secular rates over 10 days (angles), rad.
RK4_ANGLE_TOL_RAD = 1e-9
#: Decay rate against King-Hele's circular formula (brief: 2 %); the model differs by ~0.6 % through
#: the J2 radial offset of the orbit, its eccentricity and the cross-track wind.
DECAY_RATE_REL = 0.02
#: 30-day decay and node drift against the numerical reference (brief: 1 % each; measured 4e-5 and
#: 2e-6), set tighter so that a lost physical term (e.g. the J2 radial offset, 0.5 %) is caught.
DECAY_30D_REL = 5e-4
NODE_30D_REL = 2e-5
#: 1-year decay and node drift of 20 satellites against the numerical fleet propagator (issue: 1 %;
#: measured 1.6e-4 and 6.5e-6; without the mean-a short-period correction the decay is off by 2e-3).
DECAY_1Y_REL = 1e-3
NODE_1Y_REL = 5e-5
#: Drag rates against the brute-force first-order average (measured <= 3e-4 for e <= 0.005; the
#: mean-a short-period correction alone is 1e-3 at 98 deg, the J2 radial offset several per cent).
OSC_AVERAGE_REL = 6e-4
#: Automatic node count against 256 nodes (target 1e-7 from the Bessel estimate; measured <= 2e-6).
NODES_REL = 1e-5
#: Default 10-day steps with dense output against 0.25-day steps over 60 days with 7-93 km of decay
#: (measured 1.2 cm, 1.4e-8, 1e-5 rad in alpha).
STEP_A_M = 5e-2
STEP_E = 5e-8
STEP_ANGLE_RAD = 5e-5
#: A quadratic fit of the piecewise-exponential table across its kinks (sim.forces.atmosphere.base).
VALLADO_FIT_REL = 5e-3


def _leo550(e=1e-4):
    return np.array([RE + 550e3, e, 0.0, np.radians(53.0), 0.3, 0.1])


def test_no_drag_drifts_equal_secular_rates():
    m0 = np.array([_leo550(1e-3), [RE + 700e3, 0.0, 2e-3, np.radians(98.2), 1.0, 2.0]])
    t = np.linspace(0.0, 10 * DAY_S, 11)
    traj = propagate_mean(m0, t, EARTH, step_s=DAY_S)
    rates = secular_rates(m0, EARTH)
    el = traj.elements
    assert np.all(traj.status == STATUS_OK)
    np.testing.assert_array_equal(el[:, :, 0], m0[:, None, 0].repeat(t.size, 1))
    np.testing.assert_array_equal(el[:, :, 3], m0[:, None, 3].repeat(t.size, 1))
    for col in (4, 5):
        np.testing.assert_allclose(el[:, :, col], m0[:, None, col] + rates[:, None, col] * t, rtol=0,
                                   atol=RK4_ANGLE_TOL_RAD)
    e0 = np.hypot(m0[:, 1], m0[:, 2])
    # RK4 shrinks a rotating vector by ~(w h)^6 / 144 per step: w h ~ 0.05 rad here, 1.7e-10 per step.
    np.testing.assert_allclose(np.hypot(el[:, :, 1], el[:, :, 2]), e0[:, None].repeat(t.size, 1), rtol=1e-8)
    argp_dot = np.array([rates[0, 2] / m0[0, 1], -rates[1, 1] / m0[1, 2]])
    argp = np.unwrap(np.arctan2(el[:, :, 2], el[:, :, 1]), axis=1)
    np.testing.assert_allclose(argp - argp[:, :1], argp_dot[:, None] * t, rtol=0, atol=1e-7)


def test_frozen_eccentricity_stays_frozen_with_j3():
    earth = EarthModel().with_zonals(3)
    a, inc = RE + 700e3, np.radians(98.2)
    ey_frozen = -earth.zonals[3] / (2 * J2) * RE / a * np.sin(inc)
    traj = propagate_mean(np.array([a, 0.0, ey_frozen, inc, 0.0, 0.0]), np.array([0.0, 30 * DAY_S]), earth)
    drift = np.hypot(traj.elements[0, -1, 1], traj.elements[0, -1, 2] - ey_frozen)
    # A non-frozen e-vector of this size would move by ~|e| * argp_dot * 30 d ~ 1e-3.
    assert drift < 1e-3 * ey_frozen


def _king_hele_f(a, inc):
    v = np.sqrt(MU / a)
    return (1.0 - W_E * a * np.cos(inc) / v) ** 2


def test_decay_rate_matches_king_hele_circular_formula():
    m0 = _leo550()
    a, inc = m0[0], m0[3]
    expected = -ATM.density_kgpm3(a - RE) * B_M2PKG * np.sqrt(MU * a) * _king_hele_f(a, inc)
    rate = mean_rates(m0, EARTH, B_M2PKG, ATM)[0]
    assert rate == pytest.approx(expected, rel=DECAY_RATE_REL)
    traj = propagate_mean(m0, np.array([0.0, 3 * DAY_S]), EARTH, B_M2PKG, ATM)
    mean_rate = (traj.elements[0, -1, 0] - m0[0]) / (3 * DAY_S)
    assert mean_rate == pytest.approx(expected, rel=DECAY_RATE_REL)


@pytest.mark.parametrize("e", [1e-3, 5e-3, 1e-2])
def test_small_eccentricity_decay_matches_king_hele_bessel_series(e):
    """Non-rotating spherical exponential atmosphere, no J2: King-Hele's series to first order in e
    (the neglected terms are O(e^2) relative)."""
    earth = replace(EarthModel(), j2=0.0, rotation_radps=0.0)
    atm = ExponentialAtmosphere(1e-12, 400e3, 60e3)
    a = RE + 500e3
    rates = drag_rates(np.array([a, e, 0.0, np.radians(60.0), 0.0, 0.0]), earth, B_M2PKG, atm)
    c = a * e / atm.scale_height_m
    rho_p = atm.density_kgpm3(a * (1 - e) - RE)
    da = -B_M2PKG * np.sqrt(MU * a) * rho_p * np.exp(-c) * (iv(0, c) + 2 * e * iv(1, c))
    de = -B_M2PKG * np.sqrt(MU / a) * rho_p * np.exp(-c) * (iv(1, c) + e / 2 * (iv(0, c) + iv(2, c)))
    assert rates[0] == pytest.approx(da, rel=2 * e * e)
    assert rates[1] == pytest.approx(de, rel=2 * e * e)
    assert rates[2] == pytest.approx(0.0, abs=1e-12 * abs(de))


def test_ellipsoid_shape_lowers_polar_density_by_the_first_order_factor():
    """Circular polar orbit, no J2 or rotation: the ellipsoid's radius re (1 - f sin^2 phi) raises the
    altitude by re f sin^2 i sin^2 u, so the density average is scaled by exp(-k/2) I0(k/2) with
    k = re f sin^2 i / H (the exact radius differs from the first-order one by O(f^2))."""
    sphere = replace(EarthModel(), j2=0.0, rotation_radps=0.0)
    ellipsoid = replace(sphere, earth_shape="ellipsoid")
    m0 = np.array([RE + 500e3, 0.0, 0.0, np.radians(90.0), 0.0, 0.0])
    ratio = drag_rates(m0, ellipsoid, B_M2PKG, ATM)[0] / drag_rates(m0, sphere, B_M2PKG, ATM)[0]
    k = RE * sphere.flattening / ATM.scale_height_m
    assert ratio == pytest.approx(np.exp(-k / 2) * iv(0, k / 2), rel=2e-3)


def _drag_reference(m0, t_eval):
    """J2 + drag: a = -1/2 rho B |v_rel| v_rel, v_rel = v - omega_E x r, h = |r| - Re (DOP853)."""

    def gravity(r):
        x, y, z = r
        r2 = x * x + y * y + z * z
        rn = np.sqrt(r2)
        k = 1.5 * J2 * MU * RE**2 / (r2 * r2 * rn)
        s = 5.0 * z * z / r2
        g = -MU / (r2 * rn)
        return np.array([x * (g + k * (s - 1.0)), y * (g + k * (s - 1.0)), z * (g + k * (s - 3.0))])

    def rhs(_t, st):
        r, v = st[:3], st[3:]
        vrel = np.array([v[0] + W_E * r[1], v[1] - W_E * r[0], v[2]])
        rho = ATM.density_kgpm3(np.sqrt(r @ r) - RE)
        acc = gravity(r) - 0.5 * rho * B_M2PKG * np.sqrt(vrel @ vrel) * vrel
        return np.concatenate([v, acc])

    x0 = mean_to_cartesian(m0, EARTH)
    # The closed-form J2 field above is the project's (checked at the initial state).
    np.testing.assert_allclose(gravity(x0[:3]), acceleration_eci_mps2(x0[:3], MU, RE, J2), rtol=1e-13)
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), x0, method="DOP853", rtol=1e-10, atol=1e-5, t_eval=t_eval)
    assert sol.success
    return cartesian_to_mean(sol.y.T, EARTH)


def test_thirty_days_against_numerical_j2_drag_integration():
    m0 = _leo550()
    span = 30 * DAY_S
    # Samples over the first and last 6 hours: the numerical mean elements are averaged there.
    t_edge = np.arange(0.0, 6 * 3600.0, 120.0)
    t_eval = np.concatenate([t_edge, span - 6 * 3600.0 + t_edge])
    num = _drag_reference(m0, t_eval)
    assert np.all(np.isfinite(num))
    half = t_edge.size
    t_mid = np.array([t_edge.mean(), span - 6 * 3600.0 + t_edge.mean()])
    a_num = np.array([num[:half, 0].mean(), num[half:, 0].mean()])
    raan = np.unwrap(num[:, 4])
    raan_num = np.array([np.polyval(np.polyfit(t_eval[:half], raan[:half], 1), t_mid[0]),
                         np.polyval(np.polyfit(t_eval[half:], raan[half:], 1), t_mid[1])])
    traj = propagate_mean(m0, t_mid, EARTH, B_M2PKG, ATM)
    el = traj.elements[0]
    decay_num, decay_sa = a_num[1] - a_num[0], el[1, 0] - el[0, 0]
    node_num, node_sa = raan_num[1] - raan_num[0], el[1, 4] - el[0, 4]
    assert decay_num < -3e3  # several km of decay
    assert decay_sa == pytest.approx(decay_num, rel=DECAY_30D_REL)
    assert node_sa == pytest.approx(node_num, rel=NODE_30D_REL)


def test_reentry_is_flagged_frozen_and_leaves_others_alone():
    low = np.array([RE + 200e3, 0.0, 0.0, np.radians(53.0), 0.0, 0.0])
    m0 = np.array([_leo550(), low])
    t = np.linspace(0.0, 20 * DAY_S, 21)
    traj = propagate_mean(m0, t, EARTH, np.array([B_M2PKG, 0.05]), ATM, floor_altitude_m=150e3)
    assert traj.status.tolist() == [STATUS_OK, STATUS_DECAYED]
    t_stop = traj.t_stop_s[1]
    assert 0 < t_stop < t[-1] and np.isnan(traj.t_stop_s[0])
    after = t > t_stop
    assert np.all(np.isnan(traj.elements[1, after])) and np.all(np.isfinite(traj.elements[1, ~after]))
    kept = traj.elements[1, ~after]
    assert np.all(kept[:, 0] * (1 - np.hypot(kept[:, 1], kept[:, 2])) - RE > 150e3)
    alone = propagate_mean(m0[0], t, EARTH, B_M2PKG, ATM)
    np.testing.assert_allclose(traj.elements[0], alone.elements[0], rtol=0, atol=ONE_MM)
    # Already below the floor at the start: flagged at t0, no output.
    start_low = propagate_mean(low, t[:2], EARTH, 0.05, ATM, floor_altitude_m=250e3)
    assert start_low.status[0] == STATUS_DECAYED and start_low.t_stop_s[0] == 0.0
    assert np.all(np.isnan(start_low.elements))


def test_nonfinite_row_is_flagged_and_single_row_input_works():
    m0 = np.array([_leo550(), np.full(6, np.nan)])
    traj = propagate_mean(m0, np.array([0.0, DAY_S]), EARTH, B_M2PKG, ATM)
    assert traj.status.tolist() == [STATUS_OK, STATUS_NONFINITE]
    assert traj.elements.shape == (2, 2, 6) and np.all(np.isnan(traj.elements[1]))
    single = propagate_mean(_leo550(), np.array([DAY_S]), EARTH, B_M2PKG, ATM)
    np.testing.assert_array_equal(single.elements[0], traj.elements[0, 1:])


def test_drag_rates_single_and_batch_agree():
    m = np.array([_leo550(1e-3), [RE + 400e3, 0.0, 1e-3, np.radians(97.0), 1.0, 2.0]])
    batch = drag_rates(m, EARTH, np.array([0.01, 0.03]), ATM)
    single = drag_rates(m[1], EARTH, 0.03, ATM)
    # Same to rounding (the node sums go through BLAS, whose blocking depends on the batch size); the
    # e-vector rate's zero component is rounding noise at 1e-15 of the other one.
    np.testing.assert_allclose(single[[0, 3, 4]], batch[1, [0, 3, 4]], rtol=1e-13)
    np.testing.assert_allclose(single[1:3], batch[1, 1:3], rtol=0, atol=1e-13 * np.abs(batch[1, 1:3]).max())
    # The co-rotating atmosphere lowers the relative speed of a prograde orbit: F < 1.
    assert abs(batch[0, 0]) < ATM.density_kgpm3(550e3) * 0.01 * np.sqrt(MU * m[0, 0])


@pytest.mark.parametrize("kwargs, field", [
    (dict(t_out_s=np.array([DAY_S, 0.0])), "t_out_s"),
    (dict(ballistic_m2pkg=np.array([-1.0])), "ballistic_m2pkg"),
    (dict(ballistic_m2pkg=np.array([0.01, 0.02])), "ballistic_m2pkg"),
    (dict(step_s=0.0), "step_s"),
    (dict(mean_nonsingular0=np.array([RE + 550e3, 0.2, 0.0, 1.0, 0.0, 0.0])), "eccentricity"),
    (dict(atmosphere=object()), "atmosphere"),
])
def test_misuse_raises_with_field(kwargs, field):
    args = dict(mean_nonsingular0=_leo550(), t_out_s=np.array([0.0, DAY_S]), earth=EARTH,
                ballistic_m2pkg=np.array([B_M2PKG]), atmosphere=ATM)
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        propagate_mean(**args)


# --- the fast paths against references -------------------------------------------------------------


def _gauss_on_orbit(osc, earth, b, atm):
    """Gauss drag rates (a, ex, ey, i, raan) on osculating (a, ex, ey, i, raan, alpha) rows, directly."""
    a, ex, ey, inc = osc[:, 0], osc[:, 1], osc[:, 2], osc[:, 3]
    u = mean_to_true_latitude(osc[:, 5], ex, ey)
    cu, su, ci, si = np.cos(u), np.sin(u), np.cos(inc), np.sin(inc)
    p = a * (1 - ex**2 - ey**2)
    h = np.sqrt(MU * p)
    r = p / (1 + ex * cu + ey * su)
    vr, vt = np.sqrt(MU / p) * (ex * su - ey * cu), h / r
    if earth.earth_shape == "ellipsoid":
        f = earth.flattening
        radius = RE * (1 - f) / np.sqrt(1 - f * (2 - f) * (1 - (si * su) ** 2))
    else:
        radius = RE
    wt, wn = vt - W_E * r * ci, W_E * r * si * cu
    k = -0.5 * atm.density_kgpm3(r - radius) * b * np.sqrt(vr**2 + wt**2 + wn**2)
    acc_r, acc_t, acc_n = k * vr, k * wt, k * wn
    return np.stack([2 * a * a / MU * (vr * acc_r + vt * acc_t),
                     (p * su * acc_r + ((p + r) * cu + r * ex) * acc_t + r * ey * su * ci / si * acc_n) / h,
                     (-p * cu * acc_r + ((p + r) * su + r * ey) * acc_t - r * ex * su * ci / si * acc_n) / h,
                     r * cu * acc_n / h, r * su * acc_n / (h * si)], axis=1)


def _brute_force_drag_rates(m, earth, b, atm, n_nodes=64):
    """First-order average over 64 nodes uniform in mean alpha (time): every J2 short-period term at each
    node, and for a the short-period Jacobian, ``da_m/dt = <da/dt - d delta_a/dm . dm/dt>`` (central
    differences)."""
    j2_only = replace(earth, zonals={})
    nodes = np.repeat(m[None, :], n_nodes, axis=0)
    nodes[:, 5] = m[5] + 2 * np.pi * np.arange(n_nodes) / n_nodes
    rates = _gauss_on_orbit(nodes + short_period_terms(nodes, j2_only), earth, b, atm)
    jac = np.empty((n_nodes, 5))
    for j, step in enumerate([1.0, 1e-7, 1e-7, 1e-7, 1e-7]):
        up, down = nodes.copy(), nodes.copy()
        up[:, j] += step
        down[:, j] -= step
        jac[:, j] = (short_period_terms(up, j2_only)[:, 0] - short_period_terms(down, j2_only)[:, 0]) / (2 * step)
    out = rates.mean(axis=0)
    out[0] = (rates[:, 0] - (jac * rates).sum(axis=1)).mean()
    return out


@pytest.mark.parametrize("shape", ["sphere", "ellipsoid"])
def test_drag_average_matches_brute_force_first_order_average(shape):
    earth = replace(EARTH, earth_shape=shape)
    atm = ExponentialAtmosphere(6.967e-13, 500e3, 63822.0)
    rng = np.random.default_rng(4)
    for _ in range(8):
        e, argp = rng.uniform(0.0, 5e-3), rng.uniform(0, 2 * np.pi)
        m = np.array([RE + rng.uniform(400e3, 700e3), e * np.cos(argp), e * np.sin(argp),
                      np.radians(rng.uniform(30.0, 110.0)), 0.3, rng.uniform(0, 2 * np.pi)])
        ref = _brute_force_drag_rates(m, earth, B_M2PKG, atm)
        fast = drag_rates(m, earth, B_M2PKG, atm)
        assert fast[0] == pytest.approx(ref[0], rel=OSC_AVERAGE_REL)
        assert np.hypot(*(fast[1:3] - ref[1:3])) < OSC_AVERAGE_REL * abs(ref[0]) / m[0]


@pytest.mark.parametrize("e, scale_height_m, shape", [(0.0, 63822.0, "sphere"), (2e-3, 63822.0, "ellipsoid"),
                                                      (0.02, 30e3, "sphere"), (0.08, 60e3, "ellipsoid"),
                                                      (1e-3, 8e3, "ellipsoid")])
def test_automatic_node_count_is_converged(e, scale_height_m, shape):
    earth = replace(EARTH, earth_shape=shape)
    atm = ExponentialAtmosphere(1e-12, 400e3, scale_height_m)
    m = np.array([[RE + 500e3, e * np.cos(a), e * np.sin(a), np.radians(i), 0.0, 0.0]
                  for a, i in ((0.3, 53.0), (2.0, 97.0), (4.0, 30.0))])
    auto, many = drag_rates(m, earth, B_M2PKG, atm), drag_rates(m, earth, B_M2PKG, atm, n_nodes=256)
    np.testing.assert_allclose(auto[:, 0], many[:, 0], rtol=NODES_REL)
    assert np.all(np.hypot(*(auto[:, 1:3] - many[:, 1:3]).T) < NODES_REL * np.abs(many[:, 0]) / m[:, 0])


def test_large_steps_rotate_the_eccentricity_vector_exactly():
    """No drag: a and i are constant and e only turns, so 60-day steps with daily dense output must give
    the secular solution (the rotation is integrated exactly in the step's rotating frame)."""
    m0 = np.array([_leo550(2e-3), [RE + 700e3, 0.0, 1e-3, np.radians(40.0), 1.0, 2.0]])
    t = np.linspace(0.0, 120 * DAY_S, 121)
    el = propagate_mean(m0, t, EARTH, step_s=60 * DAY_S).elements
    rates = secular_rates(m0, EARTH)
    argp_dot = np.array([rates[0, 2] / m0[0, 1], -rates[1, 1] / m0[1, 2]])
    argp = np.unwrap(np.arctan2(el[:, :, 2], el[:, :, 1]), axis=1)
    np.testing.assert_allclose(argp - argp[:, :1], argp_dot[:, None] * t, rtol=0, atol=1e-9)
    e0 = np.hypot(m0[:, 1], m0[:, 2])[:, None]
    np.testing.assert_allclose(np.hypot(el[:, :, 1], el[:, :, 2]), np.broadcast_to(e0, (2, t.size)), rtol=1e-12)
    for col in (4, 5):
        np.testing.assert_allclose(el[:, :, col], m0[:, None, col] + rates[:, None, col] * t, rtol=0, atol=1e-8)


def test_default_steps_with_dense_output_match_short_steps():
    rng = np.random.default_rng(9)
    e, argp = rng.uniform(0, 2e-3, 6), rng.uniform(0, 2 * np.pi, 6)
    m0 = np.stack([RE + rng.uniform(400e3, 600e3, 6), e * np.cos(argp), e * np.sin(argp),
                   np.radians(rng.uniform(40, 98, 6)), rng.uniform(0, 6, 6), rng.uniform(0, 6, 6)], axis=1)
    t = np.sort(np.concatenate([np.linspace(0.0, 60 * DAY_S, 61), rng.uniform(0, 60 * DAY_S, 7)]))
    coarse = propagate_mean(m0, t, EARTH, B_M2PKG, ATM).elements
    fine = propagate_mean(m0, t, EARTH, B_M2PKG, ATM, step_s=0.25 * DAY_S).elements
    assert np.all(fine[:, -1, 0] - m0[:, 0] < -5e3)  # kilometres of decay; the lowest one sub-steps
    np.testing.assert_allclose(coarse[..., 0], fine[..., 0], rtol=0, atol=STEP_A_M)
    np.testing.assert_allclose(coarse[..., 1:3], fine[..., 1:3], rtol=0, atol=STEP_E)
    np.testing.assert_allclose(coarse[..., 3:], fine[..., 3:], rtol=0, atol=STEP_ANGLE_RAD)


class _DensityOnly:
    """An atmosphere without ``local_fit``: the propagator must call ``density_kgpm3`` directly."""

    name = "density-only"

    def __init__(self, atm):
        self.atm = atm

    def density_kgpm3(self, altitude_m, t_s=0.0):
        return self.atm.density_kgpm3(altitude_m, t_s)


@pytest.mark.parametrize("atm, rel", [(ATM, 1e-12), (ValladoAtmosphere(), VALLADO_FIT_REL)])
def test_local_fit_path_matches_direct_density(atm, rel):
    """Exponential: the fit is exact. Vallado table: satellites decaying through several bands refit as
    they leave their fit's range, and agree with direct evaluation to the fit's accuracy."""
    m0 = np.array([[RE + h, 1e-3, 0.0, np.radians(i), 0.0, 0.0] for h, i in ((350e3, 97.0), (450e3, 70.0),
                                                                         (600e3, 40.0))])
    t = np.linspace(0.0, 30 * DAY_S, 7)
    fit, direct = propagate_mean(m0, t, EARTH, 0.02, atm), propagate_mean(m0, t, EARTH, 0.02, _DensityOnly(atm))
    decay_fit, decay_direct = fit.elements[:, -1, 0] - m0[:, 0], direct.elements[:, -1, 0] - m0[:, 0]
    assert decay_direct[0] < -20e3  # crosses several of the table's bands
    np.testing.assert_allclose(decay_fit, decay_direct, rtol=rel)


class _DailyExponential:
    """A time-dependent exponential atmosphere: its density changes at each midnight (27-day cycle), and its
    exact local fit expires then, like a model driven by daily solar-activity data."""

    name = "daily-exponential"

    def __init__(self, base):
        self.base = base

    @staticmethod
    def _scale(t_s):
        return 1.0 + 0.3 * np.sin(2 * np.pi * np.floor(t_s / DAY_S) / 27.0)

    def density_kgpm3(self, altitude_m, t_s=0.0):
        return self.base.density_kgpm3(altitude_m) * self._scale(t_s)

    def local_fit(self, h_lo_m, h_hi_m, t_s=0.0):
        fit = self.base.local_fit(h_lo_m, h_hi_m)
        return replace(fit, c0=fit.c0 + np.log(self._scale(t_s)), valid_until_s=(np.floor(t_s / DAY_S) + 1) * DAY_S)


def test_time_dependent_density_refits_at_stage_times_with_daily_default_steps():
    atm = _DailyExponential(ATM)
    m0 = np.array([[RE + h, 1e-3, 0.0, np.radians(i), 0.0, 0.0] for h, i in ((400e3, 97.0), (500e3, 53.0),
                                                                         (600e3, 40.0))])
    t = np.linspace(0.0, 20 * DAY_S, 41)
    default = propagate_mean(m0, t, EARTH, B_M2PKG, atm, n_nodes=12)
    daily = propagate_mean(m0, t, EARTH, B_M2PKG, atm, step_s=DAY_S, n_nodes=12)
    np.testing.assert_array_equal(default.elements, daily.elements)
    direct = propagate_mean(m0, t, EARTH, B_M2PKG, _DensityOnly(atm), step_s=DAY_S, n_nodes=12)
    np.testing.assert_allclose(daily.elements[..., 0], direct.elements[..., 0], rtol=0, atol=ONE_MM)
    np.testing.assert_allclose(daily.elements[..., 1:], direct.elements[..., 1:], rtol=0, atol=1e-10)
    # A static model with the same mean density takes 10-day steps and differs by the density cycle.
    static = propagate_mean(m0, t, EARTH, B_M2PKG, ATM, n_nodes=12)
    assert np.all(np.abs(static.elements[:, -1, 0] - daily.elements[:, -1, 0]) > 1.0)


@pytest.mark.slow
def test_one_year_of_twenty_satellites_against_numerical_fleet_propagator():
    """The issue's acceptance on a subset of the benchmark fleet: 1-year mean-a decay and unwrapped node
    drift of the numerical J2 + drag run (converted to mean elements daily) within 1 %."""
    from sim.propagation.fleet import ForceModel, propagate_states

    atm = ExponentialAtmosphere(6.967e-13, 500e3, 63822.0)
    rng = np.random.default_rng(5)
    n = 20
    kep = np.stack([RE + rng.uniform(500e3, 600e3, n), np.full(n, 1e-3), np.radians(rng.uniform(40, 98, n)),
                    rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)],
                   axis=1)
    s0 = keplerian_to_cartesian(kep, MU)
    t = np.linspace(0.0, JULIAN_YEAR_S, 366)
    num = propagate_states(ForceModel(EARTH, atm), s0, t, 100.0, 100.0 * B_M2PKG)
    m_num = cartesian_to_mean(num.state_eci.reshape(-1, 6), EARTH).reshape(n, t.size, 6)
    traj = propagate_mean(m_num[:, 0], t, EARTH, B_M2PKG, atm)
    assert np.all(traj.status == STATUS_OK) and np.all(np.isfinite(m_num))
    decay_num, decay_mean = m_num[:, -1, 0] - m_num[:, 0, 0], traj.elements[:, -1, 0] - traj.elements[:, 0, 0]
    node_num = np.unwrap(m_num[:, :, 4], axis=1)[:, -1] - m_num[:, 0, 4]
    node_mean = traj.elements[:, -1, 4] - traj.elements[:, 0, 4]
    assert np.all(decay_num < -5e3)
    np.testing.assert_allclose(decay_mean, decay_num, rtol=DECAY_1Y_REL)
    np.testing.assert_allclose(node_mean, node_num, rtol=NODE_1Y_REL)


# --- third bodies and SRP ----------------------------------------------------------------------------------

EPOCH = np.datetime64("2026-03-01T00:00:00", "ns")
#: Default steps (1 day with the Moon) against 0.1-day steps over 60 days with Sun + Moon + SRP and drag
#: (measured 1.3 m along-track, 2e-9 in e, 5e-9 rad in i and raan).
LUNISOLAR_STEP_ALONG_M = 5.0
LUNISOLAR_STEP_E = 1e-8
LUNISOLAR_STEP_ANGLE_RAD = 3e-8


@pytest.mark.parametrize("kwargs, field", [
    (dict(third_body=["mars"]), "third_body"),
    (dict(third_body="sun"), "third_body"),
    (dict(third_body=("moon",), epoch=None), "epoch"),
    (dict(cr_area_over_mass_m2pkg=0.02, epoch=None), "epoch"),
    (dict(cr_area_over_mass_m2pkg=-0.02), "cr_area_over_mass_m2pkg"),
    (dict(cr_area_over_mass_m2pkg=np.array([0.01, 0.02])), "cr_area_over_mass_m2pkg"),
])
def test_third_body_and_srp_misuse_raises_with_field(kwargs, field):
    args = dict(mean_nonsingular0=_leo550(), t_out_s=np.array([0.0, DAY_S]), earth=EARTH, epoch=EPOCH)
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        propagate_mean(**args)


def test_zero_srp_coefficient_is_the_default_path():
    m0 = np.array([_leo550(1e-3), [RE + 700e3, 0.0, 2e-3, np.radians(98.2), 1.0, 2.0]])
    t = np.linspace(0.0, 30 * DAY_S, 7)
    default = propagate_mean(m0, t, EARTH, B_M2PKG, ATM)
    off = propagate_mean(m0, t, EARTH, B_M2PKG, ATM, epoch=EPOCH, cr_area_over_mass_m2pkg=np.zeros(2))
    np.testing.assert_array_equal(off.elements, default.elements)


def test_default_steps_with_sun_moon_and_srp_match_short_steps():
    """The Lawson frame with the lunisolar and SRP rates added: default (1-day) steps against 0.1-day steps."""
    m0 = np.array([[RE + 700e3, 1e-3, 0.0, np.radians(98.19), 1.0, 0.0],
                   [RE + 550e3, 0.0, 1e-3, np.radians(53.0), 0.3, 1.0]])
    t = np.linspace(0.0, 60 * DAY_S, 31)
    kw = dict(third_body=("sun", "moon"), epoch=EPOCH, cr_area_over_mass_m2pkg=0.02)
    coarse = propagate_mean(m0, t, EARTH, B_M2PKG, ATM, **kw).elements
    fine = propagate_mean(m0, t, EARTH, B_M2PKG, ATM, step_s=0.1 * DAY_S, **kw).elements
    plain = propagate_mean(m0, t, EARTH, B_M2PKG, ATM).elements
    effect = fine - plain
    assert np.abs(effect[..., 3]).max() > 1e-5 and np.abs(effect[..., 4]).max() > 1e-4  # the terms are there
    along = (coarse[..., 5] - fine[..., 5] + np.cos(m0[:, None, 3]) * (coarse[..., 4] - fine[..., 4])) * m0[:, None, 0]
    assert np.abs(along).max() < LUNISOLAR_STEP_ALONG_M
    np.testing.assert_allclose(coarse[..., 1:3], fine[..., 1:3], rtol=0, atol=LUNISOLAR_STEP_E)
    np.testing.assert_allclose(coarse[..., 3:5], fine[..., 3:5], rtol=0, atol=LUNISOLAR_STEP_ANGLE_RAD)


def test_osculating_a_offset_is_the_sum_of_the_tide_and_srp():
    from sim.forces.third_body import position_m
    from sim.propagation.averaged_srp import srp_a_offset_m
    from sim.propagation.averaged_third_body import tidal_a_offset_m
    from sim.propagation.mean import osculating_a_offset_m

    m = np.array([_leo550(1e-3), [RE + 700e3, 0.0, 2e-3, np.radians(98.2), 1.0, 2.0]])
    r = mean_to_cartesian(m, EARTH)[:, :3]
    t_s = 3 * DAY_S
    got = osculating_a_offset_m(r, m, t_s, EARTH, ("sun", "moon"), EPOCH, 0.02)
    pos = {b: position_m(b, EPOCH, t_s) for b in ("sun", "moon")}
    parts = tidal_a_offset_m(r, m, pos, EARTH) + srp_a_offset_m(m, pos["sun"], 0.02, EARTH)
    np.testing.assert_allclose(got, parts, rtol=1e-12)
    assert np.all(np.abs(got) < 3.0) and np.any(np.abs(got) > 0.05)  # metre-level, as the docstring says
    np.testing.assert_array_equal(osculating_a_offset_m(r, m, t_s, EARTH), np.zeros(2))
