"""Tests of the ``keepsim revisit`` job (sim.jobs.revisit): the case file, the measurement, the acceptance figures.

The miss is measured by the numerical J2 propagator, not by the planner: a target placed on the free
ground track is measured at ~0 km; on the bundled cases the J2 version of Veselovskiy's planner misses by
less than the report's 3 km estimate, the central-field version flown in J2 by more, and the second
switch-on approximation uses less propellant than the first.
"""

from __future__ import annotations

import json
import math
import types
from pathlib import Path

import numpy as np
import pytest

from sim.core.errors import ScenarioError
from sim.jobs.revisit import fly_plan, load_case, revisit_main, run_revisit
from sim.kernels.frames import eci_to_ecef, geocentric_lat_lon
from sim.propagation.fleet import ForceModel, propagate_states

SCENARIOS = Path(__file__).resolve().parents[2] / "constellations" / "scenarios"
BUNDLED = sorted(SCENARIOS.glob("revisit_*.toml"))
#: The report's error estimate of the J2 algorithm on the ground (Veselovskiy, eq. 3.55).
REPORT_MISS_KM = 3.0
TEN_M_KM = 0.01

CASE = """\
[satellite]
epoch_utc = "2026-01-01T00:00:00Z"
a_km = 6578.137
e = 0.0
i_deg = 65.0
raan_deg = 0.0
u_deg = 0.0
mass_kg = 2000.0
thrust_n = 20000.0
isp_s = 320.0
[target]
lat_deg = 40.0
lon_deg = -10.0
revolutions = 1
[model]
mu_m3ps2 = 3.986004418e14
re_m = 6378137.0
j2 = 1.08262668e-3
earth_rotation_radps = 7.292115e-5
"""


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_case_loads_in_si(tmp_path):
    case = load_case(write(tmp_path, CASE))
    assert np.linalg.norm(case.state_eci[:3]) == pytest.approx(6578137.0, abs=1e-6)
    assert case.target_lat_rad == pytest.approx(math.radians(40.0))
    assert case.revolutions == 1 and case.pass_kind == "auto"
    assert case.lead_angle_rad == pytest.approx(math.pi / 2)
    assert case.earth.rotation_radps == 7.292115e-5


@pytest.mark.parametrize("old, new, line, field", [
    ("i_deg = 65.0", "i_deg = 200.0", 5, "satellite.i_deg"),
    ("a_km = 6578.137", "a_km = 6400.0", 3, "satellite.a_km"),
    ("thrust_n = 20000.0", "thrust_n = -1.0", 9, "satellite.thrust_n"),
    ("revolutions = 1", "revolutions = 1.5", 14, "target.revolutions"),
    ("lat_deg = 40.0", "lat_deg = 70.0", 12, "target.lat_deg"),
    ('epoch_utc = "2026-01-01T00:00:00Z"', 'epoch_utc = "yesterday"', 2, "satellite.epoch_utc"),
    ("isp_s = 320.0", "isp_s = 320.0\nnozzle = 3", 11, "satellite.nozzle"),
    ("mass_kg = 2000.0", "mass_kg = true", 8, "satellite.mass_kg"),
    ("isp_s = 320.0", "isp_s = 1e308", 10, "satellite.isp_s"),  # once gave NaN rows with status "ok"
])
def test_bad_input_names_file_line_and_field(tmp_path, old, new, line, field):
    with pytest.raises(ScenarioError) as err:
        load_case(write(tmp_path, CASE.replace(old, new)))
    msg = err.value.messages[0]
    assert msg.startswith(f"case.toml:{line}: {field}: ")
    assert "\n" not in msg


def test_missing_section_and_several_errors(tmp_path):
    with pytest.raises(ScenarioError) as err:
        load_case(write(tmp_path, CASE.split("[target]")[0] + "[model]\nj2 = -1.0\n"))
    text = str(err.value)
    assert "target: missing section" in text and "model.j2: must be in [0.0, 0.01], got -1.0" in text
    with pytest.raises(ScenarioError, match=r"case.toml:\d+: TOML syntax"):
        load_case(write(tmp_path, "[satellite\n"))


def test_measured_miss_is_zero_on_the_free_ground_track(tmp_path):
    """No burn, target at the sub-satellite point at t = 4000 s: the job's measurement finds it."""
    case = load_case(write(tmp_path, CASE))
    t_star = 4000.0
    r = propagate_states(ForceModel(case.earth, None), case.state_eci[None], np.array([0.0, t_star]))
    lat, lon = geocentric_lat_lon(eci_to_ecef(r.state_eci[0, -1, :3], case.earth.rotation_radps * t_star))
    case = type(case)(**{**case.__dict__, "target_lat_rad": float(lat), "target_lon_rad": float(lon)})
    meas = fly_plan(case, 0.0, 0.0, 1, t_star + 37.0)
    assert meas["miss_km"] < TEN_M_KM * 1e-2
    assert meas["t_closest_s"] == pytest.approx(t_star, abs=1e-3)
    assert meas["propellant_kg"] == 0.0 and meas["burn_s"] == 0.0


def _check_acceptance(out: dict) -> None:
    rows = {(r["field"], r["approximation"]): r for r in out["cases"]}
    assert set(rows) == {("central", 1), ("central", 2), ("j2", 1), ("j2", 2)}
    for r in out["cases"]:
        assert r["status"] == "ok" and r["thrust_sign"] in (1, -1)
        assert r["t_on_s"] < r["t_off_s"] < r["t_closest_s"]
        assert r["burn_s"] == pytest.approx(r["t_off_s"] - r["t_on_s"])
    for field in ("central", "j2"):
        assert rows[(field, 2)]["propellant_kg"] < rows[(field, 1)]["propellant_kg"]
        assert rows[(field, 2)]["t_on_s"] < rows[(field, 1)]["t_on_s"]
    for approx in (1, 2):
        assert rows[("j2", approx)]["miss_km"] <= REPORT_MISS_KM
        assert rows[("central", approx)]["miss_km"] > rows[("j2", approx)]["miss_km"]
        assert rows[("j2", approx)]["dv_mps"] > out["impulsive_dv_mps"]


def test_run_revisit_reference_case(tmp_path):
    out = run_revisit(SCENARIOS / "revisit_leo400_i52_south.toml", tmp_path / "out")
    on_disk = json.loads((tmp_path / "out" / "revisit.json").read_text())
    assert on_disk["cases"] == json.loads(json.dumps(out["cases"]))
    _check_acceptance(out)
    j2 = [r for r in out["cases"] if r["field"] == "j2"]
    m0, isp = 1500.0, 300.0
    for r in j2:                                         # rocket equation from the measured mass
        m1 = m0 - r["propellant_kg"]
        assert r["dv_mps"] == pytest.approx(isp * 9.80665 * math.log(m0 / m1), rel=1e-9)
    assert all(r["time_model"] == "osculating" for r in out["j2_report_time"])


def test_revisit_main_writes_json(tmp_path):
    case = write(tmp_path, CASE.replace("revolutions = 1", "revolutions = 1\npass = \"ascending\""))
    assert revisit_main(types.SimpleNamespace(case=str(case), out=str(tmp_path / "o"))) == 0
    out = json.loads((tmp_path / "o" / "revisit.json").read_text())
    assert len(out["cases"]) == 4 and out["impulsive_dv_mps"] > 0


def test_infeasible_variant_is_reported_not_raised(tmp_path):
    case = write(tmp_path, CASE.replace("thrust_n = 20000.0", "thrust_n = 100.0"))
    out = run_revisit(case, tmp_path / "o")
    assert all(r["status"] == "infeasible" and r["miss_km"] is None for r in out["cases"])
    assert "thrust_n" in out["cases"][0]["message"]


def test_neglecting_the_mass_variation_misses_by_tens_of_km():
    """The report's warning: a constant-acceleration model (B = 0) puts the plane off by a large angle."""
    from policies.plane_rotation.planner import PlannerOptions, plan_revisit
    from sim.jobs.revisit import make_problem

    case = load_case(SCENARIOS / "revisit_leo200_i65.toml")
    meas = {}
    for vm in (True, False):
        p = plan_revisit(make_problem(case), PlannerOptions(variable_mass=vm))
        meas[vm] = fly_plan(case, p.t_on_s, p.t_off_s, p.thrust_sign, p.t_encounter_s)
    assert meas[True]["miss_km"] <= REPORT_MISS_KM < 10 * REPORT_MISS_KM < meas[False]["miss_km"]
    assert abs(meas[False]["delta_i_deg"] - meas[True]["delta_i_deg"]) > 0.3


@pytest.mark.slow
@pytest.mark.parametrize("path", BUNDLED, ids=[p.stem for p in BUNDLED])
def test_bundled_cases_meet_the_acceptance(path, tmp_path):
    _check_acceptance(run_revisit(path, tmp_path / "out"))


def test_a_variant_with_non_finite_results_fails_and_the_json_stays_valid(tmp_path, monkeypatch):
    """A flight that returns non-finite numbers is reported as ``failed`` with nulls, never as ``ok`` with a
    bare NaN (which is not JSON)."""
    import sim.jobs.revisit as rv

    real = rv.fly_plan

    def nan_dv(*args):
        return {**real(*args), "dv_mps": float("nan")}

    monkeypatch.setattr(rv, "fly_plan", nan_dv)
    out = run_revisit(SCENARIOS / "revisit_leo400_i52_south.toml", tmp_path / "o")
    doc = json.loads((tmp_path / "o" / "revisit.json").read_text(), parse_constant=pytest.fail)
    assert doc == json.loads(json.dumps(out, allow_nan=False))
    flown = [c for c in doc["cases"] if c["status"] != "infeasible"]
    assert flown and all(c["status"] == "failed" and c["dv_mps"] is None and "dv_mps" in c["message"]
                         for c in flown)
