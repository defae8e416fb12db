"""The end of a satellite's working life is visible: running dry and re-entering, in events, summary and report.

- a satellite with no propellant, or one whose tank cannot deliver a planned burn, runs dry: one
  ``propellant_exhausted`` event, the fleet's ``exhausted_ns``, no propellant left in the policies' view (so
  nothing more is planned for it), a summary entry with the day and the free drift after it, a report line;
- a finite burn's execution errors cannot overdraw the tank;
- a satellite that re-entered has its box statistics over its life, the fall counted outside the box (never
  ``time_in_box_fraction = 1.0``), and the day of its reentry in the summary; the readers of the summary (the
  sweep table) count it as out of its box.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from sim.core.constants import DAY_S
from sim.core.time import NS_PER_S as NS
from sim.engine import (
    BurnTable,
    EngineConfig,
    Fault,
    ImpulseTable,
    Plan,
    Simulation,
    load_checkpoint,
    restore_simulation,
    save_checkpoint,
)
from sim.engine.manoeuvres import propellant_for_dv_kg
from sim.jobs.report import summary_lines
from sim.jobs.run import run
from sim.jobs.sweep.table import run_row
from sim.kernels.mean_elements import cartesian_to_mean
from sim.propagation.fleet import ForceModel
from sim.record.summary import box_statistics
from tests.engine.test_engine import DAY_NS, EARTH, Recorder, ScriptedPolicy, make_fleet, simulate
from tests.scenarios import small_scenario

#: Δv of every burn the greedy policy plans, m/s.
BURN_DV_MPS = 0.5
#: Propellant of one such burn for the 100 kg, 220 s satellites of :func:`make_fleet`, kg.
BURN_KG = float(propellant_for_dv_kg(100.0, BURN_DV_MPS, 220.0))


class GreedyPolicy:
    """At every check, one tangential burn a minute later for every active satellite with propellant (the
    rule the bundled policies follow: ``view.propellant_kg > 0``); remembers what it saw."""

    name = "greedy"

    def __init__(self):
        self.seen_propellant_kg = []

    def check(self, view):
        self.seen_propellant_kg.append(np.array(view.propellant_kg))
        rows = [{"sat_id": sid, "t_ns": view.t_ns + 60 * NS, "dv_t_mps": BURN_DV_MPS, "kind": "keep",
                 "policy": self.name}
                for k, sid in enumerate(view.ids) if view.active[k] and view.propellant_kg[k] > 0]
        return Plan(impulses=ImpulseTable.from_rows(rows))


def _events(rec, kind):
    return [e for e in rec.events if e["kind"] == kind]


def test_a_satellite_without_propellant_is_dry_from_the_start():
    """Failure: a zero-propellant satellite drifted out of its box with no event at all."""
    fleet = make_fleet([550.0, 560.0])
    fleet.dry_mass_kg[0] = fleet.mass_kg[0]  # S0: empty tank
    policy = GreedyPolicy()
    sim, rec = simulate(fleet, policy, 0.25, check_interval_ns=3 * 3600 * NS)
    dry = _events(rec, "propellant_exhausted")
    assert [(e["sat_id"], e["t_ns"], e["value"]) for e in dry] == [("S0", 0, 0.0)]
    assert "no propellant at the start" in dry[0]["message"]
    assert list(sim.fleet.exhausted_ns) == [0, -1]
    assert {r["sat_id"] for r in rec.manoeuvres} == {"S1"}  # nothing planned, nothing refused for S0


def test_a_satellite_that_runs_dry_is_logged_once_and_no_longer_planned_for():
    """Failure: a satellite whose tank could not deliver a burn had it refused at every check, silently
    drifting, with no record of when it ran dry. Two burns fit in its tank, the third does not."""
    fleet = make_fleet([550.0], prop=2.5 * BURN_KG)
    policy = GreedyPolicy()
    sim, rec = simulate(fleet, policy, 0.5, check_interval_ns=3 * 3600 * NS)  # checks at 0, 3, 6 and 9 h
    assert [r["status"] for r in rec.manoeuvres] == ["executed", "executed", "refused_propellant"]
    t_dry = rec.manoeuvres[2]["t_ns"]
    dry = _events(rec, "propellant_exhausted")
    assert [(e["sat_id"], e["t_ns"]) for e in dry] == [("S0", t_dry)]
    left_kg = 1.5 * BURN_KG - float(propellant_for_dv_kg(100.0 - BURN_KG, BURN_DV_MPS, 220.0))
    assert dry[0]["value"] == pytest.approx(left_kg, rel=1e-9)  # what is left, kg
    assert "needs" in dry[0]["message"] and "drifts freely" in dry[0]["message"]
    assert sim.fleet.exhausted_ns[0] == t_dry
    assert policy.seen_propellant_kg[-1][0] == 0.0  # the last check sees no usable propellant, plans nothing
    assert len(policy.seen_propellant_kg) == 4
    assert sim.fleet.propellant_kg[0] == pytest.approx(left_kg, rel=1e-9)  # the residual is not touched


def test_a_burn_that_empties_the_tank_is_the_day_it_ran_dry():
    fleet = make_fleet([550.0], prop=BURN_KG)
    sim, rec = simulate(fleet, GreedyPolicy(), 0.25, check_interval_ns=3 * 3600 * NS)
    assert [r["status"] for r in rec.manoeuvres] == ["executed"]
    dry = _events(rec, "propellant_exhausted")
    assert len(dry) == 1 and dry[0]["t_ns"] == rec.manoeuvres[0]["t_ns"] and "tank empty" in dry[0]["message"]


def test_a_finite_burn_with_a_magnitude_error_cannot_overdraw_the_tank():
    """Failure: the propellant check of a finite burn used the planned thrust, the burn flew the perturbed
    one: +50 % of magnitude error took the tank below its dry mass."""
    thrust_n, tau_s, isp_s = 1.0, 600.0, 220.0
    planned_kg = thrust_n * tau_s / (isp_s * 9.80665)
    fleet = make_fleet([550.0], mass=200.0, prop=1.2 * planned_kg, thrust=thrust_n)
    plan = Plan(burns=BurnTable.from_rows([{"sat_id": "S0", "t_ns": 1800 * NS, "duration_s": tau_s,
                                            "thrust_n": thrust_n, "kind": "test", "policy": "scripted"}]))
    faults = (Fault("magnitude_error", "S0", 0, 2**62, value=0.5),)
    sim, rec = simulate(fleet, ScriptedPolicy(plan), 0.1, faults=faults)
    assert [r["status"] for r in rec.manoeuvres] == ["refused_propellant"]
    assert sim.fleet.mass_kg[0] == 200.0 and sim.fleet.propellant_kg[0] > 0
    assert sim.fleet.exhausted_ns[0] == 1800 * NS


def test_the_time_a_satellite_ran_dry_survives_a_checkpoint(tmp_path):
    def build(rec):
        config = EngineConfig(epoch=np.datetime64("2026-01-01T00:00:00", "ns"), duration_ns=DAY_NS // 2,
                              sample_step_ns=3600 * NS, check_interval_ns=3 * 3600 * NS)
        return Simulation(make_fleet([550.0], prop=1.5 * BURN_KG), ForceModel(EARTH, None), GreedyPolicy(), config,
                          recorders=[rec], mean_elements=lambda s: cartesian_to_mean(s, EARTH))

    first = build(Recorder())
    first.schedule_initial()
    first.run(until_ns=4 * 3600 * NS)
    assert first.fleet.exhausted_ns[0] > 0
    save_checkpoint(first, tmp_path, {}, "fp")
    second = build(Recorder())
    restore_simulation(second, *load_checkpoint(tmp_path))
    assert second.fleet.exhausted_ns[0] == first.fleet.exhausted_ns[0]
    assert second.view().propellant_kg[0] == 0.0


def test_box_statistics_count_the_samples_after_a_reentry_outside_the_box():
    """Failure: a satellite that re-entered after one sample, in its box, reported ``time_in_box_fraction = 1``."""
    t = np.arange(4) * 3600 * NS
    samples = pd.DataFrame({"t_ns": np.tile(t, 2), "sat_id": ["alive"] * 4 + ["fell"] * 4,
                            "status": ["active"] * 4 + ["active"] + ["reentered"] * 3,
                            "dev_a_m": [1.0, 2.0, -3.0, 4.0, 5.0, np.nan, np.nan, np.nan]})
    stats = box_statistics(samples, {"a_m": 10.0}, reentered={"fell"}).set_index("sat_id")
    assert stats.at["alive", "time_in_box_fraction"] == 1.0  # unchanged for a satellite that stayed alive
    assert stats.at["alive", "max_abs_dev_a_m"] == 4.0
    assert stats.at["fell", "time_in_box_fraction"] == 0.25  # its one sample in the box, then three after the fall
    assert stats.at["fell", "acquired_t_ns"] == 0
    assert stats.at["fell", "max_abs_dev_a_m"] == 5.0  # over the samples of its life


@pytest.mark.parametrize("propellant_kg", [0.0, 0.002])
def test_summary_and_report_say_when_a_satellite_ran_dry(tmp_path, propellant_kg):
    """The scenario-level failure: deadband satellites with no (or too little) propellant drifted out of their
    boxes with no event, the summary and the report silent (and, with a little, 140 refusals in 3 days)."""
    path = tmp_path / "dry.toml"
    path.write_text(small_scenario(duration_days=1.0).replace("propellant_kg = 20.0",
                                                              f"propellant_kg = {propellant_kg}"))
    out = tmp_path / "run"
    summary = run(path, out, progress=False)
    events = pd.read_parquet(out / "events.parquet")
    dry = events[events["kind"] == "propellant_exhausted"]
    assert sorted(dry["sat_id"]) == ["P1-S01", "P2-S01"]
    assert summary["totals"]["n_propellant_exhausted"] == 2
    assert summary["totals"]["n_refused"] == (0 if propellant_kg == 0.0 else 4)  # one refused pair each, then none
    for sat in summary["satellites"]:
        day = dry.loc[dry["sat_id"] == sat["id"], "t_ns"].iloc[0] / NS / DAY_S
        assert sat["propellant_exhausted"] is True
        assert sat["propellant_exhausted_day"] == pytest.approx(day, abs=1e-12)
        assert (day == 0.0) == (propellant_kg == 0.0)
        assert sat["free_drift_days"] == pytest.approx(1.0 - day, abs=1e-12)
        assert sat["alive_days"] == 1.0 and sat["reentered"] is False and sat["reentered_day"] is None
    assert json.loads((out / "summary.json").read_text())["satellites"] == summary["satellites"]
    lines = summary_lines(summary)
    assert all("ran dry day" in line for line in lines if line.startswith("P"))
    assert any(line.startswith("2 satellites ran out of propellant") for line in lines)
    row = run_row(summary, out, key="k", sample=0, policy="deadband", seed=5, fidelity="numerical", params={})
    assert row["n_propellant_exhausted"] == 2  # the sweep's table has them too


def test_a_satellite_that_reentered_is_not_reported_in_its_box(tmp_path):
    """Failure: a satellite that re-entered early in the run reported ``time_in_box_fraction = 1.0``."""
    path = tmp_path / "fall.toml"
    path.write_text(small_scenario(duration_days=0.5).replace("altitude_km = 400.0", "altitude_km = 160.0")
                    .replace("[output]", "[reentry]\naltitude_floor_km = 155.0\n\n[output]"))
    out = tmp_path / "run"
    summary = run(path, out, progress=False)
    events = pd.read_parquet(out / "events.parquet")
    for sat in summary["satellites"]:
        fell = events[(events["kind"] == "reentry") & (events["sat_id"] == sat["id"])]
        assert len(fell) == 1 and sat["reentered"] is True
        assert sat["reentered_day"] == pytest.approx(fell["t_ns"].iloc[0] / NS / DAY_S, abs=1e-12)
        assert sat["alive_days"] == sat["reentered_day"] < 0.5
        assert sat["time_in_box_fraction"] is not None and sat["time_in_box_fraction"] < 1.0
    assert summary["totals"]["n_reentered"] == 2
    assert all("reentered day" in line for line in summary_lines(summary) if line.startswith("P"))
    row = run_row(summary, out, key="k", sample=0, policy="deadband", seed=5, fidelity="numerical", params={})
    assert row["n_reentered"] == 2 and row["n_sats_out_of_box"] == 2  # the sweep's table counts them out
    assert row["n_propellant_exhausted"] == 0
