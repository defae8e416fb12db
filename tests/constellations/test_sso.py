"""Tests of constellations.sso: sun-synchronous inclination, repeat ground track, frozen eccentricity; and the
TerraSAR-X/TanDEM-X builder of constellations.formation. (The local time of the node: tests/kernels/test_sun.py.)"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from constellations.formation import helix_deputy, tandem_formation, terrasar_x_reference_orbit
from constellations.sso import (
    frozen_eccentricity,
    repeat_ground_track_a_m,
    sun_synchronous_inclination_rad,
    sun_synchronous_repeat_ground_track,
)
from sim.core.constants import DEFAULT_EARTH, EARTH_J3, SUN_SYNCHRONOUS_RATE_RADPS
from sim.forces.gravity import acceleration_eci_mps2, potential_m2ps2
from sim.kernels.elements import cartesian_to_nonsingular, keplerian_to_cartesian, nonsingular_to_cartesian
from sim.kernels.roe import ei_angle_rad, min_rn_separation_m, roe_from_mean
from sim.kernels.secular import j2_secular_rates_radps
from sim.kernels.sun import local_time_of_ascending_node_h
from tests.tolerances import ONE_KM

E = DEFAULT_EARTH


# ------------------------------------------------------------------------------------ sun-synchronous

@pytest.mark.parametrize("alt_km, e", [(400, 0.0), (514, 0.0), (800, 0.0), (800, 0.01), (1500, 0.0)])
def test_sun_synchronous_inclination_gives_sun_rate(alt_km, e):
    a = E.re_m + alt_km * 1e3
    i = sun_synchronous_inclination_rad(a, e)
    draan, _, _ = j2_secular_rates_radps(a, e, i)
    assert draan == pytest.approx(SUN_SYNCHRONOUS_RATE_RADPS, rel=1e-12)
    assert np.pi / 2 < i < np.pi


def test_sun_synchronous_inclination_vectorised_and_limits():
    a = E.re_m + np.array([500e3, 700e3])
    i = sun_synchronous_inclination_rad(a)
    assert i.shape == (2,) and i[1] > i[0]
    with pytest.raises(ValueError, match="a_m"):
        sun_synchronous_inclination_rad(20000e3)
    with pytest.raises(ValueError, match="a_m"):
        sun_synchronous_inclination_rad(-1.0)


# ------------------------------------------------------------------------------- repeat ground track

def test_repeat_condition_holds():
    i = np.deg2rad(97.44)
    a = repeat_ground_track_a_m(167, 11, i)
    draan, dargp, dm = j2_secular_rates_radps(a, 0.0, i)
    nodal_period_s = 2 * np.pi / (dargp + dm)
    nodal_day_s = 2 * np.pi / (E.rotation_radps - draan)
    assert 167 * nodal_period_s == pytest.approx(11 * nodal_day_s, abs=1e-6)


def test_sun_synchronous_repeat_solves_both_conditions():
    a, i = sun_synchronous_repeat_ground_track(167, 11)
    assert i == pytest.approx(float(sun_synchronous_inclination_rad(a)), abs=1e-14)
    assert a == pytest.approx(repeat_ground_track_a_m(167, 11, i), abs=1e-3)
    # TerraSAR-X: 97.44 deg is the published (osculating, rounded) inclination
    assert abs(np.rad2deg(i) - 97.44) < 0.05


def _osculating_at_node(a_mean, i_mean):
    """Osculating state at the ascending node of a circular mean orbit, first order in J2:
    the twice-per-orbit short-period term of a, da = 3/2 J2 Re^2 / a sin^2 i cos 2u, at u = 0."""
    a_osc = a_mean + 1.5 * E.j2 * E.re_m**2 / a_mean * np.sin(i_mean) ** 2
    return a_osc, nonsingular_to_cartesian(np.array([a_osc, 0, 0, i_mean, 0, 0]), E.mu_m3ps2)


def test_terrasar_x_repeat_ground_track_by_numerical_integration():
    """Integrate the J2 field from the ascending node: three nodal periods and the nodal regression
    measured numerically close the 167-in-11 repeat to < 5e-6 (a few seconds of time in 11 days),
    and the osculating a at the node is the 6892.9 km of the TerraSAR-X mission description."""
    a, i = sun_synchronous_repeat_ground_track(167, 11)
    a_osc, x0 = _osculating_at_node(a, i)
    assert abs(a_osc - 6892.9e3) < 0.3 * ONE_KM
    assert abs(a_osc - E.re_m - 514.8e3) < 0.3 * ONE_KM  # "altitude over the equator 514.8 km"

    def rhs(_t, y):
        return np.concatenate([y[3:], acceleration_eci_mps2(y[:3], E.mu_m3ps2, E.re_m, E.j2)])

    def node(_t, y):
        return y[2]

    node.direction = 1
    sol = solve_ivp(rhs, (0, 3.05 * 5691.0), x0, method="DOP853", rtol=1e-11, atol=1e-5, events=node)
    t_nodes = np.concatenate([[0.0], sol.t_events[0][sol.t_events[0] > 1.0]])
    y_nodes = np.vstack([x0, sol.y_events[0][sol.t_events[0] > 1.0]])
    assert t_nodes.size == 4
    period_s = (t_nodes[-1] - t_nodes[0]) / 3
    raan = np.unwrap(cartesian_to_nonsingular(y_nodes, E.mu_m3ps2)[:, 4])
    raan_rate = (raan[-1] - raan[0]) / (t_nodes[-1] - t_nodes[0])
    assert raan_rate == pytest.approx(SUN_SYNCHRONOUS_RATE_RADPS, rel=5e-3)
    nodal_day_s = 2 * np.pi / (E.rotation_radps - raan_rate)
    assert 167 * period_s == pytest.approx(11 * nodal_day_s, rel=5e-6)


def _first_order_rates(mean_nonsingular, earth):
    e = np.hypot(mean_nonsingular[1], mean_nonsingular[2])
    draan, dargp, dm = j2_secular_rates_radps(mean_nonsingular[0], e, mean_nonsingular[3], earth)
    return np.array([0.0, 0.0, 0.0, 0.0, draan, dargp + dm])


def test_pluggable_secular_rates():
    """A higher-order mean theory can be passed in (layout of sim.kernels.secular.secular_rates): the
    first-order one reproduces the default; a perturbed one is solved consistently."""
    a0, i0 = sun_synchronous_repeat_ground_track(167, 11)
    a1, i1 = sun_synchronous_repeat_ground_track(167, 11, rates=_first_order_rates)
    assert a1 == pytest.approx(a0, abs=1e-3) and i1 == pytest.approx(i0, abs=1e-12)

    def perturbed(mean_nonsingular, earth):
        return _first_order_rates(mean_nonsingular, earth) * np.array([0, 0, 0, 0, 1 - 1e-3, 1 + 2e-6])

    a2, i2 = sun_synchronous_repeat_ground_track(167, 11, rates=perturbed)
    r = perturbed(np.array([a2, 0, 0, i2, 0, 0]), E)
    assert r[4] == pytest.approx(SUN_SYNCHRONOUS_RATE_RADPS, rel=1e-12)
    assert 167 * (E.rotation_radps - r[4]) == pytest.approx(11 * r[5], rel=1e-12)
    assert a2 != pytest.approx(a0, abs=1.0) and i2 != pytest.approx(i0, abs=1e-6)
    i3 = np.deg2rad(97.0)
    a3 = repeat_ground_track_a_m(167, 11, i3, rates=perturbed)
    r = perturbed(np.array([a3, 0, 0, i3, 0, 0]), E)
    assert 167 * (E.rotation_radps - r[4]) == pytest.approx(11 * r[5], rel=1e-12)


def test_repeat_ground_track_validation():
    with pytest.raises(ValueError, match="revs"):
        repeat_ground_track_a_m(0, 1, 1.7)
    with pytest.raises(ValueError, match="days"):
        repeat_ground_track_a_m(15, 1.5, 1.7)
    with pytest.raises(ValueError, match="revs/days"):
        repeat_ground_track_a_m(40, 1, 1.7)
    with pytest.raises(ValueError, match="i_rad"):
        repeat_ground_track_a_m(15, 1, 4.0)


# --------------------------------------------------------------------------------------- frozen orbit

def _perigee_rate_from_averaged_potential(a, e, i, argp=np.pi / 2, n_quad=256):
    """d(argp)/dt from Lagrange's equations with the J2+J3 disturbing potential averaged over the mean
    anomaly numerically (trapezoid rule, spectrally accurate for the periodic integrand) and
    differentiated by central differences. Independent of the closed-form frozen condition."""
    m = np.linspace(0, 2 * np.pi, n_quad, endpoint=False)

    def r_bar(a_, e_, i_):
        kep = np.stack(np.broadcast_arrays(a_, e_, i_, 0.0, argp, m), axis=1)
        r = keplerian_to_cartesian(kep, E.mu_m3ps2)[:, :3]
        u = potential_m2ps2(r, E.mu_m3ps2, E.re_m, E.j2, {3: EARTH_J3})
        return np.mean(u - E.mu_m3ps2 / np.linalg.norm(r, axis=1))

    h = 1e-6
    n = np.sqrt(E.mu_m3ps2 / a**3)
    eta = np.sqrt(1 - e * e)
    dr_de = (r_bar(a, e + h, i) - r_bar(a, e - h, i)) / (2 * h)
    dr_di = (r_bar(a, e, i + h) - r_bar(a, e, i - h)) / (2 * h)
    return eta / (n * a * a * e) * dr_de - np.cos(i) / (np.sin(i) * n * a * a * eta) * dr_di


@pytest.mark.parametrize("alt_km, i_deg", [(514, 97.44), (800, 98.6), (1336, 66.0)])
def test_frozen_eccentricity_freezes_perigee(alt_km, i_deg):
    a, i = E.re_m + alt_km * 1e3, np.deg2rad(i_deg)
    ex, ey = frozen_eccentricity(a, i)
    assert ex == 0.0 and ey > 0.0  # argp = 90 deg for the Earth's J3 < 0
    e_num = brentq(lambda e: _perigee_rate_from_averaged_potential(a, e, i), 0.3 * ey, 3 * ey, xtol=1e-12)
    assert ey == pytest.approx(e_num, rel=1e-3)


def test_frozen_eccentricity_uses_the_models_j3():
    a, i = 6883.5e3, np.deg2rad(97.44)
    _, ey = frozen_eccentricity(a, i)
    _, ey2 = frozen_eccentricity(a, i, E.with_zonals(3))
    assert ey == ey2 and 1.0e-3 < ey < 1.2e-3


# ------------------------------------------------------------------------------- TerraSAR-X formation

def test_reference_orbit_design():
    ep = "2026-06-21T00:00:00Z"
    el = terrasar_x_reference_orbit(ep)
    a, i = el[0], el[3]
    assert abs(a - 6883.5e3) < 1.0 * ONE_KM
    draan, dargp, dm = j2_secular_rates_radps(a, np.hypot(el[1], el[2]), i)
    assert draan == pytest.approx(SUN_SYNCHRONOUS_RATE_RADPS, rel=1e-10)
    assert 167 * 2 * np.pi / (dargp + dm) == pytest.approx(11 * 2 * np.pi / (E.rotation_radps - draan), abs=1e-4)
    assert (el[1], el[2]) == pytest.approx(frozen_eccentricity(a, i), abs=1e-15)
    assert float(local_time_of_ascending_node_h(el[4], ep)) == pytest.approx(18.0, abs=1e-9)


def test_tandem_formation_defaults():
    f = tandem_formation()
    assert f.ids == ("TSX", "TDX")
    a = f.chief_mean[0]
    roe = roe_from_mean(f.chief_mean, f.deputy_mean)
    np.testing.assert_allclose(roe * a, [0, 0, 0, 300, 0, 1000], atol=1e-6)
    np.testing.assert_allclose(f.roe, roe, atol=1e-15)
    assert ei_angle_rad(f.roe) == pytest.approx(0.0, abs=1e-12)
    assert float(min_rn_separation_m(f.roe, a)) == pytest.approx(300.0, rel=1e-9)
    np.testing.assert_allclose(f.ballistic_coefficient_m2pkg,
                               f.drag_coefficient * f.drag_area_m2 / f.mass_kg, rtol=1e-15)
    assert abs(f.ballistic_coefficient_m2pkg[0] - 0.006) < 2e-4
    with pytest.raises(ValueError):
        f.elements_mean[0, 0] = 1.0


def test_helix_deputy_is_inverse_of_roe_definition_and_vectorised():
    chief = np.array([[6883.5e3, 0, 1.07e-3, np.deg2rad(97.44), 1.0, 0.2],
                      [7000e3, 1e-4, 0, np.deg2rad(60.0), 4.0, 3.0]])
    dep = helix_deputy(chief, 250.0, 600.0, np.deg2rad(30.0), along_track_m=-2000.0)
    assert dep.shape == (2, 6)
    roe = roe_from_mean(chief, dep) * chief[:, :1]
    c, s = np.cos(np.deg2rad(30.0)), np.sin(np.deg2rad(30.0))
    np.testing.assert_allclose(roe, [[0, -2000, 250 * c, 250 * s, 600 * c, 600 * s]] * 2, atol=1e-6)
    with pytest.raises(ValueError, match="a_de_m"):
        helix_deputy(chief[0], -1.0, 100.0, 0.0)
    with pytest.raises(ValueError, match="a_di_m"):
        helix_deputy(chief[0], 1.0, 1e6, 0.0)
