"""``keepsim export``: run directory -> CCSDS OEM / OPM and manoeuvre CSV, read back with sim.io.ccsds."""

from __future__ import annotations

import argparse
import csv
import re

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import sim.jobs.export.job as export_mod
from sim.core.errors import KeepsimError
from sim.io.ccsds import read_oem, read_opm
from sim.jobs.arguments import add_export_arguments
from sim.jobs.export.job import CSV_COLUMNS, export_main, export_run, oem_segments, safe_file_stem
from sim.jobs.run import run
from sim.kernels.rotations import eme2000_to_teme_matrix
from sim.record.parquet import read_table
from tests.scenarios import write_small_scenario
from tests.tolerances import ONE_MM, ONE_UM_PER_S

EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")



@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    base = tmp_path_factory.mktemp("export")
    scn = write_small_scenario(base / "scn.toml", name="export-test", duration_days=0.6, seed=3, id_prefix="A/B")
    out = base / "run"
    run(scn, out, progress=False)
    return out


@pytest.fixture(scope="module")
def exported(run_dir, tmp_path_factory):
    dest = tmp_path_factory.mktemp("exported")
    written = export_run(run_dir, oem_dir=dest / "oem", opm_dir=dest / "opm", csv_path=dest / "man.csv")
    return written, read_table(run_dir, "samples"), read_table(run_dir, "manoeuvres")


def _segments_by_object(paths):
    out = {}
    for p in paths:
        for seg in read_oem(p).segments:
            out.setdefault(seg.object_name, []).append(seg)
    return out


# -- OEM --------------------------------------------------------------------------------------------------
def test_oem_round_trip_gives_the_sampled_states_to_a_millimetre(exported):
    written, samples, manoeuvres = exported
    assert len(written["oem"]) == samples["sat_id"].nunique() == 2
    segs = _segments_by_object(written["oem"])
    for sid, g in samples.groupby("sat_id"):
        got = segs[sid]
        t = np.concatenate([((s.times - EPOCH).astype(np.int64)) for s in got])
        r = np.concatenate([s.r_eci_m for s in got])
        v = np.concatenate([s.v_eci_mps for s in got])
        g = g.sort_values("t_ns")
        # the sampled states, the post-burn one where an arc closes at a sampled burn with its pre-burn state
        last = len(t) - 1 - np.unique(t[::-1], return_index=True)[1]
        sampled = last[np.isin(t[last], g["t_ns"].to_numpy())]
        t, r, v = t[sampled], r[sampled], v[sampled]
        np.testing.assert_array_equal(t, g["t_ns"].to_numpy())
        assert np.max(np.abs(r - g[["x_m", "y_m", "z_m"]].to_numpy())) < ONE_MM
        assert np.max(np.abs(v - g[["vx_mps", "vy_mps", "vz_mps"]].to_numpy())) < ONE_UM_PER_S
        assert all(s.ref_frame == "TEME" and s.center_name == "EARTH" for s in got)


def test_oem_has_a_new_segment_at_every_executed_impulse(exported):
    written, _, manoeuvres = exported
    segs = _segments_by_object(written["oem"])
    executed = manoeuvres[(manoeuvres["status"] == "executed") & (manoeuvres["type"] == "impulse")]
    assert len(executed) > 0, "the scenario is meant to manoeuvre"
    for sid, got in segs.items():
        burns = executed.loc[executed["sat_id"] == sid, "t_ns"].to_numpy()
        for s in got:  # no segment has a burn between its first and last state (it ends at the burn)
            t = (s.times - EPOCH).astype(np.int64)
            assert not np.any((burns > t[0]) & (burns < t[-1]))
        assert len(got) <= len(np.unique(burns)) + 1


def test_arcs_meet_at_every_burn_with_the_pre_and_post_burn_states(exported):
    """Segments cover the span: each arc ends at the next burn with the pre-burn state (propagated from the last
    sample, point mass + J2..J6), the next starts there; position continuous to 0.1 m, the velocity jump is
    the executed dv."""
    written, _, manoeuvres = exported
    executed = manoeuvres[(manoeuvres["status"] == "executed") & (manoeuvres["type"] == "impulse")]
    for sid, got in _segments_by_object(written["oem"]).items():
        assert all(len(s.t_ns) >= 2 for s in got)
        for a, b in zip(got[:-1], got[1:], strict=True):
            assert a.times[-1] == b.times[0]
            assert np.linalg.norm(a.r_eci_m[-1] - b.r_eci_m[0]) < 0.1
            row = executed[(executed["sat_id"] == sid) & (executed["t_ns"] == int((b.times[0] - EPOCH).astype(int)))]
            jump = np.linalg.norm(b.v_eci_mps[0] - a.v_eci_mps[-1])
            assert jump == pytest.approx(float(row["dv_mps"].iloc[0]), rel=1e-3, abs=1e-4)


def _kepler_samples(step_s: float, hours: float = 12.0) -> pd.DataFrame:
    from sim.core.constants import EARTH_MU_M3PS2
    from sim.kernels.elements import keplerian_to_cartesian

    t_s = np.arange(0.0, hours * 3600.0 + 1.0, step_s)
    n = np.sqrt(EARTH_MU_M3PS2 / 6928137.0**3)
    kep = np.array([[6928137.0, 0.001, np.radians(53.0), 0.3, 0.2, n * t] for t in t_s])
    x = np.asarray(keplerian_to_cartesian(kep, EARTH_MU_M3PS2))
    return pd.DataFrame({"t_ns": (t_s * 1e9).astype(np.int64), "sat_id": "K", "status": "active",
                         **{c: x[:, k] for k, c in enumerate(export_mod.STATE_COLUMNS)}})


def test_hourly_samples_are_refused_with_the_step_that_would_do():
    """LEO sampled every hour (the default step) interpolates to hundreds of km: refused, naming the step that
    meets the tolerance (~900 s at 550 km for 1 m with 8 nodes); 600 s passes with 8 nodes or fewer."""
    with pytest.raises(KeepsimError) as e:
        oem_segments(_kepler_samples(3600.0), pd.DataFrame(), EPOCH)
    text = _one_line(e)
    assert "3600 s" in text and "sample_step_s <= " in text and "--interp-tolerance-m" in text
    ok = int(re.search(r"sample_step_s <= (\d+) s", text).group(1))
    assert 700 < ok < 1000
    seg = oem_segments(_kepler_samples(600.0), pd.DataFrame(), EPOCH)["K"][0]
    assert seg.interpolation_degree <= 7 and "estimated error" in seg.comments[0]


def test_export_step_thins_the_samples(run_dir, tmp_path):
    with pytest.raises(KeepsimError, match="multiple"):
        export_run(run_dir, oem_dir=tmp_path / "oem", step_s=450.0)
    written = export_run(run_dir, oem_dir=tmp_path / "oem", step_s=600.0)
    segs = [s for p in written["oem"] for s in read_oem(p).segments]
    assert all(s.interpolation_degree <= 7 for s in segs)
    inner = np.concatenate([np.diff(s.t_ns) for s in segs])
    assert 600 * 10**9 in inner and np.max(inner) <= 900 * 10**9  # no node within half a step of an arc end


def test_burn_on_a_sample_epoch_opens_the_next_segment():
    t = np.arange(6) * 60 * 10**9
    samples = pd.DataFrame({"t_ns": t, "sat_id": "S", "status": "active", "x_m": 7e6 + t / 1e9, "y_m": 0.0,
                            "z_m": 0.0, "vx_mps": 0.0, "vy_mps": 7.5e3, "vz_mps": 0.0})
    man = pd.DataFrame({"t_ns": [t[2], t[4] + 1], "sat_id": "S", "status": ["executed", "refused_propellant"],
                        "type": "impulse", "duration_s": 0.0})
    segs = oem_segments(samples, man, EPOCH)["S"]
    assert [len(s.t_ns) for s in segs] == [3, 4]  # closed by the pre-burn state; the refused burn does not split
    assert segs[1].times[0] == segs[0].times[-1] == EPOCH + np.timedelta64(int(t[2]), "ns")
    # 2 nodes 60 s apart: 0.34 m estimated, above 1 m / margin 4; 3 nodes: 1e-4 m
    assert segs[0].interpolation == "HERMITE" and segs[0].interpolation_degree == 2
    one = oem_segments(samples, man, EPOCH, split=False)["S"]
    assert len(one) == 1 and len(one[0].t_ns) == 6


def test_samples_after_reentry_and_non_finite_rows_are_left_out():
    t = np.arange(4) * 60 * 10**9
    samples = pd.DataFrame({"t_ns": t, "sat_id": "S", "status": ["active", "active", "reentered", "reentered"],
                            "x_m": [7e6, 7e6, np.nan, np.nan], "y_m": 0.0, "z_m": 0.0, "vx_mps": 0.0,
                            "vy_mps": 7.5e3, "vz_mps": 0.0})
    segs = oem_segments(samples, pd.DataFrame(), EPOCH)["S"]
    assert len(segs) == 1 and segs[0].t_ns[-1] == t[1]  # two samples (and a propagated midpoint: 60 s, 2 nodes)


def test_eme2000_export_rotates_by_precession_and_reads_back(run_dir, tmp_path):
    written = export_run(run_dir, oem_dir=tmp_path / "eme", frame="EME2000")
    samples = read_table(run_dir, "samples")
    seg = read_oem(written["oem"][0]).segments[0]
    assert seg.ref_frame == "EME2000"
    row = samples[(samples["sat_id"] == seg.object_name) & (samples["t_ns"] == 0)].iloc[0]
    r_teme = row[["x_m", "y_m", "z_m"]].to_numpy(float)
    back = eme2000_to_teme_matrix(seg.times[0]) @ seg.r_eci_m[0]
    assert np.linalg.norm(back - r_teme) < ONE_MM
    # 26 years of general precession, ~50.3 arcsec/yr, tilt the axes by about 0.36 deg
    angle = np.degrees(np.arccos(np.dot(seg.r_eci_m[0], r_teme) / np.linalg.norm(r_teme) ** 2))
    assert 0.2 < angle < 0.5


# -- OPM --------------------------------------------------------------------------------------------------
def test_opm_holds_every_executed_manoeuvre(exported):
    written, samples, manoeuvres = exported
    assert len(written["opm"]) == 2
    for path in written["opm"]:
        opm = read_opm(path)
        mine = manoeuvres[(manoeuvres["sat_id"] == opm.object_name) & (manoeuvres["status"] == "executed")]
        mine = mine.sort_values("t_ns")
        assert len(opm.maneuvers) == len(mine) > 0
        for m, (_, row) in zip(opm.maneuvers, mine.iterrows(), strict=True):
            assert m.epoch_ignition == EPOCH + np.timedelta64(int(row["t_ns"]), "ns")
            dv = row[["dv_r_mps", "dv_t_mps", "dv_n_mps"]].to_numpy(float)
            assert np.max(np.abs(m.dv_mps - dv)) < 1e-12 * max(1.0, np.max(np.abs(dv))) + 1e-15
            assert m.ref_frame == "RTN" and m.delta_mass_kg <= 0.0
            assert m.delta_mass_kg == pytest.approx(row["mass_after_kg"] - row["mass_before_kg"], abs=1e-12)
        first = samples[(samples["sat_id"] == opm.object_name) & (samples["t_ns"] == 0)].iloc[0]
        assert np.linalg.norm(opm.r_eci_m - first[["x_m", "y_m", "z_m"]].to_numpy(float)) < ONE_MM
        assert opm.mass_kg == pytest.approx(first["mass_kg"]) and opm.epoch == EPOCH


# -- CSV --------------------------------------------------------------------------------------------------
def test_csv_has_the_documented_columns_and_every_row(exported):
    written, _, manoeuvres = exported
    with open(written["csv"][0], newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    for col in CSV_COLUMNS:
        assert f"``{col}``" in export_mod.__doc__, col
    assert len(rows) == len(manoeuvres)
    key = {(r["sat_id"], int(r["t_ns"]), float(r["dv_t_mps"])) for r in rows}
    assert key == {(s, int(t), float(d)) for s, t, d in manoeuvres[["sat_id", "t_ns", "dv_t_mps"]].to_numpy()}
    for r in rows:
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z", r["epoch_utc"])
        assert float(r["t_s"]) == pytest.approx(int(r["t_ns"]) / 1e9, abs=1e-9)
        assert float(r["delta_mass_kg"]) <= 0.0


def test_file_names_are_safe_and_unique():
    used = set()
    assert safe_file_stem("A/B-0", used) == "A_B-0"
    assert safe_file_stem("A:B-0", used) == "A_B-0_2"
    assert safe_file_stem("../x", used) == "_x"


def test_cli_entry_writes_what_was_asked(run_dir, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    add_export_arguments(parser)
    rc = export_main(parser.parse_args([str(run_dir), "--csv", str(tmp_path / "m.csv")]))
    assert rc == 0 and (tmp_path / "m.csv").exists() and not (tmp_path / "oem").exists()
    assert "wrote 1 CSV file" in capsys.readouterr().out


# -- errors -----------------------------------------------------------------------------------------------
def _one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text
    return text


def test_nothing_asked_is_an_error(run_dir):
    with pytest.raises(KeepsimError) as e:
        export_run(run_dir)
    assert "--oem" in _one_line(e)


def test_not_a_run_directory(tmp_path):
    with pytest.raises(KeepsimError) as e:
        export_run(tmp_path, csv_path=tmp_path / "m.csv")
    assert "scenario.toml" in _one_line(e)
    with pytest.raises(KeepsimError) as e:
        export_run(tmp_path / "nope", csv_path=tmp_path / "m.csv")
    assert "not a directory" in _one_line(e)


def test_bad_epoch_and_corrupt_table_name_the_file(tmp_path, run_dir):
    (tmp_path / "scenario.toml").write_text('[scenario]\nepoch_utc = "yesterday"\n')
    with pytest.raises(KeepsimError) as e:
        export_run(tmp_path, csv_path=tmp_path / "m.csv")
    assert "epoch_utc" in _one_line(e)
    (tmp_path / "scenario.toml").write_text((run_dir / "scenario.toml").read_text())
    (tmp_path / "manoeuvres.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(KeepsimError) as e:
        export_run(tmp_path, csv_path=tmp_path / "m.csv")
    assert "manoeuvres.parquet" in _one_line(e)
    pq.write_table(pa.table({"t_ns": [0]}), tmp_path / "manoeuvres.parquet")
    with pytest.raises(KeepsimError) as e:
        export_run(tmp_path, csv_path=tmp_path / "m.csv")
    assert "sat_id: missing column" in _one_line(e)


def test_unwritable_output_leaves_nothing_behind(run_dir, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(KeepsimError) as e:
        export_run(run_dir, oem_dir=tmp_path / "ok", opm_dir=blocker / "sub")
    assert "cannot write" in _one_line(e)
    assert not (tmp_path / "ok").exists() or not any((tmp_path / "ok").iterdir())


def test_full_disk_midway_removes_every_staged_file(run_dir, tmp_path, monkeypatch):
    from pathlib import Path

    real, calls = Path.write_text, {"n": 0}

    def fills_up(self, text, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device", str(self))
        return real(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", fills_up)
    with pytest.raises(KeepsimError) as e:
        export_run(run_dir, oem_dir=tmp_path / "oem", opm_dir=tmp_path / "opm")
    assert "No space left on device" in _one_line(e)
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


# -- damaged tables: refused with the file, the column and the first bad row ---------------------------------------
NAT = np.iinfo(np.int64).min


def _tampered(run_dir, tmp_path, table: str, change) -> object:
    """A copy of the run directory whose ``table`` went through ``change(df) -> df``."""
    import shutil

    copy = tmp_path / "tampered"
    shutil.copytree(run_dir, copy)
    df = change(pd.read_parquet(copy / f"{table}.parquet"))
    df.to_parquet(copy / f"{table}.parquet", index=False)
    return copy


def _set(column: str, row: int, value):
    def change(df):
        df = df.copy()
        if isinstance(value, float) and df[column].dtype.kind in "iu":
            df[column] = df[column].astype(float)
        df.loc[row, column] = value
        return df
    return change


def _swap_rows(a: int, b: int):
    """Rows alternate between the two satellites: rows 2 and 6 are the same satellite's samples 1 and 3."""
    def change(df):
        order = list(range(len(df)))
        order[a], order[b] = order[b], order[a]
        return df.iloc[order].reset_index(drop=True)
    return change


@pytest.mark.parametrize("table, change, words", [
    ("samples", _set("t_ns", 7, NAT), ("samples.parquet: t_ns: row 7", "NaT")),
    ("samples", _set("t_ns", 5, np.nan), ("samples.parquet: t_ns: row 5", "nan is not a whole number")),
    ("samples", _set("t_ns", 9, -300 * 10**9), ("samples.parquet: t_ns: row 9", "before the epoch")),
    ("samples", _swap_rows(2, 6), ("samples.parquet: t_ns: row 4", "is not after row 2", "must increase")),
    ("samples", _set("x_m", 11, np.nan), ("samples.parquet: x_m: row 11", "active satellite")),
    ("samples", _set("vz_mps", 4, np.inf), ("samples.parquet: vz_mps: row 4", "inf")),
    ("manoeuvres", _set("t_ns", 0, NAT), ("manoeuvres.parquet: t_ns: row 0", "NaT")),
    ("samples", lambda df: df.assign(t_ns=df["t_ns"].astype("datetime64[ns]")),
     ("samples.parquet: t_ns: must be integer nanoseconds", "datetime64")),
])
@pytest.mark.parametrize("what", ["oem", "opm"])
def test_a_damaged_table_is_refused_naming_the_file_column_and_row(run_dir, tmp_path, table, change, words, what):
    """A NaT, negative or repeated time, or a non-finite exported state: one line, nothing written (the export
    once wrote 1677 epochs for NaT times)."""
    copy = _tampered(run_dir, tmp_path, table, change)
    with pytest.raises(KeepsimError) as e:
        export_run(copy, **{f"{what}_dir": tmp_path / what})
    text = _one_line(e)
    assert text.startswith(str(copy)), text
    for w in words:
        assert w in text, text
    assert not (tmp_path / what).exists()


def test_a_damaged_manoeuvre_time_is_refused_for_the_csv_too(run_dir, tmp_path):
    copy = _tampered(run_dir, tmp_path, "manoeuvres", _set("t_ns", 1, -1))
    with pytest.raises(KeepsimError) as e:
        export_run(copy, csv_path=tmp_path / "m.csv")
    assert "manoeuvres.parquet: t_ns: row 1" in _one_line(e) and not (tmp_path / "m.csv").exists()


def test_states_of_satellites_no_longer_active_may_be_nan(run_dir, tmp_path):
    """Only exported rows must be finite: a re-entered satellite's NaN rows are left out, as before."""
    def reentered(df):
        df = df.copy()
        last = df.index[df["sat_id"] == df["sat_id"].iloc[0]][-3:]
        df.loc[last, "status"] = "reentered"
        df.loc[last, ["x_m", "vx_mps"]] = np.nan
        return df

    written = export_run(_tampered(run_dir, tmp_path, "samples", reentered), opm_dir=tmp_path / "opm")
    assert len(written["opm"]) == 2
