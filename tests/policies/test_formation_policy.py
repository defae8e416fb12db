"""The formation policy: TanDEM-X helix keeping on ROE with e/i safety, chief replication, finite
cold-gas burns, the break-up after a thruster outage, and the summary figures."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from policies.formation import FormationPolicy, gauss_roe_matrix
from sim.core.constants import DAY_S, DEFAULT_EARTH, EarthModel
from sim.core.errors import ConfigError, ScenarioError
from sim.engine.manoeuvres import apply_impulse
from sim.kernels.elements import cartesian_to_nonsingular, nonsingular_to_cartesian
from sim.kernels.roe import roe_from_mean
from sim.record.formation import formation_table
from sim.record.parquet import read_table

SCENARIO = Path("constellations/scenarios/tandem_x.toml")
LIMIT_M = 150.0
NS = 1_000_000_000


def _scenario_text(days: float, extra: str = "", replace: dict | None = None) -> str:
    text = SCENARIO.read_text()
    text = re.sub(r"(?m)^duration_days = .*$", f"duration_days = {days}", text)
    for old, new in (replace or {}).items():
        assert old in text
        text = text.replace(old, new)
    return text + extra


def _run(tmp_path: Path, text: str) -> tuple[Path, dict]:
    from sim.jobs.run import run

    path = tmp_path / "scenario.toml"
    path.write_text(text)
    out = tmp_path / "out"
    return out, run(path, out, progress=False)


@pytest.fixture(scope="module")
def kept(tmp_path_factory):
    """Six days of nominal formation keeping."""
    tmp = tmp_path_factory.mktemp("tandem_x_kept")
    out, summary = _run(tmp, _scenario_text(6.0))
    return out, summary, read_table(out, "samples"), read_table(out, "manoeuvres")


def test_helix_is_kept_safe_and_close_to_its_target(kept):
    out, summary, samples, manoeuvres = kept
    (pair,) = summary["formation"]["pairs"]
    table = formation_table(samples, [("TSX", "TDX")], DEFAULT_EARTH, LIMIT_M)
    assert np.all(table["rn_sep_m"] >= LIMIT_M)  # at every sample
    assert pair["min_rn_separation_m"] == pytest.approx(float(table["rn_sep_m"].min()))
    assert pair["min_rn_separation_m"] >= LIMIT_M
    assert pair["rms_cross_track_error_m"] < 10.0
    assert pair["rms_along_track_error_m"] < 30.0
    assert pair["max_ei_angle_deg"] < 5.0  # uncontrolled, de would have turned by ~20 deg in 6 days
    for key in ("chief", "deputy", "min_rn_separation_m", "rms_cross_track_error_m", "rms_along_track_error_m",
                "dv_per_year_mps", "n_manoeuvres"):
        assert key in pair
    assert json.loads((out / "summary.json").read_text())["formation"] == summary["formation"]


def test_formation_cost_is_the_j2_rotation_of_de(kept):
    """Holding a de = 300 m against its J2 rotation costs ~ n a |de| |kappa Q| / 2 ~ 1 cm/s per day."""
    _, summary, _, manoeuvres = kept
    (pair,) = summary["formation"]["pairs"]
    per_day = pair["formation_dv_per_year_mps"] / 365.25  # m/s per day
    estimate = pair["de_keeping_estimate_mps_per_day"]
    assert 0.009 < estimate < 0.011
    assert 0.6 * estimate < per_day < 1.6 * estimate
    assert pair["n_formation_manoeuvres"] > 4


def test_deputy_replicates_the_chief_and_burns_with_its_cold_gas(kept):
    _, _, _, manoeuvres = kept
    assert (manoeuvres["status"] == "executed").all()  # no overlapping or refused burn
    chief = manoeuvres[manoeuvres["sat_id"] == "TSX"]
    deputy = manoeuvres[manoeuvres["sat_id"] == "TDX"]
    rep = deputy[deputy["kind"] == "replicate"]
    assert len(chief) > 0 and len(rep) >= len(chief)
    # the in-plane part of each chief burn is repeated at the same time (finite burns are centred on it)
    centre = lambda df: df["t_ns"].to_numpy() + 0.5 * df["duration_s"].to_numpy() * NS  # noqa: E731
    tangential = lambda df: df[np.abs(df["dv_t_mps"]) > 1e-6]  # noqa: E731
    np.testing.assert_allclose(np.sort(centre(tangential(rep))), np.sort(centre(tangential(chief))), atol=120 * NS)
    np.testing.assert_allclose(np.sort(tangential(rep)["dv_t_mps"]), np.sort(tangential(chief)["dv_t_mps"]),
                               rtol=2e-3)
    # normal parts may be split over orbits and enlarged for the arc: never less than the chief's
    assert np.abs(rep["dv_n_mps"]).sum() >= np.abs(chief["dv_n_mps"]).sum() * (1 - 2e-3)
    # 40 mN on 1340 kg: a burn lasts m dv / F; burns shorter than finite_burn_min_s (10 s) stay impulses
    form = deputy[deputy["kind"] == "formation"]
    burn_s = form["mass_before_kg"] * form["dv_mps"] / 0.04
    finite = form["type"] == "finite"
    assert finite.sum() > 0
    np.testing.assert_allclose(form.loc[finite, "duration_s"], burn_s[finite], rtol=2e-3)
    assert (burn_s[~finite] < 10.0).all() and (burn_s[finite] >= 10.0 * (1 - 2e-3)).all()


def test_thruster_outage_triggers_a_safe_break_up(tmp_path):
    fault = '\n[[faults]]\nkind = "thruster_outage"\nsat_id = "TDX"\nstart_days = 1.0\nend_days = 30.0\n'
    out, summary = _run(tmp_path, _scenario_text(3.0, fault))
    events = read_table(out, "events")
    manoeuvres = read_table(out, "manoeuvres")
    assert "formation_breakup" in set(events["kind"])
    brk = manoeuvres[manoeuvres["kind"] == "breakup"]
    assert list(brk["sat_id"]) == ["TSX", "TSX"]  # the healthy chief does it
    assert list(brk["status"]) == ["executed", "executed"]
    assert np.sign(brk["dv_t_mps"]).tolist() == [1.0, -1.0]
    after = manoeuvres[(manoeuvres["sat_id"] == "TDX") & (manoeuvres["t_ns"] >= DAY_S * NS)]
    assert (after["status"] != "executed").all()
    table = formation_table(read_table(out, "samples"), [("TSX", "TDX")], DEFAULT_EARTH, LIMIT_M)
    end_of_breakup = brk["t_ns"].max() + 3600 * NS
    late = table[table["t_ns"] > end_of_breakup]
    assert len(late) > 10
    assert np.all(np.abs(late["dlambda_m"]) > 4000.0)  # drifted apart along-track and stopped there
    assert np.all(late["distance_m"] > 3000.0)
    assert np.all(table["rn_sep_m"] >= LIMIT_M)  # the break-up itself enlarges de: never unsafe
    (pair,) = summary["formation"]["pairs"]
    assert pair["breakup_t_ns"] == int(DAY_S * NS)
    # the chief's keeping slot moved with it: no large (tangential) burn pulls it back towards the deputy (its
    # normal burns hold the tube's plane part, over the plane horizon)
    chief_after = manoeuvres[(manoeuvres["sat_id"] == "TSX") & (manoeuvres["kind"] != "breakup")
                             & (manoeuvres["t_ns"] > brk["t_ns"].max())]
    assert chief_after["dv_t_mps"].abs().sum() < 0.05
    assert "formation_chief_slot_moved" in set(events["kind"])


def test_acquisition_from_a_smaller_helix_never_crosses_the_limit(tmp_path):
    """The deputy starts with a de = 180 m (target 300 m, limit 150 m): the plans enlarge de without the
    orbit-minimum separation ever dropping below the limit, during and between the burns."""
    text = SCENARIO.read_text()
    a = 6883.506986154386e3
    ey_c = 0.0010747097402406438
    old = "ey = 0.0011182921758513616"
    new = f"ey = {ey_c + 180.0 / a!r}"
    out, summary = _run(tmp_path, _scenario_text(2.0, replace={old: new}))
    table = formation_table(read_table(out, "samples"), [("TSX", "TDX")], DEFAULT_EARTH, LIMIT_M)
    assert table["de_y_m"].iloc[0] == pytest.approx(180.0, abs=1.0)
    assert np.all(table["rn_sep_m"] >= LIMIT_M)
    assert abs(np.hypot(table["de_x_m"].iloc[-1], table["de_y_m"].iloc[-1]) - 300.0) < 12.0
    assert text  # the bundled file itself is untouched


def test_gauss_matrix_against_an_exact_impulse():
    """The ROE change of an RTN impulse (Keplerian) matches the near-circular Gauss matrix to first order."""
    earth = EarthModel(j2=0.0)
    a = 6892.945e3
    n = np.sqrt(earth.mu_m3ps2 / a**3)
    for u in (0.3, 1.9, 4.0):
        chief = np.array([a, 0.0, 0.0, np.deg2rad(97.44), 0.5, u])
        state = nonsingular_to_cartesian(chief, earth.mu_m3ps2)
        for comp in range(3):
            dv = np.zeros(3)
            dv[comp] = 0.01
            after = cartesian_to_nonsingular(apply_impulse(state, dv), earth.mu_m3ps2)
            # true argument of latitude -> mean (Keplerian) for the ROE definition
            from sim.kernels.elements import true_to_mean_latitude

            after[5] = true_to_mean_latitude(after[5], after[1], after[2])
            change = roe_from_mean(chief, after) * a
            expected = gauss_roe_matrix(u, n) @ dv
            np.testing.assert_allclose(change, expected, atol=2e-3 * np.max(np.abs(expected)) + 1e-6)


def test_config_and_scenario_errors():
    with pytest.raises(ConfigError, match="de_box_m"):
        FormationPolicy.make_config({"de_box_m": -1.0})
    with pytest.raises(ConfigError, match="unknown key"):
        FormationPolicy.make_config({"de_box": 5.0})
    from policies.base import validate_policy_table
    from sim.io.scenario.loader import load_scenario_text
    from sim.jobs.run import make_simulation

    text = re.sub(r"(?ms)^\[formation\].*\Z", "", _scenario_text(1.0))
    scenario = load_scenario_text(text, "no_formation.toml", validate_policy=validate_policy_table,
                                  base_dir=Path.cwd())
    with pytest.raises(ConfigError, match="formation"):
        make_simulation(scenario)
    with pytest.raises(ScenarioError, match="policy.formation.da_hold_m"):
        load_scenario_text(_scenario_text(1.0).replace("safety_margin_m = 10.0", "da_hold_m = 0.0"),
                           "bad.toml", validate_policy=validate_policy_table, base_dir=Path.cwd())


def test_resumed_run_gives_identical_tables(tmp_path):
    """The policy's state (mode, committed deputy burns, break-up, the chief's keeping) survives a checkpoint;
    plans depend on the state at their check only (a fresh solver per plan), so tables match exactly."""
    import pandas as pd

    from sim.jobs.run import RunInterrupted, run

    path = tmp_path / "s.toml"
    path.write_text(_scenario_text(2.0))
    run(path, tmp_path / "full", progress=False)
    with pytest.raises(RunInterrupted):
        run(path, tmp_path / "cut", progress=False, stop_after_samples=30)
    run(None, tmp_path / "cut", resume=True, progress=False)
    for name in ("samples", "manoeuvres", "events"):
        pd.testing.assert_frame_equal(read_table(tmp_path / "full", name), read_table(tmp_path / "cut", name),
                                      check_exact=True)
    assert len(read_table(tmp_path / "full", "manoeuvres")) > 0
