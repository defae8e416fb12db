"""Absolute and relative station keeping: boxes, cost against the drag floor, cadence, fallbacks."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from policies.base import make_policy, validate_policy_table
from sim.core.errors import ConfigError

MU = 3.986004418e14
BOX_M = 5000.0

SINGLE = """
[scenario]
name = "single-absolute"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = {days}
seed = 1
[force_model]
j2 = true
drag = true
atmosphere = "exponential"
rho0_kgpm3 = 6.967e-13
h0_km = 500.0
scale_height_km = 63.822
[spacecraft]
mass_kg = 260.0
drag_area_m2 = 2.6
cd = 2.2
isp_s = 220.0
propellant_kg = 20.0
[[satellites]]
id = "SAT"
elements = "mean"
altitude_km = 550.0
e = 0.0
i_deg = 53.0
raan_deg = 0.0
argp_deg = 0.0
mean_anomaly_deg = 0.0
[policy]
kind = "absolute"
check_interval_s = 21600.0
[policy.absolute]
along_track_box_km = {box_km}
{extra}
[output]
sample_step_s = 1800.0
"""


def _run(tmp_path, text, name="s"):
    from sim.jobs.run import run

    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / name
    summary = run(path, out, progress=False)
    return summary, pd.read_parquet(out / "samples.parquet"), pd.read_parquet(out / "manoeuvres.parquet"), \
        pd.read_parquet(out / "events.parquet")


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("keep"), SINGLE.format(days=60.0, box_km=BOX_M / 1e3, extra=""))


def test_absolute_keeps_the_box_after_acquisition(single):
    summary, samples, _m, _e = single
    sat = summary["satellites"][0]
    assert sat["time_in_box_fraction"] == 1.0
    assert np.abs(samples["dev_along_track_dev_m"]).max() <= BOX_M


def test_absolute_spends_close_to_the_drag_floor(single):
    sat = single[0]["satellites"][0]
    assert sat["drag_dv_mps"] > 0.5
    assert sat["dv_total_mps"] <= 1.05 * sat["drag_dv_mps"]
    # and it does not keep for free: at least 90 % of the drag impulse is made up
    assert sat["dv_total_mps"] >= 0.9 * sat["drag_dv_mps"]


def test_absolute_cadence_is_the_parabolic_cycle(single):
    """T = sqrt(32 W / (3 n |a_dot|)) with a_dot the measured mean decay rate between burns."""
    _s, samples, man, _e = single
    a = samples["mean_a_m"].to_numpy()
    t = samples["t_ns"].to_numpy() / 1e9
    da, dt = np.diff(a), np.diff(t)
    natural = da < 0
    a_dot = np.sum(da[natural]) / np.sum(dt[natural])
    n = np.sqrt(MU / np.mean(a) ** 3)
    cycle = np.sqrt(32 * BOX_M / (3 * n * abs(a_dot)))
    burns = np.sort(man["t_ns"].to_numpy()) / 1e9
    spacing = np.diff(burns)
    assert len(burns) >= 10
    assert np.mean(spacing) == pytest.approx(cycle, rel=0.10)


def test_infeasible_box_falls_back_with_an_event(tmp_path):
    """A burn limit far too small for the box makes every plan infeasible: logged fallback, no crash."""
    extra = "max_dv_per_burn_mps = 1e-5"
    summary, _s, man, events = _run(tmp_path, SINGLE.format(days=12.0, box_km=2.0, extra=extra), "inf")
    assert (events["kind"] == "plan_fallback").any()
    assert (man["kind"] == "fallback").any()
    assert summary["satellites"][0]["n_manoeuvres"] > 0


def test_policy_configs_reject_unknown_keys_and_bad_values():
    with pytest.raises(ConfigError, match="unknown key"):
        validate_policy_table("absolute", {"along_track_box": 10})
    with pytest.raises(ConfigError, match="along_track_box_km"):
        validate_policy_table("absolute", {"along_track_box_km": -1.0})
    with pytest.raises(ConfigError, match="common_mode"):
        validate_policy_table("relative", {"common_mode": "sometimes"})
    cfg = validate_policy_table("relative", {"spacing_box_km": 5.0, "altitude_band_km": [530.0, 560.0]})
    assert cfg.spacing_box_m == 5000.0 and cfg.altitude_band_m == (530e3, 560e3)
    cfg = validate_policy_table("absolute", {"along_track_box_m": 2500.0})
    assert cfg.along_track_box_m == 2500.0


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
    from policies.keeping.absolute import reference_mean

    t_s = 1000.0
    moved = reference_mean(nominal, t_s, earth)
    moved[:, 0] -= 800.0          # common decay
    moved[:, 5] += 0.01           # common phase drift
    moved[2, 5] += 1e-4           # one satellite ahead by 1e-4 rad
    view = make_view(fleet, int(t_s * 1e9), ctx.epoch, earth, fleet.state_eci, moved, moved)
    dev = pol.tracked(view)["along_track_dev_m"]
    a_common = moved[0, 0]
    expected = np.full(n, -a_common * 1e-4 / n)  # everybody is behind the new mean phase by 1e-4/n
    expected[2] += a_common * 1e-4
    np.testing.assert_allclose(dev, expected, atol=1e-3)


@pytest.mark.slow
def test_shell_keeps_every_box_under_both_policies(tmp_path):
    """24-satellite shell, both policies: every box held at every sample after acquisition."""
    from sim.jobs.compare import compare
    from sim.jobs.demo import bundled_scenario

    table = compare(bundled_scenario(), ["absolute", "relative"], tmp_path / "cmp", years=0.25, workers=2)
    assert set(table["policy"]) == {"absolute", "relative"}
    for policy in ("absolute", "relative"):
        doc = json.loads((tmp_path / "cmp" / policy / "summary.json").read_text())
        assert all(s["time_in_box_fraction"] == 1.0 for s in doc["satellites"]), policy
    absolute = table.set_index("policy").loc["absolute", "dv_per_sat_per_year_mps"]
    relative = table.set_index("policy").loc["relative", "dv_per_sat_per_year_mps"]
    assert relative < absolute
    for name in ("comparison.csv", "cumulative_dv.png", "deviation_envelopes.png", "dv_per_satellite.png"):
        assert (tmp_path / "cmp" / name).stat().st_size > 0


def test_resumed_absolute_and_relative_runs_give_identical_tables(tmp_path):
    """OSQP warm starts are part of the checkpoint, so resumed plans are bit-identical."""
    from sim.jobs.run import RunInterrupted, run

    text = SINGLE.format(days=10.0, box_km=2.0, extra="").replace("propellant_kg = 20.0", """propellant_kg = 20.0
ballistic_spread_frac = 0.3
injection_sigma_a_m = 30.0""").replace('[[satellites]]', '''[[shells]]
kind = "walker-delta"
altitude_km = 550.0
inclination_deg = 53.0
total = 4
planes = 2
phasing = 1
[[satellites]]''')
    for policy in ("absolute", "relative"):
        path = tmp_path / f"{policy}.toml"
        path.write_text(text.replace('kind = "absolute"', f'kind = "{policy}"')
                        + "[policy.relative]\nspacing_box_km = 1.0\n")
        run(path, tmp_path / f"{policy}-full", progress=False)
        with pytest.raises(RunInterrupted):
            run(path, tmp_path / f"{policy}-cut", progress=False, stop_after_samples=250)
        run(None, tmp_path / f"{policy}-cut", resume=True, progress=False)
        for name in ("samples", "manoeuvres", "events"):
            full = pd.read_parquet(tmp_path / f"{policy}-full" / f"{name}.parquet")
            cut = pd.read_parquet(tmp_path / f"{policy}-cut" / f"{name}.parquet")
            pd.testing.assert_frame_equal(full, cut, check_exact=True)
        assert len(pd.read_parquet(tmp_path / f"{policy}-full" / "manoeuvres.parquet")) > 0


def test_no_burn_in_eclipse_keeps_burns_in_sunlight(tmp_path):
    from sim.kernels.mean_elements import cartesian_to_mean
    from sim.kernels.shadow import in_earth_shadow

    extra = "no_burn_in_eclipse = true"
    summary, samples, man, _e = _run(tmp_path, SINGLE.format(days=12.0, box_km=2.0, extra=extra), "ecl")
    assert len(man) >= 2
    epoch = np.datetime64("2026-01-01T00:00:00", "ns")
    from sim.core.constants import EarthModel
    from sim.propagation.fleet import ForceModel, propagate_states

    earth = EarthModel()
    for _, row in man.iterrows():
        before = samples[samples["t_ns"] <= row["t_ns"]].iloc[-1]
        state0 = before[["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]].to_numpy(dtype=float)[None]
        dt = (row["t_ns"] - before["t_ns"]) / 1e9
        st = propagate_states(ForceModel(earth, None), state0, np.array([0.0, dt])).state_eci[0, -1]
        mean = cartesian_to_mean(st, earth)
        assert not in_earth_shadow(epoch, np.array([row["t_ns"] / 1e9]), mean, earth, np.array([mean[5]]))[0]


def _states_at_burns(samples, man, earth):
    """Inertial states at each manoeuvre time, propagated from the last sample before it."""
    from sim.propagation.fleet import ForceModel, propagate_states

    out = []
    for _, row in man.iterrows():
        before = samples[samples["t_ns"] <= row["t_ns"]].iloc[-1]
        state0 = before[["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]].to_numpy(dtype=float)[None]
        dt = (row["t_ns"] - before["t_ns"]) / 1e9
        out.append(propagate_states(ForceModel(earth, None), state0, np.array([0.0, dt])).state_eci[0, -1])
    return np.array(out)


def test_ground_station_mask_keeps_burns_out_of_contacts(tmp_path):
    """Four equatorial stations with a 5 deg mask cover about 40 % of the node slots: with the mask no
    burn is made over a station (to the mean-orbit prediction's accuracy), without it some are."""
    from sim.core.constants import EarthModel
    from sim.kernels.stations import elevation_rad

    stations = [[0.0, lon, 5.0] for lon in (0.0, 90.0, 180.0, 270.0)]
    earth = EarthModel()
    epoch = np.datetime64("2026-01-01T00:00:00", "ns")
    st_rad = np.deg2rad(np.array(stations))
    elev, in_box = {}, {}
    window = "window_orbits = 3"  # more slots to choose from when some are masked
    for name, extra in (("free", window), ("masked", f"{window}\nburn_mask_stations_deg = {stations}")):
        summary, samples, man, _e = _run(tmp_path, SINGLE.format(days=12.0, box_km=2.0, extra=extra), name)
        assert len(man[man["kind"] == "keeping"]) >= 4  # (and the fallback pairs obey the mask too)
        in_box[name] = summary["satellites"][0]["time_in_box_fraction"]
        states = _states_at_burns(samples, man, earth)
        elev[name] = np.rad2deg(elevation_rad(states[:, :3], epoch, man["t_ns"].to_numpy() / 1e9, st_rad, earth))
    assert np.any(elev["free"] >= 5.0)  # unmasked plans do burn in contacts
    assert np.all(elev["masked"] < 5.0 + 1.0)  # 1 deg: mean-orbit position (~10 km) seen near the horizon
    # some plans find no feasible impulses among the unmasked slots and take the logged fallback pair, which
    # restores a but not the phase (measured: twice in the 12 days, 96 % of the time in the box against 100 %)
    assert in_box["masked"] >= in_box["free"] - 0.1, in_box


def test_station_mask_is_validated():
    cfg = validate_policy_table("relative", {"burn_mask_stations_deg": [[52.2, 4.4, 5.0]]})
    np.testing.assert_allclose(cfg.burn_mask_stations_rad, np.deg2rad([[52.2, 4.4, 5.0]]))
    for policy in ("absolute", "relative"):
        for bad in ([[95.0, 0.0, 5.0]], [[0.0, 0.0, 90.0]], [[0.0, 0.0]], [], "here", [[0.0, 400.0, 5.0]]):
            with pytest.raises(ConfigError, match="burn_mask_stations_deg"):
                validate_policy_table(policy, {"burn_mask_stations_deg": bad})


def test_along_track_drift_closed_form_equals_the_full_free_drift():
    """The phase-free closed form of the along-track output (used to probe the whole shell) is the
    along-track output of the full free drift (transition + drag + J2 + plane terms)."""
    from policies.keeping.model import J2Coupling, along_track_drift, free_drift

    rng = np.random.default_rng(3)
    r0, i0, n = 6.928e6, 0.925, 40
    x = rng.normal(size=(n, 6)) * [100.0, 0.1, 0.1, 1e-5, 100.0, 0.1]
    drag = -rng.uniform(1e-7, 1e-6, n)
    d_udot, d_raandot = rng.normal(size=(2, n)) * 1e-9
    u_now = rng.uniform(0.0, 2 * np.pi, n)
    coupling = J2Coupling(*(rng.normal(size=(5, n)) * [[1e-12], [1e-6], [1e-12], [1e-6], [1e-6]]))
    plane = {"d_idot": rng.normal(size=n) * 1e-12, "coupling": coupling}
    period = 2 * np.pi * np.sqrt(r0**3 / MU)
    shared = 0.25 * period * np.arange(80)
    per_sat = shared[None, :] + rng.uniform(0.0, 1e4, (n, 1))
    for t in (shared, per_sat):
        for kw in ({}, plane):
            full = free_drift(r0, MU, i0, t, x, drag, d_udot, d_raandot, u_now, **kw)[..., 0]
            fast = along_track_drift(r0, MU, i0, t, x, drag, d_udot, d_raandot, kw.get("d_idot"),
                                     kw.get("coupling"))
            np.testing.assert_allclose(fast, full, rtol=0, atol=1e-6)  # 1 um on ~100 km
