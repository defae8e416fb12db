"""``keepsim propagate``: the acceptance interface (JSON in, CSV out, one-line errors)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from sim.core.constants import EarthModel
from sim.jobs.cli import main
from sim.kernels.elements import keplerian_to_cartesian

EARTH = EarthModel()


def job(drag=True, n=2, duration=600.0, step=60.0):
    kep = np.array([[EARTH.re_m + 700e3 + 10e3 * k, 0.001, np.deg2rad(98.19), 0.1 * k, 0.0, 0.2 * k]
                    for k in range(n)])
    st = keplerian_to_cartesian(kep, EARTH.mu_m3ps2)
    atm = {"atmosphere": {"model": "exponential", "rho0_kgpm3": 3.614e-13, "h0_m": 700000.0,
                          "scale_height_m": 88667.0}} if drag else None
    return {"epoch_utc": "2024-01-01T00:00:00Z", "duration_s": duration, "output_step_s": step,
            "force_model": {"mu_m3ps2": 3.986004418e14, "re_m": 6378137.0, "j2": 1.08262668e-3,
                            "earth_rotation_radps": 7.292115e-5, "earth_shape": "sphere", "drag": atm},
            "satellites": [{"id": chr(65 + k), "r_eci_m": st[k, :3].tolist(), "v_eci_mps": st[k, 3:].tolist(),
                            "mass_kg": 100.0, "drag_area_m2": 1.0, "cd": 2.2} for k in range(n)]}


def run_cli(tmp_path, data, capsys):
    src = tmp_path / "in.json"
    src.write_text(json.dumps(data))
    out = tmp_path / "out.csv"
    rc = main(["propagate", str(src), "--out", str(out)])
    return rc, out, capsys.readouterr().err


@pytest.mark.parametrize("drag", [True, False])
def test_writes_one_row_per_satellite_per_output_time(tmp_path, capsys, drag):
    rc, out, err = run_cli(tmp_path, job(drag=drag, duration=650.0), capsys)
    assert rc == 0, err
    header = out.read_text().splitlines()[0]
    assert header == "id,t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps"
    df = pd.read_csv(out)
    # 0, 60, ..., 600 and the final 650
    assert sorted(df["t_s"].unique()) == [*np.arange(0.0, 601.0, 60.0), 650.0]
    assert len(df) == 2 * 12
    first = df[(df["id"] == "A") & (df["t_s"] == 0.0)].iloc[0]
    assert first["x_m"] == job()["satellites"][0]["r_eci_m"][0]


def test_csv_keeps_full_double_precision(tmp_path, capsys):
    rc, out, _ = run_cli(tmp_path, job(), capsys)
    assert rc == 0
    df = pd.read_csv(out)
    st = job()["satellites"][1]
    row = df[(df["id"] == "B") & (df["t_s"] == 0)].iloc[0]
    assert [row["vx_mps"], row["vy_mps"], row["vz_mps"]] == st["v_eci_mps"]


def _mutate(path, value):
    data = job()
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


BAD = [
    (("duration_s",), KeyError, "duration_s"),
    (("satellites", 0, "mass_kg"), -1.0, "satellites[0].mass_kg"),
    (("satellites", 1, "r_eci_m"), [7000.0, 0.0, 0.0], "satellites[1].r_eci_m"),  # km given as m
    (("satellites", 0, "r_eci_km"), [7000.0, 0.0, 0.0], "r_eci_km"),
    (("force_model", "mu_m3ps2"), "big", "force_model.mu_m3ps2"),
    (("force_model", "earth_shape"), "pear", "force_model.earth_shape"),
    (("force_model", "drag", "atmosphere", "rho0_kgpm3"), -3.0, "rho0_kgpm3"),
    (("force_model", "drag", "atmosphere", "model"), "jacchia", "model"),
    (("epoch_utc",), "yesterday", "epoch_utc"),
    (("output_step_s",), 0.0, "output_step_s"),
    (("satellites", 0, "v_eci_mps"), [1.0, 2.0], "satellites[0].v_eci_mps"),
    (("satellites", 0, "v_eci_mps"), [0.0, 20000.0, 0.0], "satellites[0].v_eci_mps"),
    (("satellites", 1, "id"), "A", "satellites[1].id"),
]


@pytest.mark.parametrize("path, value, field", BAD)
def test_bad_input_gives_one_line_naming_the_field(tmp_path, capsys, path, value, field):
    rc, out, err = run_cli(tmp_path, _mutate(path, value), capsys)
    assert rc == 2
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    assert field in lines[0]
    assert "in.json" in lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_invalid_json_names_the_line(tmp_path, capsys):
    src = tmp_path / "in.json"
    src.write_text('{"epoch_utc": "2024-01-01T00:00:00Z",\n "duration_s": ,}')
    rc = main(["propagate", str(src), "--out", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and "in.json:2" in err


def test_console_script_runs_as_a_process(tmp_path):
    src = tmp_path / "in.json"
    data = copy.deepcopy(job(n=1, duration=120.0))
    src.write_text(json.dumps(data))
    res = subprocess.run([sys.executable, "-m", "sim.jobs.cli", "propagate", str(src),
                          "--out", str(tmp_path / "o.csv")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "o.csv").read_text().count("\n") == 4


# -- third bodies and solar radiation pressure --------------------------------------------------------

BAD_FORCES = [
    (("force_model", "third_body"), ["sun", "jupiter"], "force_model.third_body"),
    (("force_model", "third_body"), "moon", "force_model.third_body"),
    (("force_model", "srp"), "yes", "force_model.srp"),
    (("satellites", 1, "cr"), -1.3, "satellites[1].cr"),
    (("satellites", 0, "cr"), 0.0, "satellites[0].cr"),
    (("satellites", 0, "srp_area_m2"), -2.0, "satellites[0].srp_area_m2"),
    (("satellites", 0, "srp_area_km2"), 2.0, "srp_area_km2"),
]


@pytest.mark.parametrize("path, value, field", BAD_FORCES)
def test_bad_third_body_or_srp_input_gives_one_line_naming_the_field(tmp_path, capsys, path, value, field):
    data = _mutate(path, value)
    data["force_model"].setdefault("srp", True)
    rc, out, err = run_cli(tmp_path, data, capsys)
    assert rc == 2
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and field in lines[0] and "in.json" in lines[0], err
    if field.endswith(".cr"):
        assert "dimensionless" in lines[0]
    if field.endswith("srp_area_m2"):
        assert "m^2" in lines[0]
    assert not out.exists()


def test_srp_needs_an_area_and_a_mass(tmp_path, capsys):
    data = job(drag=False)
    data["force_model"]["srp"] = True
    for s in data["satellites"]:
        del s["drag_area_m2"]
    rc, _, err = run_cli(tmp_path, data, capsys)
    assert rc == 2 and "satellites[0].srp_area_m2" in err and "m^2" in err


def test_sun_moon_and_srp_move_the_satellites_as_the_library_does(tmp_path, capsys):
    """The JSON keys reach the force model: the CSV equals an in-process run with the same forces (epoch from
    epoch_utc, C_R A from cr and srp_area_m2, srp area defaulting to drag_area_m2), and differs from J2 + drag."""
    from sim.core.time import parse_epoch_utc
    from sim.forces.atmosphere import ExponentialAtmosphere
    from sim.propagation.fleet import ForceModel, propagate_states

    data = job(duration=7200.0, step=3600.0)
    data["force_model"].update({"third_body": ["moon", "sun"], "srp": True})
    data["satellites"][0].update({"cr": 1.8, "srp_area_m2": 3.0})  # satellite B: cr 1.3, srp area = drag area 1 m^2
    rc, out, err = run_cli(tmp_path, data, capsys)
    assert rc == 0, err
    df = pd.read_csv(out)
    got = df[df["t_s"] == 7200.0][["x_m", "y_m", "z_m"]].to_numpy()
    sats = data["satellites"]
    s0 = np.array([s["r_eci_m"] + s["v_eci_mps"] for s in sats])
    atm = ExponentialAtmosphere(3.614e-13, 700e3, 88667.0)
    force = ForceModel(EARTH, atm, tol=1e-11, third_body=("sun", "moon"), srp=True,
                       epoch=parse_epoch_utc(data["epoch_utc"]))
    ref = propagate_states(force, s0, np.array([0.0, 3600.0, 7200.0]), 100.0, 2.2, cr_area_m2=np.array([5.4, 1.3]))
    assert np.abs(got - ref.state_eci[:, -1, :3]).max() < 1e-6
    rc, plain_out, _ = run_cli(tmp_path, job(duration=7200.0, step=3600.0), capsys)
    plain = pd.read_csv(plain_out)
    assert np.abs(plain[plain["t_s"] == 7200.0][["x_m", "y_m", "z_m"]].to_numpy() - got).max() > 0.1


# -- issue 17: units, plausibility, bounds and the surface stop -------------------------------------------

def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _refused(tmp_path, capsys, data) -> str:
    """The one stderr line of a refused input (exit 2, no CSV), checked to name the file."""
    rc, out, err = run_cli(tmp_path, data, capsys)
    line = _one_line(err)
    assert rc == 2 and "in.json" in line and not out.exists(), err
    return line


def _field_path(data):
    """Make the vectorised fast path give up (an integer id), so the field-by-field checks run."""
    data["satellites"][0]["id"] = 7
    return data


@pytest.mark.parametrize("paths", ["fast", "field"])
def test_velocities_in_km_per_s_are_refused_by_the_perigee_check(tmp_path, capsys, paths):
    """Issue 17: [0, 7.6, 0] at 550 km was propagated 1,779 km underground."""
    data = job()
    data["satellites"][1].update(r_eci_m=[EARTH.re_m + 550e3, 0.0, 0.0], v_eci_mps=[0.0, 7.6, 0.0])
    line = _refused(tmp_path, capsys, data if paths == "fast" else _field_path(data))
    assert "satellites[1].v_eci_mps" in line and "perigee" in line and "velocities are in m/s" in line


@pytest.mark.parametrize("paths", ["fast", "field"])
def test_a_perigee_below_100_km_is_refused_at_a_plausible_speed(tmp_path, capsys, paths):
    r = EARTH.re_m + 300e3
    apogee_speed = np.sqrt(EARTH.mu_m3ps2 * 2 * (EARTH.re_m + 90e3) / (r * (r + EARTH.re_m + 90e3)))
    data = job()
    data["satellites"][0].update(r_eci_m=[r, 0.0, 0.0], v_eci_mps=[0.0, apogee_speed, 0.0])  # perigee 90 km
    line = _refused(tmp_path, capsys, data if paths == "fast" else _field_path(data))
    assert "satellites[0].v_eci_mps" in line and "perigee altitude 90.0 km is below 100 km" in line
    assert "velocities are in m/s" not in line


def test_velocity_parallel_to_the_position_names_the_field(tmp_path, capsys):
    data = job()
    data["satellites"][1].update(r_eci_m=[7.0e6, 0.0, 0.0], v_eci_mps=[7000.0, 0.0, 0.0])
    line = _refused(tmp_path, capsys, data)
    assert "satellites[1].v_eci_mps: parallel to r_eci_m: zero angular momentum" in line


def _low_circular(altitude_m):
    r = EARTH.re_m + altitude_m
    return {"id": "LOW", "r_eci_m": [r, 0.0, 0.0], "v_eci_mps": [0.0, np.sqrt(EARTH.mu_m3ps2 / r), 0.0],
            "mass_kg": 100.0, "drag_area_m2": 1.0, "cd": 2.2}


def test_a_decaying_satellite_stops_at_the_reentry_altitude(tmp_path, capsys):
    """Issue 17: no surface stop. A satellite at 101 km under Vallado's atmosphere re-enters within minutes: its
    rows end at the last output time above 100 km, one stderr line names it and the time, and the other
    satellite's rows are complete (before, both ended as NaN: the fallen one's density fit broke the fleet's)."""
    from sim.forces.atmosphere import ValladoAtmosphere
    from sim.propagation.fleet import ForceModel, propagate_states

    data = job(duration=1200.0, step=10.0)
    data["force_model"]["drag"] = {"atmosphere": {"model": "vallado"}}
    data["satellites"].append(_low_circular(101e3))
    rc, out, err = run_cli(tmp_path, data, capsys)
    assert rc == 0, err
    line = _one_line(err)
    assert "satellite LOW re-entered: found below 100 km at t = " in line and "rows end at t = " in line
    df = pd.read_csv(out)
    low = df[df["id"] == "LOW"]
    assert len(df[df["id"] == "A"]) == len(df[df["id"] == "B"]) == 121
    assert 0 < len(low) < 121 and np.all(np.isfinite(df[["x_m", "vz_mps"]].to_numpy()))
    h = np.linalg.norm(low[["x_m", "y_m", "z_m"]].to_numpy(), axis=1) - EARTH.re_m
    assert np.all(h >= 100e3)
    assert f"rows end at t = {low['t_s'].iloc[-1]:g} s" in line
    # Without the stop, the next output time is below 100 km (or already a NaN row).
    s = data["satellites"][-1]
    with np.errstate(over="ignore"):  # the density below the ground overflows
        free = propagate_states(ForceModel(EARTH, ValladoAtmosphere(), tol=1e-11),
                                np.array([s["r_eci_m"] + s["v_eci_mps"]]), np.arange(0.0, 1201.0, 10.0),
                                100.0, 2.2).state_eci[0]
    np.testing.assert_allclose(free[:len(low), :3], low[["x_m", "y_m", "z_m"]].to_numpy(), rtol=0, atol=1.0)
    assert not np.linalg.norm(free[len(low), :3]) - EARTH.re_m >= 100e3


@pytest.mark.parametrize("duration", [1e308, 1000 * 365.25 * 86400.0])
def test_a_duration_beyond_100_years_is_refused(tmp_path, capsys, duration):
    """Issue 17: accepted, then never finished."""
    line = _refused(tmp_path, capsys, job(duration=duration, step=1e9))
    assert "duration_s: must be in (0, 3.15576e+09] s" in line and "100 Julian years" in line


def test_too_many_output_rows_are_refused_with_the_csv_size(tmp_path, capsys):
    """2 satellites x 1.2e7 output times: 2.4e7 rows, above the bound of 2e7 (about 3 GB of CSV)."""
    line = _refused(tmp_path, capsys, job(duration=1.2e7, step=1.0))
    assert "output_step_s: 2 satellites x 1.2e+07 output times = 2.4e+07 rows" in line
    assert "a CSV of about 2.93 GB" in line and "bound of 2e+07 rows" in line


@pytest.mark.parametrize("path, value, field", [
    (("duration_s",), "604800", "duration_s"),
    (("force_model", "j2"), "1.08e-3", "force_model.j2"),
    (("satellites", 1, "mass_kg"), "100", "satellites[1].mass_kg"),
    (("satellites", 0, "cd"), "2.2", "satellites[0].cd"),
    (("satellites", 1, "r_eci_m", 0), "7078137", "satellites[1].r_eci_m"),
    (("satellites", 0, "v_eci_mps", 2), "7500", "satellites[0].v_eci_mps"),
])
def test_numbers_written_as_strings_are_refused_with_the_field(tmp_path, capsys, path, value, field):
    """Issue 17: numbers written as strings were accepted (the fast path converted them)."""
    line = _refused(tmp_path, capsys, _mutate(path, value))
    assert f"{field}: expected a" in line and "number" in line


def test_a_number_in_a_list_names_the_field(tmp_path, capsys):
    """Issue 17: ``"mass_kg": [100]`` gave a raw numpy message."""
    line = _refused(tmp_path, capsys, _mutate(("satellites", 1, "mass_kg"), [100]))
    assert "satellites[1].mass_kg: expected a number (kg), got [100]" in line


def test_an_epoch_without_z_is_refused_with_the_example(tmp_path, capsys):
    """Issue 17: "2024-01-01T00:00:00" was accepted (read as UTC by guess)."""
    line = _refused(tmp_path, capsys, _mutate(("epoch_utc",), "2024-01-01T00:00:00"))
    assert "epoch_utc: write the time zone" in line and "00:00:00Z" in line
    rc, _, err = run_cli(tmp_path, _mutate(("epoch_utc",), "2024-01-01T00:00:00+00:00"), capsys)
    assert rc == 0, err


@pytest.mark.parametrize("key, value, name", [
    ("mu_m3ps2", 398600.4418, "mu_m3ps2"), ("re_m", 6378.137, "re_m"), ("j2", 0.5, "j2"),
    ("earth_rotation_radps", 4.178e-3, "earth_rotation_radps"),
    ("j3", 0.5, "zonal"), ("j4", -1.0, "zonal"), ("j5", 1e-3, "zonal"), ("j6", -2e-4, "zonal"),
])
def test_earth_constants_outside_the_plausible_range_give_the_reason(tmp_path, capsys, key, value, name):
    """Issue 17: j3..j6 had no bound; mu, Re, J2 and the rotation now share the scenario's ranges and reasons."""
    from sim.core.plausible import PLAUSIBLE

    line = _refused(tmp_path, capsys, _mutate(("force_model", key), value))
    assert f"force_model.{key}: must be in [" in line and line.endswith(f"({PLAUSIBLE[name].why})")


def test_the_plausible_earth_constants_of_other_models_are_accepted(tmp_path, capsys):
    data = job(n=1)
    data["force_model"].update(mu_m3ps2=3.986004415e14, re_m=6378136.3, j2=1.0826359e-3, j3=-2.5324e-6,
                               j4=-1.6198976e-6, j5=-2.2775e-7, j6=5.406681e-7, earth_rotation_radps=0.0)
    rc, _, err = run_cli(tmp_path, data, capsys)
    assert rc == 0, err


@pytest.mark.parametrize("key, value, words", [
    ("h0_m", 700e6, "h0_m: must be in the plausible range [0, 2e+06]"),
    ("scale_height_m", 88.667, "scale_height_m: must be in the plausible range [1000, 2e+06]"),
    ("rho0_kgpm3", 3.614e-10, "rho0_kgpm3: must be within a factor 100 of the mean atmosphere"),
])
def test_an_implausible_exponential_atmosphere_is_refused(tmp_path, capsys, key, value, words):
    line = _refused(tmp_path, capsys, _mutate(("force_model", "drag", "atmosphere", key), value))
    assert f"in.json: force_model.drag.atmosphere.{words}" in line
