"""Tests of Veselovskiy's plane-rotation planner (policies.plane_rotation.policy*).

Evidence, kernel by kernel: (1) the variable-mass thrust law integrates to the rocket equation and to the
mass the numerical propagator burns; (2) the gamma variables satisfy eqs. 2.10-2.15 and the plane equations
reproduce a numerically propagated normal burn; (3) the analytic J2 free flight (eq. 3.41, App. 3.7) agrees
with the model ODE and with J2 numerical propagation to O(eps1^2), while the central-field solution is off
by O(eps1); (4) the cut-off is a sign-changing root of the functional, located to ~1e-9 s; (5) the second
approximation centres the first burn's impulse (eq. 2.21); (6) the mean-element time relation predicts the
encounter time far better than eq. 3.47; (7) the policy wrapper plans once through the registry.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from policies.plane_rotation import model as M
from policies.plane_rotation.planner import (
    PlanError,
    PlannerOptions,
    RevisitProblem,
    _Planner,
    impulsive_optimum,
    plan_revisit,
)
from policies.plane_rotation.policy import FiniteBurn, PlaneRotationPolicy
from policies.plane_rotation.time import LinearTime, MeanElementTime
from sim.core.constants import EARTH_J2, EARTH_MU_M3PS2, EARTH_RE_M, EARTH_ROTATION_RADPS, G0_MPS2, EarthModel
from sim.kernels.elements import cartesian_to_keplerian, nonsingular_to_cartesian
from sim.propagation.fleet import ConstantThrust, ForceModel, propagate_states
from tests.tolerances import ONE_KM

MU = EARTH_MU_M3PS2
R0 = EARTH_RE_M + 300e3
EPS1 = M.EPS_PER_J2 * EARTH_J2 * (EARTH_RE_M / R0) ** 2
ONE_MPS = 1.0
ONE_GRAM = 1e-3


def circular_state(i_deg: float, raan_deg: float = 0.0, u_deg: float = 0.0, r_m: float = R0) -> np.ndarray:
    return nonsingular_to_cartesian(np.array([r_m, 0.0, 0.0, np.radians(i_deg), np.radians(raan_deg),
                                              np.radians(u_deg)]), MU)


def problem(**kw) -> RevisitProblem:
    base = dict(state_eci=circular_state(65.0, r_m=EARTH_RE_M + 200e3), t0_s=0.0, mass_kg=2000.0,
                thrust_n=20000.0, isp_s=320.0, target_lat_rad=np.radians(40.0),
                target_lon_rad=np.radians(-10.0), revolutions=1, mu_m3ps2=MU, re_m=EARTH_RE_M, j2=EARTH_J2,
                earth_rotation_radps=EARTH_ROTATION_RADPS)
    base.update(kw)
    return RevisitProblem(**base)


# -- (1) variable-mass thrust -------------------------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(thrust=st.floats(1.0, 5e4), mass=st.floats(10.0, 1e4), isp=st.floats(50.0, 5000.0),
       frac=st.floats(0.0, 0.95))
def test_impulse_is_the_rocket_equation(thrust, mass, isp, frac):
    mdot = thrust / (isp * G0_MPS2)
    tau = frac * mass / mdot
    k0, b = thrust / mass, mdot / mass
    dv = float(M.burn_impulse_mps(k0, b, tau))
    m1 = mass - mdot * tau
    assert dv == pytest.approx(isp * G0_MPS2 * -np.log1p(-frac), rel=1e-12, abs=1e-12)      # Isp g0 ln(m0/m1)
    assert dv == pytest.approx(isp * G0_MPS2 * np.log(mass / m1), rel=1e-6, abs=1e-9)
    assert float(M.impulse_time_s(dv, k0, b)) == pytest.approx(tau, rel=1e-9, abs=1e-9)
    # k0 / (1 - B tau) is F over the remaining mass
    assert float(M.thrust_acceleration_mps2(k0, b, tau)) == pytest.approx(thrust / m1, rel=1e-12)


def test_constant_thrust_limit_of_eq_2_22():
    """Eq. 2.24: as B -> 0 the half-impulse time tends to P0 / (2 k0)."""
    k0, p0 = 3.0, 400.0
    assert float(M.impulse_time_s(p0 / 2, k0, 1e-12)) == pytest.approx(p0 / (2 * k0), rel=1e-9)
    assert float(M.impulse_time_s(p0 / 2, k0, 0.0)) == p0 / (2 * k0)
    assert float(M.burn_impulse_mps(k0, 0.0, 10.0)) == 30.0


def test_burn_clock_and_tank_limit():
    assert np.allclose(M.burn_clock_s([0.0, 5.0, 20.0], 2.0, 12.0), [0.0, 3.0, 10.0])
    with pytest.raises(ValueError, match="tau_s"):
        M.thrust_acceleration_mps2(1.0, 0.01, 100.0)


def test_mass_model_matches_the_propagator():
    """The propagator's mass flow F/(Isp g0) is the law behind k = k0 / (1 - B tau)."""
    force = ForceModel(EarthModel(), None)
    thrust, isp, m0, tau = 5000.0, 300.0, 1500.0, np.array([0.0, 30.0, 90.0])
    tr = propagate_states(force, circular_state(50.0)[None], tau, mass_kg=m0,
                          thrust=ConstantThrust(isp, thrust_rtn_n=np.array([[0.0, 0.0, thrust]])))
    b = thrust / (isp * G0_MPS2) / m0
    assert np.allclose(tr.mass_kg[0], m0 * (1 - b * tau), rtol=0, atol=ONE_GRAM)


# -- (2) gamma variables and plane equations ----------------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(i=st.floats(1.0, 179.0), raan=st.floats(0.0, 359.0), u=st.floats(0.0, 359.0))
def test_gamma_relations(i, raan, u):
    s = circular_state(i, raan, u)
    ps = M.plane_state_from_eci(s)
    g1, g2, g3 = ps[:3]
    assert g1 * g1 + g2 * g2 + g3 * g3 == pytest.approx(1.0, abs=1e-14)          # eq. 2.10
    r = s[:3] / np.linalg.norm(s[:3])
    assert g1 == pytest.approx(r[2], abs=1e-14)                                   # eq. 2.12: sin(latitude)
    assert g3 == pytest.approx(np.cos(np.radians(i)), abs=1e-12)
    ra = np.arctan2(r[1], r[0])
    lam = ps[3] + np.arctan2(g1 * g3, g2)                                         # eq. 2.15
    assert float(M.wrap_pi(lam - ra)) == pytest.approx(0.0, abs=1e-11)
    basis = M.basis_from_plane_state(ps)
    assert np.allclose(basis[0], r, atol=1e-12)


def test_plane_equations_reproduce_a_numerical_normal_burn():
    """Central field: a 200 s variable-mass burn along r x v, integrated as eq. 2.1/App. 1 and by heyoka."""
    earth = EarthModel(j2=0.0)
    s0 = circular_state(60.0, 30.0, 10.0)
    thrust, isp, m0, tau = 8000.0, 300.0, 1200.0, 200.0
    tr = propagate_states(ForceModel(earth, None), s0[None], np.array([0.0, tau]), mass_kg=m0,
                          thrust=ConstantThrust(isp, thrust_rtn_n=np.array([[0.0, 0.0, thrust]])))
    k0, b = thrust / m0, thrust / (isp * G0_MPS2) / m0
    nu0 = np.sqrt(MU / R0**3)

    def rhs(t, y):
        return nu0 * M.plane_rhs(y, float(M.thrust_acceleration_mps2(k0, b, t)) / (nu0**2 * R0), 0.0)

    y = solve_ivp(rhs, (0, tau), M.plane_state_from_eci(s0), method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    ps_num = M.plane_state_from_eci(tr.state_eci[0, -1])
    assert np.allclose(y[:4], ps_num[:4], atol=1e-8)
    assert np.linalg.norm(tr.state_eci[0, -1, :3]) == pytest.approx(R0, abs=ONE_KM * 1e-3)  # stays circular


def test_impulsive_rotation_is_the_short_burn_limit():
    ps = M.plane_state_from_eci(circular_state(70.0, 10.0, 40.0))
    delta, arc = 0.05, 1e-8          # the whole rotation over a vanishing arc of orbit
    y = solve_ivp(lambda t, y: M.plane_rhs(y, delta / arc, 0.0), (0, arc), ps, method="DOP853", rtol=1e-12,
                  atol=1e-15).y[:, -1]
    rot = M.rotate_plane(ps, delta)
    assert np.allclose(rot[:4], y[:4], atol=1e-7)


# -- (3) analytic J2 free flight ----------------------------------------------------------------------

def _model_free_flight(ps0, eps1, dv):
    sol = solve_ivp(lambda t, y: M.plane_rhs(y, 0.0, eps1), (0, dv[-1]), ps0, t_eval=dv, method="DOP853",
                    rtol=1e-12, atol=1e-14)
    return sol.y.T


@pytest.mark.parametrize("i_deg", [30.0, 65.0, 97.8, 140.0])
def test_free_flight_is_second_order_in_eps1(i_deg):
    """Eq. 3.41 + App. 3.7 against the ODE (3.9): error <= 1.24 eps1^2 over a quarter turn (section 11)."""
    ps0 = M.plane_state_from_eci(circular_state(i_deg, 20.0, 35.0))
    dv = np.linspace(0, np.pi / 2, 50)
    err = {}
    for eps1 in (EPS1, 2 * EPS1):
        ref = _model_free_flight(ps0, eps1, dv)
        ana = M.free_flight(ps0, eps1, dv)
        err[eps1] = np.max(np.abs(ana[:, :4] - ref[:, :4]))
        assert err[eps1] <= 1.24 * eps1**2
        assert np.max(np.abs(ana[:, 4] - ref[:, 4])) <= 2.0 * eps1**2               # argument of latitude
    assert err[2 * EPS1] > 2.0 * err[EPS1]                                            # quadratic, not linear
    central = M.free_flight(ps0, 0.0, dv)
    assert np.max(np.abs(central[:, :4] - _model_free_flight(ps0, EPS1, dv)[:, :4])) > 0.1 * EPS1


def test_free_flight_against_numerical_j2_propagation():
    """Eq. 3.41 against heyoka with J2 over a quarter turn, in the variable v = int |h| / r^2 dt."""
    s0 = circular_state(65.0, 40.0, 20.0)
    t = np.linspace(0.0, 0.25 * 2 * np.pi / np.sqrt(MU / R0**3), 1400)
    st_ = propagate_states(ForceModel(EarthModel(), None), s0[None], t).state_eci[0]
    h = np.linalg.norm(np.cross(st_[:, :3], st_[:, 3:]), axis=1)
    rate = h / np.einsum("ij,ij->i", st_[:, :3], st_[:, :3])
    v = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    num = M.plane_state_from_eci(st_)
    ps0 = num[0]
    eps1 = M.EPS_PER_J2 * EARTH_J2 * (EARTH_RE_M / np.linalg.norm(s0[:3])) ** 2
    ana = M.free_flight(ps0, eps1, v)
    err = np.max(np.abs(ana[:, :3] - num[:, :3]))
    err_node = np.max(np.abs(M.wrap_pi(ana[:, 3] - num[:, 3])))
    assert err < 3 * eps1**2 and err_node < 3 * eps1**2
    cen = M.free_flight(ps0, 0.0, v)
    assert np.max(np.abs(M.wrap_pi(cen[:, 3] - num[:, 3]))) > 100 * err_node        # node regression matters


def test_node_increment_starts_at_zero_and_has_the_printed_rate():
    ps0 = M.plane_state_from_eci(circular_state(50.0, 0.0, 80.0))
    k0, m0, l0 = M.free_flight_constants(ps0, EPS1)
    assert float(M.node_increment_rad(0.0, EPS1, k0, m0, l0)) == 0.0
    d = 1e-6
    rate = float(M.node_increment_rad(d, EPS1, k0, m0, l0)) / d
    assert rate == pytest.approx(-2 * EPS1 * np.sqrt(1 - m0**2) * np.sin(l0) ** 2, rel=1e-4)   # App. 3.6


def test_b_point_on_the_ellipse_is_at_the_target_latitude():
    ps = M.plane_state_from_eci(circular_state(51.6, 0.0, 0.0))
    g1z = np.sin(np.radians(-45.0))
    exact = M.predict_encounter(ps, EPS1, g1z, 1, 5.0)
    printed = M.predict_encounter(ps, EPS1, g1z, 1, 5.0, on_ellipse=False)
    assert exact["gamma1_b"] == pytest.approx(g1z, abs=1e-14)
    assert EPS1**2 < abs(printed["gamma1_b"] - g1z) < EPS1
    # with eps1 = 0 both are Appendix 1: dv_y = u_B - u, lambda_B = raan + atan(g1z g3 / g2B)
    c = M.predict_encounter(ps, 0.0, g1z, 1, 5.0)
    g2b = np.sqrt(1 - g1z**2 - ps[2] ** 2)
    assert c["dv_y"] == pytest.approx(np.arctan2(g1z, g2b) + 2 * np.pi - ps[4], abs=1e-12)
    assert c["lambda_s"] == pytest.approx(ps[3] + np.arctan2(g1z * ps[2], g2b), abs=1e-12)


# -- (4) the cut-off functional and its root ---------------------------------------------------------

def test_cutoff_is_a_sign_changing_root_of_the_functional():
    prob = problem()
    plan = plan_revisit(prob, PlannerOptions(field="j2", approximation=1))
    pl = _Planner(prob, PlannerOptions(field="j2"))
    pl.set_pass(plan.branch)
    t_on = plan.t_on_s
    time = pl.time

    def rhs(t, y):
        rate = time.rate(t)
        k = plan.thrust_sign * pl.k0 / (1 - pl.b * (t - t_on)) / (rate**2 * time.radius_m(t))
        return rate * M.plane_rhs(y, k, pl.eps1)

    sol = solve_ivp(rhs, (t_on, plan.t_off_s + 1.0), pl.coast_state(t_on), method="DOP853", rtol=1e-12,
                    atol=1e-14, dense_output=True)
    j = [pl.functional(sol.sol(t), t)[0] for t in (plan.t_off_s - 1e-3, plan.t_off_s, plan.t_off_s + 1e-3)]
    assert j[0] * j[2] < 0
    assert abs(j[1]) < 1e-3 * abs(j[0] - j[2])          # root within ~1e-6 s of the located cut-off
    j_on = pl.functional(pl.coast_state(t_on), t_on)[0]
    assert abs(j_on) > 1e-3                              # the burn was needed


def test_central_planner_is_exact_in_a_central_field():
    """With J2 = 0 the central algorithm is exact: flown numerically, the miss is metres."""
    prob = problem(j2=0.0)
    plan = plan_revisit(prob, PlannerOptions(field="central", approximation=2))
    earth = EarthModel(j2=0.0)
    force = ForceModel(earth, None)
    s_on = propagate_states(force, prob.state_eci[None], np.array([0.0, plan.t_on_s])).state_eci[:, -1]
    tr = propagate_states(force, s_on, np.array([0.0, plan.burn_s]), mass_kg=prob.mass_kg,
                          thrust=ConstantThrust(prob.isp_s, thrust_rtn_n=np.array([[0, 0, plan.thrust_sign *
                                                                                      prob.thrust_n]])))
    dt = plan.t_encounter_s - plan.t_off_s
    r = propagate_states(force, tr.state_eci[:, -1], np.array([0.0, dt])).state_eci[0, -1, :3]
    theta = EARTH_ROTATION_RADPS * plan.t_encounter_s
    lat, lon = np.arcsin(r[2] / np.linalg.norm(r)), np.arctan2(r[1], r[0]) - theta
    phi, lam = prob.target_lat_rad, prob.target_lon_rad
    target = np.array([np.cos(phi) * np.cos(lam), np.cos(phi) * np.sin(lam), np.sin(phi)])
    sat = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    assert EARTH_RE_M * np.arccos(np.clip(sat @ target, -1, 1)) < 0.02 * ONE_KM
    assert tr.mass_kg[0, -1] == pytest.approx(prob.mass_kg - plan.propellant_kg, abs=ONE_GRAM)


# -- (5) switch-on approximations --------------------------------------------------------------------

def test_second_switch_on_centres_the_impulse():
    k0, b, t_on1, t_off1 = 2.0, 4e-3, 1000.0, 1150.0
    t_on2 = M.second_switch_on_s(t_on1, t_off1, k0, b)
    p0 = float(M.burn_impulse_mps(k0, b, t_off1 - t_on1))
    assert float(M.burn_impulse_mps(k0, b, t_on1 - t_on2)) == pytest.approx(p0 / 2, rel=1e-12)   # eq. 2.21
    assert M.second_switch_on_s(t_on1, t_off1, k0, b, variable_mass=False) == 925.0                 # eq. 2.26
    assert t_on1 - t_on2 > 75.0          # a falling mass: the first half of the impulse takes longer


def test_second_approximation_saves_propellant_on_long_burns():
    prob = problem(state_eci=circular_state(65.0, r_m=EARTH_RE_M + 300e3), thrust_n=900.0,
                   target_lon_rad=np.radians(0.31), pass_kind="ascending")
    p1 = plan_revisit(prob, PlannerOptions(approximation=1))
    p2 = plan_revisit(prob, PlannerOptions(approximation=2))
    assert p2.t_on_s < p1.t_on_s == p2.t_on1_s
    assert p2.burn_s < p1.burn_s and p2.propellant_kg < 0.95 * p1.propellant_kg
    assert p2.dv_mps > p2.impulsive_dv_mps


def test_infeasible_and_bad_input():
    with pytest.raises(PlanError, match="thrust_n"):
        plan_revisit(problem(thrust_n=50.0, target_lon_rad=np.radians(-20.0)))
    with pytest.raises(PlanError, match="target_lat"):
        plan_revisit(problem(target_lat_rad=np.radians(70.0)))
    with pytest.raises(ValueError, match="revolutions"):
        problem(revolutions=0)
    with pytest.raises(ValueError, match="field"):
        PlannerOptions(field="j3")


# -- (6) time relation -------------------------------------------------------------------------------

def test_mean_time_relation_beats_eq_3_47():
    s0 = circular_state(51.6, 0.0, 0.0)
    earth = EarthModel()
    t = np.linspace(0.0, 6000.0, 3001)
    st_ = propagate_states(ForceModel(earth, None), s0[None], t).state_eci[0]
    h = np.linalg.norm(np.cross(st_[:, :3], st_[:, 3:]), axis=1)
    rate = h / np.einsum("ij,ij->i", st_[:, :3], st_[:, :3])
    v = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    mean = MeanElementTime(s0, 0.0, 6500.0, earth)
    lin = LinearTime(0.0, rate[0], R0)
    err_mean = np.max(np.abs(mean.v(t) - v))
    err_lin = np.max(np.abs(lin.v(t) - v))
    assert err_mean < 2e-5 and err_lin > 50 * err_mean
    assert mean.arc_time(100.0, 1.0) == pytest.approx(float(np.interp(v[50] + 1.0, v, t)) - 100.0, abs=0.05)


def test_impulsive_optimum_is_a_minimum():
    prob = problem()
    imp = impulsive_optimum(prob)
    pl = _Planner(prob, PlannerOptions())
    pl.set_pass(imp.branch)
    for dt in (-60.0, 60.0):
        assert pl.impulsive_dv_mps(imp.t_s + dt) > imp.dv_mps
    assert abs(imp.t_s - imp.t_lead_s) < 0.05 * 2 * np.pi / np.sqrt(MU / R0**3)
    speed = np.sqrt(MU / (EARTH_RE_M + 200e3))
    assert imp.dv_mps == pytest.approx(2 * speed * abs(np.sin(imp.delta_rad / 2)), rel=1e-3)


# -- (7) policy wrapper ------------------------------------------------------------------------------

def test_policy_plans_once_through_the_registry():
    from policies.base import make_policy

    pol = make_policy("plane_rotation", {"target_lat_deg": 40.0, "target_lon_deg": -10.0, "isp_s": 320.0},
                      context=None)
    assert isinstance(pol, PlaneRotationPolicy) and pol.config.field == "j2"
    s = circular_state(65.0, r_m=EARTH_RE_M + 200e3)
    view = types.SimpleNamespace(t_s=0.0, ids=("a", "b", "c"), state_eci=np.stack([s, s, s]),
                                 mass_kg=np.full(3, 2000.0), thrust_n=np.array([20000.0, 20000.0, 10.0]),
                                 isp_s=np.full(3, 300.0), earth=EarthModel(),
                                 active=np.array([True, False, True]))
    burns = pol.plan(view)
    assert [b.sat_id for b in burns] == ["a"]            # b inactive, c too weak to meet the target
    b = burns[0]
    assert isinstance(b, FiniteBurn) and b.isp_s == 320.0 and b.direction_rtn[2] in (1.0, -1.0)
    assert pol.plans["a"].t_on_s == b.t_start_s
    assert len(pol.check(view)) == 0                     # planned once
    pol.set_state({})
    row = pol.check(view).burns.rows()[0]
    assert row["attitude"] == "rtn" and row["dir_3"] == b.direction_rtn[2]
    assert row["t_ns"] == round(b.t_start_s * 1e9)


def test_policy_burn_flies_over_the_target():
    """The policy's burn, executed in J2, leaves the planned inclination change (osculating, to 0.05 deg)."""
    cfg = PlaneRotationPolicy.make_config({"target_lat_deg": 40.0, "target_lon_deg": -10.0})
    pol = PlaneRotationPolicy(cfg)
    s = circular_state(65.0, r_m=EARTH_RE_M + 200e3)
    view = types.SimpleNamespace(t_s=0.0, ids=("a",), state_eci=s[None], mass_kg=np.array([2000.0]),
                                 thrust_n=np.array([20000.0]), isp_s=np.array([320.0]), earth=EarthModel())
    b = pol.plan(view)[0]
    force = ForceModel(EarthModel(), None)
    s_on = propagate_states(force, s[None], np.array([0.0, b.t_start_s])).state_eci[:, -1]
    tr = propagate_states(force, s_on, np.array([0.0, b.duration_s]), mass_kg=2000.0,
                          thrust=ConstantThrust(b.isp_s, thrust_rtn_n=np.array([[0, 0, b.direction_rtn[2] *
                                                                                  b.thrust_n]])))
    di = cartesian_to_keplerian(tr.state_eci[0, -1], MU)[2] - cartesian_to_keplerian(s_on[0], MU)[2]
    assert abs(di) > np.radians(1.0)
    dv = 320.0 * G0_MPS2 * np.log(2000.0 / tr.mass_kg[0, -1])
    assert dv == pytest.approx(pol.plans["a"].dv_mps, abs=ONE_MPS * 1e-3)
