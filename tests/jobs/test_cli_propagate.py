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
