"""The engine's mean-element fast path (``fidelity = "mean"``): agreement with the numerical path, and
which groups take it."""

from __future__ import annotations

import numpy as np
import pytest

from sim.engine import MEAN_MIN_GROUP, FleetPropagator, ImpulseTable, Plan
from sim.forces.atmosphere import ExponentialAtmosphere
from tests.engine.test_engine import EARTH, NS, ScriptedPolicy, make_fleet, simulate

ATM = ExponentialAtmosphere(6.967e-13, 500e3, 63822.0)  # Vallado table 8-4, 500 km band
N_SATS = MEAN_MIN_GROUP + 4


def _run(fidelity, plan=None, days=4.0, monkeypatch=None):
    fleet = make_fleet([550.0 + 0.5 * k for k in range(N_SATS)])
    calls = []
    if monkeypatch is not None:
        real = FleetPropagator._propagate_group_mean

        def counting(self, sel, dt_s, t0_ns):
            calls.append(len(sel))
            return real(self, sel, dt_s, t0_ns)

        monkeypatch.setattr(FleetPropagator, "_propagate_group_mean", counting)
    sim, rec = simulate(fleet, ScriptedPolicy(plan or Plan()), days, atmosphere=ATM, sample_s=21600.0,
                        fidelity=fidelity)
    return sim, rec, calls


def test_mean_path_decay_and_drag_dv_match_the_numerical_path():
    num, rec_n, _ = _run("numerical")
    mean, rec_m, _ = _run("mean")
    a_n = np.array([s[1]["mean_a_m"] for s in rec_n.samples])
    a_m = np.array([s[1]["mean_a_m"] for s in rec_m.samples])
    decay_n, decay_m = a_n[0] - a_n[-1], a_m[0] - a_m[-1]
    assert np.all(decay_n > 5.0)  # a few metres in 4 days at 550 km: a real signal to compare
    assert decay_m == pytest.approx(decay_n, rel=0.02)
    assert mean.fleet.drag_dv_mps == pytest.approx(num.fleet.drag_dv_mps, rel=0.02)


def test_fleet_wide_spans_take_the_mean_path_and_a_lone_catch_up_does_not(monkeypatch):
    # one satellite burns between two samples: its own advance and its catch-up run numerically
    plan = Plan(impulses=ImpulseTable.from_rows([{"sat_id": "S3", "t_ns": 7 * 3600 * NS, "dv_t_mps": 0.05,
                                                  "kind": "test", "policy": "scripted"}]))
    sim, rec, calls = _run("mean", plan, days=1.0, monkeypatch=monkeypatch)
    assert calls and min(calls) >= MEAN_MIN_GROUP
    assert rec.manoeuvres[0]["status"] == "executed"
    assert np.isfinite(sim.fleet.state_eci).all()
    t = np.array([s[0] for s in rec.samples])
    a = np.array([s[1]["mean_a_m"] for s in rec.samples])
    before, after = np.flatnonzero(t < 7 * 3600 * NS)[-1], np.flatnonzero(t > 7 * 3600 * NS)[0]
    change = a[after] - a[before]
    jump = change[3] - np.delete(change, 3).mean()  # less the common drag decay (~8 m in those 6 h)
    assert jump == pytest.approx(2 * 0.05 * np.sqrt(a[0, 3] ** 3 / EARTH.mu_m3ps2), rel=0.01)
