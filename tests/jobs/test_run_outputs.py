"""Run outputs: the Rerun recording of a real run read back, user plugins by module:Class, replay, and the extra
products of ``[output] formats`` (the recording, OEM files)."""

from __future__ import annotations

import re
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest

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


# -- [output] formats: the extra products of a run ---------------------------------------------------------------
def _with_formats(small_scenario_file, formats: str, **overrides):
    path = small_scenario_file(name="fmt/run", **overrides)
    path.write_text(path.read_text() + f"formats = {formats}\n")
    return path


def _oem_bodies(folder) -> dict:
    """Each OEM file's text without its CREATION_DATE line (the only line that depends on when it was written)."""
    return {p.name: [line for line in p.read_text().splitlines() if not line.startswith("CREATION_DATE")]
            for p in sorted(folder.glob("*.oem"))}


def test_formats_rerun_writes_the_recording_that_rrd_writes(tmp_path, small_scenario_file):
    """``formats = ["rerun"]`` writes DIR/<name>.rrd (the name made a safe file name), the recording of --rrd."""
    from sim.jobs.run import run
    from sim.record.rerun import read_rrd

    scn = _with_formats(small_scenario_file, '["rerun"]')
    run(scn, tmp_path / "a", progress=False)
    run(scn, tmp_path / "b", rrd=str(tmp_path / "given.rrd"), progress=False)  # --rrd wins
    assert (tmp_path / "a" / "fmt_run.rrd").is_file() and not list((tmp_path / "b").glob("*.rrd"))
    samples = pd.read_parquet(tmp_path / "a" / "samples.parquet")
    for path in (tmp_path / "a" / "fmt_run.rrd", tmp_path / "given.rrd"):
        assert len(read_rrd(path)["positions"].merge(samples, on=["t_ns", "sat_id"])) == len(samples)


def test_formats_oem_writes_what_export_writes(tmp_path, small_scenario_file):
    from sim.jobs.export import export_run
    from sim.jobs.run import run

    out = tmp_path / "run"
    run(_with_formats(small_scenario_file, '["oem"]'), out, progress=False)
    export_run(out, oem_dir=tmp_path / "exported")
    got, want = _oem_bodies(out / "oem"), _oem_bodies(tmp_path / "exported")
    assert len(got) == 2 and got == want
    assert not list(out.rglob("*.partial"))


def test_default_formats_write_only_the_record(tmp_path, small_scenario_file):
    from sim.jobs.run import run

    out = tmp_path / "run"
    run(small_scenario_file(), out, progress=False)
    assert not list(out.glob("*.rrd")) and not (out / "oem").exists()
    assert (out / "samples.parquet").is_file() and (out / "summary.json").is_file()


def test_mean_elements_are_always_in_the_samples(tmp_path, small_scenario_file):
    from sim.jobs.run import run

    out = tmp_path / "run"
    run(small_scenario_file(), out, progress=False)
    columns = pd.read_parquet(out / "samples.parquet").columns
    assert {"mean_a_m", "mean_ex", "mean_ey", "mean_i_rad", "mean_raan_rad", "mean_alpha_rad"} <= set(columns)


@pytest.mark.parametrize("line, words", [
    ("record_mean_elements = true", ("output.record_mean_elements", "removed", "mean elements are always recorded")),
    ('formats = ["parquet"]', ("output.formats", "'parquet' is always written", "'rerun' or 'oem'")),
    ('formats = ["rerun", "summary"]', ("output.formats", "'summary' is always written")),
])
def test_removed_key_and_always_written_formats_are_clear_errors(tmp_path, small_scenario_file, line, words, capsys):
    from sim.jobs.cli import main

    scn = small_scenario_file()
    scn.write_text(scn.read_text() + line + "\n")
    assert main(["run", str(scn), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(scn) in err and "unknown key" not in err, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "run").exists()


def test_oem_with_a_step_too_coarse_is_refused_before_the_run(tmp_path, small_scenario_file, monkeypatch, capsys):
    """400 km sampled hourly cannot interpolate to 1 m: refused with the step that would do, nothing written."""
    import sim.jobs.run
    from sim.jobs.cli import main

    def fail(*a, **k):
        raise AssertionError("the OEM sampling must be checked before the work starts")

    monkeypatch.setattr(sim.jobs.run, "make_simulation", fail)
    scn = _with_formats(small_scenario_file, '["oem"]', sample_step_s=3600.0)
    assert main(["run", str(scn), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{scn}: output.formats: 'oem'" in err, err
    ok = int(re.search(r"sample_step_s <= (\d+) s", err).group(1))
    assert 500 < ok < 1000, err
    assert not (tmp_path / "run").exists()


def test_oem_files_that_fail_at_the_end_do_not_hold_the_run_back(tmp_path, small_scenario_file, monkeypatch):
    """Should the OEM tolerance fail on the final tables (an orbit that decayed), the run is committed without
    them and the error says how to export them; a resume then finds a finished run."""
    import sim.jobs.finalize
    from sim.core.errors import KeepsimError
    from sim.jobs.run import run

    def too_coarse(*a, **k):
        raise KeepsimError("--oem: satellite P1-S01: states 300 s apart interpolate to 9 m at best")

    monkeypatch.setattr(sim.jobs.finalize, "oem_files", too_coarse)
    out = tmp_path / "run"
    scn = _with_formats(small_scenario_file, '["oem"]')
    with pytest.raises(KeepsimError) as e:
        run(scn, out, progress=False)
    text = str(e.value)
    assert "has finished" in text and "interpolate to 9 m" in text and f"keepsim export {out} --oem" in text
    assert (out / "summary.json").is_file() and not (out / "checkpoint.npz").exists()
    assert not (out / "finalize.json").exists() and not list(out.rglob("*.partial"))
    assert run(None, out, resume=True, progress=False)["already_finished"] is True
