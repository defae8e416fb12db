"""Tests of the Rerun recorder: write synthetic run tables to an .rrd, read them back, compare.

No test opens a window: the live test streams to a Rerun gRPC server that it starts on 127.0.0.1 (the
``rerun`` executable saving what arrives) and reads that back. The 1,000-satellite day is a slow test
that prints its wall time (no timing assertion) and checks the recording's manifest.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import time

import numpy as np
import pandas as pd
import pytest
import rerun as rr
from hypothesis import given
from hypothesis import strategies as st

from sim.core.constants import DEFAULT_EARTH, EARTH_FLATTENING, EARTH_MU_M3PS2, EARTH_RE_M
from sim.record.rerun import RecordingMeta, RerunRecorder, plane_rgba, read_rrd, write_rrd
from sim.record.rerun.colours import INACTIVE_RGBA, plane_angles_deg
from sim.record.rerun.dense import (
    BYTES_PER_POINT_BUDGET,
    BYTES_PER_SAT_DAY_BUDGET,
    DEFAULT_DENSE_STEP_S,
    MAX_DENSE_POINTS,
    _move,
    chord_sagitta,
    dense_plan,
    dense_track,
)
from sim.record.rerun.read import _split_path
from tests.tolerances import ONE_M

#: Rerun stores positions as float32: one unit in the last place, relative.
FLOAT32_RTOL = 2.0**-23
#: Scalars are float64 in the recording; only the m -> km division rounds.
FLOAT64_RTOL = 1e-15
ONE_NS = 1
ONE_MICRODEG = 1e-6
EPOCH = "2026-01-01T00:00:00Z"
#: Sample step of the synthetic tables: 10 min, so that a 60 s dense track (the tests' step; the default is
#: coarser) has 9 points between samples.
STEP_NS = 600 * 1_000_000_000
DENSE_NS = 60 * 1_000_000_000


def _circular_states(raan_rad, inc_rad, u_rad, a_m):
    """Inertial r, v (m, m/s) of circular orbits: node ``raan``, inclination ``inc``, argument of latitude
    ``u``; arrays broadcast together, output ``(..., 3)`` each."""
    n = np.sqrt(EARTH_MU_M3PS2 / a_m**3)
    cu, su = np.cos(u_rad), np.sin(u_rad)
    cO, sO = np.cos(raan_rad), np.sin(raan_rad)
    ci, si = np.cos(inc_rad), np.sin(inc_rad)
    p_hat = np.stack([cO * cu - sO * su * ci, sO * cu + cO * su * ci, su * si], axis=-1)
    q_hat = np.stack([-cO * su - sO * cu * ci, -sO * su + cO * cu * ci, cu * si], axis=-1)
    a = np.asarray(a_m, dtype=float)[..., None]
    return a * p_hat, (a * np.asarray(n)[..., None]) * q_hat


def make_tables(n_sats=5, n_times=50, n_planes=2, seed=1):
    """Synthetic run tables: ``n_sats`` circular orbits in ``n_planes`` planes (RAAN 0, 90, ... deg)."""
    rng = np.random.default_rng(seed)
    ids = [f"S{k:03d}" for k in range(n_sats)]
    if n_sats >= 5:
        ids[4] = "sat 4/x"          # needs escaping in an entity path
    plane = np.arange(n_sats) % n_planes
    t_ns = np.arange(n_times, dtype=np.int64) * STEP_NS
    a_m = EARTH_RE_M + 500e3 + 1e3 * np.arange(n_sats)
    u0 = rng.uniform(0, 2 * np.pi, n_sats)
    n_rad_s = np.sqrt(EARTH_MU_M3PS2 / a_m**3)
    u = u0[:, None] + n_rad_s[:, None] * (t_ns[None, :] / 1e9)
    r, v = _circular_states(np.radians(90.0 * plane)[:, None], np.radians(53.0), u, a_m[:, None])
    along = 10.0 * np.sin(u)
    if n_sats >= 4:
        along[3] = np.nan              # tracks nothing
    along[0, 7] = np.nan
    status = np.full((n_sats, n_times), "active", dtype=object)
    status[1, -5:] = "reentered"
    dv_cum = np.cumsum(rng.uniform(0, 1e-3, (n_sats, n_times)), axis=1)
    samples = pd.DataFrame({
        "t_ns": np.tile(t_ns, n_sats), "sat_id": np.repeat(ids, n_times),
        "x_m": r[..., 0].ravel(), "y_m": r[..., 1].ravel(), "z_m": r[..., 2].ravel(),
        "vx_mps": v[..., 0].ravel(), "vy_mps": v[..., 1].ravel(), "vz_mps": v[..., 2].ravel(),
        "altitude_m": (np.linalg.norm(r, axis=-1) - EARTH_RE_M).ravel(), "mass_kg": 100.0,
        "dv_cum_mps": dv_cum.ravel(), "along_track_m": along.ravel(), "status": status.ravel(),
    })
    samples = samples.sample(frac=1.0, random_state=seed).reset_index(drop=True)   # rows in any order
    manoeuvres = pd.DataFrame({
        "t_ns": t_ns[np.minimum([5, 5, 20, 33], n_times - 1)], "sat_id": [ids[0], ids[1], ids[0], ids[-1]],
        "dv_r_mps": 0.0, "dv_t_mps": [1e-3, 2e-3, -1e-3, 5e-3], "dv_n_mps": 0.0,
        "dv_mps": [1e-3, 2e-3, 1e-3, 5e-3], "kind": "impulse", "policy": "absolute",
        "status": ["executed", "executed", "refused", "executed"],
    })
    events = pd.DataFrame({"t_ns": t_ns[[0, min(45, n_times - 1)]], "sat_id": ["", ids[1]],
                           "kind": ["start", "reentry"], "message": ["run started", "altitude below 100 km"]})
    return samples, manoeuvres, events, plane, ids


def make_formation(n_times=50):
    t_ns = np.arange(n_times, dtype=np.int64) * STEP_NS
    ph = 2 * np.pi * t_ns / 5.7e12
    return pd.DataFrame({
        "t_ns": t_ns, "chief": "TSX", "deputy": "TDX",
        "r_rtn_r_m": 300 * np.cos(ph), "r_rtn_t_m": 50.0 + 0 * ph, "r_rtn_n_m": 500 * np.sin(ph),
        "de_x_m": 300.0 + 0 * ph, "de_y_m": 0.0 * ph, "di_x_m": 0.0 * ph, "di_y_m": 500.0 + 0 * ph,
        "rn_sep_m": 300.0 + 10 * np.sin(ph), "rn_limit_m": 150.0,
    })


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    samples, manoeuvres, events, plane, ids = make_tables()
    samples["dev_radial_m"] = 0.5 * samples["along_track_m"].fillna(0.0)
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    meta = {"epoch_utc": EPOCH, "run_name": "synthetic", "re_m": EARTH_RE_M, "flattening": EARTH_FLATTENING,
            "dense_step_s": DENSE_NS / 1e9}
    write_rrd(path, samples, manoeuvres, events, meta, formation=make_formation())
    return read_rrd(path), samples, manoeuvres, events, plane, ids


def _sorted(df, *keys):
    return df.sort_values(list(keys), kind="stable").reset_index(drop=True)


def test_positions_pass_through_every_sample_and_are_dense_between(recorded):
    out, samples, *_ = recorded
    got = _sorted(out["positions"], "sat_id", "t_ns")
    want = _sorted(samples, "sat_id", "t_ns")
    at_samples = want[["sat_id", "t_ns"]].merge(got, on=["sat_id", "t_ns"], how="left")
    for axis in "xyz":
        np.testing.assert_allclose(at_samples[f"{axis}_km"], want[f"{axis}_m"] / 1000.0, rtol=FLOAT32_RTOL, atol=0)
    steps = got.groupby("sat_id")["t_ns"].diff().dropna()
    assert set(steps) == {DENSE_NS}                                     # every 60 s, samples included
    n_times = want["t_ns"].nunique()
    assert (got.groupby("sat_id").size() == (n_times - 1) * (STEP_NS // DENSE_NS) + 1).all()
    # between samples the points stay on the circular orbits (radius within 1 m)
    r_km = np.linalg.norm(got[["x_km", "y_km", "z_km"]].to_numpy(float), axis=1)
    a_km = got["sat_id"].map(want.groupby("sat_id")["x_m"].apply(lambda _: 0.0)).to_numpy()
    a_km = np.hypot.reduce(want.groupby("sat_id")[["x_m", "y_m", "z_m"]].first().to_numpy(), axis=1) / 1e3
    radius = dict(zip(want.groupby("sat_id").first().index, a_km, strict=True))
    np.testing.assert_allclose(r_km, got["sat_id"].map(radius).to_numpy(), atol=ONE_M / 1e3 + 1e-3)


def test_dense_track_reproduces_j2_secular_motion():
    """States made with the dense model itself (Keplerian + J2 secular) come back to 1 m between samples."""
    from sim.kernels.elements import cartesian_to_keplerian

    r0, v0 = _circular_states(0.3, 1.2, 0.0, EARTH_RE_M + 550e3)
    kep0 = cartesian_to_keplerian(np.concatenate([r0, v0])[None], EARTH_MU_M3PS2)
    kep0[0, 1] = 1e-3                                                  # a little eccentricity
    from sim.kernels.secular import j2_secular_rates_radps

    rates = np.stack(j2_secular_rates_radps(kep0[:, 0], kep0[:, 1], kep0[:, 2], DEFAULT_EARTH), axis=1)
    t_s = np.arange(0, 6 * 3600 + 1, 60.0)
    truth = _move(np.repeat(kep0, len(t_s), 0), np.repeat(rates, len(t_s), 0), t_s, DEFAULT_EARTH)
    hourly = slice(None, None, 60)
    t_d, s_d, k = dense_track((t_s[hourly] * 1e9).astype(np.int64), truth[hourly], DENSE_NS)
    np.testing.assert_array_equal(t_d, (t_s * 1e9).astype(np.int64))
    np.testing.assert_allclose(s_d[:, :3], truth[:, :3], atol=ONE_M)
    assert list(np.bincount(k)) == [60] * 6 + [1]


@pytest.mark.parametrize("shape", ["one sample", "NaN gap"])
def test_dense_track_edges(shape):
    r, v = _circular_states(0.0, 0.9, np.array([0.0, 0.4, 0.8]), 7e6)
    s = np.concatenate([r, v], axis=1)
    t = np.array([0, 600, 1200], dtype=np.int64) * 1_000_000_000
    if shape == "one sample":
        t_d, s_d, _ = dense_track(t[:1], s[:1], DENSE_NS)
        assert list(t_d) == [0] and np.array_equal(s_d, s[:1])
    else:
        s[1] = np.nan                                               # a reentered row: no points around it
        t_d, s_d, _ = dense_track(t, s, DENSE_NS)
        assert list(t_d) == list(t) and np.isnan(s_d[1]).all()


def test_dense_plan_keeps_the_budget():
    assert dense_plan(24, 86400.0) == (DEFAULT_DENSE_STEP_S, 86400.0)
    step, span = dense_plan(24, 365.25 * 86400.0)                 # the demo: 24 satellites, a year
    assert step == DEFAULT_DENSE_STEP_S and 24 * span / step <= MAX_DENSE_POINTS + 1
    step, span = dense_plan(24, 10 * 86400.0, 60.0, max_points=24 * 10 * 86400 // 120)
    assert (step, span) == (120.0, 10 * 86400.0)                    # a finer step is coarsened first


def test_default_step_draws_arcs_not_chords():
    """At the default step the chord between two dense points stays within 1 % of the radius from the arc,
    for a 550 km orbit and down to 220 km; measured on a dense track as well as by the formula."""
    one_percent = 0.01
    a_m = EARTH_RE_M + 550e3
    period_s = 2 * np.pi * np.sqrt(a_m**3 / EARTH_MU_M3PS2)
    assert chord_sagitta(DEFAULT_DENSE_STEP_S, period_s) <= 0.0087
    low_period_s = 2 * np.pi * np.sqrt((EARTH_RE_M + 220e3) ** 3 / EARTH_MU_M3PS2)
    assert chord_sagitta(DEFAULT_DENSE_STEP_S, low_period_s) <= one_percent
    r, v = _circular_states(0.2, 0.9, np.array([0.0, 2 * np.pi * 3600.0 / period_s]), a_m)
    t = np.array([0, 3600], dtype=np.int64) * 1_000_000_000
    _, s_d, _ = dense_track(t, np.concatenate([r, v], axis=1), int(DEFAULT_DENSE_STEP_S * 1e9))
    mid = 0.5 * (s_d[1:, :3] + s_d[:-1, :3])                          # chord midpoints: the deepest points
    depth = 1.0 - np.linalg.norm(mid, axis=1) / a_m
    np.testing.assert_allclose(depth.max(), chord_sagitta(DEFAULT_DENSE_STEP_S, period_s), rtol=1e-3)


def test_paths_join_consecutive_positions(recorded):
    out, *_ = recorded
    paths, pos = _sorted(out["paths"], "sat_id", "t_ns"), _sorted(out["positions"], "sat_id", "t_ns")
    assert len(paths) == len(pos) and (paths["n_points"] == 2).all()
    k = np.arange(len(pos)) - pos.groupby("sat_id").cumcount().to_numpy()        # each row's first row
    earlier = np.maximum(np.arange(len(pos)) - 1, k)
    for axis in "xyz":
        np.testing.assert_array_equal(paths[f"{axis}_km"], pos[f"{axis}_km"])
        np.testing.assert_array_equal(paths[f"first_{axis}_km"], pos[f"{axis}_km"].to_numpy()[earlier])


def test_ground_track_is_the_earth_fixed_position(recorded):
    from sim.core.time import gmst_rad, parse_epoch_utc

    out, *_ = recorded
    pos, geo = _sorted(out["positions"], "sat_id", "t_ns"), _sorted(out["map"], "sat_id", "t_ns")
    assert len(geo) == len(pos)
    theta = gmst_rad(parse_epoch_utc(EPOCH), pos["t_ns"].to_numpy() / 1e9)
    x, y, z = (pos[c].to_numpy(float) for c in ("x_km", "y_km", "z_km"))
    lon = (np.degrees(np.arctan2(y, x) - theta) + 180.0) % 360.0 - 180.0
    d_lon = (geo["lon_deg"].to_numpy() - lon + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(d_lon, 0.0, atol=1e-3)
    np.testing.assert_allclose(geo["lat_deg"], np.degrees(np.arctan2(z, np.hypot(x, y))), atol=1e-3)


def test_earth_fixed_option_rotates_the_positions(tmp_path, recorded):
    from sim.core.time import gmst_rad, parse_epoch_utc

    out, samples, manoeuvres, events, *_ = recorded
    meta = RecordingMeta(epoch_utc=EPOCH, earth_fixed=True, dense_step_s=DENSE_NS / 1e9)
    write_rrd(tmp_path / "e.rrd", samples, manoeuvres, events, meta)
    fixed = _sorted(read_rrd(tmp_path / "e.rrd")["positions"], "sat_id", "t_ns")
    inertial = _sorted(out["positions"], "sat_id", "t_ns")
    theta = gmst_rad(parse_epoch_utc(EPOCH), inertial["t_ns"].to_numpy() / 1e9)
    x, y = inertial["x_km"].to_numpy(float), inertial["y_km"].to_numpy(float)
    np.testing.assert_allclose(fixed["x_km"], np.cos(theta) * x + np.sin(theta) * y, atol=1e-3)
    np.testing.assert_allclose(fixed["y_km"], -np.sin(theta) * x + np.cos(theta) * y, atol=1e-3)
    assert "Earth-fixed" in " ".join(read_rrd(tmp_path / "e.rrd")["blueprint"]["display_name"])


def test_colours_follow_planes_and_status(recorded):
    out, samples, _, _, plane, ids = recorded
    got = out["positions"].merge(samples[["sat_id", "t_ns", "status"]], on=["sat_id", "t_ns"])
    active = got[got["status"] == "active"]
    per_sat = active.groupby("sat_id")["rgba"].unique()
    assert all(len(c) == 1 for c in per_sat)                  # one colour per satellite while active
    colour = {s: int(per_sat[s][0]) for s in per_sat.index}
    for a, pa_ in zip(ids, plane, strict=True):
        for b, pb in zip(ids, plane, strict=True):
            assert (colour[a] == colour[b]) == (pa_ == pb), (a, b)
    assert (got.loc[got["status"] != "active", "rgba"] == INACTIVE_RGBA).all()
    assert (got["status"] != "active").sum() == 5


def test_burns_are_marked_where_the_satellite_is(recorded):
    out, _, manoeuvres, *_ = recorded
    burns, pos = out["burns"], out["positions"]
    executed = manoeuvres[manoeuvres["status"] == "executed"]
    assert len(burns) == len(executed)
    hit = burns.merge(pos, on=["sat_id", "t_ns"], suffixes=("", "_pos"))
    assert len(hit) == len(burns)
    np.testing.assert_array_equal(hit["x_km"], hit["x_km_pos"])
    assert sorted(out["burn_dv"]["value"]) == sorted(executed["dv_mps"])


def test_scalars_match_the_table(recorded):
    out, samples, *_ = recorded
    want = _sorted(samples, "sat_id", "t_ns")
    alt, dv = _sorted(out["altitude"], "sat_id", "t_ns"), _sorted(out["dv_cum"], "sat_id", "t_ns")
    np.testing.assert_array_equal(alt["t_ns"], want["t_ns"])
    np.testing.assert_allclose(alt["altitude_km"], want["altitude_m"] / 1000.0, rtol=FLOAT64_RTOL)
    np.testing.assert_array_equal(dv["dv_cum_mps"], want["dv_cum_mps"])
    finite = want[np.isfinite(want["along_track_m"])]
    dev = _sorted(out["along_track"], "sat_id", "t_ns")
    np.testing.assert_array_equal(dev[["sat_id", "t_ns"]].to_numpy(), finite[["sat_id", "t_ns"]].to_numpy())
    np.testing.assert_array_equal(dev["along_track_m"], finite["along_track_m"])
    assert "S003" not in set(dev["sat_id"])                    # all-NaN series: no entity at all
    radial = _sorted(out["dev/radial_m"], "sat_id", "t_ns")
    np.testing.assert_array_equal(radial["dev_radial_m"], want["dev_radial_m"])


def test_text_log_has_each_manoeuvre_and_event_at_its_time(recorded):
    out, _, manoeuvres, events, *_ = recorded
    log = out["text_log"]
    burns = log[log["entity"] == "log/manoeuvres"]
    assert len(burns) == len(manoeuvres)
    for m in manoeuvres.itertuples():
        hit = burns[(burns["t_ns"] == m.t_ns) & burns["text"].str.startswith(f"{m.sat_id}: ")
                    & burns["text"].str.contains(f"{m.dv_mps:.4f} m/s")]
        assert len(hit) == 1, m
        assert hit["level"].iloc[0] == ("WARN" if m.status == "refused" else "INFO")
    ev = log[log["entity"] == "log/events"].set_index("t_ns")
    assert list(ev.index) == list(events["t_ns"])
    assert list(ev["level"]) == ["INFO", "WARN"]
    assert ev["text"].iloc[0] == "start: run started"


def test_meta_earth_and_blueprint(recorded):
    out, *_ = recorded
    meta = out["meta"].iloc[0]
    assert meta["epoch_utc"] == EPOCH and meta["run_name"] == "synthetic" and meta["length_unit"] == "km"
    earth = out["earth"].iloc[0]
    want_km = [EARTH_RE_M / 1e3, EARTH_RE_M * (1 - EARTH_FLATTENING) / 1e3]
    np.testing.assert_allclose([earth["x_km"], earth["z_km"]], want_km, rtol=FLOAT32_RTOL)
    views = out["blueprint"]
    assert views["store"].nunique() == 1                        # everything known up front: one blueprint
    kinds = dict(zip(views["space_origin"], views["class_identifier"], strict=True))
    assert kinds["/"] == "3D" and kinds["/map"] == "2D"
    for fam in ("plots/altitude", "plots/along_track", "plots/dv_cum", "plots/dev/radial_m",
                "plots/formation", "plots/focus/along_track_m", "plots/focus/radial_m", "plots/burn_dv"):
        assert kinds[fam] == "TimeSeries", fam
    assert kinds["log"] == "TextLog" and kinds["formation/rtn"] == "3D" and kinds["formation/roe"] == "2D"
    plots = views[views["class_identifier"] == "TimeSeries"]["display_name"]
    assert all("(" in n and ")" in n for n in plots), list(plots)          # every plot says its unit
    assert not any("_m" in n or "dev_" in n for n in views["display_name"])  # words, not column names


def test_focus_deviation_has_its_box_limits(tmp_path):
    samples, manoeuvres, events, *_ = make_tables()
    meta = RecordingMeta(epoch_utc=EPOCH, boxes={"along_track_m": 8.0}, focus_sat="S002")
    write_rrd(tmp_path / "f.rrd", samples, manoeuvres, events, meta)
    out = read_rrd(tmp_path / "f.rrd")
    focus = out["focus/along_track_m"]
    want = _sorted(samples[samples["sat_id"] == "S002"], "t_ns")
    want = want[np.isfinite(want["along_track_m"])]
    np.testing.assert_array_equal(focus.loc[focus["line"] == "value", "value"], want["along_track_m"])
    assert set(focus.loc[focus["line"] == "upper", "value"]) == {8.0}
    assert set(focus.loc[focus["line"] == "lower", "value"]) == {-8.0}
    names = set(out["blueprint"]["display_name"])
    assert "S002: Along-track deviation (m), with its box limits" in names


def test_nothing_empty_without_along_track(tmp_path):
    """A deadband-like run tracks no along-track deviation: no such view, and no tab without data."""
    samples, manoeuvres, events, *_ = make_tables()
    samples = samples.drop(columns="along_track_m").assign(dev_a_decay_m=5.0)
    write_rrd(tmp_path / "d.rrd", samples, manoeuvres.iloc[:0], events, {"epoch_utc": EPOCH,
                                                                         "boxes": {"a_decay_m": 1000.0}})
    out = read_rrd(tmp_path / "d.rrd")
    origins = set(out["blueprint"]["space_origin"])
    assert "plots/along_track" not in origins and "plots/burn_dv" not in origins
    assert "formation/rtn" not in origins
    assert {"plots/focus/a_decay_m", "plots/dev/a_decay_m", "plots/altitude"} <= origins
    for origin in origins:
        if origin.startswith("plots/"):
            family = origin[len("plots/"):]
            assert any(k == family or k.startswith(family) for k in out), origin


def test_dense_size_budget(tmp_path):
    """24 satellites sampled hourly at the default step: each further day of recording stays within the stated
    bytes per dense point and per satellite-day (the difference of a 3-day and a 1-day recording; the fixed
    part, static entities and chunk headers, is printed)."""
    size = {}
    for days in (1, 3):
        samples, manoeuvres, events, *_ = make_tables(n_sats=24, n_times=24 * days + 1, n_planes=3)
        samples["status"] = "active"
        for table in (samples, manoeuvres, events):
            table["t_ns"] *= 6                                          # hourly samples
        write_rrd(tmp_path / f"{days}.rrd", samples, manoeuvres, events, {"epoch_utc": EPOCH})
        size[days] = (tmp_path / f"{days}.rrd").stat().st_size
    per_sat_day = (size[3] - size[1]) / 2 / 24
    per_point = per_sat_day / (86400 / DEFAULT_DENSE_STEP_S)
    print(f"\n{per_point:.0f} bytes per dense point, {per_sat_day / 1e3:.1f} kB per satellite-day at "
          f"{DEFAULT_DENSE_STEP_S:.0f} s; fixed part {(size[1] - 24 * per_sat_day) / 1e6:.2f} MB")
    assert per_point <= BYTES_PER_POINT_BUDGET
    assert per_sat_day <= BYTES_PER_SAT_DAY_BUDGET


def test_formation_round_trip(recorded):
    out, *_ = recorded
    f = make_formation()
    rtn = _sorted(out["formation_rtn"], "t_ns")
    assert set(rtn["chief"]) == {"TSX"} and set(rtn["deputy"]) == {"TDX"}
    for got, want in (("r_m", "r_rtn_r_m"), ("t_m", "r_rtn_t_m"), ("n_m", "r_rtn_n_m")):
        np.testing.assert_allclose(rtn[got], f[want], rtol=FLOAT32_RTOL, atol=1e-4)
    for name in ("de", "di"):
        got = _sorted(out[f"formation_{name}"], "t_ns")
        want = f[[f"{name}_x_m", f"{name}_y_m"]].to_numpy()
        np.testing.assert_allclose(got[["x_m", "y_m"]].to_numpy(), want, rtol=FLOAT32_RTOL)
    np.testing.assert_array_equal(_sorted(out["formation/rn_sep"], "t_ns")["rn_sep_m"], f["rn_sep_m"])
    np.testing.assert_array_equal(out["formation/rn_limit"]["rn_limit_m"], f["rn_limit_m"])


def test_formation_rtn_is_dense_from_the_two_tracks(tmp_path):
    from sim.kernels.frames import relative_rtn

    samples, manoeuvres, events, *_ = make_tables()
    pair = make_formation().assign(chief="S000", deputy="S002")
    write_rrd(tmp_path / "r.rrd", samples, manoeuvres, events, {"epoch_utc": EPOCH, "dense_step_s": DENSE_NS / 1e9},
              formation=pair)
    rtn = _sorted(read_rrd(tmp_path / "r.rrd")["formation_rtn"], "t_ns")
    assert (np.diff(rtn["t_ns"]) == DENSE_NS).all()                   # dense, not the table's 10 min
    cols = ["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]
    c = _sorted(samples[samples["sat_id"] == "S000"], "t_ns")
    d = _sorted(samples[samples["sat_id"] == "S002"], "t_ns")
    want = relative_rtn(c[cols].to_numpy(), d[cols].to_numpy())
    at = rtn[rtn["t_ns"].isin(c["t_ns"])]
    np.testing.assert_allclose(at[["r_m", "t_m", "n_m"]].to_numpy(), want[:, :3], rtol=1e-6, atol=1.0)


def test_streaming_in_chunks_equals_one_shot(tmp_path, recorded):
    out, samples, manoeuvres, events, *_ = recorded
    rec = RerunRecorder(batch_rows=7)                   # flushes mid-run: dense tracks and paths continue across
    rec.start(RecordingMeta(epoch_utc=EPOCH, run_name="chunks", dense_step_s=DENSE_NS / 1e9), spawn=False,
              rrd_path=tmp_path / "s.rrd")
    by_time = samples.sort_values("t_ns", kind="stable")
    for _, chunk in by_time.groupby(by_time["t_ns"] // (10 * STEP_NS), sort=True):
        rec.on_samples(chunk)
    rec.on_manoeuvres(manoeuvres)
    rec.on_events(events)
    rec.close()
    streamed = read_rrd(tmp_path / "s.rrd")
    for family in ("positions", "paths", "map", "altitude", "dv_cum", "along_track", "dev/radial_m", "burns"):
        a, b = _sorted(streamed[family], "sat_id", "t_ns"), _sorted(out[family], "sat_id", "t_ns")
        pd.testing.assert_frame_equal(a, b, check_dtype=False)
    assert len(streamed["text_log"]) == len(out["text_log"])
    # the dev_radial_m view was not announced at start: the blueprint was sent again when it appeared
    views = streamed["blueprint"]
    assert "plots/dev/radial_m" in set(views.loc[views["store"] == views["store"].max(), "space_origin"])


def test_explicit_plane_level_and_limit_win(tmp_path):
    samples, manoeuvres, events, *_ = make_tables()
    samples["plane"] = 7                                          # overrides the orbit-normal grouping
    events["level"] = ["debug", "error"]
    formation = make_formation().drop(columns="rn_limit_m")
    meta = RecordingMeta(epoch_utc=EPOCH, rn_limit_m=200.0)
    write_rrd(tmp_path / "p.rrd", samples, manoeuvres, events, meta, formation=formation)
    out = read_rrd(tmp_path / "p.rrd")
    active = out["positions"].merge(samples[["sat_id", "t_ns", "status"]], on=["sat_id", "t_ns"])
    assert set(active.loc[active["status"] == "active", "rgba"]) == {plane_rgba(7)}
    ev = out["text_log"][out["text_log"]["entity"] == "log/events"]
    assert list(ev["level"]) == ["DEBUG", "ERROR"]
    assert (out["formation/rn_limit"]["rn_limit_m"] == 200.0).all()


def test_misuse_raises_with_the_field(tmp_path):
    samples, manoeuvres, events, *_ = make_tables()
    with pytest.raises(ValueError, match="x_m"):
        write_rrd(tmp_path / "a.rrd", samples.drop(columns="x_m"), manoeuvres, events, {"epoch_utc": EPOCH})
    with pytest.raises(ValueError, match="epoch_utc"):
        write_rrd(tmp_path / "b.rrd", samples, manoeuvres, events, {"epoch_utc": "yesterday"})
    with pytest.raises(ValueError, match="re_m"):
        RecordingMeta(epoch_utc=EPOCH, re_m=-1.0)
    with pytest.raises(ValueError, match="formation_trail_samples"):
        RerunRecorder(formation_trail_samples=1)
    with pytest.raises(ValueError, match="dense_step_s"):
        RecordingMeta(epoch_utc=EPOCH, dense_step_s=0.0)
    with pytest.raises(ValueError, match="boxes"):
        RecordingMeta(epoch_utc=EPOCH, boxes={"along_track_m": -1.0})
    rec = RerunRecorder()
    with pytest.raises(ValueError, match="not started"):
        rec.on_samples(samples)
    with pytest.raises(ValueError, match="rrd_path"):
        rec.start({"epoch_utc": EPOCH}, spawn=False, rrd_path=None)
    rec.start({"epoch_utc": EPOCH}, rrd_path=tmp_path / "c.rrd")
    with pytest.raises(ValueError, match="samples.sat_id"):
        rec.on_samples(samples.assign(sat_id=""))
    with pytest.raises(ValueError, match="samples.status"):
        rec.on_samples(samples.assign(status=0))
    with pytest.raises(ValueError, match="kind"):
        rec.on_manoeuvres(manoeuvres.drop(columns="kind"))
    rec.close()


@pytest.mark.parametrize("shape", [(3,), (4, 3)])
def test_plane_angles_match_the_elements(shape):
    rng = np.random.default_rng(7)
    raan = rng.uniform(0, 2 * np.pi, shape[:-1] or (1,))
    inc = rng.uniform(0.1, 3.0, raan.shape)
    r, v = _circular_states(raan, inc, rng.uniform(0, 2 * np.pi, raan.shape), 7e6)
    got_raan, got_inc = plane_angles_deg(r.reshape(-1, 3), v.reshape(-1, 3))
    np.testing.assert_allclose(got_inc, np.degrees(inc), atol=ONE_MICRODEG)
    d = (got_raan - np.degrees(raan) + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(d, 0.0, atol=ONE_MICRODEG)


def test_plane_colours_are_distinct():
    colours = [plane_rgba(k) for k in range(24)]
    assert len(set(colours)) == 24 and INACTIVE_RGBA not in colours
    assert all(c & 0xFF == 0xFF for c in colours)


@given(st.text(min_size=1, max_size=20))
def test_entity_path_parts_round_trip(name):
    path = "/fleet/" + rr.escape_entity_path_part(name) + "/position"
    assert _split_path(path) == ["fleet", name, "position"]


@pytest.mark.slow
def test_thousand_satellite_day(tmp_path):
    """1,000 satellites x 1,440 samples: prints the wall time of write_rrd (reported, not asserted)."""
    from rerun.chunk import RrdReader

    samples, manoeuvres, events, *_ = make_tables(n_sats=1000, n_times=1440, n_planes=20)
    for table in (samples, manoeuvres, events):          # a day sampled every 60 s: no point in between
        table["t_ns"] //= STEP_NS // DENSE_NS
    t0 = time.perf_counter()
    write_rrd(tmp_path / "big.rrd", samples, manoeuvres, events, {"epoch_utc": EPOCH})
    wall_s = time.perf_counter() - t0
    size_mb = (tmp_path / "big.rrd").stat().st_size / 1e6
    print(f"\nwrite_rrd 1000 sats x 1440 samples: {wall_s:.2f} s, {size_mb:.0f} MB")
    rows = {}
    for line in RrdReader(tmp_path / "big.rrd").store().summary().splitlines():
        path, rest = line.rsplit(" rows=", 1)
        count = int(rest.split()[0])
        if path.startswith("/fleet/") and path.endswith("/position") and "static=True" not in rest:
            rows[path] = rows.get(path, 0) + count
    assert len(rows) == 1000 and set(rows.values()) == {1440}


def test_flush_from_parquet_parts_as_the_run_does(tmp_path):
    """The live path of ``keepsim run``: the Parquet recorder writes parts, the Rerun recorder sends them."""
    from sim.engine.fleet import ACTIVE, REENTERED
    from sim.record.parquet import ParquetRecorder, read_table

    samples, manoeuvres, events, *_ = make_tables()
    samples = samples.rename(columns={"along_track_m": "dev_along_track_m"})   # the engine's name
    tables = ParquetRecorder(tmp_path / "run")
    live = RerunRecorder()
    live.start({"epoch_utc": EPOCH, "name": "parts"}, rrd_path=tmp_path / "live.rrd")
    for k, (t, chunk) in enumerate(samples.groupby("t_ns", sort=True)):
        cols = {c: chunk[c].to_numpy() for c in chunk.columns if c not in ("t_ns", "status")}
        cols["status"] = np.where(chunk["status"] == "active", ACTIVE, REENTERED)
        tables.on_sample(int(t), cols)
        if k % 20 == 19:                                            # a checkpoint: flush, then forward
            tables.flush()
            live.flush_from(tables)
    for row in manoeuvres.to_dict("records"):
        tables.on_manoeuvre(row)
    for row in events.to_dict("records"):
        tables.on_event(row)
    tables.flush()
    live.flush_from(tables)
    live.flush_from(tables)                                         # nothing new: nothing sent twice
    live.close()
    want = _sorted(read_table(tmp_path / "run", "samples"), "sat_id", "t_ns")
    out = read_rrd(tmp_path / "live.rrd")
    assert out["meta"]["run_name"].iloc[0] == "parts"
    got = want[["sat_id", "t_ns", "x_m"]].merge(out["positions"], on=["sat_id", "t_ns"], how="left")
    np.testing.assert_allclose(got["x_km"], got["x_m"] / 1000.0, rtol=FLOAT32_RTOL)    # every sample, dense between
    assert len(out["positions"]) == len(pd.concat([out["positions"]]).drop_duplicates(["sat_id", "t_ns"]))
    dev = out["along_track"]
    assert len(dev) == int(np.isfinite(want["dev_along_track_m"]).sum())
    assert not any(k.startswith("dev/") for k in out)              # not plotted a second time under dev/
    assert (out["text_log"]["entity"] == "log/manoeuvres").sum() == len(manoeuvres)
    assert (out["text_log"]["entity"] == "log/events").sum() == len(events)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def _rerun_server(save_path):
    """A real Rerun gRPC server on 127.0.0.1 that saves what arrives to ``save_path``; yields its port. On exit it
    is stopped with SIGINT, which makes it complete its file."""
    from sim.record.rerun.recorder import _listening, find_viewer

    port = _free_port()
    server = subprocess.Popen([find_viewer(), "--save", str(save_path), "--bind", "127.0.0.1", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env={**os.environ, "RERUN_ANALYTICS": "0"})
    try:
        deadline = time.monotonic() + 20
        while not _listening("127.0.0.1", port):
            assert server.poll() is None and time.monotonic() < deadline, "the Rerun server did not start"
            time.sleep(0.1)
        yield port
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


@pytest.mark.filterwarnings("ignore:RRD file has no footer")      # a server's saved stream has no manifest
def test_live_stream_to_a_rerun_server(tmp_path):
    """``--spawn``'s path against a real Rerun gRPC server on 127.0.0.1 that saves what arrives."""
    samples, manoeuvres, events, *_ = make_tables(n_times=12)
    got = tmp_path / "arrived.rrd"
    with _rerun_server(got) as port:
        live = RerunRecorder(batch_rows=10)
        live.start({"epoch_utc": EPOCH, "name": "live"}, spawn=True, rrd_path=None, port=port)
        for _, chunk in samples.groupby("t_ns", sort=True):
            live.on_samples(chunk)
        live.on_manoeuvres(manoeuvres)
        live.on_events(events)
        live.close()
        time.sleep(0.5)
    out = read_rrd(got)
    assert out["meta"]["run_name"].iloc[0] == "live"
    pos = out["positions"]
    want = _sorted(samples, "sat_id", "t_ns")
    at = want[["sat_id", "t_ns", "x_m"]].merge(pos, on=["sat_id", "t_ns"], how="left")
    np.testing.assert_allclose(at["x_km"], at["x_m"] / 1000.0, rtol=FLOAT32_RTOL)
    assert (out["text_log"]["entity"] == "log/manoeuvres").sum() == len(manoeuvres)
    assert len(out["burns"]) == (manoeuvres["status"] == "executed").sum()
    assert "/map" in set(out["blueprint"]["space_origin"])


def _blueprint_entities(path) -> set[str]:
    """Every entity path of the recording's blueprints (views, their properties and overrides)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    return {ch.entity_path for store in reader.blueprints() for ch in reader.stream(store=store)}


def test_current_position_marker_is_one_point_per_satellite_and_time(recorded, tmp_path):
    """The 3-D and map views mark each satellite's current position: its ``position`` entity holds one point
    per satellite and dense time, drawn latest-at (no time range on the view) and larger than the orbit line;
    only the path segments and burns are drawn as the trail of the last orbit (per-entity overrides)."""
    from rerun.chunk import RrdReader

    out, samples, *_ = recorded
    pos, geo = out["positions"], out["map"]
    for table in (pos, geo):
        assert not table.duplicated(["sat_id", "t_ns"]).any()               # one point per satellite and time
        assert set(table["sat_id"]) == set(samples["sat_id"])
        assert (table.groupby("sat_id").size() == pos.groupby("sat_id").size()).all()
    samples, manoeuvres, events, *_ = make_tables()
    path = tmp_path / "m.rrd"
    write_rrd(path, samples, manoeuvres, events, {"epoch_utc": EPOCH})
    radii = {}
    for ch in RrdReader(path).stream():
        b = ch.to_record_batch()
        for arch in ("Points3D", "LineStrips3D", "Points2D", "LineStrips2D"):
            if ch.entity_path.startswith(("/fleet/S000/", "/map/S000/")) and f"{arch}:radii" in b.schema.names:
                radii[ch.entity_path] = -float(b.column(f"{arch}:radii").flatten()[0].as_py())   # ui points < 0
    assert radii["/fleet/S000/position"] >= 4 * radii["/fleet/S000/path"]
    assert radii["/map/S000/position"] >= 4 * radii["/map/S000/path"]
    entities = _blueprint_entities(path)
    overridden = {e.split("/ViewContents/overrides", 1)[1].removesuffix("/visualizers") for e in entities
                  if "/ViewContents/overrides/" in e}
    sats = [rr.escape_entity_path_part(s) for s in samples["sat_id"].unique()]
    assert overridden == ({f"/fleet/{s}/path" for s in sats} | {f"/fleet/{s}/burns" for s in sats}
                          | {f"/map/{s}/path" for s in sats})
    view_ranges = [e for e in entities if e.endswith("/VisibleTimeRanges") and "/ViewContents/" not in e]
    assert not view_ranges                                                  # the views themselves: latest-at


def test_no_chords_before_the_dense_span(tmp_path):
    """Before the dense span only the samples are sent, as markers: no path segment spans more than a step."""
    samples, manoeuvres, events, *_ = make_tables()
    rec = RerunRecorder(dense_step_s=DENSE_NS / 1e9)
    rec.dense_from_ns = 30 * STEP_NS
    rec.start({"epoch_utc": EPOCH}, rrd_path=tmp_path / "c.rrd")
    rec.on_samples(samples)
    rec.close()
    out = read_rrd(tmp_path / "c.rrd")
    paths = out["paths"]
    chord = np.hypot.reduce((paths[["x_km", "y_km", "z_km"]].to_numpy()
                             - paths[["first_x_km", "first_y_km", "first_z_km"]].to_numpy()), axis=1)
    assert chord.max() < 7.7 * DENSE_NS / 1e9                              # km: one step at LEO speed
    assert (paths["t_ns"] < 30 * STEP_NS).sum() == samples["sat_id"].nunique()   # the first points, length 0
    before = out["positions"][out["positions"]["t_ns"] < 30 * STEP_NS]
    assert set(np.diff(np.sort(before["t_ns"].unique()))) == {STEP_NS}      # the samples alone, as markers


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_live_stream_has_the_formation_views(tmp_path):
    """``--spawn`` with a [formation] section (the meta's ``formation_pairs``, as ``keepsim run`` gives it): the
    first blueprint already has the formation views, and the pair's rows, made from the samples as they are
    forwarded from the Parquet parts, arrive at a real Rerun gRPC server on 127.0.0.1."""
    from sim.engine.fleet import ACTIVE, REENTERED
    from sim.record.parquet import ParquetRecorder
    samples, manoeuvres, events, *_ = make_tables(n_times=12)
    samples["status"] = "active"
    got = tmp_path / "arrived.rrd"
    with _rerun_server(got) as port:
        tables = ParquetRecorder(tmp_path / "run")
        live = RerunRecorder()
        meta = {"epoch_utc": EPOCH, "name": "live pair",
                "formation_pairs": [{"chief": "S000", "deputy": "S002", "limit_m": 150.0}]}
        live.start(meta, spawn=True, rrd_path=tmp_path / "local.rrd", port=port)
        for k, (t, chunk) in enumerate(samples.groupby("t_ns", sort=True)):
            cols = {c: chunk[c].to_numpy() for c in chunk.columns if c not in ("t_ns", "status")}
            cols["status"] = np.where(chunk["status"] == "active", ACTIVE, REENTERED)
            tables.on_sample(int(t), cols)
            if k % 5 == 4:
                tables.flush()
                live.flush_from(tables)
        tables.flush()
        live.flush_from(tables)
        live.close()
        time.sleep(0.5)
    out = read_rrd(got)
    views = out["blueprint"]
    first = set(views.loc[views["store"] == 0, "space_origin"])
    assert {"formation/rtn", "formation/roe", "plots/formation"} <= first
    rtn = out["formation_rtn"]
    assert set(rtn["chief"]) == {"S000"} and set(rtn["deputy"]) == {"S002"}
    assert (np.diff(np.sort(rtn["t_ns"].to_numpy())) <= int(DEFAULT_DENSE_STEP_S * 1e9)).all()   # dense
    assert set(samples["t_ns"]) < set(rtn["t_ns"])
    assert len(out["formation_de"]) == len(out["formation/rn_sep"]) == samples["t_ns"].nunique()
    assert set(out["formation/rn_limit"]["rn_limit_m"]) == {150.0}
    local = read_rrd(tmp_path / "local.rrd")                            # what arrived is what was recorded
    pd.testing.assert_frame_equal(_sorted(local["formation_rtn"], "t_ns"), _sorted(rtn, "t_ns"))
