"""Energy-honest Δv accounting of ``summary.json`` / ``comparison.csv`` against analytic theory.

- free drift: the run burns nothing, so the corrected budget ``dv_total - (n/2) da`` is the drag impulse
  it flew (Gauss's equation for a), and the nominal floor is King-Hele's circular-orbit decay integral;
- absolute keeping: the corrected budget balances the flown drag impulse and does not jump when the
  horizon is cut just after a burn instead of just before (the raw budget jumps by the burn);
- the kernels against exact Hohmann / plane-change Δv and the Bessel-function orbit average of an
  exponential atmosphere over an oblate Earth.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sim.core.constants import JULIAN_YEAR_S, EarthModel
from sim.jobs.demo import bundled_scenario
from sim.record import accounting as acc
from sim.record.parquet import read_table
from sim.record.summary import orbit_change
from tests.tolerances import ONE_PERCENT, THREE_PERCENT, TWO_PERCENT

TENTH_PERCENT = 1e-3
MU = 3.986004418e14
RE_M = 6378137.0
OMEGA_E = 7.292115e-5
# exponential atmosphere of the bundled scenario (Vallado 2013 table 8-4, 500 km band)
RHO0, H0_M, SCALE_H_M = 6.967e-13, 500e3, 63.822e3


def _run(tmp_path_factory, policy: str, days: float):
    from sim.jobs.run import run

    out = tmp_path_factory.mktemp(policy) / "run"
    summary = run(bundled_scenario(), out, years=days / 365.25, policy=policy, progress=False)
    return out, summary


@pytest.fixture(scope="module")
def free(tmp_path_factory):
    return _run(tmp_path_factory, "none", 30.0)


@pytest.fixture(scope="module")
def absolute(tmp_path_factory):
    return _run(tmp_path_factory, "absolute", 45.0)


def _col(summary, key):
    return np.array([s[key] for s in summary["satellites"]], dtype=float)


def test_free_drift_corrected_budget_is_the_flown_drag_impulse(free):
    out, s = free
    assert np.all(_col(s, "dv_total_mps") == 0.0)
    change = _col(s, "dv_orbit_change_mps")
    assert np.all(change < 0.0)
    # (n/2) da from the samples, independently of the summary code
    samples = read_table(out, "samples")
    for sat in s["satellites"][:3]:
        g = samples[samples["sat_id"] == sat["id"]].sort_values("t_ns")
        a0, a1 = g["mean_a_m"].iloc[0], g["mean_a_m"].iloc[-1]
        assert sat["dv_orbit_change_mps"] == pytest.approx(0.5 * math.sqrt(MU / a0**3) * (a1 - a0), rel=1e-9)
        assert sat["mean_altitude_end_km"] == pytest.approx((a1 - RE_M) / 1e3, abs=1e-9)
        assert a1 - RE_M < sat["mean_altitude_avg_km"] * 1e3 < a0 - RE_M
    np.testing.assert_allclose(_col(s, "dv_corrected_mps"), _col(s, "drag_dv_mps"), rtol=ONE_PERCENT)


def test_free_drift_nominal_floor_is_king_heles_circular_decay(free):
    """King-Hele (1987) eq. 5.9: dv = 1/2 rho(h) B v^2 (1 - w a cos i / v)^2 T, h = a - Re (spherical Earth)."""
    from sim.jobs.assemble import build_setup
    from sim.jobs.run import load_run_scenario

    out, s = free
    setup = build_setup(load_run_scenario(out / "scenario.toml"))
    nom = setup.fleet.nominal_mean
    b = setup.fleet.cd_area_m2 / setup.initial_mass_kg
    v = np.sqrt(MU / nom[:, 0])
    rho = RHO0 * np.exp(-(nom[:, 0] - RE_M - H0_M) / SCALE_H_M)
    wind = (1.0 - OMEGA_E * nom[:, 0] * np.cos(nom[:, 3]) / v) ** 2
    expected = 0.5 * rho * b * v**2 * wind * s["duration_days"] * 86400.0
    floor = _col(s, "drag_floor_nominal_mps")
    np.testing.assert_allclose(floor, expected, rtol=ONE_PERCENT)
    # the flown orbit decays by ~1 km, so it meets a little more air than the nominal one
    np.testing.assert_allclose(floor, _col(s, "drag_dv_mps"), rtol=THREE_PERCENT)


def test_absolute_keeping_corrected_budget_balances_drag(absolute):
    _out, s = absolute
    assert np.all(_col(s, "dv_total_mps") > 0.0)
    np.testing.assert_allclose(_col(s, "dv_corrected_mps"), _col(s, "drag_dv_mps"), rtol=TWO_PERCENT)
    np.testing.assert_allclose(_col(s, "drag_floor_nominal_mps"), _col(s, "drag_dv_mps"), rtol=THREE_PERCENT)


def test_corrected_budget_does_not_jump_across_a_burn(absolute):
    """Cut the horizon at the sample just before a satellite's burn and at the one just after it."""
    out, _s = absolute
    samples = read_table(out, "samples")
    man = read_table(out, "manoeuvres")
    man = man[man["status"] == "executed"].sort_values("t_ns")
    sid = man["sat_id"].iloc[len(man) // 2]
    mine = man[man["sat_id"] == sid]
    t_burn = int(mine["t_ns"].iloc[len(mine) // 2])
    cluster = mine[(mine["t_ns"] >= t_burn) & (mine["t_ns"] < t_burn + 3 * 3600 * 10**9)]
    burn_dv = float(np.sum(np.linalg.norm(cluster[["dv_r_mps", "dv_t_mps", "dv_n_mps"]].to_numpy(), axis=1)))
    g = samples[samples["sat_id"] == sid]
    t_before = int(g["t_ns"][g["t_ns"] < t_burn].max())
    t_after = int(g["t_ns"][g["t_ns"] > cluster["t_ns"].max()].min())
    earth = EarthModel()
    raw, corrected = [], []
    for t_cut in (t_before, t_after):
        cut = g[g["t_ns"] <= t_cut]
        change = orbit_change(cut, [sid], earth).at[sid, "dv_orbit_change_mps"]
        raw.append(float(cut["dv_cum_mps"].iloc[-1]))
        corrected.append(raw[-1] - change)
    assert raw[1] - raw[0] == pytest.approx(burn_dv, rel=ONE_PERCENT)
    assert abs(corrected[1] - corrected[0]) < 0.1 * burn_dv


def test_totals_and_comparison_row_are_consistent(absolute):
    from sim.jobs.compare import comparison_row

    out, s = absolute
    years = s["duration_days"] * 86400.0 / JULIAN_YEAR_S
    t = s["totals"]
    assert t["dv_corrected_per_sat_per_year_mps"] == pytest.approx(np.mean(_col(s, "dv_corrected_mps")) / years,
                                                                   rel=1e-12)
    assert isinstance(t["n_fallback_plans"], int) and t["n_fallback_plans"] >= 0
    for sat in s["satellites"]:
        assert sat["dv_corrected_mps"] == pytest.approx(sat["dv_total_mps"] - sat["dv_orbit_change_mps"], abs=1e-12)
    assert json.loads((out / "summary.json").read_text())["totals"] == t
    row = comparison_row("absolute", out, s)
    assert row["dv_corrected_per_sat_per_year_mps"] == pytest.approx(t["dv_corrected_per_sat_per_year_mps"], rel=1e-12)
    assert row["fallback_plans"] == t["n_fallback_plans"]


def test_dv_a_is_the_small_hohmann_transfer():
    """Exact Hohmann Δv (vis-viva) between a and a + da -> (n/2) da as da/a -> 0."""
    a1, da = 6928e3, 2e3
    a2 = a1 + da
    at = 0.5 * (a1 + a2)
    hohmann = (math.sqrt(MU * (2 / a1 - 1 / at)) - math.sqrt(MU / a1)
               + math.sqrt(MU / a2) - math.sqrt(MU * (2 / a2 - 1 / at)))
    dv = float(acc.dv_semi_major_axis_mps([a1], [a2], MU)[0])
    assert dv == pytest.approx(hohmann, rel=TENTH_PERCENT)
    assert float(acc.dv_semi_major_axis_mps([a2], [a1], MU)[0]) < 0.0


def test_dv_plane_is_the_small_plane_change():
    """Exact single-burn plane change 2 v sin(dp/2) (Vallado eq. 6-25) for di = 0.01 deg, dRAAN = 0.02 deg."""
    a, i = 6928e3, math.radians(53.0)
    di, dn = math.radians(0.01), math.radians(0.02)
    # angle between the two plane normals, exactly
    n1 = np.array([math.sin(i) * math.sin(0.0), -math.sin(i) * math.cos(0.0), math.cos(i)])
    n2 = np.array([math.sin(i + di) * math.sin(dn), -math.sin(i + di) * math.cos(dn), math.cos(i + di)])
    dp = math.acos(float(np.clip(n1 @ n2, -1, 1)))
    exact = 2 * math.sqrt(MU / a) * math.sin(dp / 2)
    dv = float(acc.dv_plane_mps([a], acc.plane_deviation_rad([di], [dn], [i]), [0.0], MU)[0])
    assert dv == pytest.approx(exact, rel=ONE_PERCENT)


def test_orbit_average_density_over_an_oblate_earth():
    """<exp(-c sin^2 u)> = exp(-c/2) I0(c/2), c = Re f sin^2 i / H, to first order in the flattening."""
    from scipy.special import i0

    f, a, i = 1 / 298.257223563, RE_M + 550e3, math.radians(97.5)
    rho = acc.orbit_average_density_kgpm3(lambda h, t: RHO0 * np.exp(-(h - H0_M) / SCALE_H_M), [a], [i], 0.0,
                                          RE_M, f)[0]
    c = RE_M * f * math.sin(i) ** 2 / SCALE_H_M
    expected = RHO0 * math.exp(-(a - RE_M - H0_M) / SCALE_H_M) * math.exp(-c / 2) * i0(c / 2)
    assert rho == pytest.approx(expected, rel=ONE_PERCENT)
    assert rho < RHO0 * math.exp(-(a - RE_M - H0_M) / SCALE_H_M)


def test_time_varying_floor_integrates_the_density_history():
    """rho(t) = rho0 (1 + t/T) on a spherical Earth: the integral is 3/2 of the static one over T = 10 days."""
    span_s = 10 * 86400.0
    a, i, b = 7e6, 0.9, 0.01
    static = acc.drag_floor_nominal_mps([a], [i], [b], span_s, lambda h, t: RHO0 + 0.0 * np.asarray(h),
                                        mu_m3ps2=MU, re_m=RE_M, rotation_radps=OMEGA_E)[0]
    ramp = acc.drag_floor_nominal_mps([a], [i], [b], span_s,
                                      lambda h, t: RHO0 * (1 + t / span_s) + 0.0 * np.asarray(h),
                                      mu_m3ps2=MU, re_m=RE_M, rotation_radps=OMEGA_E)[0]
    v = math.sqrt(MU / a)
    assert static == pytest.approx(0.5 * RHO0 * b * v**2 * (1 - OMEGA_E * a * math.cos(i) / v) ** 2 * span_s,
                                   rel=1e-9)
    assert ramp == pytest.approx(1.5 * static, rel=1e-9)


def test_compare_ranks_on_the_corrected_budget_and_says_why():
    """A policy with the smaller raw dv but the larger corrected one ranks second; ``why`` gives its figures."""
    import pandas as pd

    from sim.jobs.compare import rank_and_explain

    rows = [{"policy": "relative", "dv_per_sat_per_year_mps": 0.2, "dv_corrected_per_sat_per_year_mps": 6.4,
             "drag_dv_per_sat_per_year_mps": 6.6, "drag_floor_nominal_per_sat_per_year_mps": 5.9,
             "mean_altitude_avg_km": 545.2, "fallback_plans": 0},
            {"policy": "absolute", "dv_per_sat_per_year_mps": 5.9, "dv_corrected_per_sat_per_year_mps": 5.93,
             "drag_dv_per_sat_per_year_mps": 5.92, "drag_floor_nominal_per_sat_per_year_mps": 5.9,
             "mean_altitude_avg_km": 550.0, "fallback_plans": 2}]
    table = rank_and_explain(pd.DataFrame(rows))
    assert list(table["policy"]) == ["absolute", "relative"]
    assert list(table["rank"]) == [1, 2]
    rel = table.loc[1, "why"]
    assert "1.08x the cheapest" in rel and "1.08x the nominal-orbit drag floor" in rel and "545.2 km" in rel
    assert "overhead beyond its own drag -0.200" in rel
    assert "2 fallback plans" in table.loc[0, "why"]
