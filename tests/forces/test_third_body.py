"""Third-body gravity of the Sun and the Moon: ephemerides, the perturbation, and its integration."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from sim.core.constants import EarthModel
from sim.forces import srp
from sim.forces import third_body as tb
from sim.forces.gravity import acceleration_eci_mps2
from sim.kernels.elements import keplerian_to_cartesian
from sim.propagation.dynamics import Dynamics
from sim.propagation.fleet import ForceModel, pack_ephemeris_pars, propagate_states
from sim.propagation.numerical import propagate_fleet
from tests.tolerances import ONE_CM, ONE_M, ONE_MM

EARTH = EarthModel()
DAY_S = 86400.0
EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")
#: The numpy and heyoka right-hand sides agree to rounding: the perturbation is compared after removing the
#: ~8 m/s^2 central attraction (a few ulp, 2e-15 m/s^2); 5e-15 m/s^2 is 5e-9 of the Moon's tidal
#: acceleration in LEO and 1e-6 of a typical SRP acceleration.
RHS_MATCH_MPS2 = 5e-15
#: First-order perturbation theory (Gauss's equation along the unperturbed orbit) against the integrated
#: inclination change: the neglected terms are second order (J2 x lunisolar, ~1e-3 relative).
TWO_PERCENT = 0.02
#: Sun direction against the almanac at equinoxes and solstices: the series' truncation (0.008 deg), the
#: Earth-Moon barycentre offset (0.002 deg), aberration (the almanac's Sun is apparent, ours geometric:
#: 20.5 arcsec = 0.006 deg) and the equinox times' rounding to the minute (0.0007 deg).
SUN_DIRECTION_TOL_DEG = 0.02
#: Relative error of the tidal (first-order in r/d) approximation: the next term is 3/2 (r/d).
TIDAL_ORDER = 2.0


def sso_state(alt_m=700e3, inc_deg=98.19, raan_deg=30.0, u_deg=40.0, e=0.001):
    kep = np.array([EARTH.re_m + alt_m, e, np.deg2rad(inc_deg), np.deg2rad(raan_deg), 0.0, np.deg2rad(u_deg)])
    return keplerian_to_cartesian(kep, EARTH.mu_m3ps2)


def rhs_cfunc(dyn: Dynamics):
    import heyoka as hy

    system = dyn.system()
    return hy.cfunc([rhs for _, rhs in system], [var for var, _ in system])


def penumbra_position(sun_m: np.ndarray, r_m: float) -> np.ndarray:
    """A position at radius ``r_m`` in the plane of the Sun and inertial z where the smoothed shadow is 1/2."""
    s_hat = sun_m / np.linalg.norm(sun_m)
    perp = np.cross(s_hat, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    psi = np.linspace(np.arcsin(EARTH.re_m / r_m) - 0.02, np.arcsin(EARTH.re_m / r_m) + 0.02, 40_001)
    cand = r_m * (-np.cos(psi)[:, None] * s_hat + np.sin(psi)[:, None] * perp)
    nu = srp.shadow_factor(cand, sun_m, EARTH.re_m)
    return cand[np.argmin(np.abs(nu - 0.5))]


@pytest.mark.parametrize("thrust", [False, True])
def test_heyoka_right_hand_side_equals_the_numpy_accelerations(thrust):
    dyn = Dynamics(EARTH, drag=False, thrust=thrust, third_body=("sun", "moon"), srp=True)
    cf = rhs_cfunc(dyn)
    t0_s = np.array([0.0, 3.3 * DAY_S, 17.9 * DAY_S, 40.0 * DAY_S])  # the lanes' own clocks
    t_local_s = np.array([0.0, 1234.5, 20_000.0, 3.0 * DAY_S])  # the integrator's time in each lane
    t_abs = t0_s + t_local_s
    sun = tb.position_m("sun", EPOCH, t_abs)
    states = np.stack([sso_state(u_deg=10.0), sso_state(600e3, 53.0, 100.0, 250.0),
                       sso_state(1200e3, 30.0, 200.0, 120.0), sso_state()])
    states[3, :3] = penumbra_position(sun[3], 7.0e6)  # one lane half in the Earth's shadow
    mass = np.array([100.0, 250.0, 40.0, 100.0])
    cr_area = np.array([1.3, 2.6, 0.5, 13.0])
    coef = cr_area if thrust else cr_area / mass
    y = np.vstack([states.T] + ([mass] if thrust else []) + [np.zeros(4)])  # the last: the shadow-edge monitor
    pars = np.zeros((len(dyn.par_names), 4))
    if thrust:  # zero thrust: only the SRP coefficient's division by the mass state remains
        pars[dyn.par_index("mass_flow_kgps")] = 0.0
    eph = pack_ephemeris_pars(ForceModel(EARTH, None, srp=True, third_body=("sun", "moon"), epoch=EPOCH), t0_s, coef)
    pars[-eph.shape[1]:] = eph.T
    out = np.asarray(cf(np.ascontiguousarray(y), pars=pars, time=t_local_s))
    r = states[:, :3]
    bodies = {b: tb.position_m(b, EPOCH, t_abs) for b in ("sun", "moon")}
    expect = (tb.acceleration_mps2(r, bodies) + srp.acceleration_mps2(r, sun, cr_area / mass, EARTH.re_m))
    grav = acceleration_eci_mps2(r, EARTH.mu_m3ps2, EARTH.re_m, EARTH.j2)
    got = out[3:6].T - grav
    assert np.abs(got - expect).max() < RHS_MATCH_MPS2
    nu = srp.shadow_factor(r, sun, EARTH.re_m)
    assert abs(nu[3] - 0.5) < 0.01 and np.all(nu[:3] > 0.999)  # the test covers the penumbra
    monitor = out[-1]  # (C_R A/m) tanh(x), tanh(x) = 2 nu - 1
    assert np.allclose(monitor, (cr_area / mass) * (2.0 * nu - 1.0), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("when, ra_deg, dec_deg", [
    # USNO, Earth's seasons 2024: March equinox 20 Mar 03:06 UTC, June solstice 20 Jun 20:51 UTC, September
    # equinox 22 Sep 12:44 UTC, December solstice 21 Dec 09:20 UTC; true obliquity 2024 = 23.436 deg
    ("2024-03-20T03:06", 0.0, 0.0), ("2024-06-20T20:51", 90.0, 23.436), ("2024-09-22T12:44", 180.0, 0.0),
    ("2024-12-21T09:20", 270.0, -23.436)])
def test_sun_direction_at_the_equinoxes_and_solstices(when, ra_deg, dec_deg):
    epoch = np.datetime64(when, "ns")
    s = tb.position_m("sun", epoch, 0.0)  # TEME of the epoch: true equator, mean equinox of date
    ra = np.degrees(np.arctan2(s[1], s[0]))
    dec = np.degrees(np.arcsin(s[2] / np.linalg.norm(s)))
    assert abs((ra - ra_deg + 180.0) % 360.0 - 180.0) < SUN_DIRECTION_TOL_DEG
    assert abs(dec - dec_deg) < SUN_DIRECTION_TOL_DEG
    assert 0.983 < np.linalg.norm(s) / tb.AU_M < 1.017  # perihelion 0.9833 au, aphelion 1.0167 au


def test_moon_distance_stays_between_perigee_and_apogee_extremes():
    t = np.arange(0.0, 366 * DAY_S, 3600.0)
    d_km = np.linalg.norm(tb.position_m("moon", np.datetime64("2024-01-01T00:00", "ns"), t), axis=1) / 1e3
    assert 356_000.0 < d_km.min() < 370_400.0  # every perigee lies within 356,400-370,400 km
    assert 404_000.0 < d_km.max() < 407_000.0  # every apogee within 404,000-406,700 km


@pytest.mark.parametrize("body", ["sun", "moon"])
def test_acceleration_matches_the_tidal_approximation(body):
    s = tb.position_m(body, EPOCH, 0.0)
    d = np.linalg.norm(s)
    s_hat = s / d
    side = np.cross(s_hat, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    r = 7.0e6
    mu = tb.MU_M3PS2[body]
    along = tb.acceleration_mps2(r * s_hat, {body: s})  # tidal: 2 mu r / d^3, away from the Earth
    across = tb.acceleration_mps2(r * side, {body: s})  # tidal: mu r / d^3, towards the Earth
    tol = TIDAL_ORDER * r / d
    assert abs(along @ s_hat / (2.0 * mu * r / d**3) - 1.0) < tol
    assert abs(-(across @ side) / (mu * r / d**3) - 1.0) < tol


def test_two_day_propagation_matches_an_independent_scipy_integration():
    s0 = sso_state()
    t = np.linspace(0.0, 2 * DAY_S, 9)
    t0_s = 5.0 * DAY_S  # the states are 5 days after the epoch
    force = ForceModel(EARTH, None, tol=1e-12, third_body=("sun", "moon"), epoch=EPOCH)
    traj = propagate_states(force, s0[None], t, t0_s=t0_s)

    def rhs(t_s, y):
        r = y[:3]
        bodies = {b: tb.position_m(b, EPOCH, t0_s + t_s) for b in ("sun", "moon")}
        a = acceleration_eci_mps2(r, EARTH.mu_m3ps2, EARTH.re_m, EARTH.j2) + tb.acceleration_mps2(r, bodies)
        return np.concatenate([y[3:], a])

    ref = solve_ivp(rhs, (t[0], t[-1]), s0, method="DOP853", rtol=1e-12, atol=1e-6, t_eval=t).y.T
    err = np.linalg.norm(traj.state_eci[0, :, :3] - ref[:, :3], axis=1)
    assert err.max() < ONE_CM
    plain = propagate_states(ForceModel(EARTH, None), s0[None], t).state_eci[0]
    assert np.linalg.norm(plain[-1, :3] - ref[-1, :3]) > 100.0 * ONE_M  # the perturbation is well resolved


def test_lanes_with_different_clocks_share_a_batch():
    force = ForceModel(EARTH, None, third_body=("sun", "moon"), epoch=EPOCH)
    dyn = force.dynamics()
    y0 = np.stack([sso_state(), sso_state(650e3, 53.0, 120.0, 300.0)])
    t0_s = np.array([0.0, 9.5 * DAY_S])  # a week and a half apart: the Moon has moved ~125 deg
    pars = pack_ephemeris_pars(force, t0_s)
    both = propagate_fleet(dyn, y0, pars, 1.5 * DAY_S).y_end
    for k in range(2):
        alone = propagate_fleet(dyn, y0[k:k + 1], pars[k:k + 1], 1.5 * DAY_S).y_end[0]
        assert np.linalg.norm(both[k, :3] - alone[:3]) < ONE_MM
    swapped = propagate_fleet(dyn, y0[:1], pack_ephemeris_pars(force, t0_s[1:]), 1.5 * DAY_S).y_end[0]
    assert np.linalg.norm(swapped[:3] - both[0, :3]) > ONE_M  # the clock matters


SCENARIO = """
[scenario]
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = 2.0

[force_model]
drag = false
{extra}

[spacecraft]
mass_kg = 100.0
drag_area_m2 = 1.0
propellant_kg = 0.0

[[satellites]]
id = "SSO"
a_km = 7078.137
e = 0.001
i_deg = 98.19
raan_deg = 30.0
argp_deg = 0.0
mean_anomaly_deg = 40.0
"""


def test_engine_run_with_sun_and_moon_tilts_the_orbit_as_gauss_predicts(tmp_path):
    """The inclination change the Sun and Moon add in 2 days, against Gauss's equation
    ``di/dt = r cos(u) a_N / h`` integrated along the J2-only orbit (first order in the perturbation)."""
    import json

    from sim.jobs.run import run

    finals = {}
    for name, extra in (("j2", ""), ("lunisolar", 'third_body = ["sun", "moon"]')):
        path = tmp_path / f"{name}.toml"
        path.write_text(SCENARIO.format(extra=extra))
        run(path, tmp_path / name, progress=False)
        samples = pd.read_parquet(tmp_path / name / "samples.parquet")
        finals[name] = samples[["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]].to_numpy()[-1]
    recorded = json.loads((tmp_path / "lunisolar" / "run.json").read_text())["force_model"]
    assert recorded == {"third_body": ["sun", "moon"], "srp": False}

    def inclination(st):
        h = np.cross(st[:3], st[3:])
        return np.arccos(h[2] / np.linalg.norm(h))

    di = inclination(finals["lunisolar"]) - inclination(finals["j2"])
    from sim.io.scenario.loader import load_scenario
    from sim.jobs.assemble import build_setup

    s0 = build_setup(load_scenario(tmp_path / "j2.toml")).fleet.state_eci
    t = np.linspace(0.0, 2 * DAY_S, 2 * 1440 + 1)
    ref = propagate_states(ForceModel(EARTH, None), s0, t).state_eci[0]
    r, v = ref[:, :3], ref[:, 3:]
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=1)
    n_hat = h / hn[:, None]
    node = np.cross([0.0, 0.0, 1.0], n_hat)
    node /= np.linalg.norm(node, axis=1, keepdims=True)
    cos_u = np.einsum("ij,ij->i", r, node) / np.linalg.norm(r, axis=1)
    a_n = np.einsum("ij,ij->i", tb.acceleration_mps2(r, {b: tb.position_m(b, EPOCH, t) for b in ("sun", "moon")}),
                    n_hat)
    predicted = np.trapezoid(np.linalg.norm(r, axis=1) * cos_u * a_n / hn, t)
    assert abs(predicted) > 1e-6  # a lunisolar tilt of a few arcseconds over two days
    assert abs(di / predicted - 1.0) < TWO_PERCENT


#: Forces of the clock test: the Sun's gravity and radiation pressure (the Moon would add ~15 s of compilation
#: on a cold cache and nothing the test pins).
CLOCK_TEST_BODIES = ("sun",)


def test_engine_burns_keep_each_satellite_on_its_own_ephemeris_clock():
    """A finite burn and an impulse under Sun + Moon + SRP, flown by the engine (per-satellite clocks, shared
    batches), against the same arcs chained by hand with their start times since the epoch."""
    from sim.core.constants import G0_MPS2
    from sim.core.time import NS_PER_S as NS
    from sim.engine.fleet import Fleet
    from sim.engine.manoeuvres import BurnTable, ImpulseTable, Plan, apply_impulse
    from sim.engine.simulation import EngineConfig, Simulation
    from sim.kernels.mean_elements import cartesian_to_mean
    from sim.propagation.fleet import ConstantThrust

    class Once:
        name = "scripted"

        def __init__(self, plan):
            self.plan, self.done = plan, False

        def check(self, view):
            if self.done:
                return Plan()
            self.done = True
            return self.plan

    n = 3
    states = np.stack([sso_state(700e3, 98.19, 30.0 * k, 50.0 * k) for k in range(n)])
    mass, cr_area, isp = 100.0, 5.0, 220.0
    fleet = Fleet(ids=("S0", "S1", "S2"), state_eci=states, mass_kg=np.full(n, mass), dry_mass_kg=np.full(n, 90.0),
                  cd_area_m2=np.full(n, 2.2), isp_s=np.full(n, isp), thrust_n=np.full(n, 1.0),
                  group=np.array(["G"] * n, dtype=object), slot=np.arange(n),
                  nominal_mean=cartesian_to_mean(states, EARTH), cr_area_m2=np.full(n, cr_area))
    t_burn, tau, thrust_n, t_imp, dv = 0.3 * DAY_S, 600.0, 1.0, 0.55 * DAY_S, 0.05
    plan = Plan(burns=BurnTable.from_rows([{"sat_id": "S0", "t_ns": int(t_burn * NS), "duration_s": tau,
                                            "thrust_n": thrust_n, "attitude": "rtn", "dir_1": 0.0, "dir_2": 1.0,
                                            "dir_3": 0.0, "kind": "test", "policy": "scripted"}]),
                impulses=ImpulseTable.from_rows([{"sat_id": "S1", "t_ns": int(t_imp * NS), "dv_t_mps": dv,
                                                  "kind": "test", "policy": "scripted"}]))
    force = ForceModel(EARTH, None, third_body=CLOCK_TEST_BODIES, srp=True, epoch=EPOCH)
    config = EngineConfig(epoch=EPOCH, duration_ns=int(DAY_S * NS), sample_step_ns=int(0.25 * DAY_S * NS))
    sim = Simulation(fleet, force, Once(plan), config, seed=1, mean_elements=lambda s: cartesian_to_mean(s, EARTH))
    sim.schedule_initial()
    sim.run()

    def arc(s, t0_s, span_s, m, **kw):
        return propagate_states(force, s[None], np.array([0.0, span_s]), m, t0_s=t0_s, cr_area_m2=cr_area,
                                **kw).state_eci[0, -1]

    s = arc(states[0], 0.0, t_burn, mass)
    burn = ConstantThrust(isp, thrust_rtn_n=np.array([[0.0, thrust_n, 0.0]]))
    s = arc(s, t_burn, tau, mass, thrust=burn)
    m1 = mass - thrust_n * tau / (isp * G0_MPS2)
    s0_ref = arc(s, t_burn + tau, DAY_S - t_burn - tau, m1)
    s = apply_impulse(arc(states[1], 0.0, t_imp, mass), np.array([0.0, dv, 0.0]))
    s1_ref = arc(s, t_imp, DAY_S - t_imp, mass)
    s2_ref = arc(states[2], 0.0, DAY_S, mass)
    got = sim.fleet.state_eci
    assert sim.fleet.mass_kg[0] == pytest.approx(m1, rel=1e-9)
    for k, ref in enumerate((s0_ref, s1_ref, s2_ref)):
        assert np.linalg.norm(got[k, :3] - ref[:3]) < ONE_CM


def test_interrupted_run_with_sun_moon_and_srp_resumes_bit_identical(tmp_path):
    """Per-lane ephemeris clocks survive a checkpoint: the 24-satellite shell under absolute keeping with the
    Sun, the Moon and SRP, interrupted after 40 samples and resumed, writes the uninterrupted run's tables."""
    from pathlib import Path

    from sim.jobs.run import RunInterrupted, run

    root = Path(__file__).resolve().parents[2]
    text = (root / "constellations" / "scenarios" / "walker_24_550.toml").read_text()
    text = text.replace("[force_model]\n", '[force_model]\nthird_body = ["sun", "moon"]\nsrp = true\n', 1)
    text = text.replace('kind = "deadband"', 'kind = "absolute"')
    path = tmp_path / "w.toml"
    path.write_text(text)
    run(path, tmp_path / "full", years=0.01, progress=False)
    with pytest.raises(RunInterrupted):
        run(path, tmp_path / "cut", years=0.01, progress=False, stop_after_samples=40)
    run(None, tmp_path / "cut", resume=True, progress=False)
    for table in ("samples", "manoeuvres"):
        full = pd.read_parquet(tmp_path / "full" / f"{table}.parquet")
        cut = pd.read_parquet(tmp_path / "cut" / f"{table}.parquet")
        assert len(full) > 0 and full.equals(cut), table
