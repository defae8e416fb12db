"""Whole-fleet numerical propagation: accuracy, invariants, thrust, per-satellite failures."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim.core.constants import G0_MPS2, EarthModel
from sim.forces.atmosphere import ExponentialAtmosphere
from sim.forces.gravity import acceleration_eci_mps2, potential_m2ps2
from sim.kernels.elements import keplerian_to_cartesian
from sim.propagation.dynamics import Dynamics
from sim.propagation.fleet import ConstantThrust, ForceModel, finite_burn_dv_mps, propagate_states
from sim.propagation.numerical import STATUS_NONFINITE, default_tolerance, propagate_fleet
from tests.tolerances import ONE_M, ONE_MM

DAY_S = 86400.0
EARTH = EarthModel()
#: Vallado table 8-4 bands used as "strong" and nominal exponential atmospheres.
ATM_700 = ExponentialAtmosphere(3.614e-13, 700e3, 88667.0)
ATM_400 = ExponentialAtmosphere(3.725e-12, 400e3, 58515.0)


def circularish(alt_m, inc_deg, raan_deg=0.0, u_deg=0.0, e=0.001):
    kep = np.array([EARTH.re_m + alt_m, e, np.deg2rad(inc_deg), np.deg2rad(raan_deg), 0.0, np.deg2rad(u_deg)])
    return keplerian_to_cartesian(kep, EARTH.mu_m3ps2)


def scipy_reference(state, t_s, atm, cd_area_over_mass, earth=EARTH):
    """Independent right-hand side (numpy) integrated with DOP853 at tight tolerance."""
    w = np.array([0.0, 0.0, earth.rotation_radps])

    def rhs(_t, s):
        r, v = s[:3], s[3:]
        a = acceleration_eci_mps2(r, earth.mu_m3ps2, earth.re_m, earth.j2, earth.zonals)
        if atm is not None:
            h = np.linalg.norm(r) - earth.re_m
            vrel = v - np.cross(w, r)
            a = a - 0.5 * atm.density_kgpm3(h) * cd_area_over_mass * np.linalg.norm(vrel) * vrel
        return np.concatenate([v, a])

    sol = solve_ivp(rhs, (t_s[0], t_s[-1]), state, method="DOP853", rtol=1e-13, atol=1e-7, t_eval=t_s)
    return sol.y.T


@pytest.mark.parametrize("alt_km, inc_deg, atm", [(550, 53, ATM_700), (700, 98.19, None), (400, 51.6, ATM_400)])
def test_matches_independent_scipy_integration(alt_km, inc_deg, atm):
    s0 = circularish(alt_km * 1e3, inc_deg, 30.0, 40.0)
    t = np.linspace(0.0, DAY_S, 9)
    traj = propagate_states(ForceModel(EARTH, atm), s0[None], t, 100.0, 2.2)
    ref = scipy_reference(s0, t, atm, 0.022)
    err = np.linalg.norm(traj.state_eci[0, :, :3] - ref[:, :3], axis=1)
    assert err.max() < 10 * ONE_MM


def test_zonals_match_independent_integration():
    earth = EARTH.with_zonals(6)
    s0 = circularish(800e3, 63.4, 10.0, 20.0, e=0.01)
    t = np.linspace(0.0, 0.5 * DAY_S, 5)
    traj = propagate_states(ForceModel(earth, None), s0[None], t)
    ref = scipy_reference(s0, t, None, 0.0, earth)
    assert np.linalg.norm(traj.state_eci[0, :, :3] - ref[:, :3], axis=1).max() < 10 * ONE_MM


def test_energy_and_polar_angular_momentum_conserved_without_drag():
    """Zonal field about inertial +Z: E = v^2/2 - U and h_z are exact integrals."""
    earth = EARTH.with_zonals(6)
    s0 = np.stack([circularish(700e3, 98.19, 0, 0), circularish(1200e3, 30.0, 50, 10, e=0.05)])
    t = np.linspace(0.0, 7 * DAY_S, 29)
    st = propagate_states(ForceModel(earth, None), s0, t).state_eci
    r, v = st[..., :3], st[..., 3:]
    energy = 0.5 * np.einsum("nki,nki->nk", v, v) - potential_m2ps2(r, earth.mu_m3ps2, earth.re_m, earth.j2,
                                                                   earth.zonals)
    hz = r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0]
    assert np.max(np.abs(energy / energy[:, :1] - 1.0)) < 1e-11
    assert np.max(np.abs(hz / hz[:, :1] - 1.0)) < 1e-11


@pytest.mark.parametrize("case", ["sso700_j2_7d", "drag700_7d", "drag400_7d", "drag400_30d", "walker550_1d"])
def test_default_tolerance_within_one_metre_of_tight_run(case):
    """The acceptance cases: default accuracy vs the same integrator at tol 1e-15 (max error over the span)."""
    alt, inc, atm, days, b = {"sso700_j2_7d": (700e3, 98.19, None, 7, 0.0),
                              "drag700_7d": (700e3, 98.19, ATM_700, 7, 0.022),
                              "drag400_7d": (400e3, 51.6, ATM_400, 7, 0.05),
                              "drag400_30d": (400e3, 51.6, ATM_400, 30, 0.022),
                              "walker550_1d": (550e3, 53.0, ATM_700, 1, 0.022)}[case]
    s0 = np.stack([circularish(alt, inc, 15.0 * k, 40.0 * k, e=0.001 * (k + 1)) for k in range(4)])
    t = np.linspace(0.0, days * DAY_S, 4 * days + 1)
    tol = default_tolerance(days * DAY_S)  # what `keepsim propagate` uses for that span
    default = propagate_states(ForceModel(EARTH, atm, tol=tol), s0, t, 100.0, 100.0 * b).state_eci
    tight = propagate_states(ForceModel(EARTH, atm, tol=1e-15), s0, t, 100.0, 100.0 * b).state_eci
    err = np.linalg.norm(default[..., :3] - tight[..., :3], axis=-1)
    assert err.max() < ONE_M


def test_finite_burn_delivers_rocket_equation_dv():
    """Far from a vanishing central body the velocity change is the whole thrust impulse."""
    weak = EarthModel(mu_m3ps2=1.0, j2=0.0, rotation_radps=0.0)
    s0 = np.array([[1e7, 0.0, 0.0, 0.0, 1e-4, 0.0]])
    thrust_n, isp_s, m0, tau = 20.0, 300.0, 500.0, 2000.0
    traj = propagate_states(ForceModel(weak, None), s0, np.array([0.0, tau]), m0,
                            thrust=ConstantThrust(isp_s, thrust_eci_n=np.array([[0.0, thrust_n, 0.0]])))
    m1 = traj.mass_kg[0, -1]
    assert m1 == pytest.approx(m0 - thrust_n * tau / (isp_s * G0_MPS2), rel=1e-12)
    dv = np.linalg.norm(traj.state_eci[0, -1, 3:] - s0[0, 3:])
    assert dv == pytest.approx(finite_burn_dv_mps(isp_s, m0, m1), rel=1e-9)


def test_rtn_thrust_direction_follows_the_orbit():
    """A normal (RTN 'N') burn changes the inclination and leaves the energy nearly untouched."""
    s0 = circularish(550e3, 53.0, e=0.0)[None]
    period = 2 * np.pi * np.sqrt((EARTH.re_m + 550e3) ** 3 / EARTH.mu_m3ps2)
    traj = propagate_states(ForceModel(EarthModel(j2=0.0), None), s0, np.array([0.0, 0.1 * period]), 1000.0,
                            thrust=ConstantThrust(300.0, thrust_rtn_n=np.array([[0.0, 0.0, 10.0]])))
    r, v = traj.state_eci[0, -1, :3], traj.state_eci[0, -1, 3:]
    energy0 = 0.5 * s0[0, 3:] @ s0[0, 3:] - EARTH.mu_m3ps2 / np.linalg.norm(s0[0, :3])
    energy1 = 0.5 * v @ v - EARTH.mu_m3ps2 / np.linalg.norm(r)
    assert abs(energy1 / energy0 - 1.0) < 1e-8
    h0 = np.cross(s0[0, :3], s0[0, 3:])
    h1 = np.cross(r, v)
    assert np.degrees(np.arccos(h0 @ h1 / np.linalg.norm(h0) / np.linalg.norm(h1))) > 1e-3


def test_fleet_shapes_and_padding():
    """n not a multiple of the SIMD batch; (n, k, 6) out; each satellite as if propagated alone."""
    s0 = np.stack([circularish(500e3 + 50e3 * k, 40.0 + 5 * k, 20 * k, 30 * k) for k in range(7)])
    t = np.array([0.0, 3000.0, 6000.0])
    fleet = propagate_states(ForceModel(EARTH, ATM_700), s0, t, 200.0, 2.0)
    assert fleet.state_eci.shape == (7, 3, 6)
    alone = propagate_states(ForceModel(EARTH, ATM_700), s0[5:6], t, 200.0, 2.0)
    np.testing.assert_allclose(fleet.state_eci[5], alone.state_eci[0], rtol=0, atol=1e-6)


def test_a_bad_satellite_does_not_stop_the_fleet():
    dyn = Dynamics(EARTH, drag=False)
    s0 = np.stack([circularish(600e3, 50.0), circularish(600e3, 60.0), circularish(600e3, 70.0)])
    s0[1, 0] = np.nan
    res = propagate_fleet(dyn, s0, None, 3000.0)
    assert res.status[1] == STATUS_NONFINITE
    assert np.all(np.isfinite(res.y_end[[0, 2]]))
    assert np.all(np.isnan(res.y_end[1]))


def test_dense_output_matches_grid_output():
    dyn = Dynamics(EARTH, drag=False)
    s0 = np.stack([circularish(600e3, 50.0), circularish(900e3, 80.0, e=0.02)])
    res = propagate_fleet(dyn, s0, None, 5000.0, t_grid_s=np.array([1234.5, 5000.0]), dense=True)
    np.testing.assert_allclose(res.dense(1234.5), res.y_grid[:, 0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.dense(5000.0), res.y_end, rtol=0, atol=1e-6)


def test_drag_dv_integral_matches_quadrature_of_drag_along_track():
    s0 = circularish(400e3, 51.6)[None]
    t = np.linspace(0.0, DAY_S / 4, 2001)
    traj = propagate_states(ForceModel(EARTH, ATM_400), s0, t, 100.0, 2.2, track_drag_dv=True)
    st = traj.state_eci[0]
    h = np.linalg.norm(st[:, :3], axis=1) - EARTH.re_m
    vrel = st[:, 3:] - np.cross([0.0, 0.0, EARTH.rotation_radps], st[:, :3])
    acc = -0.5 * ATM_400.density_kgpm3(h)[:, None] * 0.022 * np.linalg.norm(vrel, axis=1)[:, None] * vrel
    rhat = st[:, :3] / np.linalg.norm(st[:, :3], axis=1)[:, None]
    nvec = np.cross(st[:, :3], st[:, 3:])
    that = np.cross(nvec / np.linalg.norm(nvec, axis=1)[:, None], rhat)
    integrand = np.abs(np.einsum("ij,ij->i", acc, that))
    quad = np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(t))
    assert traj.drag_dv_mps[0, -1] == pytest.approx(quad, rel=1e-5)


def test_mean_a_decay_rate_matches_king_hele():
    """d(mean a)/dt = -rho B sqrt(mu a) F, F = (1 - omega_E a cos i / v)^2 (co-rotating atmosphere)."""
    from sim.kernels.mean_elements import cartesian_to_mean

    atm = ExponentialAtmosphere(6.967e-13, 500e3, 63822.0)
    alt, inc, b = 550e3, 53.0, 0.022
    s0 = circularish(alt, inc, e=0.0)[None]
    t = np.linspace(0.0, 2 * DAY_S, 97)
    traj = propagate_states(ForceModel(EARTH, atm), s0, t, 100.0, 100.0 * b)
    mean_a = cartesian_to_mean(traj.state_eci[0], EARTH)[:, 0]
    rate = np.polyfit(t, mean_a, 1)[0]
    a = mean_a.mean()
    v = np.sqrt(EARTH.mu_m3ps2 / a)
    f = (1 - EARTH.rotation_radps * a * np.cos(np.deg2rad(inc)) / v) ** 2
    expected = -atm.density_kgpm3(a - EARTH.re_m) * b * np.sqrt(EARTH.mu_m3ps2 * a) * f
    assert rate == pytest.approx(expected, rel=0.02)


def test_sun_synchronous_node_drift_with_the_numerical_propagator():
    """A 700 km SSO (first-order inclination) drifts +0.9856 deg/day in mean RAAN (within 0.2 %)."""
    from constellations.sso import sun_synchronous_inclination_rad
    from sim.kernels.mean_elements import cartesian_to_mean, mean_to_cartesian

    a = EARTH.re_m + 700e3
    inc = sun_synchronous_inclination_rad(a, 0.0, EARTH)
    s0 = mean_to_cartesian(np.array([a, 0.0, 0.0, inc, 0.2, 0.0]), EARTH)[None]
    t = np.linspace(0.0, 7 * DAY_S, 29)
    traj = propagate_states(ForceModel(EARTH, None), s0, t)
    raan = np.unwrap(cartesian_to_mean(traj.state_eci[0], EARTH)[:, 4])
    rate_deg_day = np.degrees(np.polyfit(t, raan, 1)[0]) * DAY_S
    assert rate_deg_day == pytest.approx(360.0 / 365.2421897, rel=2e-3)


# -- third bodies and SRP: the time-dependent right-hand side ------------------------------------------

EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")


def test_without_third_bodies_or_srp_the_system_stays_autonomous():
    """The plain J2 + drag system has no clock: the same state gives the same orbit whatever t0_s; with the
    Sun and Moon the start time matters (the bodies move) and only the start time does."""
    from sim.propagation.fleet import pack_ephemeris_pars

    s0 = circularish(550e3, 53.0)[None]
    t = np.array([0.0, DAY_S / 2])
    for thrust in (False, True):
        assert not any(n in Dynamics(EARTH, thrust=thrust, drag_dv=True).par_names for n in ("t_tt_s", "cr_area_m2"))
    assert pack_ephemeris_pars(ForceModel(EARTH, ATM_700), np.zeros(3)).shape == (3, 0)
    plain = ForceModel(EARTH, ATM_700)
    a = propagate_states(plain, s0, t, 100.0, 2.2).state_eci[0, -1]
    b = propagate_states(plain, s0, t, 100.0, 2.2, t0_s=7 * DAY_S).state_eci[0, -1]
    assert np.array_equal(a, b)
    lunisolar = ForceModel(EARTH, ATM_700, third_body=("sun", "moon"), epoch=EPOCH)
    a = propagate_states(lunisolar, s0, t, 100.0, 2.2).state_eci[0, -1]
    b = propagate_states(lunisolar, s0, t, 100.0, 2.2, t0_s=7 * DAY_S).state_eci[0, -1]
    shifted = propagate_states(lunisolar, s0, t + 5000.0, 100.0, 2.2, t0_s=7 * DAY_S).state_eci[0, -1]
    assert np.linalg.norm(a[:3] - b[:3]) > ONE_M
    assert np.linalg.norm(shifted[:3] - b[:3]) < ONE_MM  # t0_s is the time of t_out_s[0], whatever its value


def test_srp_in_a_finite_burn_uses_the_mass_state():
    """With thrust on, SRP's C_R A is divided by the mass state: a zero-thrust arc flies the coast orbit."""
    s0 = circularish(700e3, 98.19, 30.0, 40.0)[None]
    t = np.array([0.0, DAY_S / 4])
    force = ForceModel(EARTH, None, srp=True, epoch=EPOCH)
    coast = propagate_states(force, s0, t, 50.0, cr_area_m2=5.0).state_eci[0, -1]
    burn = propagate_states(force, s0, t, 50.0, cr_area_m2=5.0,
                            thrust=ConstantThrust(300.0, thrust_rtn_n=np.zeros((1, 3)))).state_eci[0, -1]
    assert np.linalg.norm(burn[:3] - coast[:3]) < ONE_MM
    no_srp = propagate_states(ForceModel(EARTH, None), s0, t).state_eci[0, -1]
    assert np.linalg.norm(no_srp[:3] - coast[:3]) > 5 * ONE_M  # C_R A/m = 0.1 m^2/kg: ~7 m in 6 h
