"""Fuzz campaign at a reduced count: mutated scenario, propagate, pc and revisit inputs never crash keepsim and
are rejected with messages that name the field, unit mistakes are refused or plausible, and requests for huge work
are refused or small under a time and memory watchdog (the oracles are in ``tests/fuzz_harness.py``;
``benchmarks/fuzz.py`` runs the full campaign). Examples are derandomised, so a failure reproduces; the regressions
below pin each problem the campaign found."""

from __future__ import annotations

import json
import tomllib

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests import fuzz_harness as fh

EXAMPLES = 150
#: Examples of the run-directory targets (a ``finalize`` example is a whole run killed and resumed).
LIFECYCLE_EXAMPLES = {"outpath": 40, "nested": 60, "finalize": 6}
#: Unit mistakes per reader (in-process), and random size requests (each a watched child process, seconds each).
UNIT_EXAMPLES = 50
SIZE_EXAMPLES = 2


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    work = tmp_path_factory.mktemp("fuzz")
    return work, fh.strategies(work)


def test_every_base_input_is_accepted(env):
    work, _ = env
    for target, items in fh.base_inputs(work).items():
        for name, data in items.items():
            out = fh.CHECKS[target](data, work)
            if name == "sso_msis_everything.toml":  # its policy tables are format examples, not registered policies
                assert out.status == "rejected" and "policy.absolute.band_km" in out.detail
                continue
            assert out.status == "accepted", (target, name, out.detail)


@pytest.mark.parametrize("target", fh.TARGETS)
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
@given(data=st.data())
def test_mutated_inputs_are_handled(env, target, data):
    work, strategies = env
    blob = data.draw(strategies[target], label="input")
    out = fh.CHECKS[target](blob, work)
    assert out.ok, f"{out.detail}\ninput: {blob[:600]!r}"


@pytest.mark.parametrize("target", fh.LIFECYCLE_TARGETS)
def test_run_directory_classes_are_handled(env, target):
    work, _ = env
    strategy = fh.lifecycle_strategies(work)[target]

    @settings(max_examples=LIFECYCLE_EXAMPLES[target], deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(blob=strategy)
    def one(blob):
        out = fh.CHECKS[target](blob, work)
        assert out.ok, f"{out.detail}\ninput: {blob[:600]!r}"

    one()


def test_the_lifecycle_oracles_can_fail(env, monkeypatch):
    """A bad output path that reaches the work, and a resume that exits 0 with rows missing, are FAIL."""
    import sim.jobs.finalize
    import sim.jobs.propagate
    import sim.jobs.run

    work, _ = env
    for user in (sim.jobs.run, sim.jobs.propagate):  # the modules that call it (patched where it is looked up)
        monkeypatch.setattr(user, "check_output_file", lambda path, option: path)
    case = json.dumps({"command": "run", "option": "--rrd", "kind": "fifo"}).encode()
    assert fh.check_outpath(case, work).status == "FAIL"
    monkeypatch.undo()
    real = sim.jobs.finalize.finalize_run

    def drops_rows(scenario, opts, sim_, setup, out, recorder, *args):
        recorder.seq["samples"] = 1  # "forgets" parts, as the old finalisation after a kill did
        return real(scenario, opts, sim_, setup, out, recorder, *args)

    case = json.dumps({"kill": "checkpoint:2", "kill_on_resume": None, "rrd": False, "policy": "none"}).encode()
    fh._finalize_reference(work, "none", False)  # with the real finalisation
    monkeypatch.setattr(sim.jobs.finalize, "finalize_run", drops_rows)
    out = fh.check_finalize(case, work)
    assert out.status == "FAIL" and "exit 0 but samples has" in out.detail, out.detail


# -- regressions: one per problem the campaign found ---------------------------------------------------------
def _scenario(work, base: str, path: tuple, value) -> fh.Outcome:
    doc = tomllib.loads(fh.scenario_bases(work)[base])
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return fh.check_scenario(tomli_w.dumps(doc).encode(), work)


@pytest.mark.parametrize("base, path, value, message", [
    ("walker.toml", ("shells", 0, "total"), 3_000_000, "shells[0].total: must be <= 100000"),  # was a hang
    ("walker.toml", ("output", "sample_step_s"), 1e-12, "output.sample_step_s: must be >= 1 (s)"),  # 0 ns step
    ("walker.toml", ("policy", "check_interval_s"), 1e-12, "policy.check_interval_s: must be >= 1 (s)"),
    ("walker.toml", ("scenario", "duration_days"), 1e-20, "scenario.duration_days: must be at least 1 s"),
    ("walker.toml", ("scenario", "epoch_utc"), "2261-12-31T23:59:59Z", "the run would end after 2262-04-11"),
    ("walker.toml", ("spacecraft", "drag_area_m2"), 1e308, "spacecraft.drag_area_m2: must be in [0, 10000] (m^2)"),
    ("walker.toml", ("shells", 0, "altitude_km"), 1e308, "shells[0].altitude_km: must be a finite number"),
    ("walker.toml", ("shells", 0, "altitude_km"), 2e6, "shells[0].altitude_km: must be in [150, 100000] (km)"),
    ("walker.toml", ("satellites", 0, "a_km"), 1e300, "satellites[0].a_km: a - Re must be <= 100000 km"),
    ("walker.toml", ("force_model", "h0_km"), 1e308, "force_model.h0_km: must be a finite number, got 1e+308"),
    ("walker.toml", ("satellites", 0, "e"), 0.2, "satellites[0].e: eccentricity 0.2 is too large"),
    ("walker.toml", ("spacecraft", "injection_sigma_a_m"), 1e7, "shells[0].injection_sigma_a_m: the seeded"),
    ("walker.toml", ("spacecraft", "injection_sigma_e"), 0.9, "shells[0].injection_sigma_e: the seeded"),
    ("walker.toml", ("satellites", 0, "id"), "P1-S01", "satellites[0].id: duplicate satellite id 'P1-S01'"),
    ("everything_no_policy.toml", ("satellites", 2, "elements"), "mean",
     "satellites[2].elements: Cartesian states are osculating"),
    ("everything_no_policy.toml", ("satellites", 2, "v_eci_mps"), [0.0, 9000.0, 0.0],
     "satellites[2].v_eci_mps: eccentricity 0.4"),
    ("everything_no_policy.toml", ("faults", 0, "sat_id"), "NOPE", "faults[0].sat_id: 'NOPE' is not a satellite"),
])
def test_scenario_regressions(env, base, path, value, message):
    out = _scenario(env[0], base, path, value)
    assert out.status == "rejected" and message in out.detail, out.detail


def test_injection_error_below_zero_inclination(env):
    """Once refused or accepted by the seed; now folded back into [0, 180] deg, whatever the seed."""
    doc = tomllib.loads(fh.scenario_bases(env[0])["walker.toml"])
    doc["shells"][0]["inclination_deg"] = 0.0
    doc["spacecraft"]["injection_sigma_i_deg"] = 0.01
    for seed in range(3):
        doc["scenario"]["seed"] = seed
        out = fh.check_scenario(tomli_w.dumps(doc).encode(), env[0])
        assert out.status == "accepted", out.detail


def test_non_utf8_inputs_name_the_line(env):
    work, _ = env
    good = json.dumps(fh.propagate_bases()["drag.json"], indent=1).encode()
    out = fh.check_propagate(good.replace(b'"duration_s"', b'"dur\xffation_s"'), work)
    assert out.status == "rejected" and out.detail.startswith("keepsim propagate: in.json:3: invalid JSON: not UTF-8")
    out = fh.check_pc(b'{"r1_m": [1, \xe9]}', work)
    assert out.status == "rejected" and "not valid JSON (not UTF-8 text at line 1 column 14)" in out.detail
    case = next(iter(fh.revisit_bases().values())).encode()
    out = fh.check_revisit(b"# \xff\n" + case, work)
    assert out.status == "rejected" and out.detail.startswith("case.toml:1: TOML syntax: not UTF-8")


def test_epochs_outside_the_nanosecond_clock(env):
    work, _ = env
    doc = fh.propagate_bases()["drag.json"]
    out = fh.check_propagate(json.dumps({**doc, "epoch_utc": "9999-01-01T00:00:00Z"}).encode(), work)
    assert out.status == "rejected" and "in.json: epoch_utc: must be within 1678-2261" in out.detail
    case = next(iter(fh.revisit_bases().values()))
    out = fh.check_revisit(case.replace('"2026-01-01T00:00:00Z"', '"1600-01-01T00:00:00Z"').encode(), work)
    assert out.status == "rejected" and "satellite.epoch_utc: must be within 1678-2261" in out.detail


def test_the_oracle_rejects_bad_messages(env):
    """The checks can fail: a message without a field, and an exception escaping, are FAIL."""
    assert fh._one_line_ok("keepsim pc: x.json: something broke\n", "keepsim pc: x.json", fh.PC_ROOTS,
                           fh.re.compile(r"^$")) is not None
    assert fh._one_line_ok("keepsim pc: x.json: r1_m: bad\n", "keepsim pc: x.json", fh.PC_ROOTS,
                           fh.re.compile(r"^$")) is None
    assert not fh._scenario_line_ok("f.toml: oops", "f.toml", {"shells"})
    assert fh._scenario_line_ok("f.toml:3: shells[0].total: must be", "f.toml", {"shells"})


def test_huge_numbers_in_propagate_give_one_line_without_warnings(env):
    work, _ = env
    doc = fh.propagate_bases()["drag.json"]
    far = json.loads(json.dumps(doc))
    far["satellites"][0]["r_eci_m"][2] = 1e308
    out = fh.check_propagate(json.dumps(far).encode(), work)
    assert out.status == "rejected" and "satellites[0].r_eci_m: altitude" in out.detail and "above" in out.detail
    fast = json.loads(json.dumps(doc))
    fast["satellites"][0]["v_eci_mps"][1] = -1e308
    out = fh.check_propagate(json.dumps(fast).encode(), work)
    assert out.status == "rejected" and "satellites[0].v_eci_mps: speed" in out.detail


@pytest.mark.parametrize("patch, field", [({"hbr_m": 2**64}, None), ({"hbr_m": 10**400}, "hbr_m"),
                                          ({"r1_m": [10**400, 0, 0]}, "r1_m")])
def test_integers_beyond_the_float_range_in_pc(env, patch, field):
    work, _ = env
    out = fh.check_pc(json.dumps({**fh.pc_bases()["foster.json"], **patch}).encode(), work)
    assert out.ok and (field is None or f": {field}: " in out.detail), out.detail


def test_integers_beyond_the_float_range_elsewhere(env):
    work, _ = env
    doc = fh.propagate_bases()["drag.json"]
    out = fh.check_propagate(json.dumps({**doc, "duration_s": 10**400}).encode(), work)
    assert out.status == "rejected" and "in.json: duration_s: must be finite" in out.detail
    sats = json.loads(json.dumps(doc["satellites"]))
    sats[1]["r_eci_m"][0] = 10**400
    out = fh.check_propagate(json.dumps({**doc, "satellites": sats}).encode(), work)
    assert out.status == "rejected" and "satellites[1].r_eci_m: must be finite" in out.detail
    case = next(iter(fh.revisit_bases().values()))
    out = fh.check_revisit(case.replace("mu_m3ps2 = 3.986004418e14", "mu_m3ps2 = 1" + "0" * 400).encode(), work)
    assert out.status == "rejected" and "model.mu_m3ps2: must be a finite number" in out.detail
    out = _scenario(work, "sso_microsat.toml", ("shells", 0, "total"), 10**400)
    assert out.status == "rejected" and "shells[0].total: must be <= 100000, got more than 1e300" in out.detail


def test_covariance_near_the_float_limit_gives_no_warning_lines(env):
    work, _ = env
    case = fh.pc_bases()["foster.json"]
    cov = [[1e4, 0.0, 0.0], [0.0, 1e308, 0.0], [0.0, 0.0, 1e4]]
    out = fh.check_pc(json.dumps({**case, "cov1_m2": cov, "r2_m": [1.0]}).encode(), work)
    assert out.status == "rejected" and ": r2_m: " in out.detail


# -- unit mistakes and sizes (issue 17) ----------------------------------------------------------------------
@pytest.mark.parametrize("reader", fh.UNIT_READERS)
def test_unit_mistakes_are_handled(env, reader):
    work, _ = env
    strategy = fh.units_inputs(work, (reader,))

    @settings(max_examples=UNIT_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(blob=strategy)
    def one(blob):
        out = fh.check_units(blob, work)
        assert out.ok, f"{out.detail}\ninput: {blob[:600]!r}"

    one()


def _unit_case(work, reader: str, base: str, path: tuple, mistake: str, start=None) -> fh.Outcome:
    """``mistake`` on the value at ``path`` of a base (first set to ``start`` when given: a key the base leaves out)."""
    doc = fh.unit_bases(work)[reader][base]  # decoded afresh: changing it changes no other test's base
    if start is not None:
        fh._get(doc, path[:-1])[path[-1]] = start
    return fh.check_units(fh.unit_input(reader, doc, path, mistake), work)


@pytest.mark.parametrize("reader, base, path, mistake, start", [
    ("scenario", "walker.toml", ("force_model", "mu_m3ps2"), "km^3/s^2 for m^3/s^2", 3.986004418e14),
    ("scenario", "walker.toml", ("force_model", "re_m"), "km under a _m key", 6378137.0),
    ("scenario", "walker.toml", ("force_model", "earth_rotation_radps"), "deg/s for rad/s", 7.292115e-5),
    ("scenario", "walker.toml", ("shells", 0, "altitude_km"), "metres under a _km key", None),
    ("scenario", "everything_no_policy.toml", ("satellites", 0, "altitude_km"), "metres under a _km key", None),
    ("scenario", "walker.toml", ("satellites", 0, "a_km"), "metres under a _km key", None),
    ("scenario", "walker.toml", ("force_model", "h0_km"), "metres under a _km key", None),
    ("scenario", "walker.toml", ("force_model", "scale_height_km"), "metres under a _km key", None),
    ("scenario", "walker.toml", ("force_model", "rho0_kgpm3"), "a density 1000 times too large", None),
    ("scenario", "walker.toml", ("spacecraft", "drag_area_m2"), "cm^2 under a _m2 key", None),
    ("propagate", "drag.json", ("satellites", 0, "v_eci_mps"), "km/s for m/s", None),
    ("propagate", "drag.json", ("duration_s",), fh.AS_STRING, None),
    ("revisit", "revisit_leo200_i65.toml", ("model", "re_m"), "km under a _m key", None),
])
def test_unit_mistakes_of_the_issue(env, reader, base, path, mistake, start):
    """The unit mistakes issue 17 found accepted: each is now refused with a line naming the field."""
    out = _unit_case(env[0], reader, base, path, mistake, start)
    assert out.status == "rejected", out.detail


def test_the_units_oracle_can_fail(env, monkeypatch):
    """A reader that accepts mu in km^3/s^2, a velocity in km/s or a number as a string, or that refuses with a
    message naming another field, is FAIL."""
    work, _ = env
    accept = fh.Outcome("propagate", "accepted", "")
    monkeypatch.setitem(fh.CHECKS, "propagate", lambda data, workdir: accept)
    for path, mistake in ((("force_model", "mu_m3ps2"), "km^3/s^2 for m^3/s^2"),
                          (("satellites", 1, "v_eci_mps"), "km/s for m/s"), (("duration_s",), fh.AS_STRING)):
        out = _unit_case(work, "propagate", "drag.json", path, mistake)
        assert out.status == "FAIL" and "accepted, but" in out.detail, out.detail
    elsewhere = fh.Outcome("propagate", "rejected", "keepsim propagate: in.json: epoch_utc: bad")
    monkeypatch.setitem(fh.CHECKS, "propagate", lambda data, workdir: elsewhere)
    out = _unit_case(work, "propagate", "drag.json", ("force_model", "re_m"), "km under a _m key")
    assert out.status == "FAIL" and "no line names re_m" in out.detail, out.detail


@pytest.mark.parametrize("case", fh.ISSUE_SIZE_CASES, ids=lambda c: json.dumps(c, sort_keys=True))
def test_size_requests_of_the_issue(env, case):
    """The hangs and blow-ups issue 17 found: each is now refused quickly, under the watchdog, naming the knob."""
    out = fh.check_sizes(json.dumps(case).encode(), env[0])
    assert out.status == "rejected", out.detail


def test_random_size_requests_are_handled(env):
    work, _ = env

    @settings(max_examples=SIZE_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(blob=fh.sizes_inputs())
    def one(blob):
        out = fh.check_sizes(blob, work)
        assert out.ok, f"{out.detail}\ninput: {blob[:600]!r}"

    one()


def test_the_sizes_watchdog_can_fail(env, monkeypatch):
    """A child that outlives the time limit, or outgrows the memory limit, is killed and FAIL; the huge requests
    are the ones that must be refused."""
    work, _ = env
    monkeypatch.setattr(fh, "SIZE_TIME_LIMIT_S", 0.5)
    out = fh.check_sizes(json.dumps({"command": "revisit", "revolutions": 50}).encode(), work)
    assert out.status == "FAIL" and "no answer within 0.5 s of CPU time" in out.detail, out.detail
    monkeypatch.undo()
    monkeypatch.setattr(fh, "SMALL_RUN_RSS_B", 0)
    monkeypatch.setattr(fh, "SIZE_MEMORY_GROWTH_B", 30 * 2**20)  # below what the imports alone take
    out = fh.check_sizes(json.dumps({"command": "revisit", "revolutions": 50}).encode(), work)
    assert out.status == "FAIL" and ("resident set above" in out.detail or "peak resident set" in out.detail), \
        out.detail
    monkeypatch.undo()
    assert fh.must_refuse({"command": "screen", "days": 1e9}) and not fh.must_refuse({"command": "screen",
                                                                                     "days": 0.01})
    assert fh.must_refuse({"command": "run", "duration_days": fh.MAX_SPAN_DAYS, "sample_step_s": 1.0})
    assert fh.must_refuse({"command": "revisit", "thrust_n": 1e12})
