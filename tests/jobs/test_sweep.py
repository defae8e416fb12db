"""Tests of Monte Carlo sweeps (sim.jobs.sweep.job, sim.jobs.sweep.spec, sim.jobs.sweep.table).

The ``--vary`` grammar and its checks against a scenario need no cluster. The sweep itself runs a
24-satellite shell for a few days, 3 samples x 2 policies, on a two-process LocalCluster: once clean
(the reference table), once restarted after two finished runs are deleted, and once with a worker
process SIGKILLed while it runs a task; every run's row (all columns but the wall time) must be
identical to the clean sweep's.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.core.errors import ConfigError
from sim.jobs.arguments import add_sweep_arguments
from sim.jobs.run import load_run_scenario
from sim.jobs.sweep.job import plan_sweep, run_sweep
from sim.jobs.sweep.spec import DISTRIBUTIONS, bind, draw, parse_varies, parse_vary, run_seed, variant
from sim.jobs.sweep.table import NONDETERMINISTIC, PERCENTILES

SCENARIO = Path(__file__).resolve().parents[2] / "constellations" / "scenarios" / "walker_24_550.toml"
#: A horizon long enough for every satellite to be kept a few times, short enough for a quick test.
DAYS = 3.0
YEARS = DAYS * 86400.0 / (365.25 * 86400.0)
SAMPLES = 3
VARY = ["spacecraft.ballistic_spread_frac=uniform(0.02,0.1)", "spacecraft.injection_sigma_u_deg=uniform(0.001,0.01)",
        "execution_errors.magnitude_sigma_frac=loguniform(0.001,0.05)"]
DEG = math.pi / 180.0
#: Relative round-off allowed when a value goes through TOML text and back.
ROUND_TRIP = 1e-15


@pytest.fixture(scope="module")
def resolved():
    return load_run_scenario(SCENARIO).resolved_dict()


def deterministic(path: Path):
    table = pq.read_table(path)
    return table.drop_columns([c for c in NONDETERMINISTIC if c in table.column_names])


# -- the --vary grammar --------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, needle", [
    ("spacecraft.cd", "expected KEY=DIST"),
    ("spacecraft.cd=", "expected KEY=DIST"),
    ("spacecraft.cd=uniform(1,2", "must look like name(a,b)"),
    ("spacecraft.cd=unifrom(1,2)", "did you mean uniform"),
    ("spacecraft.cd=uniform(2,1)", "needs lo < hi"),
    ("spacecraft.cd=uniform(1)", "takes 2 numbers, got 1"),
    ("spacecraft.cd=uniform(1,x)", "takes 2 finite numbers"),
    ("spacecraft.cd=uniform(1,inf)", "takes 2 finite numbers"),
    ("spacecraft.cd=loguniform(0,2)", "needs 0 < lo < hi"),
    ("spacecraft.cd=normal(2,-1)", "needs sigma >= 0"),
    ("spacecraft.cd=choice()", "takes at least 1 value"),
    ("spacecraft.cd=choice(1,,2)", "empty argument"),
    ("spacecraft.cd=const(1,2)", "takes exactly 1 value"),
    ("cd=uniform(1,2)", "KEY must be section.key"),
    ("spacecraft.cd.x=uniform(1,2)", "only policy keys have three parts"),
])
def test_vary_syntax_errors_are_one_line_and_name_the_option(text, needle):
    with pytest.raises(ConfigError) as exc:
        parse_vary(text)
    msg = str(exc.value)
    assert msg.startswith("--vary: ") and needle in msg and "\n" not in msg


def test_a_key_varied_twice_is_an_error():
    with pytest.raises(ConfigError, match="varied twice"):
        parse_varies(["spacecraft.cd=const(2)", "spacecraft.cd=uniform(2,3)"])


@pytest.mark.parametrize("text, needle", [
    ("spacecraft.ballistc_spread_frac=uniform(0,0.1)", "did you mean ballistic_spread_frac"),
    ("spacecraf.cd=uniform(2,3)", "did you mean spacecraft"),
    ("spacecraft.ballistic_spread_frac=uniform(0.5,1.5)", "must be >= 0 and < 1 (fraction)"),
    ("spacecraft.injection_sigma_u_deg=uniform(-1,1)", "must be >= 0 and <= 180 (deg)"),
    ("spacecraft.injection_sigma_u_rad=const(4)", "<= 3.14159"),
    ("shells.total=uniform(10,20)", "is an integer key"),
    ("shells.total=choice(24,25.5)", "is an integer"),
    ("shells[3].altitude_km=const(550)", "index 3 out of range: the scenario has 1"),
    ("spacecraft[0].cd=const(2)", "is not an array of tables"),
    ("force_model.atmosphere=choice(vallado,msis)", "must be one of"),
    ("force_model.drag=const(maybe)", "is true or false"),
    ("scenario.seed=const(3)", "set by the sweep"),
    ("screening.volume_rtn_km=const(1)", "cannot be varied"),
    ("solar_level_sfu=uniform(70,250)", "needs [force_model] atmosphere = \"nrlmsis\""),
])
def test_vary_is_checked_against_the_scenario(resolved, text, needle):
    with pytest.raises(ConfigError) as exc:
        bind(parse_vary(text), resolved)
    assert needle in str(exc.value) and str(exc.value).startswith("--vary: ")


def test_units_convert_like_the_loader_and_inherited_values_follow(resolved):
    from sim.io.scenario.loader import load_scenario_text

    b = [bind(parse_vary("spacecraft.injection_sigma_u_deg=const(0.02)"), resolved),
         bind(parse_vary("shells.altitude_km=const(560)"), resolved),
         bind(parse_vary("execution_errors.pointing_sigma_deg=const(0.5)"), resolved),
         bind(parse_vary("force_model.drag=choice(false)"), resolved)]
    d = variant(resolved, b, draw(b, 0, 0))
    assert d["spacecraft"]["injection_sigma_u_rad"] == pytest.approx(0.02 * DEG, rel=ROUND_TRIP)
    assert d["shells"][0]["injection_sigma_u_rad"] == pytest.approx(0.02 * DEG, rel=ROUND_TRIP)
    assert resolved["shells"][0]["injection_sigma_u_rad"] != d["shells"][0]["injection_sigma_u_rad"]
    import tomli_w

    scn = load_scenario_text(tomli_w.dumps(d), "variant.toml")
    assert scn.shells[0].spacecraft.injection_sigma_u_rad == pytest.approx(0.02 * DEG, rel=ROUND_TRIP)
    assert scn.shells[0].altitude_m == 560e3
    assert scn.execution_errors.pointing_sigma_rad == pytest.approx(0.5 * DEG, rel=ROUND_TRIP)
    assert scn.force_model.drag is False


def test_solar_shortcuts_set_the_nrlmsis_inputs(resolved):
    import tomli_w

    from sim.io.scenario.loader import load_scenario_text

    msis = json.loads(json.dumps(resolved))
    fm = msis["force_model"]
    for k in ("rho0_kgpm3", "h0_m", "scale_height_m"):
        fm.pop(k)
    fm.update(atmosphere="nrlmsis", solar_activity="constant", f107_sfu=150.0, f107a_sfu=150.0, ap=15.0)
    b = [bind(parse_vary("solar_level_sfu=const(210)"), msis)]
    scn = load_scenario_text(tomli_w.dumps(variant(msis, b, draw(b, 0, 0))), "v.toml")
    assert (scn.force_model.f107_sfu, scn.force_model.f107a_sfu) == (210.0, 210.0)
    fm.update(solar_activity="cycle", cycle_period_s=4000 * 86400.0, f107_min_sfu=70.0, f107_max_sfu=180.0,
              cycle_min_epoch_utc="2019-12-01T00:00:00Z")
    for k in ("f107_sfu", "f107a_sfu"):
        fm.pop(k)
    b = [bind(parse_vary("solar_cycle_phase=const(0.25)"), msis)]
    scn = load_scenario_text(tomli_w.dumps(variant(msis, b, draw(b, 0, 0))), "v.toml")
    shift = np.datetime64("2026-01-01T00:00:00", "ms") - np.datetime64(scn.force_model.cycle_min_epoch_utc[:-1])
    assert shift / np.timedelta64(1, "D") == pytest.approx(1000.0, abs=1e-6)


def test_draws_are_reproducible_independent_per_key_and_inside_their_support(resolved):
    one = [bind(parse_vary(VARY[0]), resolved)]
    both = [bind(v, resolved) for v in parse_varies(VARY)]
    for i in range(50):
        a, b = draw(one, 7, i), draw(both, 7, i)
        assert a == draw(one, 7, i)
        assert a[one[0].vary.key] == b[one[0].vary.key]  # adding a key leaves the others' draws alone
        assert 0.02 <= b[both[0].vary.key] < 0.1 and 0.001 <= b[both[2].vary.key] <= 0.05
    assert draw(one, 7, 0) != draw(one, 8, 0) and draw(one, 7, 0) != draw(one, 7, 1)
    assert run_seed(7, 3) == run_seed(7, 3) != run_seed(7, 4) and 0 <= run_seed(7, 3) < 2**31


def test_policy_keys_are_validated_by_the_policy():
    plan = plan_sweep(SCENARIO, 2, ["policy.absolute.along_track_box_km=uniform(5,20)"], years=YEARS)
    box = plan.tasks[0].params["param.policy.absolute.along_track_box_km"]
    assert 5 <= box < 20 and f"along_track_box_km = {box!r}" in plan.tasks[0].toml
    with pytest.raises(ConfigError) as exc:
        plan_sweep(SCENARIO, 2, ["policy.absolute.along_track_box_km=uniform(-2,-1)"], years=YEARS)
    assert str(exc.value).startswith("--vary: sample 0 (policy.absolute.along_track_box_km=-1.")
    assert "): policy.absolute.along_track_box_km: must be > 0 (km), got -1." in str(exc.value)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lo=st.floats(1e-3, 1e3), width=st.floats(1e-3, 1e3), seed=st.integers(0, 2**32), sample=st.integers(0, 10**6))
def test_uniform_and_loguniform_draws_stay_in_their_support(resolved, lo, width, seed, sample):
    hi = lo + width
    for name in ("uniform", "loguniform"):
        b = [bind(parse_vary(f"spacecraft.drag_area_m2={name}({lo!r},{hi!r})"), resolved)]
        x = draw(b, seed, sample)["spacecraft.drag_area_m2"]
        assert lo <= x <= hi


def test_a_draw_outside_the_range_stops_the_sweep_before_any_run(tmp_path):
    with pytest.raises(ConfigError) as exc:
        plan_sweep(SCENARIO, 40, ["spacecraft.injection_sigma_a_m=normal(0,10)"], seed=1, years=YEARS)
    assert "drew -" in str(exc.value) and "must be >= 0 (m)" in str(exc.value)


def test_plan_pairs_the_policies_of_a_sample():
    plan = plan_sweep(SCENARIO, 4, VARY, "absolute,relative", seed=3, years=YEARS)
    assert plan.keys == sorted(plan.keys) and len(plan.tasks) == 8
    by_sample = {}
    for t in plan.tasks:
        by_sample.setdefault(t.sample, []).append(t)
    for tasks in by_sample.values():
        assert [t.policy for t in tasks] == ["absolute", "relative"]
        assert tasks[0].seed == tasks[1].seed and tasks[0].params == tasks[1].params
        assert tasks[0].toml == tasks[1].toml
    assert len({t.seed for t in plan.tasks}) == 4
    with pytest.raises(ConfigError, match="--policies: nosuch"):
        plan_sweep(SCENARIO, 2, VARY, "absolute,nosuch", years=YEARS)
    with pytest.raises(ConfigError, match="--samples"):
        plan_sweep(SCENARIO, 0, VARY, years=YEARS)


def test_the_command_line_declares_every_option():
    p = add_sweep_arguments(argparse.ArgumentParser(prog="keepsim sweep"))
    args = p.parse_args([str(SCENARIO), "--samples", "8", "--vary", VARY[0], "--vary", VARY[1], "--out", "d",
                         "--scheduler", "tcp://127.0.0.1:8786", "--seed", "4", "--years", "0.5"])
    assert (args.samples, args.vary, args.policies, args.scheduler, args.seed) == (
        8, VARY[:2], "absolute,relative", "tcp://127.0.0.1:8786", 4)
    assert all(name in p.format_help() for name in DISTRIBUTIONS)
    with pytest.raises(SystemExit):
        p.parse_args([str(SCENARIO), "--samples", "2", "--out", "d", "--scheduler", "tcp://x:1", "--workers", "3"])


# -- sweeps on a cluster -------------------------------------------------------------------------------------
def sweep(out: Path, **kw):
    return run_sweep(SCENARIO, SAMPLES, VARY, "absolute,relative", out, seed=5, years=YEARS, **kw)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The reference: the sweep on its own LocalCluster of 2 workers (the default path)."""
    out = tmp_path_factory.mktemp("sweep") / "clean"
    df = sweep(out, workers=2)
    return out, df


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                     silence_logs=50)
    yield c
    c.close()


@pytest.mark.slow
def test_sweep_writes_a_row_per_run_a_summary_and_a_plot(clean):
    out, df = clean
    assert len(df) == SAMPLES * 2 and list(df["key"]) == sorted(df["key"])
    assert set(df["fidelity"]) == {"numerical"} and (df["n_sats"] == 24).all()
    assert (df["duration_days"] == DAYS).all() and (df["n_manoeuvres"] > 0).all()
    for _, g in df.groupby("sample"):
        assert g["seed"].nunique() == 1 and g["param.spacecraft.ballistic_spread_frac"].nunique() == 1
    sat_total = np.array([np.sum(v) for v in df["sat_dv_mps"]])
    np.testing.assert_allclose(sat_total, df["dv_total_mps"], rtol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    for pol in ("absolute", "relative"):
        x = df.loc[df["policy"] == pol, "dv_per_sat_per_year_mps"].to_numpy()
        got = summary["policies"][pol]["dv_per_sat_per_year_mps"]
        for p in PERCENTILES:
            assert got[f"p{p}"] == pytest.approx(np.percentile(x, p), rel=1e-12)
    assert summary["n_finished"] == summary["n_runs"] == SAMPLES * 2
    assert "relative-absolute" in summary["paired"]
    assert (out / "dv_distribution.png").read_bytes()[:4] == b"\x89PNG"
    assert pq.read_table(out / "runs").num_rows == SAMPLES * 2  # the parts read as one dataset


@pytest.mark.slow
def test_a_restarted_sweep_runs_only_the_missing_runs_and_ends_with_the_same_table(clean, cluster, tmp_path):
    src, _ = clean
    out = tmp_path / "restart"
    shutil.copytree(src, out)
    (out / "runs.parquet").unlink()
    parts = sorted((out / "runs").glob("part-*.parquet"))
    removed = [parts[1], parts[4]]
    kept_wall = {p.name: pq.read_table(p)["wall_time_s"][0].as_py() for p in parts if p not in removed}
    for p in removed:
        p.unlink()
    sweep(out, scheduler=cluster.scheduler_address)
    assert all(p.exists() for p in removed)
    for name, wall in kept_wall.items():  # finished runs are not run again
        assert pq.read_table(out / "runs" / name)["wall_time_s"][0].as_py() == wall
    assert deterministic(out / "runs.parquet").equals(deterministic(src / "runs.parquet"))
    with pytest.raises(ConfigError, match="holds another sweep"):
        run_sweep(SCENARIO, SAMPLES, VARY[:1], "absolute,relative", out, seed=5, years=YEARS,
                  scheduler=cluster.scheduler_address)


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_no_result(clean, cluster, tmp_path):
    from distributed import Client

    src, _ = clean
    out = tmp_path / "killed"
    killed = {}

    def killer():
        with Client(cluster.scheduler_address) as c:
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and not killed:
                busy = {w: ks for w, ks in c.processing().items() if any("keepsim-sweep-" in str(k) for k in ks)}
                if busy and list((out / "runs").glob("part-*.parquet")):
                    worker = sorted(busy)[0]
                    pid = c.run(os.getpid, workers=[worker])[worker]
                    os.kill(pid, signal.SIGKILL)
                    killed[worker] = busy[worker]
                time.sleep(0.01)

    thread = threading.Thread(target=killer)
    thread.start()
    try:
        sweep(out, scheduler=cluster.scheduler_address)
    finally:
        thread.join()
    assert killed, "no worker was killed while running a task"
    assert deterministic(out / "runs.parquet").equals(deterministic(src / "runs.parquet"))
