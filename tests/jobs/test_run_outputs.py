"""Run outputs: the Rerun recording of a real run read back, user plugins by module:Class, replay."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pandas as pd

from tests.scenarios import EXPONENTIAL_500KM_KEYS, WALKER_4_550

SCENARIO = ("""
[scenario]
name = "tiny"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = 0.5
seed = 2
[force_model]
j2 = true
drag = true
""" + EXPONENTIAL_500KM_KEYS + """[spacecraft]
mass_kg = 100.0
drag_area_m2 = 1.0
cd = 2.2
isp_s = 220.0
propellant_kg = 2.0
""" + WALKER_4_550 + """[policy]
kind = "{kind}"
check_interval_s = 3600.0
[output]
sample_step_s = 600.0
""")


def test_rrd_of_a_run_matches_its_tables(tmp_path):
    from sim.jobs.run import run
    from sim.record.rerun import read_rrd

    path = tmp_path / "tiny.toml"
    path.write_text(SCENARIO.format(kind="deadband"))
    out = tmp_path / "out"
    run(path, out, rrd=str(out / "run.rrd"), progress=False)
    samples = pd.read_parquet(out / "samples.parquet")
    rec = read_rrd(out / "run.rrd")
    pos = rec["positions"]
    merged = pos.merge(samples, on=["t_ns", "sat_id"])
    assert len(merged) == len(samples)
    err_km = np.abs(merged[["x_km", "y_km", "z_km"]].to_numpy() - merged[["x_m", "y_m", "z_m"]].to_numpy() / 1e3)
    assert err_km.max() < 1e-3  # float32 storage: better than a metre
    alt = rec["altitude"].merge(samples, on=["t_ns", "sat_id"])
    assert len(alt) == len(samples)


def test_replay_builds_the_same_recording(tmp_path):
    from sim.jobs.run import replay, run
    from sim.record.rerun import read_rrd

    path = tmp_path / "tiny.toml"
    path.write_text(SCENARIO.format(kind="none"))
    out = tmp_path / "out"
    run(path, out, progress=False)
    replay(out, tmp_path / "again.rrd")
    rec = read_rrd(tmp_path / "again.rrd")
    assert rec["positions"]["sat_id"].nunique() == 4


def test_user_plugin_policy_by_module_and_class(tmp_path, monkeypatch):
    plugin = tmp_path / "my_keeping_plugin.py"
    plugin.write_text(textwrap.dedent('''
        from sim.engine.manoeuvres import ImpulseTable, Plan

        class Kick:
            name = "kick"

            def __init__(self, config, context):
                self.done = False

            def check(self, view):
                if self.done:
                    return Plan()
                self.done = True
                rows = [{"sat_id": view.ids[0], "t_ns": view.t_ns + 60_000_000_000, "dv_t_mps": 0.05,
                         "kind": "plugin", "policy": "kick"}]
                return Plan(impulses=ImpulseTable.from_rows(rows))
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    from sim.jobs.run import run

    path = tmp_path / "tiny.toml"
    path.write_text(SCENARIO.format(kind="my_keeping_plugin:Kick"))
    summary = run(path, tmp_path / "out", progress=False, allow_plugin=True)  # a plugin is code: asked for
    assert summary["totals"]["n_manoeuvres"] == 1
    man = pd.read_parquet(tmp_path / "out" / "manoeuvres.parquet")
    assert man["kind"].tolist() == ["plugin"]
    sys.modules.pop("my_keeping_plugin", None)
