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

import policies.plane_rotation.planner as planner
from policies.plane_rotation import MeanElementTime
from sim.core.constants import EARTH_RE_M
from sim.core.errors import PlanError, ScenarioError
from sim.core.plausible import MAX_ALTITUDE_M, MIN_ALTITUDE_M
from sim.jobs.cli import main
from sim.jobs.revisit import fly_plan, load_case, plan_case, revisit_main, run_revisit, search_grid_s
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


# -- plausibility and bounded work (issue 17) -------------------------------------------------------------

#: Bounds on the work of any accepted case, as the module docstring of sim.jobs.revisit states them.
MAX_TIME_TABLE_SAMPLES = 30_000
MAX_SEARCH_GRID_POINTS = 902


def refused_by_cli(tmp_path, monkeypatch, capsys, text: str) -> str:
    """Run ``keepsim revisit`` on a case that must be refused before any planning: exit 2, one line, no output."""
    import sim.jobs.revisit as rv

    monkeypatch.setattr(rv, "plan_case", lambda *a, **k: pytest.fail("planned a case that should be refused"))
    rc = main(["revisit", str(write(tmp_path, text)), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.rstrip("\n").split("\n")
    assert rc == 2 and len(err) == 1, err
    assert not (tmp_path / "o").exists()
    return err[0].removeprefix("keepsim revisit: ")


def test_a_huge_thrust_is_refused_before_planning(tmp_path, monkeypatch, capsys):
    """1e12 N once planned a 1.3 us burn in 10,000 integrator steps per burn (the burn clock t - t_on is resolved
    only to 1e-12 s at t = 4,600 s): refused by the plausible thrust range."""
    msg = refused_by_cli(tmp_path, monkeypatch, capsys, CASE.replace("thrust_n = 20000.0", "thrust_n = 1e12"))
    assert msg.startswith("case.toml:9: satellite.thrust_n: must be in (0.0, 1000000.0] (N), got 1000000000000.0 (")
    assert msg.endswith("(the largest upper-stage engines give about 1e5 N)")


def test_a_thrust_acceleration_beyond_10_g_is_refused(tmp_path, monkeypatch, capsys):
    """A plausible thrust on a tiny mass: the burn would again be shorter than the planner resolves."""
    msg = refused_by_cli(tmp_path, monkeypatch, capsys, CASE.replace("mass_kg = 2000.0", "mass_kg = 1.0"))
    assert msg.startswith("case.toml:9: satellite.thrust_n: thrust / mass must be <= 100 m/s^2, got 20000 m/s^2 (")
    assert "time resolution of the planner's integration" in msg


def test_the_thrust_acceleration_limit_still_plans(tmp_path):
    """At 100 m/s^2 (2e5 N on 2 t) the burn is 6.4 s and the planner and the flight resolve it."""
    case = load_case(write(tmp_path, CASE.replace("thrust_n = 20000.0", "thrust_n = 200000.0")))
    plan = plan_case(case, "j2", 2)
    meas = fly_plan(case, plan.t_on_s, plan.t_off_s, plan.thrust_sign, plan.t_encounter_s)
    assert 1.0 < plan.burn_s < 10.0 and meas["miss_km"] < REPORT_MISS_KM


@pytest.mark.parametrize("old, new, line, field, why", [
    ("mu_m3ps2 = 3.986004418e14", "mu_m3ps2 = 398600.4418", 16, "model.mu_m3ps2", "in km^3/s^2 it is 398600.4"),
    ("j2 = 1.08262668e-3", "j2 = 1.08262668", 18, "model.j2", "Earth's J2 is 1.0826e-3"),
    ("earth_rotation_radps = 7.292115e-5", "earth_rotation_radps = 4.178e-3", 19, "model.earth_rotation_radps",
     "in deg/s it is 4.178e-3"),
    ("mass_kg = 2000.0", "mass_kg = 2e6", 8, "satellite.mass_kg", "the ISS 4.2e5 kg"),
    ("mass_kg = 2000.0", "mass_kg = 1e-300", 8, "satellite.mass_kg", "chipsats weigh a few grams"),
    ("isp_s = 320.0", "isp_s = 3.2e5", 10, "satellite.isp_s", "beyond any electric thruster"),
])
def test_implausible_model_and_thruster_are_refused_before_planning(tmp_path, monkeypatch, capsys, old, new, line,
                                                                   field, why):
    """mu in km^3/s^2 once took 5.9 GB in 28 s (a mean-element time table of 2.1e7 samples for a period 3e4 times
    too long); each value is now refused by its plausible range, the reason at the end of the line."""
    msg = refused_by_cli(tmp_path, monkeypatch, capsys, CASE.replace(old, new))
    assert msg.startswith(f"case.toml:{line}: {field}: must be in ")
    assert f", got {float(new.split(' = ')[1])!r} (" in msg and msg.endswith(")") and why in msg


def test_earth_radius_in_km_is_refused(tmp_path, monkeypatch, capsys):
    """Re = 6.4 km once reported a perfect miss (every sub-satellite point on a 6.4 km sphere is near the target)."""
    msg = refused_by_cli(tmp_path, monkeypatch, capsys, CASE.replace("re_m = 6378137.0", "re_m = 6400.0"))
    assert msg == ("case.toml:17: model.re_m: must be in [6300000.0, 6400000.0] (m), got 6400.0 "
                   "(Earth's equatorial radius is 6378137 m; in km it is 6378.137)")


@pytest.mark.parametrize("old, new, text", [
    ("a_km = 6578.137", "a_km = 6478.137", "perigee altitude a (1 - e) - re must be >= 150 km, got 100 km ("),
    ("e = 0.0", "e = 0.05", "perigee altitude a (1 - e) - re must be >= 150 km, got -128.907 km ("),
    ("a_km = 6578.137", "a_km = 6578137.0", "altitude a - re must be <= 100000 km, got 6.57176e+06 km ("),
])
def test_the_orbit_altitude_is_that_of_the_scenarios(tmp_path, monkeypatch, capsys, old, new, text):
    """The scenario's altitude range (perigee from 150 km, a - re up to 100,000 km): 100 km up, a perigee under
    ground (e = 0.05 at 200 km) and a semi-major axis in metres are refused."""
    msg = refused_by_cli(tmp_path, monkeypatch, capsys, CASE.replace(old, new))
    assert msg.startswith(f"case.toml:3: satellite.a_km: {text}") and msg.endswith("is 550,000 km)")


def test_the_altitude_limits_are_accepted(tmp_path):
    for h_m in (MIN_ALTITUDE_M, MAX_ALTITUDE_M):
        a_km = (EARTH_RE_M + h_m) / 1e3
        case = load_case(write(tmp_path, CASE.replace("a_km = 6578.137", f"a_km = {a_km!r}")))
        assert np.linalg.norm(case.state_eci[:3]) == pytest.approx(EARTH_RE_M + h_m, rel=1e-12)


class _TableBuilt(Exception):
    pass


def test_the_largest_accepted_case_has_bounded_work(tmp_path, monkeypatch):
    """Revolutions 50 of the longest orbit accepted (a - re = 100,000 km, e = 0.05, starting at apogee where h / r^2
    is slowest, the lowest mu), the largest mass and a tiny thrust: the planner's time table and the search grid stay
    within the bounds the module docstring states. The table is recorded, then planning is stopped."""
    a_km = (EARTH_RE_M + MAX_ALTITUDE_M) / 1e3
    text = (CASE.replace("a_km = 6578.137", f"a_km = {a_km!r}").replace("e = 0.0", "e = 0.05")
            .replace("u_deg = 0.0", "u_deg = 180.0").replace("mass_kg = 2000.0", "mass_kg = 1e6")
            .replace("thrust_n = 20000.0", "thrust_n = 1e-9").replace("revolutions = 1", "revolutions = 50")
            .replace("mu_m3ps2 = 3.986004418e14", "mu_m3ps2 = 3.9e14"))
    case = load_case(write(tmp_path, text))
    samples = []

    class Recorded(MeanElementTime):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            samples.append(self.samples)
            raise _TableBuilt

    monkeypatch.setattr(planner, "MeanElementTime", Recorded)
    with pytest.raises(_TableBuilt):
        plan_case(case, "j2", 2)
    assert 500 * 50 < samples[0] <= MAX_TIME_TABLE_SAMPLES
    horizon_s = 51.5 * 2.0 * math.pi * math.sqrt((a_km * 1e3) ** 3 / case.mu_m3ps2)
    assert search_grid_s(0.0, horizon_s).size <= MAX_SEARCH_GRID_POINTS
    assert search_grid_s(horizon_s - 1.0, horizon_s).size <= MAX_SEARCH_GRID_POINTS


def test_the_lowest_thrust_on_the_largest_mass_is_infeasible_not_slow(tmp_path):
    """The other end: 1e-9 N on 1e6 kg, 50 revolutions in LEO (and, on revolution 50, a target the track misses)."""
    text = (CASE.replace("mass_kg = 2000.0", "mass_kg = 1e6").replace("thrust_n = 20000.0", "thrust_n = 1e-9"))
    for revolutions, problem in ((1, "thrust_n"), (50, "target")):
        case = load_case(write(tmp_path, text.replace("revolutions = 1", f"revolutions = {revolutions}")))
        with pytest.raises(PlanError, match=problem):
            plan_case(case, "j2", 2)
