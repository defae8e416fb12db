"""Avoidance planning, the collision check of keeping plans, and a short run of the 24-shell with debris."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from constellations.debris import plant_encounter, tle_text
from policies.avoidance import safe_support
from sim.conjunction.assess import encounter_pc, rtn_covariance_m2
from sim.conjunction.pc import pc_foster_2d
from sim.conjunction.predict import predict_fleet
from sim.conjunction.screen import ScreeningVolume, screen_grid
from sim.engine.manoeuvres import ImpulseTable, Plan
from tests.scenarios import EXPONENTIAL_500KM_KEYS

NS = 1_000_000_000
SCENARIOS = Path(__file__).resolve().parents[2] / "constellations" / "scenarios"

SCENARIO = ("""
[scenario]
name = "avoid-test"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = 2.0
seed = 3

[force_model]
drag = true
""" + EXPONENTIAL_500KM_KEYS + """
[spacecraft]
mass_kg = 260.0
drag_area_m2 = 2.6
propellant_kg = 20.0

[[shells]]
kind = "walker-delta"
altitude_km = 550.0
inclination_deg = 53.0
total = 2
planes = 2

[policy]
kind = "none"

[screening]
enabled = true
horizon_days = 1.0
""")


class Collect:
    def __init__(self):
        self.events, self.rows, self.manoeuvres = [], [], []

    def on_event(self, row):
        self.events.append(row)

    def on_row(self, table, row):
        self.rows.append((table, row))

    def on_manoeuvre(self, row):
        self.manoeuvres.append(row)


def _build(tmp_path, plant=None):
    """Scenario (2 satellites) and, with ``plant = (t_s, burn)``, a debris object planted 15 m from satellite
    0 at ``t_s`` on its trajectory with the optional impulse ``burn = (t_b_s, dv_rtn)`` applied."""
    from sim.io.scenario.loader import load_scenario
    from sim.jobs.assemble import build_setup
    from sim.jobs.run import make_simulation

    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    text = SCENARIO
    if plant is not None:
        sc = load_scenario(path)
        setup = build_setup(sc)
        f = setup.fleet
        t_c, burn = plant
        grid = np.array([0.0, t_c])
        imp = [] if burn is None else [(0, burn[0], np.asarray(burn[1]))]
        st = predict_fleet(setup.force, f.state_eci, f.mass_kg, f.cd_area_m2, 0.0, grid, imp)[0, -1]
        sat = plant_encounter(st, t_c, sc.epoch, 91000, miss_rtn_m=(15.0, 0.0, -5.0),
                              crossing_angle_rad=np.radians(70.0))
        (tmp_path / "debris.tle").write_text(tle_text([sat]))
        text = SCENARIO + 'catalog_file = "debris.tle"\n'
        path.write_text(text)
    sc = load_scenario(path)
    rec = Collect()
    sim, setup = make_simulation(sc, [rec])
    return sim, setup, rec


def _hooks(sim):
    return sim.plan_screen.__self__


def test_safe_half_planes_bound_the_pc():
    """Every miss on the tangent line n . m = h(n) (hence in the half-plane beyond) has Pc <= the limit, and the
    line touches the boundary Pc = limit."""
    cov = np.array([[300.0**2, 0.4 * 300 * 140], [0.4 * 300 * 140, 140.0**2]])
    hbr, limit = 5.0, 5e-5
    th = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    normals = np.stack([np.cos(th), np.sin(th)], axis=1)
    h = safe_support(cov, hbr, limit, None, normals)
    for n, hn in zip(normals, h, strict=True):
        along = np.array([-n[1], n[0]])
        pts = hn * n + np.linspace(-2000, 2000, 801)[:, None] * along
        pc = pc_foster_2d(pts, np.broadcast_to(cov, (801, 2, 2)), hbr).pc
        assert np.all(pc <= limit * 1.001)
        assert pc.max() > 0.97 * limit  # the line touches the boundary: the bound is tight
    with_limit = safe_support(cov, hbr, 1e-9 * limit, 5000.0, normals)
    assert np.all(with_limit >= 1.1 * 5000.0 - 1e-9)


def test_avoidance_brings_pc_below_threshold_in_nonlinear_propagation(tmp_path):
    t_c = 0.45 * 86400.0
    sim, setup, rec = _build(tmp_path, plant=(t_c, None))
    hooks = _hooks(sim)
    cfg = hooks.config
    rows, rep = hooks.planner.plan(sim.context, 0, 0)
    assert rep["pc_before"] > cfg.pc_threshold
    assert rows and rep["ok"] and rep["pc_after"] <= cfg.pc_threshold
    assert all(r["t_ns"] < t_c * NS for r in rows)
    # independent check: the satellite with the burns on a 5 s grid around the TCA against SGP4
    f = setup.fleet
    imp = [(0, r["t_ns"] / NS, np.array([r["dv_r_mps"], r["dv_t_mps"], r["dv_n_mps"]])) for r in rows]
    t = np.arange(0.0, t_c + 900.0, 5.0)
    sat = predict_fleet(setup.force, f.state_eci[:1], f.mass_kg[:1], f.cd_area_m2[:1], 0.0, t, imp)
    deb = hooks.screener.catalogue.states(np.array([0]), t)
    both = np.concatenate([sat, deb])
    window = t > t_c - 900.0
    enc = screen_grid(both[:, window, :3], both[:, window, 3:], t[window], ScreeningVolume(sphere_radius_m=50e3))
    assert len(enc) == 1
    cov = rtn_covariance_m2(cfg.sigma_rtn_m, cfg.sigma_growth_rtn_mps, enc.tca_s)
    pc, _ = encounter_pc(enc, cov, cov, cfg.hbr_m)
    assert pc[0] < cfg.pc_threshold
    assert pc[0] == pytest.approx(rep["pc_after"], rel=0.05)
    # without the burns the same check gives the planted encounter above threshold
    base = predict_fleet(setup.force, f.state_eci[:1], f.mass_kg[:1], f.cd_area_m2[:1], 0.0, t)
    both0 = np.concatenate([base, deb])
    enc0 = screen_grid(both0[:, window, :3], both0[:, window, 3:], t[window], ScreeningVolume(sphere_radius_m=50e3))
    assert encounter_pc(enc0, cov, cov, cfg.hbr_m)[0][0] > cfg.pc_threshold
    assert enc0.miss_m[0] < 60.0
    dv = sum(np.linalg.norm(v) for *_x, v in imp)
    assert dv == pytest.approx(rep["dv_mps"]) and dv < 0.2


def test_plan_screen_shifts_a_burn_that_would_create_a_conjunction(tmp_path):
    t_b, dv = 0.2 * 86400.0, (0.0, 0.05, 0.0)
    t_c = 0.6 * 86400.0
    sim, setup, rec = _build(tmp_path, plant=(t_c, (t_b, dv)))
    hooks = _hooks(sim)
    f = setup.fleet
    args = (0.0, f.state_eci, f.mass_kg, f.cd_area_m2, f.status == 0)
    assert not hooks.screener.screen(*args, primaries=[0]).action.any()  # no encounter without the burn
    assert hooks.screener.screen(*args, impulses=[(0, t_b, np.array(dv))], primaries=[0]).action.any()
    plan = Plan(impulses=ImpulseTable.from_rows([{"sat_id": f.ids[0], "t_ns": int(t_b * NS), "dv_t_mps": dv[1],
                                                  "kind": "keeping", "policy": "test"}]))
    out = sim.plan_screen(plan, sim.context)
    kinds = [e["kind"] for e in rec.events]
    assert "plan_shifted" in kinds or "plan_deferred" in kinds
    if len(out.impulses):
        shifted = int(out.impulses.t_ns[0]) - int(t_b * NS)
        assert shifted > 0
        imp = [(0, out.impulses.t_ns[0] / NS, np.array(dv))]
        assert not hooks.screener.screen(*args, impulses=imp, primaries=[0]).action.any()
    # a harmless plan (the other satellite) comes back unchanged
    other = Plan(impulses=ImpulseTable.from_rows([{"sat_id": f.ids[1], "t_ns": int(t_b * NS), "dv_t_mps": 0.01,
                                                   "kind": "keeping", "policy": "test"}]))
    assert sim.plan_screen(other, sim.context) is other


@pytest.mark.slow
def test_short_run_of_the_debris_scenario_avoids_every_encounter(tmp_path):
    """The bundled 24-shell + debris scenario over 2.2 days (the first planted encounter, at day 1.6):
    conjunctions are recorded, the encounter above threshold is avoided with a small burn, none is left."""
    from sim.jobs.run import run
    from sim.jobs.screen import collision_report

    out = tmp_path / "run"
    run(SCENARIOS / "walker_24_550_debris.toml", out, years=2.2 / 365.25, progress=False)
    rep = collision_report(out)
    assert rep["encounters"] >= 1 and rep["encounters_above_threshold"] >= 1
    assert rep["events_avoidance_planned"] >= 1 and rep["avoidance_burns"] >= 1
    assert 0.0 < rep["avoidance_dv_mps"] < 0.2
    assert rep["left_above_threshold"] == 0
    assert (out / "conjunctions.parquet").exists()
