"""The discrete-event engine: ordering, event location, manoeuvres, reentry, resume, determinism."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from sim.core.constants import G0_MPS2, EarthModel
from sim.core.time import NS_PER_S as NS
from sim.engine import (
    ACTIVE,
    REENTERED,
    BurnTable,
    DetectorSettings,
    EngineConfig,
    Event,
    EventKind,
    EventQueue,
    Fault,
    Fleet,
    ImpulseTable,
    Plan,
    Priority,
    Simulation,
    locate_roots,
)
from sim.forces.atmosphere import ExponentialAtmosphere
from sim.kernels.elements import keplerian_to_cartesian, mean_motion_radps
from sim.kernels.mean_elements import cartesian_to_mean
from sim.propagation.dynamics import Dynamics
from sim.propagation.fleet import ForceModel
from sim.propagation.numerical import propagate_fleet
from tests.scenarios import EXPONENTIAL_500KM_KEYS
from tests.tolerances import ONE_MS

EARTH = EarthModel()
DAY_NS = 86400 * NS


class Recorder:
    def __init__(self):
        self.samples, self.manoeuvres, self.events = [], [], []

    def on_sample(self, t_ns, cols):
        self.samples.append((t_ns, {k: np.array(v, copy=True) for k, v in cols.items()}))

    def on_manoeuvre(self, row):
        self.manoeuvres.append(row)

    def on_event(self, row):
        self.events.append(row)


class ScriptedPolicy:
    """Returns a fixed plan at the first check, nothing afterwards."""

    name = "scripted"

    def __init__(self, plan: Plan):
        self.plan = plan
        self.done = False

    def check(self, view):
        if self.done:
            return Plan()
        self.done = True
        return self.plan


def make_fleet(alts_km, inc_deg=53.0, mass=100.0, prop=5.0, cd_area=2.2, isp=220.0, thrust=np.nan):
    n = len(alts_km)
    kep = np.array([[EARTH.re_m + h * 1e3, 0.0005, np.deg2rad(inc_deg), 0.3 * k, 0.0, 0.5 * k]
                    for k, h in enumerate(alts_km)])
    states = keplerian_to_cartesian(kep, EARTH.mu_m3ps2)
    return Fleet(ids=tuple(f"S{k}" for k in range(n)), state_eci=states, mass_kg=np.full(n, mass),
                 dry_mass_kg=np.full(n, mass - prop), cd_area_m2=np.full(n, cd_area), isp_s=np.full(n, isp),
                 thrust_n=np.full(n, thrust), group=np.array(["G"] * n, dtype=object), slot=np.arange(n),
                 nominal_mean=cartesian_to_mean(states, EARTH))


def simulate(fleet, policy, days, atmosphere=None, sample_s=3600.0, **cfg):
    rec = Recorder()
    config = EngineConfig(epoch=np.datetime64("2026-01-01T00:00:00", "ns"), duration_ns=int(days * DAY_NS),
                          sample_step_ns=int(sample_s * NS), **cfg)
    sim = Simulation(fleet, ForceModel(EARTH, atmosphere), policy, config, recorders=[rec], seed=7,
                     mean_elements=lambda s: cartesian_to_mean(s, EARTH))
    sim.schedule_initial()
    sim.run()
    return sim, rec


def test_queue_orders_by_time_then_priority_then_insertion():
    q = EventQueue()
    q.push(Event(10, Priority.SAMPLE, EventKind.SAMPLE, {"name": "b"}))
    q.push(Event(10, Priority.MANOEUVRE, EventKind.MANOEUVRE, {"name": "a"}))
    q.push(Event(5, Priority.END, EventKind.END, {"name": "first"}))
    q.push(Event(10, Priority.MANOEUVRE, EventKind.MANOEUVRE, {"name": "a2"}))
    assert [q.pop().data["name"] for _ in range(4)] == ["first", "a", "a2", "b"]
    with pytest.raises(TypeError):
        q.push(Event(1.5, 0, EventKind.SAMPLE))


def test_an_event_kind_is_a_member_of_the_enum():
    assert Event(0, Priority.SAMPLE, "sample").kind is EventKind.SAMPLE  # a snapshot's name becomes the member
    with pytest.raises(ValueError):
        Event(0, Priority.SAMPLE, "no_such_kind")


def test_queue_snapshot_round_trip_keeps_order():
    q = EventQueue()
    for k, (t, p) in enumerate([(3, 1), (1, 5), (3, 0), (1, 5)]):
        q.push(Event(t, p, EventKind.TASK, {"k": f"e{k}"}))
    r = EventQueue.restore(q.snapshot())
    assert [e.data["k"] for e in (r.pop() for _ in range(4))] == ["e1", "e3", "e2", "e0"]
    assert all(e["kind"] == "task" for e in q.snapshot())  # stored by name


def test_node_crossing_located_to_a_millisecond():
    """Two-body orbit: ascending-node time from Kepler's equation vs the g-function z(t) root."""
    earth = EarthModel(j2=0.0)
    a, e, i, argp, m0 = EARTH.re_m + 700e3, 0.01, np.deg2rad(60.0), np.deg2rad(30.0), np.deg2rad(10.0)
    s0 = keplerian_to_cartesian(np.array([a, e, i, 0.4, argp, m0]), earth.mu_m3ps2)
    n = mean_motion_radps(a, earth.mu_m3ps2)
    nu_node = -argp  # true anomaly at the ascending node
    big_e = 2 * np.arctan(np.sqrt((1 - e) / (1 + e)) * np.tan(nu_node / 2))
    m_node = big_e - e * np.sin(big_e)
    t_expected = np.mod(m_node - m0, 2 * np.pi) / n
    res = propagate_fleet(Dynamics(earth, drag=False), s0[None], None, 2 * np.pi / n, dense=True)
    roots = locate_roots(lambda t: res.dense(t)[0, 2], 0.0, 2 * np.pi / n, DetectorSettings(max_check_s=300.0),
                         direction=+1)
    assert len(roots) == 1
    assert abs(roots[0] - t_expected) < ONE_MS


def test_tangential_impulse_raises_mean_a_by_gauss():
    fleet = make_fleet([550.0])
    dv = 0.5
    plan = Plan(impulses=ImpulseTable.from_rows([{"sat_id": "S0", "t_ns": 3 * 3600 * NS, "dv_t_mps": dv,
                                                  "kind": "test", "policy": "scripted"}]))
    _sim, rec = simulate(fleet, ScriptedPolicy(plan), 0.5, sample_s=600.0)
    t = np.array([s[0] for s in rec.samples])
    a = np.array([s[1]["mean_a_m"][0] for s in rec.samples])
    before = a[t < 3 * 3600 * NS].mean()
    after = a[t > 3 * 3600 * NS].mean()
    expected = 2 * dv * np.sqrt(before**3 / EARTH.mu_m3ps2)
    assert (after - before) == pytest.approx(expected, rel=0.01)
    row = rec.manoeuvres[0]
    assert row["status"] == "executed"
    assert row["mass_after_kg"] == pytest.approx(100.0 * np.exp(-dv / (220.0 * G0_MPS2)), rel=1e-12)


def test_finite_burn_mass_and_dv_follow_the_rocket_equation():
    fleet = make_fleet([550.0], mass=200.0, prop=10.0, thrust=1.0)
    f_n, tau, isp = 1.0, 600.0, 220.0
    plan = Plan(burns=BurnTable.from_rows([{"sat_id": "S0", "t_ns": 1800 * NS, "duration_s": tau, "thrust_n": f_n,
                                            "attitude": "rtn", "dir_1": 0.0, "dir_2": 1.0, "dir_3": 0.0,
                                            "kind": "test", "policy": "scripted"}]))
    sim, rec = simulate(fleet, ScriptedPolicy(plan), 0.25, sample_s=600.0)
    m1 = sim.fleet.mass_kg[0]
    assert m1 == pytest.approx(200.0 - f_n * tau / (isp * G0_MPS2), rel=1e-9)
    row = rec.manoeuvres[0]
    assert row["dv_mps"] == pytest.approx(isp * G0_MPS2 * np.log(200.0 / m1), rel=1e-9)
    # the burn's effect on the orbit: mean a up by 2 dv / n (tangential, tau << period)
    a = np.array([s[1]["mean_a_m"][0] for s in rec.samples])
    t = np.array([s[0] for s in rec.samples])
    da = a[t >= 3600 * NS].mean() - a[t < 1800 * NS].mean()
    n = mean_motion_radps(a[0], EARTH.mu_m3ps2)
    assert da == pytest.approx(2 * row["dv_mps"] / n, rel=0.01)


def test_refused_burn_on_empty_tank_never_makes_negative_mass():
    fleet = make_fleet([550.0, 560.0], prop=0.01)
    plan = Plan(impulses=ImpulseTable.from_rows([
        {"sat_id": "S0", "t_ns": 600 * NS, "dv_t_mps": 50.0, "kind": "big", "policy": "scripted"},
        {"sat_id": "S1", "t_ns": 600 * NS, "dv_t_mps": 0.01, "kind": "small", "policy": "scripted"}]))
    sim, rec = simulate(fleet, ScriptedPolicy(plan), 0.05)
    status = {r["sat_id"]: r["status"] for r in rec.manoeuvres}
    assert status == {"S0": "refused_propellant", "S1": "executed"}
    assert sim.fleet.mass_kg[0] == 100.0
    assert np.all(sim.fleet.propellant_kg >= 0)
    assert any(e["kind"] == "burn_refused" and e["sat_id"] == "S0" for e in rec.events)


def test_thruster_outage_refuses_burns_inside_the_window():
    fleet = make_fleet([550.0])
    plan = Plan(impulses=ImpulseTable.from_rows([
        {"sat_id": "S0", "t_ns": 600 * NS, "dv_t_mps": 0.1, "kind": "k", "policy": "p"},
        {"sat_id": "S0", "t_ns": 7200 * NS, "dv_t_mps": 0.1, "kind": "k", "policy": "p"}]))
    faults = (Fault("thruster_outage", "S0", 0, 3600 * NS),)
    _sim, rec = simulate(fleet, ScriptedPolicy(plan), 0.125, faults=faults)
    assert [r["status"] for r in rec.manoeuvres] == ["refused_thruster_outage", "executed"]


def test_reentry_retires_the_satellite_and_the_run_goes_on():
    atm = ExponentialAtmosphere(2.0e-10, 200e3, 37105.0)  # Vallado table 8-4, 200 km band
    fleet = make_fleet([205.0, 550.0], cd_area=20.0)
    sim, rec = simulate(fleet, ScriptedPolicy(Plan()), 3.0, atmosphere=atm, reentry_floor_m=180e3)
    assert sim.fleet.status[0] == REENTERED
    assert sim.fleet.status[1] == ACTIVE
    ev = [e for e in rec.events if e["kind"] == "reentry"]
    assert len(ev) == 1 and ev[0]["sat_id"] == "S0"
    assert ev[0]["value"] == pytest.approx(180e3, abs=1.0)  # altitude at retirement: the floor
    assert sim.t_ns == 3 * DAY_NS
    last = rec.samples[-1][1]
    assert last["status"][1] == ACTIVE and np.isfinite(last["x_m"][1])


def _small_scenario(tmp_path, policy="deadband", days=3.0, extra=""):
    text = f"""
[scenario]
name = "small"
epoch_utc = "2026-01-01T00:00:00Z"
duration_days = {days}
seed = 3
[force_model]
j2 = true
drag = true
{EXPONENTIAL_500KM_KEYS}[spacecraft]
mass_kg = 100.0
drag_area_m2 = 5.0
cd = 2.2
isp_s = 220.0
propellant_kg = 5.0
ballistic_spread_frac = 0.05
injection_sigma_a_m = 10.0
[[shells]]
kind = "walker-delta"
altitude_km = 520.0
inclination_deg = 53.0
total = 6
planes = 2
phasing = 1
[policy]
kind = "{policy}"
check_interval_s = 21600.0
[policy.deadband]
max_decay_km = 0.2
[output]
sample_step_s = 1800.0
[execution_errors]
magnitude_sigma_frac = 0.01
pointing_sigma_deg = 0.5
[navigation]
position_sigma_m = 5.0
{extra}
"""
    path = tmp_path / "small.toml"
    path.write_text(text)
    return path


def _tables(out):
    return {name: pd.read_parquet(out / f"{name}.parquet") for name in ("samples", "manoeuvres", "events")}


def test_same_seed_gives_identical_tables(tmp_path):
    from sim.jobs.run import run

    path = _small_scenario(tmp_path)
    run(path, tmp_path / "a", progress=False)
    run(path, tmp_path / "b", progress=False)
    ta, tb = _tables(tmp_path / "a"), _tables(tmp_path / "b")
    assert len(ta["manoeuvres"]) > 0
    for name in ta:
        pd.testing.assert_frame_equal(ta[name], tb[name], check_exact=True)


def test_resume_after_interruption_gives_identical_tables(tmp_path):
    from sim.jobs.run import RunInterrupted, run

    path = _small_scenario(tmp_path)
    run(path, tmp_path / "full", progress=False)
    with pytest.raises(RunInterrupted):
        run(path, tmp_path / "cut", progress=False, stop_after_samples=70)
    # the interrupted directory is readable as it is
    from sim.record.parquet import read_table

    partial = read_table(tmp_path / "cut", "samples")
    assert 0 < partial["t_ns"].nunique() < 145
    run(None, tmp_path / "cut", resume=True, progress=False)
    full, cut = _tables(tmp_path / "full"), _tables(tmp_path / "cut")
    for name in full:
        pd.testing.assert_frame_equal(full[name], cut[name], check_exact=True)


def test_summary_has_the_documented_fields(tmp_path):
    import json

    from sim.jobs.run import run

    out = tmp_path / "s"
    run(_small_scenario(tmp_path), out, progress=False)
    doc = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "policy", "seed", "duration_days", "wall_time_s", "satellites", "totals"):
        assert key in doc
    sat = doc["satellites"][0]
    for key in ("id", "dv_total_mps", "n_manoeuvres", "drag_dv_mps", "propellant_used_kg", "reentered",
                "max_abs_dev_along_track_m", "time_in_box_fraction"):
        assert key in sat
    for key in ("dv_total_mps", "dv_per_sat_per_year_mps", "n_manoeuvres"):
        assert key in doc["totals"]
    assert (out / "scenario.toml").exists()
    assert sat["drag_dv_mps"] > 0


def test_impulse_at_an_argument_of_latitude_fires_there():
    """``u_rad`` in a plan: the engine locates the next crossing of that argument of latitude (g-function)."""
    from sim.kernels.elements import cartesian_to_nonsingular
    from sim.propagation.fleet import propagate_states

    fleet = make_fleet([600.0])
    s0 = fleet.state_eci.copy()
    target = np.deg2rad(123.0)
    plan = Plan(impulses=ImpulseTable.from_rows([{"sat_id": "S0", "t_ns": 1000 * NS, "dv_t_mps": 0.01,
                                                  "u_rad": target, "kind": "at_u", "policy": "scripted"}]))
    _sim, rec = simulate(fleet, ScriptedPolicy(plan), 0.2)
    t_burn = rec.manoeuvres[0]["t_ns"] / NS
    assert t_burn >= 1000.0
    state = propagate_states(ForceModel(EARTH, None), s0, np.array([0.0, t_burn])).state_eci[0, -1]
    u = cartesian_to_nonsingular(state, EARTH.mu_m3ps2)[5]
    assert abs(np.angle(np.exp(1j * (u - target)))) < np.deg2rad(1e-3)


def test_burns_due_at_one_instant_fire_where_each_satellite_is():
    """Several satellites burning at the same nanosecond, then each again half an orbit later (a group
    raise): every satellite, advanced in shared batches between burns, ends where it would alone."""
    alts = [520.0, 540.0, 560.0]
    t0 = 3 * 3600 * NS

    def plan_for(ids, fleet):
        rows = []
        for k, sid in enumerate(ids):
            half = int(np.pi / mean_motion_radps(EARTH.re_m + alts[k] * 1e3, EARTH.mu_m3ps2) * NS)
            rows += [{"sat_id": sid, "t_ns": t0, "dv_t_mps": 2.0, "kind": "raise", "policy": "scripted"},
                     {"sat_id": sid, "t_ns": t0 + half, "dv_t_mps": 2.0, "kind": "raise", "policy": "scripted"}]
        return Plan(impulses=ImpulseTable.from_rows(rows))

    fleet = make_fleet(alts)
    together, _ = simulate(fleet, ScriptedPolicy(plan_for(fleet.ids, fleet)), 0.5, sample_s=86400.0)
    for k in range(len(alts)):
        one = make_fleet(alts)
        alone = Fleet(ids=one.ids[k:k + 1], state_eci=one.state_eci[k:k + 1], mass_kg=one.mass_kg[k:k + 1],
                      dry_mass_kg=one.dry_mass_kg[k:k + 1], cd_area_m2=one.cd_area_m2[k:k + 1],
                      isp_s=one.isp_s[k:k + 1], thrust_n=one.thrust_n[k:k + 1], group=one.group[k:k + 1],
                      slot=one.slot[k:k + 1], nominal_mean=one.nominal_mean[k:k + 1])
        rows = [r for r in plan_for(one.ids, one).impulses.rows() if r["sat_id"] == one.ids[k]]
        sim1, _ = simulate(alone, ScriptedPolicy(Plan(impulses=ImpulseTable.from_rows(rows))), 0.5, sample_s=86400.0)
        np.testing.assert_allclose(together.fleet.state_eci[k, :3], sim1.fleet.state_eci[0, :3], rtol=0, atol=ONE_MS)
