"""Relative keeping with the whole common mode (issue 14): reference, group raises, band, ``common_mode = "none"``.

Analytic checks of the kernels of :mod:`policies.keeping.relative` and :mod:`policies.keeping.common_mode`,
then short runs of a 12-satellite Walker shell on the
mean path (``fidelity = "mean"``):

- the common mode carries a launch batch's common offsets of a, e, i, node and phase, so the J2 rate
  differences a biased shell shows against its reference are zero to first order (against the nominal
  inclination they are not: that was the old reference);
- a shell with a common bias in a and i spends no more than the same shell without it (+5 %), holds its box at
  every sample after acquisition and needs no fallback plan;
- a group raise is one Hohmann pair per satellite, (n/4) da per burn of the change it makes, all prograde, and
  the keeping between raises is prograde too;
- ``common_mode = "none"`` never raises the shell and reports the decay and its Δv worth.

Budgets are compared on ``dv_corrected_per_sat_per_year_mps`` (raw Δv minus the Δv worth of the change of the
mean elements): the raw figure depends on whether a keeping burn falls just before or just after the window's
end (and, with a group raise, on whether the raise is inside it).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from policies.base import PolicyContext, make_policy, validate_policy_table
from policies.keeping import (
    common_mode_deviation,
    hohmann_pair_dv_mps,
    raise_spacing_offset_m,
)
from sim.core.constants import EarthModel
from sim.core.errors import ConfigError
from tests.scenarios import EXPONENTIAL_500KM_KEYS, SPACECRAFT_260KG
from tests.tolerances import ONE_MM, THREE_PERCENT

MU = 3.986004418e14
EARTH = EarthModel()
A_M = EARTH.re_m + 550e3
I_RAD = np.deg2rad(53.0)
FIVE_PERCENT = 0.05

SHELL = ("""
[scenario]
name = "relative-{name}"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = {days}
seed = 3
[force_model]
j2 = true
drag = true
fidelity = "mean"
""" + EXPONENTIAL_500KM_KEYS + """[spacecraft]
""" + SPACECRAFT_260KG + """ballistic_spread_frac = 0.05
injection_sigma_a_m = 20.0
injection_sigma_u_deg = 0.005
injection_sigma_i_deg = 0.001
injection_sigma_raan_deg = 0.001
injection_sigma_e = 2e-5
{bias}
[[shells]]
kind = "walker-delta"
altitude_km = 550.0
inclination_deg = 53.0
total = 12
planes = 3
phasing = 1
[policy]
kind = "relative"
check_interval_s = 86400.0
[policy.relative]
spacing_box_km = 10.0
{relative}
[output]
sample_step_s = 3600.0
""")
#: a launch-batch bias: 300 m high and 0.015 deg more inclined (the acceptance check uses other values)
BIAS = "injection_bias_a_m = 300.0\ninjection_bias_i_deg = 0.015"


def _run(tmp_path_factory, name: str, days: float, bias: str = "", relative: str = ""):
    from sim.jobs.run import run

    d = tmp_path_factory.mktemp(name)
    path = d / "scenario.toml"
    path.write_text(SHELL.format(name=name, days=days, bias=bias, relative=relative))
    summary = run(path, d / "out", progress=False)
    tables = {k: pd.read_parquet(d / "out" / f"{k}.parquet") for k in ("samples", "manoeuvres", "events")}
    assert summary == json.loads((d / "out" / "summary.json").read_text())
    return summary, tables


def _context(nominal: np.ndarray, atmosphere=None) -> PolicyContext:
    n = len(nominal)
    return PolicyContext(earth=EARTH, epoch=np.datetime64("2026-01-01", "ns"), check_interval_s=86400.0, seed=0,
                         ids=tuple(f"S{k}" for k in range(n)), group=np.zeros(n), slot=np.arange(n),
                         nominal_mean=nominal, atmosphere=atmosphere)


def _view(nominal: np.ndarray, mean: np.ndarray, t_s: float, cd_area_m2=None, mass_kg=None):
    from sim.engine.fleet import Fleet, make_view

    n = len(nominal)
    fleet = Fleet(ids=tuple(f"S{k}" for k in range(n)), state_eci=np.zeros((n, 6)) + 1.0,
                  mass_kg=np.full(n, 260.0) if mass_kg is None else mass_kg, dry_mass_kg=np.full(n, 240.0),
                  cd_area_m2=np.full(n, 5.72) if cd_area_m2 is None else cd_area_m2, isp_s=np.full(n, 220.0),
                  thrust_n=np.full(n, np.nan), group=np.zeros(n), slot=np.arange(n), nominal_mean=nominal)
    return make_view(fleet, int(round(t_s * 1e9)), np.datetime64("2026-01-01", "ns"), EARTH, fleet.state_eci, mean,
                     mean)


def _walker(n_planes: int = 3, per_plane: int = 4) -> np.ndarray:
    return np.array([[A_M, 0.0, 0.0, I_RAD, 2 * np.pi * p / n_planes,
                      2 * np.pi * (s / per_plane + p / (n_planes * per_plane))]
                     for p in range(n_planes) for s in range(per_plane)])


# ---------------------------------------------------------------------------------------------- kernels
def test_common_mode_is_the_mean_of_every_element():
    """A common offset of all six mean elements plus zero-mean per-satellite scatter: D is the common offset,
    also when the phases straddle +/- pi."""
    rng = np.random.default_rng(5)
    nominal = _walker()
    common = np.array([250.0, 3e-5, -2e-5, 2.6e-4, 1.2e-3, np.pi - 1e-3])
    scatter = rng.normal(size=nominal.shape) * [20.0, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5]
    scatter -= scatter.mean(axis=0)
    mean = nominal + common + scatter
    mean[:, 4:] = np.mod(mean[:, 4:], 2 * np.pi)
    d = common_mode_deviation(mean, nominal)
    assert np.all(np.abs(d[:4] - common[:4]) <= [ONE_MM, 1e-12, 1e-12, 1e-12]), d[:4] - common[:4]
    # the angles: circular means (scatter 1e-5 rad averages out to ~1e-10 at second order)
    np.testing.assert_allclose(d[4], common[4], rtol=0, atol=1e-9)
    assert abs(np.mod(d[5] - common[5] + np.pi, 2 * np.pi) - np.pi) < 1e-9


def test_reference_carries_a_common_bias_so_it_drifts_with_the_shell():
    """The free differential drift of a biased shell is zero to first order when the reference carries the bias.

    A common +0.02 deg of inclination and +300 m of a changes every satellite's node and phase rates alike;
    against the policy's reference the J2 rate differences vanish, against the nominal slots the node's is
    ``d raan_dot / d i * di = -raan_dot tan i di`` ~ 4e-10 rad/s (and the phase's a similar amount).
    """
    from policies.keeping import reference_mean
    from policies.keeping.model import j2_rate_differences
    from sim.kernels.secular import secular_rates

    nominal = _walker()
    pol = make_policy("relative", {}, _context(nominal))
    t_s = 5 * 86400.0
    moved = reference_mean(nominal, t_s, EARTH)
    di, da = np.deg2rad(0.02), 300.0
    mean = moved + [da, 0.0, 0.0, di, 0.0, 0.0]
    mean[:, 4] += 0.01       # the common node drift the bias caused since the epoch
    mean[:, 5] += 0.3        # and the common phase drift
    view = _view(nominal, mean, t_s)
    ref = pol.reference.mean(view)
    np.testing.assert_allclose(ref[:, 3], nominal[:, 3] + di, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ref[:, 0], A_M + da, rtol=0, atol=ONE_MM)
    d_udot, d_raandot = j2_rate_differences(mean, ref, EARTH)
    np.testing.assert_allclose(np.r_[d_udot, d_raandot], 0.0, rtol=0, atol=1e-18)
    # the old reference (a, node and phase of the common mode, nominal i and e) saw a differential node drift
    old = ref.copy()
    old[:, 1:4] = moved[:, 1:4]
    _, d_raandot_old = j2_rate_differences(mean, old, EARTH)
    raan_dot = secular_rates(ref[:1], EARTH)[0, 4]
    np.testing.assert_allclose(d_raandot_old, -raan_dot * np.tan(I_RAD) * di, rtol=THREE_PERCENT)
    # and the configuration is untouched: the along-track deviations are the scatter's phase only (zero here)
    np.testing.assert_allclose(pol.tracked(view)["along_track_m"], 0.0, atol=ONE_MM)


def test_hohmann_pair_is_n_over_4_da_per_burn():
    """Vis-viva Hohmann pair against the first-order (n/4) da per burn; and the energy it adds."""
    da = np.array([100.0, 1e3, 15e3, -1e3])
    dv1, dv2 = hohmann_pair_dv_mps(np.full(4, A_M), A_M + da, MU)
    n = np.sqrt(MU / A_M**3)
    for dv in (dv1, dv2):  # the first-order formula is exact to O(da/a) relative
        assert np.all(np.abs(dv / (n / 4 * da) - 1.0) <= 1.5 * np.abs(da) / A_M), dv / (n / 4 * da) - 1.0
    # the first burn's apoapsis is the target radius (vis-viva)
    v = np.sqrt(MU / A_M) + dv1
    a_transfer = 1.0 / (2.0 / A_M - v**2 / MU)
    np.testing.assert_allclose(2 * a_transfer - A_M, A_M + da, rtol=0, atol=ONE_MM)


def test_raise_spacing_offset_puts_the_vertex_on_the_back_edge():
    """After the raise, lambda(t) = lambda0 + (v_J2 - 3/2 n da) t - 3/2 T t^2 has its minimum at -W."""
    n = np.sqrt(MU / A_M**3)
    w = 9500.0
    along = np.array([-3000.0, 0.0, 4000.0, 9000.0])
    drag = np.array([-2e-9, -8e-9, -1e-8, -4e-9])
    rate = np.array([0.0, 1e-3, -2e-3, 0.0])
    da = raise_spacing_offset_m(along, drag, rate, n, w)
    t = np.linspace(0.0, 1e8, 200001)[None, :]
    lam = along[:, None] + (rate - 1.5 * n * da)[:, None] * t - 1.5 * drag[:, None] * t**2
    np.testing.assert_allclose(lam.min(axis=1), -w, rtol=0, atol=1.0)
    assert np.all(da > 0)  # more drag than the reference: the satellite is left higher, to drift back first
    # no differential drag: the raise only stops the drift
    np.testing.assert_allclose(raise_spacing_offset_m(along, 0.0 * drag, rate, n, w), rate / (1.5 * n))


def test_band_is_centred_on_nominal_by_default_and_configurable():
    nominal = _walker()
    h = A_M - EARTH.re_m
    default = make_policy("relative", {}, _context(nominal))
    assert default.band(A_M, EARTH) == pytest.approx((h - 15e3, h + 15e3))
    around = make_policy("relative", {"band_around_nominal_km": [-5.0, 25.0]}, _context(nominal))
    assert around.band(A_M, EARTH) == pytest.approx((h - 5e3, h + 25e3))
    absolute = make_policy("relative", {"altitude_band_km": [540.0, 570.0]}, _context(nominal))
    assert absolute.band(A_M, EARTH) == pytest.approx((540e3, 570e3))
    with pytest.raises(ConfigError, match="band_around_nominal_km"):
        make_policy("relative", {"band_around_nominal_km": [5.0, -5.0]}, _context(nominal))
    with pytest.raises(ConfigError, match="common_mode"):
        validate_policy_table("relative", {"common_mode": "never"})
    assert validate_policy_table("relative", {"common_mode": "none"}).common_mode == "none"


def test_group_raise_is_one_prograde_pair_per_satellite_with_its_spacing_share():
    """At the band floor every satellite gets one Hohmann pair starting at the same instant; the satellites
    with more drag are raised more (their spacing correction rides on the raise)."""
    from sim.forces.atmosphere.exponential import ExponentialAtmosphere

    atmosphere = ExponentialAtmosphere(6.967e-13, 500e3, 63.822e3)
    nominal = _walker()
    n_sat = len(nominal)
    pol = make_policy("relative", {"band_around_nominal_km": [-1.0, 1.0]}, _context(nominal, atmosphere))
    mean = nominal.copy()
    mean[:, 0] -= 1.2e3  # the shell decayed below its floor
    area = 5.72 * (1.0 + 0.05 * np.linspace(-1.0, 1.0, n_sat))
    view = _view(nominal, mean, 0.0, cd_area_m2=area)
    plan = pol.check(view)
    rows = pd.DataFrame(plan.impulses.rows())
    assert set(rows["kind"]) == {"group_raise"} and len(rows) == 2 * n_sat
    assert (rows["dv_t_mps"] > 0).all()
    first = rows.groupby("sat_id")["t_ns"].min()
    assert first.nunique() == 1
    per_sat = rows.groupby("sat_id", sort=False)["dv_t_mps"].sum().loc[list(view.ids)].to_numpy()
    n = np.sqrt(MU / A_M**3)
    # the shell is raised by 2.2 km to the band top, each satellite by that plus its spacing share (< 100 m)
    np.testing.assert_allclose(per_sat, n / 2 * 2.2e3, rtol=100.0 / 2.2e3)
    assert np.corrcoef(area, per_sat)[0, 1] > 0.95  # more drag, raised more
    assert pol.n_group_raises == 1
    # while it raises, the shell is not planned again
    later = _view(nominal, mean, 3600.0, cd_area_m2=area)
    assert len(pol.check(later).impulses) == 0


# ---------------------------------------------------------------------------------------------- runs
DAYS = 50.0


@pytest.fixture(scope="module")
def unbiased(tmp_path_factory):
    return _run(tmp_path_factory, "unbiased", DAYS)


@pytest.fixture(scope="module")
def biased(tmp_path_factory):
    return _run(tmp_path_factory, "biased", DAYS, bias=BIAS)


def test_a_common_launch_bias_costs_nothing(unbiased, biased):
    """Common a and i bias: no more than the unbiased shell + 5 % (corrected figure: the raw one depends on
    where the window ends), every box held after acquisition, no fallback plan, no normal burns."""
    for summary, tables in (unbiased, biased):
        assert summary["totals"]["n_fallback_plans"] == 0
        assert all(s["time_in_box_fraction"] == 1.0 for s in summary["satellites"])
        assert np.abs(tables["manoeuvres"]["dv_n_mps"]).max() == 0.0
    cost = {name: s["totals"]["dv_corrected_per_sat_per_year_mps"] for name, (s, _t) in
            (("unbiased", unbiased), ("biased", biased))}
    assert cost["unbiased"] > 1.0  # it does pay for the drag
    assert cost["biased"] <= (1.0 + FIVE_PERCENT) * cost["unbiased"], cost
    # the bias was flown: the shell started 300 m high and 0.015 deg more inclined, and stays so
    samples = biased[1]["samples"]
    first = samples.groupby("sat_id").head(1)
    assert np.mean(first["mean_a_m"]) - A_M == pytest.approx(300.0, abs=30.0)
    assert np.rad2deg(np.mean(samples["mean_i_rad"]) - I_RAD) == pytest.approx(0.015, abs=0.003)


def test_keeping_between_raises_is_prograde(unbiased):
    """Against a reference decay slower than the shell's least every satellite only has to be raised: after
    acquisition (10 days: the injection errors) under 10 % of the keeping Δv is retrograde (the old forcing
    relative to the shell-mean drag: ~50 %)."""
    man = unbiased[1]["manoeuvres"]
    keep = man[(man["kind"] == "keeping") & (man["t_ns"] > 10 * 86400e9)]
    assert len(keep) >= 12
    retro = keep["dv_t_mps"].clip(upper=0.0).abs().sum()
    assert retro <= 0.10 * keep["dv_t_mps"].abs().sum()


@pytest.fixture(scope="module")
def narrow(tmp_path_factory):
    """A 1 km band (+/-0.5 km around nominal): the shell reaches the floor in ~12 days and is raised."""
    return _run(tmp_path_factory, "narrow", 30.0, relative="band_around_nominal_km = [-0.5, 0.5]")


@pytest.fixture(scope="module")
def none_mode(tmp_path_factory):
    return _run(tmp_path_factory, "none", 30.0,
                relative='common_mode = "none"\nband_around_nominal_km = [-0.5, 0.5]')


def test_group_raise_costs_n_over_4_da_per_burn_of_the_flown_change(narrow):
    """Each satellite's pair against the change of its mean a across the raise (samples an hour either side)."""
    summary, t = narrow
    man, samples = t["manoeuvres"], t["samples"]
    raise_ = man[man["kind"] == "group_raise"]
    assert raise_["sat_id"].nunique() == 12 and len(raise_) == 24  # one pair per satellite: one raise
    assert (raise_["dv_t_mps"] > 0).all()
    assert summary["relative_common_mode"][next(iter(summary["relative_common_mode"]))]["n_group_raises"] == 1
    for sid, pair in raise_.groupby("sat_id"):
        s = samples[samples["sat_id"] == sid]
        before = s[s["t_ns"] < pair["t_ns"].min()].iloc[-1]
        after = s[s["t_ns"] > pair["t_ns"].max()].iloc[0]
        n = np.sqrt(MU / before["mean_a_m"] ** 3)
        da = after["mean_a_m"] - before["mean_a_m"]
        assert da > 0.9e3
        np.testing.assert_allclose(pair["dv_t_mps"].to_numpy(), n / 4 * da, rtol=THREE_PERCENT)
    assert all(s["time_in_box_fraction"] == 1.0 for s in summary["satellites"])
    assert summary["totals"]["n_fallback_plans"] == 0


def test_common_mode_none_never_raises_and_reports_the_decay(none_mode, narrow):
    summary, t = none_mode
    man, samples = t["manoeuvres"], t["samples"]
    assert not (man["kind"] == "group_raise").any()
    entry = next(iter(summary["relative_common_mode"].values()))
    assert entry["common_mode"] == "none" and entry["n_group_raises"] == 0
    act = samples.sort_values("t_ns").groupby("sat_id")["mean_a_m"]
    decay_km = float(np.mean(act.last() - act.first())) / 1e3
    assert entry["altitude_change_km"] == pytest.approx(decay_km, abs=1e-6)
    assert decay_km < -0.8  # below the floor of the narrow band: 'free' raised it, 'none' did not
    assert f"decayed by {-decay_km:.2f} km" in entry["note"]
    sats = summary["satellites"]
    # the Δv worth of the decay, (n/2) da per satellite (Gauss), is in dv_orbit_change_mps ...
    worth = np.array([s["dv_orbit_change_mps"] for s in sats])
    assert np.mean(worth) == pytest.approx(entry["dv_worth_of_change_per_sat_mps"], rel=1e-6)
    n = np.sqrt(MU / A_M**3)
    assert np.mean(worth) == pytest.approx(0.5 * n * decay_km * 1e3, rel=THREE_PERCENT)
    # ... so the corrected budget is the drag impulse the shell flew (tangential keeping: energy balance)
    corrected = np.sum([s["dv_corrected_mps"] for s in sats])
    drag = np.sum([s["drag_dv_mps"] for s in sats])
    assert corrected == pytest.approx(drag, rel=THREE_PERCENT)
    # and the raw budget is only the differential keeping, a small part of it
    raw = np.sum([s["dv_total_mps"] for s in sats])
    assert raw < 0.5 * corrected
    assert all(s["time_in_box_fraction"] == 1.0 for s in sats)
    assert summary["totals"]["n_fallback_plans"] == 0


def test_band_cycles_measure_the_rate_between_raises():
    """Three raises of two satellites 100 and 110 days apart: two cycles, their Δv per satellite and the rate."""
    import pandas as pd

    from policies.keeping import band_cycles
    from sim.core.constants import JULIAN_YEAR_S

    day = 86_400 * 10**9
    rows = []
    for t_raise in (10, 110, 220):  # a raise is a pair of burns half an orbit apart
        for sid in ("A", "B"):
            rows += [{"sat_id": sid, "t_ns": t_raise * day + dt, "kind": "group_raise", "status": "executed",
                      "dv_mps": 4.0} for dt in (0, 2_900 * 10**9)]
    rows += [{"sat_id": "A", "t_ns": 50 * day, "kind": "keeping", "status": "executed", "dv_mps": 0.2},
             {"sat_id": "B", "t_ns": 150 * day, "kind": "keeping", "status": "refused", "dv_mps": 9.0}]
    out = band_cycles(pd.DataFrame(rows), ["A", "B"], 300 * 86400.0)
    assert out["band_cycles_complete"] == 2
    assert out["band_cycle_days"] == pytest.approx([100.0, 110.0])
    assert out["dv_per_band_cycle_per_sat_mps"] == pytest.approx([8.1, 8.0])
    assert out["dv_per_sat_per_year_over_band_cycles_mps"] == pytest.approx(16.1 / (210 * 86400 / JULIAN_YEAR_S))
    one_raise = band_cycles(pd.DataFrame(rows[:4]), ["A", "B"], 300 * 86400.0)
    assert one_raise["dv_per_sat_per_year_over_band_cycles_mps"] is None


def test_relative_reference_is_the_common_mode():
    """Moving every satellite by the same phase and a does not change the relative deviations."""
    from policies.base import PolicyContext
    from sim.core.constants import EarthModel
    from sim.engine.fleet import Fleet, make_view

    earth = EarthModel()
    n = 6
    nominal = np.array([[earth.re_m + 550e3, 0, 0, np.deg2rad(53), 0.3 * (k // 3), 2 * np.pi * k / 3]
                        for k in range(n)])
    ctx = PolicyContext(earth=earth, epoch=np.datetime64("2026-01-01", "ns"), check_interval_s=86400.0, seed=0,
                        ids=tuple(f"S{k}" for k in range(n)), group=np.zeros(n), slot=np.arange(n),
                        nominal_mean=nominal)
    pol = make_policy("relative", {}, ctx)
    fleet = Fleet(ids=ctx.ids, state_eci=np.zeros((n, 6)) + 1.0, mass_kg=np.full(n, 100.0),
                  dry_mass_kg=np.full(n, 90.0), cd_area_m2=np.ones(n), isp_s=np.full(n, 200.0),
                  thrust_n=np.full(n, np.nan), group=np.zeros(n), slot=np.arange(n), nominal_mean=nominal)
    from policies.keeping import reference_mean

    t_s = 1000.0
    moved = reference_mean(nominal, t_s, earth)
    moved[:, 0] -= 800.0          # common decay
    moved[:, 5] += 0.01           # common phase drift
    moved[2, 5] += 1e-4           # one satellite ahead by 1e-4 rad
    view = make_view(fleet, int(t_s * 1e9), ctx.epoch, earth, fleet.state_eci, moved, moved)
    dev = pol.tracked(view)["along_track_m"]
    a_common = moved[0, 0]
    expected = np.full(n, -a_common * 1e-4 / n)  # everybody is behind the new mean phase by 1e-4/n
    expected[2] += a_common * 1e-4
    np.testing.assert_allclose(dev, expected, atol=1e-3)
