"""Injection biases (``injection_bias_*``, ``[[plane_biases]]``): the flown mean elements of every satellite are its
nominal slot plus exactly the bias of its table (spacecraft < shell or satellite < plane < slot), the slots stay
nominal, the seeded per-satellite errors still add on top with the same draws, biases outside the mean elements'
domain are refused in one line naming the key and its unit, and sweeps vary the biases like any other key.

The expected offsets are the scenario's own inputs, converted here with ``math.radians``; the flown mean elements are
recovered from the fleet's Cartesian states by the osculating-to-mean inversion (round trip below 1e-8 m).
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from sim.core.errors import ConfigError, ScenarioError
from sim.io.scenario.loader import load_scenario_text
from sim.jobs.assemble import build_setup
from sim.jobs.run import load_run_scenario
from sim.kernels.injection import bias_increments
from sim.kernels.mean_elements import cartesian_to_mean
from tests.tolerances import ONE_MM, ONE_NRAD

HERE = Path(__file__).resolve().parents[1]
BIASED = HERE / "scenarios_ok" / "injection_biases.toml"
WALKER = HERE.parent / "constellations" / "scenarios" / "walker_24_550.toml"
#: Mean elements: eccentricity-vector components and angles after the Cartesian round trip.
E_TOL = 1e-12
DEG = math.radians(1.0)


def _doc() -> dict:
    return tomllib.loads(BIASED.read_text())


def _setup(doc: dict, name: str = "biases.toml"):
    return build_setup(load_scenario_text(tomli_w.dumps(doc), name))


def _strip_biases(doc: dict) -> dict:
    """The same scenario without any injection bias."""
    for table in [doc["spacecraft"], *doc.get("shells", []), *doc.get("satellites", [])]:
        for key in [k for k in table if k.startswith("injection_bias_")]:
            del table[key]
    doc.pop("plane_biases", None)
    return doc


def _flown_offsets(setup) -> np.ndarray:
    """Flown mean elements minus the nominal slots, (n, 6), angles wrapped to (-pi, pi]."""
    d = cartesian_to_mean(setup.fleet.state_eci, setup.force.earth) - setup.fleet.nominal_mean
    d[:, 3:] = (d[:, 3:] + np.pi) % (2.0 * np.pi) - np.pi
    return d


def _assert_offsets(got: np.ndarray, want: np.ndarray, ids) -> None:
    for k, sid in enumerate(ids):
        assert abs(got[k, 0] - want[k, 0]) < ONE_MM, (sid, got[k, 0], want[k, 0])
        assert np.all(np.abs(got[k, 1:3] - want[k, 1:3]) < E_TOL), (sid, got[k, 1:3], want[k, 1:3])
        assert np.all(np.abs(got[k, 3:] - want[k, 3:]) < ONE_NRAD), (sid, got[k, 3:], want[k, 3:])


def _expected_offsets(ids) -> np.ndarray:
    """The offsets the file declares, satellite by satellite (a_m, ex, ey, i, raan, alpha)."""
    batch_a, batch_i = -150.0, 0.002 * DEG
    e_b, w = 1e-4, 225.0 * DEG
    shell = np.array([batch_a, e_b * math.cos(w), e_b * math.sin(w), batch_i, -0.01 * DEG, 0.0])
    out = []
    for sid in ids:
        row = shell.copy()
        if sid.startswith("P2-"):
            row[0], row[5] = 400.0, 0.05 * DEG
        if sid == "P3-S02":
            row[5] = -0.2 * DEG
        if sid == "SAT-X":
            row = np.array([batch_a, 0.0, 0.0, -0.004 * DEG, 0.0, 0.0])
        if sid == "SAT-Y":
            row = np.array([batch_a, 0.0, 0.0, batch_i, 0.0, 0.0])
        out.append(row)
    return np.array(out)


# -- the flown elements ------------------------------------------------------------------------------------------
def test_flown_mean_elements_are_the_slots_plus_the_biases():
    setup = _setup(_doc())
    ids = setup.fleet.ids
    assert len(ids) == 14
    _assert_offsets(_flown_offsets(setup), _expected_offsets(ids), ids)


def test_the_nominal_slots_are_those_of_the_unbiased_scenario():
    biased, plain = _setup(_doc()), _setup(_strip_biases(_doc()))
    assert biased.fleet.ids == plain.fleet.ids
    assert np.array_equal(biased.fleet.nominal_mean, plain.fleet.nominal_mean)
    # without biases nor seeded errors every satellite flies its slot
    _assert_offsets(_flown_offsets(plain), np.zeros((len(plain.fleet), 6)), plain.fleet.ids)


@pytest.mark.parametrize("drop, changed", [
    (lambda d: d["plane_biases"].pop(0), lambda sid: sid.startswith("P2-")),       # one plane's entry
    (lambda d: d["plane_biases"].pop(1), lambda sid: sid == "P3-S02"),             # one slot's entry
    (lambda d: d["satellites"][0].pop("injection_bias_i_deg"), lambda sid: sid == "SAT-X"),  # one satellite's
])
def test_an_override_changes_only_its_satellites(drop, changed):
    doc = _doc()
    drop(doc)
    with_it, without = _setup(_doc()), _setup(doc)
    ids = with_it.fleet.ids
    moved = [sid for k, sid in enumerate(ids)
             if not np.array_equal(with_it.fleet.state_eci[k], without.fleet.state_eci[k])]
    assert moved == [sid for sid in ids if changed(sid)]
    assert np.array_equal(with_it.fleet.nominal_mean, without.fleet.nominal_mean)


def test_a_slot_entry_overrides_its_plane_entry_in_any_order():
    doc = _doc()
    doc["plane_biases"].append({"plane": 3, "injection_bias_phase_deg": 0.1, "injection_bias_raan_deg": 0.03})
    setup = _setup(doc)  # the slot's entry comes first in the file, the plane's last
    ids = setup.fleet.ids
    want = _expected_offsets(ids)
    for k, sid in enumerate(ids):
        if sid.startswith("P3-"):
            want[k, 4] = 0.03 * DEG  # the plane's node, for the slot too (its entry leaves it)
            want[k, 5] = -0.2 * DEG if sid == "P3-S02" else 0.1 * DEG
    _assert_offsets(_flown_offsets(setup), want, ids)


def test_seeded_errors_add_on_top_of_the_biases_with_the_same_draws():
    doc = _doc()
    doc["spacecraft"].update(injection_sigma_a_m=30.0, injection_sigma_i_deg=0.003, injection_sigma_raan_deg=0.003,
                             injection_sigma_u_deg=0.01, injection_sigma_e=5e-5)
    first, again = _setup(doc), _setup(doc)
    assert np.array_equal(first.fleet.state_eci, again.fleet.state_eci)  # reproducible
    noise_only = _setup(_strip_biases(doc))
    ids = first.fleet.ids
    both = _flown_offsets(first) - _flown_offsets(noise_only)
    _assert_offsets(both, _expected_offsets(ids), ids)  # the errors are the same draws, the bias comes on top
    errors = _flown_offsets(noise_only)
    assert np.all(np.abs(errors[:, 0]) > 0.0) and np.std(errors[:, 0]) > 1.0  # the seeded errors are there


def test_the_eccentricity_bias_is_a_vector_of_its_magnitude_and_direction():
    for w_deg, (cx, cy) in [(0.0, (1.0, 0.0)), (90.0, (0.0, 1.0)), (225.0, (-math.sqrt(0.5), -math.sqrt(0.5)))]:
        inc = bias_increments(np.array([[0.0, 2e-4, math.radians(w_deg), 0.0, 0.0, 0.0]] * 2))
        assert inc.shape == (2, 6)
        assert np.all(np.abs(inc[:, 1:3] - 2e-4 * np.array([cx, cy])) < E_TOL), w_deg
    single = bias_increments(np.array([5.0, 0.0, 1.0, 2e-5, 3e-5, 4e-5]))
    assert single.shape == (6,) and single.tolist() == [5.0, 0.0, 0.0, 2e-5, 3e-5, 4e-5]


def test_resolved_scenario_keeps_the_biases():
    scn = load_run_scenario(BIASED)
    again = load_scenario_text(tomli_w.dumps(scn.resolved_dict()), str(BIASED))
    assert again == scn
    p2, slot = scn.plane_biases
    assert (p2.shell, p2.plane, p2.slot, p2.injection_bias_a_m) == (1, 2, None, 400.0)
    assert p2.injection_bias_i_rad is None  # left to the shell
    assert (slot.shell, slot.plane, slot.slot) == (1, 3, 2)
    assert abs(scn.shells[0].spacecraft.injection_bias_e_angle_rad - 225.0 * DEG) < ONE_NRAD
    assert scn.satellites[1].spacecraft.injection_bias_a_m == -150.0


# -- validation ------------------------------------------------------------------------------------------------
def _messages(doc: dict, name: str = "b.toml") -> tuple[str, ...]:
    with pytest.raises(ScenarioError) as info:
        _setup(doc, name)
    return info.value.messages


def test_an_inherited_bias_is_reported_on_the_table_it_breaks():
    doc = _doc()
    doc["spacecraft"]["injection_bias_a_m"] = -450e3  # 100 km perigee at 550 km
    got = _messages(doc)
    text = tomli_w.dumps(doc).splitlines()
    line = text.index("[[shells]]") + 1
    assert got[0] == (f"b.toml:{line}: shells[0].injection_bias_a_m: with the bias the perigee altitude "
                      "a (1 - e) - Re must be >= 150 km, got 100 km")
    assert len(got) == 3 and "satellites[0].injection_bias_a_m" in got[1] and "satellites[1]" in got[2]


def test_a_bias_beyond_a_sun_synchronous_inclination_is_refused_at_the_build():
    """Where the inclination is only known once the shell is built, the fleet builder refuses it."""
    doc = _strip_biases(_doc())
    doc.pop("satellites")
    doc["shells"] = [{"kind": "sun-synchronous", "altitude_km": 550.0, "ltan_h": 10.5, "total": 4,
                      "injection_bias_i_deg": 90.0}]
    (msg,) = _messages(doc)
    m = re.fullmatch(r"b\.toml: shells\[0\]\.injection_bias_i_deg: the injection bias gives 'P1-S01' an inclination "
                     r"of (?P<deg>[\d.]+) deg \(must be in \[0, 180\] deg\); reduce it", msg)
    assert m, msg
    # the node's J2 rate -3/2 n J2 (Re/a)^2 cos i equal to the mean Sun's (Vallado, 4th ed., ch. 9), circular orbit
    mu, re_m, j2 = 3.986004418e14, 6378137.0, 1.08262668e-3
    a = re_m + 550e3
    rate = 2.0 * math.pi / (365.2421897 * 86400.0)
    i_sso = math.degrees(math.acos(-2.0 / 3.0 * rate * a**3.5 / (j2 * re_m**2 * math.sqrt(mu))))
    assert abs(float(m["deg"]) - (i_sso + 90.0)) < 0.01  # degrees: the analytic J2 value vs the builder's


def test_a_slot_entry_over_its_plane_entry_is_checked_at_the_build():
    doc = _strip_biases(_doc())
    doc["shells"][0]["altitude_km"] = 400.0
    doc["plane_biases"] = [{"plane": 1, "injection_bias_a_m": -200e3},  # perigee 200 km: fine alone
                           {"plane": 1, "slot": 2, "injection_bias_e": 0.01}]  # alone 333 km, with plane 1's 134 km
    (msg,) = _messages(doc)
    hp_km = ((6378137.0 + 200e3) * (1.0 - 0.01) - 6378137.0) / 1e3
    assert msg == (f"b.toml: plane_biases[1].injection_bias_e: the injection bias gives 'P1-S02' a perigee altitude "
                   f"a (1 - e) - Re of {hp_km:.6g} km (must be >= 150 km); reduce it")


def test_a_cartesian_satellite_bias_is_checked_at_the_build():
    doc = _strip_biases(_doc())
    v_mps = math.sqrt(3.986004418e14 / 6928.137e3)  # circular speed, 52 deg inclination
    sat = {"id": "CART", "r_eci_km": [6928.137, 0.0, 0.0], "v_eci_mps": [0.0, v_mps * math.cos(52 * DEG),
                                                                        v_mps * math.sin(52 * DEG)],
           "injection_bias_e": 0.2}
    doc["satellites"] = [sat]
    (msg,) = _messages(doc)
    assert msg.startswith("b.toml: satellites[0].injection_bias_e: the injection bias gives 'CART' an eccentricity of ")
    assert msg.endswith("(keepsim's near-circular theory needs e < 0.1); reduce it")
    assert abs(float(msg.split("eccentricity of ")[1].split()[0]) - 0.2) < 0.01  # the bias on a near-circular orbit


# -- sweeps ----------------------------------------------------------------------------------------------------
def test_a_sweep_varies_the_batch_inclination_bias():
    from sim.jobs.sweep.job import plan_sweep

    plan = plan_sweep(WALKER, 3, ["spacecraft.injection_bias_i_deg=uniform(0,0.02)",
                                  "spacecraft.injection_sigma_i_deg=const(0)"], policies=("absolute",), seed=4)
    drawn = [t.params["param.spacecraft.injection_bias_i_deg"] for t in plan.tasks]
    assert len(set(drawn)) == 3 and all(0.0 <= x <= 0.02 for x in drawn)
    for task, bias_deg in zip(plan.tasks, drawn, strict=True):
        setup = build_setup(load_scenario_text(task.toml, f"{task.key}.toml"))
        d_i = _flown_offsets(setup)[:, 3]
        assert np.all(np.abs(d_i - bias_deg * DEG) < ONE_NRAD), task.key


def test_sweep_bias_keys_are_validated():
    from sim.jobs.sweep.job import plan_sweep
    from sim.jobs.sweep.spec import bind, parse_vary, variant

    with pytest.raises(ConfigError, match=r"must be >= -180 and <= 180 \(deg\)"):
        plan_sweep(WALKER, 1, ["spacecraft.injection_bias_i_deg=uniform(-200,0)"], policies=("absolute",))
    with pytest.raises(ConfigError) as info:  # within the key's range, but below 150 km for the shell
        plan_sweep(WALKER, 1, ["spacecraft.injection_bias_a_m=const(-450000)"], policies=("absolute",))
    assert "shells[0].injection_bias_a_m: with the bias the perigee altitude" in str(info.value)
    resolved = load_run_scenario(BIASED).resolved_dict()
    b = bind(parse_vary("plane_biases[1].injection_bias_a_m=const(250)"), resolved)
    scn = load_scenario_text(tomli_w.dumps(variant(resolved, [b], {b.vary.key: 250.0})), "v.toml")
    assert scn.plane_biases[1].injection_bias_a_m == 250.0 and scn.plane_biases[0].injection_bias_a_m == 400.0
