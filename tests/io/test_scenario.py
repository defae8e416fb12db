"""Scenario files: the broken corpus, line numbers, SI resolution, round trip, overrides, fuzzing."""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from policies.base import PolicyContext, policy_from_config, validate_policy_table
from sim.core.constants import EARTH_RE_M, JULIAN_YEAR_S, EarthModel
from sim.core.errors import ConfigError, ScenarioError
from sim.core.plausible import PLAUSIBLE
from sim.forces.atmosphere import atmosphere_from_settings, implausible_density, make_atmosphere
from sim.io.scenario.loader import apply_overrides, field_name, load_scenario, load_scenario_text
from sim.io.schema import fields as schema
from sim.io.tomlpos import TomlLocator
from sim.jobs.assemble import build_setup
from tests.scenarios import import_scenario_head, small_scenario
from tests.tolerances import ONE_MM, ONE_NRAD

HERE = Path(__file__).resolve().parents[1]
BROKEN = sorted((HERE / "scenarios_broken").glob("*.toml"))
OK = sorted((HERE / "scenarios_ok").glob("*.toml"))
WALKER = HERE / "scenarios_ok" / "walker.toml"
#: ``file:line: field: message``; the field may hold a quoted policy name, the message anything.
MESSAGE = re.compile(r"^(?P<file>.+?):(?P<line>\d+): (?P<field>.+?): (?P<msg>.+)$")


def deadband_hook(kind: str, table: dict) -> object:
    """A stand-in for the policy registry: knows 'deadband' (max_decay_km > 0) and 'absolute'."""
    if kind not in ("deadband", "absolute"):
        raise ConfigError("", f"unknown policy kind {kind!r}")
    for key in table:
        if key != "max_decay_km":
            raise ConfigError(key, "unknown key")
    x = table.get("max_decay_km", 1.0)
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not x > 0:
        raise ConfigError("max_decay_km", f"must be > 0 (km), got {x!r}")
    return ("deadband-config", float(x))


def expectations(path: Path) -> list[str]:
    out = []
    for line in path.read_text().splitlines():
        if not line.startswith("# expect: "):
            break
        out.append(line.removeprefix("# expect: "))
    return out


def messages_of(text: str, name: str = "t.toml", **kw) -> tuple[str, ...]:
    with pytest.raises(ScenarioError) as info:
        load_scenario_text(text, name, **kw)
    return info.value.messages


# -- the broken corpus ---------------------------------------------------------------------------------
def test_corpus_is_large_enough():
    assert len(BROKEN) >= 25
    assert all(expectations(p) for p in BROKEN), "every broken file states its expected message"


@pytest.mark.parametrize("path", BROKEN, ids=lambda p: p.stem)
def test_broken_file_gives_exactly_its_message(path):
    expected = expectations(path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, validate_policy=deadband_hook)
    got = info.value.messages
    assert len(got) == len(expected), "\n".join(got)
    for message, want in zip(got, expected, strict=True):
        assert message.startswith(f"{path}:{want}"), f"{message!r} does not start with {path}:{want!r}"
        assert MESSAGE.match(message), message
    assert str(info.value) == "\n".join(got)


def test_broken_line_numbers_point_at_the_offending_text():
    """Independent of the corpus comments: the reported line holds the key the message names."""
    checked = 0
    for path in BROKEN:
        lines = path.read_text().splitlines()
        try:
            load_scenario(path, validate_policy=deadband_hook)
        except ScenarioError as err:
            for m in err.messages:
                g = MESSAGE.match(m)
                key = re.split(r"[.\[]", g["field"])[-1].rstrip("]")
                text = lines[int(g["line"]) - 1]
                if "missing" not in g["msg"] and key and not key.isdigit() and g["field"] != "toml":
                    assert key in text or f"[{key}" in text, (m, text)
                    checked += 1
    assert checked >= 25


def test_explicit_line_numbers():
    text = WALKER.read_text()
    lines = text.splitlines()
    bad = text.replace("mass_kg = 260.0", "mass_kg = -5.0").replace("phasing = 1", "phasing = 7")
    bad = bad.replace("drag_area_m2 = 2.7", "drag_area_m2 = -2.7")
    got = messages_of(bad, "walker.toml")
    assert got == (
        f"walker.toml:{lines.index('mass_kg = 260.0') + 1}: spacecraft.mass_kg: must be in [0.001, 1000000] (kg), "
        "got -5.0 (chipsats weigh a few grams, the ISS 4.2e5 kg)",
        f"walker.toml:{lines.index('phasing = 1') + 1}: shells[0].phasing: "
        "must be in [0, planes - 1] = [0, 2], got 7",
        f"walker.toml:{next(i for i, s in enumerate(lines) if s.startswith('drag_area_m2 = 2.7')) + 1}: "
        "satellites[0].drag_area_m2: must be in [0, 10000] (m^2), got -2.7 (the ISS's solar arrays are about "
        "2,500 m^2; an area in cm^2 is 1e4 times larger)",
    )
    # a missing key is reported at its table's header
    got = messages_of(text.replace("total = 24\n", ""), "walker.toml")
    assert got == (f"walker.toml:{lines.index('[[shells]]                         # Walker delta i:T/P/F') + 1}: "
                   "shells[0].total: missing required key",)


def test_all_errors_not_just_the_first():
    text = WALKER.read_text().replace("cd = 2.2", 'cd = "high"').replace("total = 24", "total = -1")
    got = messages_of(text + "\n[bogus]\nx = 1\n", "w.toml")
    assert [MESSAGE.match(m)["field"] for m in got] == ["spacecraft.cd", "shells[0].total", "bogus"]


# -- the locator -----------------------------------------------------------------------------------------
def test_locator_tables_arrays_dotted_inline_strings():
    text = (
        '# comment\n[a]\nx = "not [a header]"\ns = """\n[fake]\ny = 1\n"""\n'      # 1-7
        "[[arr]]\nk = 1\n[[arr]]\nk = 2\n[arr.sub]\nz = 3\n"                          # 8-13
        "[b]\nd.e.f = 1\nt = { p = 1, q = { r = 2 } }\nv = [\n  1,\n  2,\n]\n"        # 14-20
        "[[arr]]\n'quoted key' = 1\n\"esc\\u0041\" = 2\n"                            # 21-23
    )
    tomllib.loads(text)  # the fixture is valid TOML
    loc = TomlLocator(text)
    assert loc.line(("a", "x")) == 3
    assert loc.line(("fake",)) == 1 and loc.line(("a", "y")) == 2  # inside a string: not a key
    assert loc.line(("arr", 0, "k")) == 9 and loc.line(("arr", 1, "k")) == 11
    assert loc.line(("arr", 1, "sub", "z")) == 13 and loc.line(("arr", 1, "sub")) == 12
    assert loc.line(("b", "d", "e", "f")) == 15 and loc.line(("b", "t", "q", "r")) == 16
    assert loc.line(("b", "v", 1)) == 19
    assert loc.line(("arr", 2, "quoted key")) == 22 and loc.line(("arr", 2, "escA")) == 23
    assert loc.line(("arr", 2, "missing")) == 21  # falls back to the header
    assert loc.line(("nowhere", 3)) == 1


def test_field_name():
    assert field_name(("shells", 0, "altitude_km")) == "shells[0].altitude_km"
    assert field_name(("screening", "sigma_rtn_m", 1)) == "screening.sigma_rtn_m[1]"


# -- resolution to SI ----------------------------------------------------------------------------------
def test_walker_resolves_to_si():
    scn = load_scenario(WALKER)
    assert scn.name == "walker-24-550" and scn.seed == 1
    assert scn.duration_s == 365.0 * 86400.0
    assert scn.epoch == np.datetime64("2026-01-01T00:00:00", "ns")
    shell = scn.shells[0]
    assert shell.altitude_m == 550e3 and shell.total == 24 and shell.planes == 3 and shell.phasing == 1
    assert abs(shell.inclination_rad - math.radians(53.0)) < ONE_NRAD
    assert shell.spacecraft.mass_kg == 260.0
    sat = scn.satellites[0]
    assert abs(sat.a_m - 6928137.0) < ONE_MM and sat.elements == "mean" and sat.element_set == "keplerian"
    assert sat.spacecraft.drag_area_m2 == 2.7 and sat.spacecraft.cd == 2.2  # override + inherited
    fm = scn.force_model
    assert (fm.atmosphere, fm.rho0_kgpm3, fm.h0_m, fm.scale_height_m) == ("exponential", 3.614e-13, 700e3, 88667.0)
    assert scn.policy.kind == "deadband" and scn.policy.config == {"max_decay_km": 1.0}
    assert scn.policy.check_interval_s == 86400.0
    assert scn.output.sample_step_s == 3600.0 and scn.formation is None and scn.faults == ()


def test_si_twins_give_the_same_scenario():
    text = WALKER.read_text()
    twin = (text.replace("duration_days = 365.0", "duration_s = 31536000.0")
            .replace("altitude_km = 550.0", "altitude_m = 550000.0")
            .replace("h0_km = 700.0", "h0_m = 700000.0")
            .replace("inclination_deg = 53.0", f"inclination_rad = {math.radians(53.0)!r}"))
    assert load_scenario_text(twin, str(WALKER)) == load_scenario(WALKER)


def test_altitude_of_an_explicit_satellite_becomes_a():
    text = WALKER.read_text().replace("a_km = 6928.137", "altitude_km = 550.0")
    sat = load_scenario_text(text, "w.toml").satellites[0]
    assert abs(sat.a_m - (EARTH_RE_M + 550e3)) < ONE_MM and sat.altitude_m is None


def test_nrlmsis_specs(tmp_path):
    base = WALKER.read_text().split("[force_model]")[0] + WALKER.read_text().split("scale_height_km = 88.667")[1]
    const = load_scenario_text(base + '\n[force_model]\natmosphere = "nrlmsis"\nf107_sfu = 120\n', "c.toml")
    fm = const.force_model
    assert (fm.atmosphere, fm.solar_activity, fm.f107_sfu, fm.f107a_sfu, fm.ap) == ("nrlmsis", "constant", 120.0, 150.0,
                                                                                   15.0)
    sub = tmp_path / "scen"
    sub.mkdir()
    (sub / "f107.txt").write_text("2026-01-01 150 150 15\n")
    path = sub / "msis.toml"
    path.write_text(base + '\n[force_model]\natmosphere = "nrlmsis"\nsolar_activity = "table"\n'
                    'solar_activity_file = "f107.txt"\n')
    fm = load_scenario(path).force_model
    assert (fm.atmosphere, fm.solar_activity, fm.solar_activity_file) == ("nrlmsis", "table",
                                                                          str((sub / "f107.txt").resolve()))
    assert Path(fm.solar_activity_file).is_absolute()



@pytest.mark.parametrize("table, spec", [
    ('atmosphere = "vallado"', {"model": "vallado"}),
    ('atmosphere = "exponential"\nrho0_kgpm3 = 3.614e-13\nh0_km = 700.0\nscale_height_km = 88.667',
     {"model": "exponential", "rho0_kgpm3": 3.614e-13, "h0_m": 700e3, "scale_height_m": 88667.0}),
    ('atmosphere = "nrlmsis"\nf107_sfu = 120', {"model": "nrlmsis", "f107_sfu": 120.0, "f107a_sfu": 150.0, "ap": 15.0}),
    ('atmosphere = "nrlmsis"\nsolar_activity = "cycle"\nap = 20',
     {"model": "nrlmsis", "solar_activity": {"kind": "cycle", "f107_min_sfu": 70.0, "f107_max_sfu": 180.0,
                                             "cycle_min_epoch_utc": "2019-12-01T00:00:00Z",
                                             "cycle_period_s": 11.0 * 365.25 * 86400.0, "ap": 20.0}}),
], ids=["vallado", "exponential", "nrlmsis-constant", "nrlmsis-cycle"])
def test_the_validated_force_model_builds_the_atmosphere_its_plain_table_gives(table, spec):
    """The loaded [force_model] goes to the factory as it is (validated once, no dict round trip) and gives the
    atmosphere that the same model written as a plain table (the propagate JSON form) gives."""
    base = WALKER.read_text().split("[force_model]")[0] + WALKER.read_text().split("scale_height_km = 88.667")[1]
    scn = load_scenario_text(base + "\n[force_model]\n" + table + "\n", "a.toml")
    built, ref = atmosphere_from_settings(scn.force_model, scn.epoch), make_atmosphere(spec, scn.epoch)
    h_m = np.array([300e3, 500e3, 800e3])
    assert type(built) is type(ref)
    np.testing.assert_array_equal(built.density_kgpm3(h_m, 3600.0), ref.density_kgpm3(h_m, 3600.0))


def test_the_policy_gets_the_config_validated_at_load():
    """A policy table is validated once, at load: the policy is built from ``Scenario.policy.config`` as it is."""
    scn = load_scenario(WALKER, validate_policy=validate_policy_table)
    ctx = PolicyContext(earth=EarthModel(), epoch=scn.epoch, check_interval_s=86400.0, seed=0, ids=(),
                        group=np.zeros(0, int), slot=np.zeros(0, int), nominal_mean=np.zeros((0, 6)))
    policy = policy_from_config(scn.policy.kind, scn.policy.config, ctx)
    assert policy.config is scn.policy.config and policy.config.max_decay_m == 1e3
    assert policy_from_config("none", None, ctx).config == validate_policy_table("none", {})

def test_every_field_is_documented():
    for sec in schema.SECTIONS:
        assert sec.doc
        for f in sec.fields:
            assert f.doc and f.doc.endswith("."), (sec.name, f.key)
            if f.default not in (None, schema.REQUIRED) and f.kind == "float":
                lo = f.gt if f.gt is not None else f.ge
                assert lo is None or f.default >= lo, (sec.name, f.key)
    md = schema.describe_markdown()
    assert all(f"`{f.key}`" in md for s in schema.SECTIONS for f in s.fields)


# -- plausible ranges: unit mistakes ---------------------------------------------------------------------
def _why(name: str) -> str:
    return f" ({PLAUSIBLE[name].why})"


#: (text of walker.toml, what replaces it, the field named, the message): every value is a unit mistake that was
#: once accepted (issue 17); the last line of the replacement is the line the message names.
UNIT_MISTAKES = [
    ("j2 = true", "j2 = true\nmu_m3ps2 = 398600.4418", "force_model.mu_m3ps2",
     "must be in [3.9e+14, 4.07e+14] (m^3/s^2), got 398600.4418" + _why("mu_m3ps2")),
    ("j2 = true", "j2 = true\nre_m = 6378.137", "force_model.re_m",
     "must be in [6300000, 6400000] (m), got 6378.137" + _why("re_m")),
    ("j2 = true", "j2 = true\nearth_rotation_radps = 4.178e-3", "force_model.earth_rotation_radps",
     "must be in [0, 0.0001] (rad/s), got 0.004178" + _why("earth_rotation_radps")),
    ("j2 = true", "j2 = true\nj2_value = 1.0826", "force_model.j2_value",
     "must be in [0, 0.01], got 1.0826" + _why("j2")),
    ("altitude_km = 550.0", "altitude_km = 550000.0", "shells[0].altitude_km",
     "must be in [150, 100000] (km), got 550000.0" + _why("altitude_m")),
    ("a_km = 6928.137", "altitude_km = 550000.0", "satellites[0].altitude_km",
     "must be in [150, 100000] (km), got 550000.0" + _why("altitude_m")),
    ("a_km = 6928.137", "a_km = 6928137.0", "satellites[0].a_km",
     "a - Re must be <= 100000 km, got 6.92176e+06 km" + _why("altitude_m")),
    ("h0_km = 700.0", "h0_km = 700000.0", "force_model.h0_km",
     "must be in [0, 2000] (km), got 700000.0" + _why("atmosphere_h0_m")),
    ("scale_height_km = 88.667", "scale_height_km = 88667.0", "force_model.scale_height_km",
     "must be in [1, 2000] (km), got 88667.0" + _why("scale_height_m")),
    ("rho0_kgpm3 = 3.614e-13", "rho0_kgpm3 = 3.614e-10", "force_model.rho0_kgpm3",
     implausible_density(3.614e-10, 700e3, "h0_km = 700")),
    ("drag_area_m2 = 2.6", "drag_area_m2 = 26000.0", "spacecraft.drag_area_m2",
     "must be in [0, 10000] (m^2), got 26000.0" + _why("area_m2")),
    ("drag_area_m2 = 2.6", "drag_area_m2 = 2.6\nsrp_area_m2 = 26000.0", "spacecraft.srp_area_m2",
     "must be in [0, 10000] (m^2), got 26000.0" + _why("area_m2")),
    ("mass_kg = 260.0", "mass_kg = 2.6e6", "spacecraft.mass_kg",
     "must be in [0.001, 1000000] (kg), got 2600000.0" + _why("mass_kg")),
    ("isp_s = 220.0", "isp_s = 2.2e6", "spacecraft.isp_s",
     "must be in (0, 100000] (s), got 2200000.0" + _why("isp_s")),
    ("isp_s = 220.0", "isp_s = 220.0\nthrust_n = 1e7", "spacecraft.thrust_n",
     "must be in (0, 1000000] (N), got 10000000.0" + _why("thrust_n")),
]


@pytest.mark.parametrize("old, new, field, message", UNIT_MISTAKES, ids=[m[2] for m in UNIT_MISTAKES])
def test_a_unit_mistake_is_refused_with_the_range_and_the_reason(old, new, field, message):
    text = WALKER.read_text()
    assert text.count(old) == 1
    bad = text.replace(old, new)
    line = next(i for i, s in enumerate(bad.splitlines()) if s.startswith(new.splitlines()[-1])) + 1
    assert messages_of(bad, "walker.toml") == (f"walker.toml:{line}: {field}: {message}",)


def test_a_position_in_metres_under_r_eci_km_is_one_message():
    text = (WALKER.read_text().split("[[shells]]")[0] + '[[satellites]]\nid = "C"\n'
            "r_eci_km = [6928137.0, 0.0, 0.0]\nv_eci_mps = [0.0, 7584.0, 0.0]\n")
    line = text.splitlines().index("r_eci_km = [6928137.0, 0.0, 0.0]") + 1
    assert messages_of(text, "c.toml") == (f"c.toml:{line}: satellites[0].r_eci_km: altitude |r| - Re must be <= "
                                           "100000 km, got 6.92176e+06 km" + _why("altitude_m"),)


def test_the_bundled_values_are_inside_the_ranges():
    """The reference values the ranges are built around, and the walker scenario, load."""
    text = WALKER.read_text().replace("j2 = true", "j2 = true\nmu_m3ps2 = 3.986004418e14\nre_m = 6378137.0\n"
                                      "earth_rotation_radps = 7.292115e-5\nj2_value = 1.08262668e-3")
    fm = load_scenario_text(text, "w.toml").force_model
    assert (fm.mu_m3ps2, fm.re_m, fm.earth_rotation_radps) == (3.986004418e14, 6378137.0, 7.292115e-5)


# -- the fleet's size ------------------------------------------------------------------------------------
def _big_shell(total: int, prefix: str = "A") -> str:
    return (f'\n[[shells]]\nkind = "walker-delta"\naltitude_km = 550.0\ninclination_deg = 53.0\ntotal = {total}\n'
            f'planes = 1\nid_prefix = "{prefix}"\n')


def test_eleven_shells_of_100000_are_refused_at_load_with_the_count():
    text = WALKER.read_text().split("[[shells]]")[0] + "".join(_big_shell(100_000, f"S{k}") for k in range(11))
    line = [i for i, s in enumerate(text.splitlines()) if s == "total = 100000"][1] + 1
    assert messages_of(text, "big.toml") == (
        f"big.toml:{line}: shells[1].total: the fleet would have 1,100,000 satellites (1,100,000 in 11 [[shells]], "
        "0 [[satellites]]): keepsim runs at most 100,000 satellites",)


def test_an_explicit_satellite_beyond_the_bound_is_named():
    text = WALKER.read_text().replace("total = 24", "total = 100000").replace("planes = 3", "planes = 4")
    line = text.splitlines().index('id = "SAT-X"') + 1
    assert messages_of(text, "w.toml") == (
        f"w.toml:{line}: satellites[0].id: the fleet would have 100,001 satellites (100,000 in 1 [[shells]], "
        "1 [[satellites]]): keepsim runs at most 100,000 satellites",)


def test_an_import_beyond_the_bound_is_refused_before_its_satellites_are_built(tmp_path):
    shutil.copy(HERE / "reference" / "tle" / "two_objects.3le", tmp_path)
    head = import_scenario_head("2006-06-26T00:00:00Z")
    (tmp_path / "full.toml").write_text(head + _big_shell(99_999) + '\n[[imports]]\nfile = "two_objects.3le"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "full.toml")
    (message,) = info.value.messages
    assert ": imports[0].file: 2 objects, but the fleet has room for 1 more (keepsim runs at most 100,000 " \
        "satellites: shells, satellites and 1 [[imports]] together)" in message
    (tmp_path / "fits.toml").write_text(head + _big_shell(99_999) + '\n[[imports]]\nfile = "two_objects.3le"\n'
                                        'objects = ["DELTA 1 DEB"]\n')
    scn = load_scenario(tmp_path / "fits.toml")
    assert scn.shells[0].total + len(scn.satellites) == 100_000


# -- from the scenario to the fleet ---------------------------------------------------------------------
def test_a_duplicate_id_against_a_large_shell_is_found_quickly():
    """The duplicate search was quadratic in the fleet (minutes for 100,000 satellites)."""
    text = (WALKER.read_text().replace("total = 24", "total = 99999").replace('id = "SAT-X"', 'id = "P3-S33333"'))
    scn = load_scenario_text(text, "dup.toml")
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as info:
        build_setup(scn)
    assert time.perf_counter() - t0 < 20.0
    assert info.value.messages == ("dup.toml: satellites[0].id: duplicate satellite id 'P3-S33333' (also made by "
                                   "shells[0]; set id_prefix on shells)",)


@pytest.mark.parametrize("inclination_deg", [0.0, 180.0])
def test_an_equatorial_shell_with_an_inclination_error_builds_whatever_the_seed(inclination_deg):
    """An error past 0 or 180 deg is folded back into [0, 180] deg: the same plane seen from its other node."""
    text = (WALKER.read_text().replace("inclination_deg = 53.0", f"inclination_deg = {inclination_deg}")
            .replace("isp_s = 220.0", "isp_s = 220.0\ninjection_sigma_i_deg = 0.01"))
    for seed in range(6):
        setup = build_setup(load_scenario_text(text.replace("seed = 1", f"seed = {seed}"), "eq.toml"))
        r, v = setup.fleet.state_eci[:24, :3], setup.fleet.state_eci[:24, 3:]
        h = np.cross(r, v)
        tilt_deg = np.degrees(np.arccos(np.clip(h[:, 2] / np.linalg.norm(h, axis=1), -1.0, 1.0)))
        assert np.all(np.abs(tilt_deg - inclination_deg) < 0.1), (seed, tilt_deg)  # 10 sigma: no flipped orbit
        assert np.any(np.abs(tilt_deg - inclination_deg) > 1e-4), seed  # the error was applied


# -- round trip ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", OK, ids=lambda p: p.stem)
def test_round_trip_through_resolved_toml(path):
    scn = load_scenario(path)
    text = tomli_w.dumps(scn.resolved_dict())
    again = load_scenario_text(text, "resolved.toml")
    assert dataclasses.replace(again, source_path=scn.source_path) == scn
    assert again.resolved_dict() == scn.resolved_dict()


def test_everything_scenario_sections():
    scn = load_scenario(HERE / "scenarios_ok" / "sso_msis_everything.toml")
    assert [s.kind for s in scn.shells] == ["sun-synchronous", "walker-star"]
    assert scn.shells[0].ltan_s == 10.5 * 3600.0 and scn.shells[0].planes == 1
    assert scn.shells[1].spacecraft.mass_kg == 690.0 and scn.shells[0].spacecraft.mass_kg == 150.0
    assert [s.element_set for s in scn.satellites] == ["keplerian", "nonsingular", "cartesian"]
    assert scn.satellites[2].r_eci_m == (6928137.0, 0.0, 0.0)
    assert scn.screening.sphere_radius_m == 5e3 and scn.screening.volume_rtn_m is None
    assert scn.force_model.earth_model().zonals.keys() == {3, 4}
    assert set(scn.policy.tables) == {"absolute", "mypkg.custom:MyPolicy"}
    assert [f.kind for f in scn.faults][:2] == ["thruster_outage", "missed_manoeuvre"]
    assert scn.formation.a_di_m == 400.0 and scn.epoch_utc == "2026-03-20T12:00:00Z"


# -- policy hook and overrides -----------------------------------------------------------------------
def test_policy_hook_gets_every_sub_table_and_the_active_kind():
    calls = []

    def hook(kind, table):
        calls.append((kind, table))
        return kind.upper()

    text = WALKER.read_text() + "\n[policy.absolute]\nband_km = 2.0\n"
    scn = load_scenario_text(text, "w.toml", validate_policy=hook)
    assert calls == [("deadband", {"max_decay_km": 1.0}), ("absolute", {"band_km": 2.0})]
    assert scn.policy.configs == {"deadband": "DEADBAND", "absolute": "ABSOLUTE"}
    assert scn.policy.config == "DEADBAND"


def test_policy_hook_bugs_are_reported_not_raised():
    def hook(kind, table):
        raise KeyError("oops")

    got = messages_of(WALKER.read_text(), "w.toml", validate_policy=hook)
    assert len(got) == 1 and ": policy.deadband: KeyError: 'oops'" in got[0]


def test_apply_overrides():
    scn = load_scenario(WALKER, validate_policy=deadband_hook)
    new = apply_overrides(scn, years=2.0, policy="absolute", seed=7, validate_policy=deadband_hook)
    assert new.duration_s == 2.0 * JULIAN_YEAR_S and new.seed == 7 and new.policy.kind == "absolute"
    assert new.policy.config == ("deadband-config", 1.0) and scn.duration_s == 365.0 * 86400.0
    with pytest.raises(ScenarioError) as info:
        apply_overrides(scn, years=-1.0, seed=-3, policy="bad kind")
    assert info.value.messages == (
        "<command line>:1: years: must be in (0, 100] (years), got -1.0",
        "<command line>:1: seed: must be >= 0, got -3",
        "<command line>:1: policy: must be a registered name (letters, digits, - and _) or 'module:Class', "
        "got 'bad kind'")
    with pytest.raises(ScenarioError, match="policy.nope: unknown policy kind"):
        apply_overrides(scn, policy="nope", validate_policy=deadband_hook)


def test_unreadable_files(tmp_path):
    with pytest.raises(ScenarioError, match=r"missing\.toml:1: file: cannot read"):
        load_scenario(tmp_path / "missing.toml")
    (tmp_path / "latin1.toml").write_bytes(b'[scenario]\nname = "caf\xe9"\n')
    with pytest.raises(ScenarioError, match=r"latin1\.toml:2: toml: not UTF-8 text"):
        load_scenario(tmp_path / "latin1.toml")


# -- fuzzing -------------------------------------------------------------------------------------------
BASES = [tomllib.loads(p.read_text()) for p in OK]


def _paths(node, prefix=()):
    """Every key path of a parsed TOML tree (tables, arrays of tables, leaves)."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for k, v in items:
        yield prefix + (k,), v
        if isinstance(v, dict) or (isinstance(v, list) and v and isinstance(v[0], dict)):
            yield from _paths(v, prefix + (k,))


def _parent(tree, path):
    for p in path[:-1]:
        tree = tree[p]
    return tree


GARBAGE = st.one_of(st.text("abcxyz_ 019.-", min_size=1, max_size=8), st.sampled_from(["mass_kg", "kind"]))
VALUES = st.one_of(st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                   st.text(max_size=6), st.lists(st.floats(-1e3, 1e3), max_size=4),
                   st.dictionaries(st.sampled_from(["a", "kind", "x_km"]), st.integers(), max_size=2))


@st.composite
def mutated(draw):
    tree = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(tree)]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _parent(tree, path), path[-1]
        op = draw(st.sampled_from(["delete", "retype", "insert", "negate"]))
        if op == "delete":
            del parent[key]
        elif op == "retype":
            parent[key] = draw(VALUES)
        elif op == "insert":
            target = parent[key] if isinstance(parent[key], dict) else parent
            if isinstance(target, dict):
                target[draw(GARBAGE)] = draw(VALUES)
        else:
            value = parent[key]
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                parent[key] = -abs(value) * draw(st.sampled_from([1, 2, 1e6]))
    return tree


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=mutated(), strict_policy=st.booleans())
def test_mutations_only_ever_raise_scenario_errors(tree, strict_policy):
    text = tomli_w.dumps(tree)
    n_lines = text.count("\n") + 1
    try:
        load_scenario_text(text, "fuzz.toml", validate_policy=deadband_hook if strict_policy else None)
    except ScenarioError as err:
        assert err.messages
        for m in err.messages:
            g = MESSAGE.match(m)
            assert g and g["file"] == "fuzz.toml", m
            assert 1 <= int(g["line"]) <= n_lines, m


def test_a_thrust_of_more_than_ten_g_is_refused_on_the_satellite_that_has_it(tmp_path):
    """Issue 17: 1e12 N burns last microseconds and stall the integrator; thrust / mass is bounded at 100 m/s^2."""
    text = small_scenario().replace("propellant_kg = 20.0\n", "propellant_kg = 20.0\nthrust_n = 1e5\n", 1)
    with pytest.raises(ScenarioError) as err:
        load_scenario_text(text, "ten_g.toml")
    assert "spacecraft.thrust_n: thrust / mass_kg must be <= 100 m/s^2" in str(err.value)
