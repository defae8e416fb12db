"""The engine's one state object: saved and restored whole by the checkpoint; the narrow context of tasks."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sim.core.errors import KeepsimError
from sim.core.time import NS_PER_S as NS
from sim.engine import (
    CHECKPOINT_NAME,
    FORMAT_VERSION,
    EngineConfig,
    EngineContext,
    EngineState,
    Fault,
    ImpulseTable,
    Plan,
    Simulation,
    load_checkpoint,
    restore_simulation,
    save_checkpoint,
)
from sim.engine.checkpoint import _LOAD, _SAVE
from sim.forces.atmosphere import ExponentialAtmosphere
from sim.kernels.mean_elements import cartesian_to_mean
from sim.propagation.fleet import ForceModel
from tests.engine.test_engine import DAY_NS, EARTH, Recorder, ScriptedPolicy, make_fleet, simulate

ATM = ExponentialAtmosphere(6.967e-13, 500e3, 63822.0)  # Vallado table 8-4, 500 km band


def _plan():
    return Plan(impulses=ImpulseTable.from_rows([
        {"sat_id": "S0", "t_ns": 5 * 3600 * NS, "dv_t_mps": 0.02, "kind": "k", "policy": "p"},
        {"sat_id": "S1", "t_ns": 20 * 3600 * NS, "dv_t_mps": -0.01, "kind": "k", "policy": "p"}]))


class _Stateful(ScriptedPolicy):
    """The scripted policy with its one flag as checkpointed state."""

    def get_state(self) -> dict:
        return {"done": self.done}

    def set_state(self, state: dict) -> None:
        self.done = state["done"]


def _sim(recorder):
    config = EngineConfig(epoch=np.datetime64("2026-01-01T00:00:00", "ns"), duration_ns=DAY_NS,
                          sample_step_ns=3600 * NS, check_interval_ns=6 * 3600 * NS, magnitude_sigma_frac=0.01,
                          nav_position_sigma_m=5.0)
    return Simulation(make_fleet([550.0, 560.0]), ForceModel(EARTH, ATM), _Stateful(_plan()), config,
                      recorders=[recorder], seed=3, mean_elements=lambda s: cartesian_to_mean(s, EARTH))


def test_every_state_field_has_a_codec():
    for fd in dataclasses.fields(EngineState):
        assert fd.metadata["codec"] in _SAVE and fd.metadata["codec"] in _LOAD, fd.name


def test_a_restored_state_runs_on_to_the_uninterrupted_tables(tmp_path):
    whole = Recorder()
    a = _sim(whole)
    a.schedule_initial()
    a.run()
    first, second = Recorder(), Recorder()
    b = _sim(first)
    b.schedule_initial()
    b.run(until_ns=10 * 3600 * NS)
    save_checkpoint(b, tmp_path, {}, "fp")
    c = _sim(second)
    arrays, meta = load_checkpoint(tmp_path)
    restore_simulation(c, arrays, meta)
    assert c.t_ns == b.t_ns and c.n_samples == b.n_samples and c.policy.done
    c.run()
    assert len(whole.manoeuvres) == 2 and first.manoeuvres + second.manoeuvres == whole.manoeuvres
    samples = first.samples + second.samples
    assert [t for t, _ in samples] == [t for t, _ in whole.samples]
    for (_, got), (_, want) in zip(samples, whole.samples, strict=True):
        for key in ("x_m", "vx_mps", "mass_kg", "mean_a_m", "drag_dv_mps"):
            assert np.array_equal(got[key], want[key]), key


def test_an_old_format_checkpoint_is_refused_with_advice(tmp_path):
    meta = {"format": 2, "fingerprint": "0" * 64, "t_ns": 0, "n_samples": 0, "recorder_seq": {}, "parts": {},
            "extra": {}}
    np.savez(tmp_path / CHECKPOINT_NAME, meta_json=np.array(json.dumps(meta)))
    with pytest.raises(KeepsimError, match=f"checkpoint format 2 is not {FORMAT_VERSION}") as err:
        load_checkpoint(tmp_path)
    assert str(tmp_path / CHECKPOINT_NAME) in str(err.value) and "--overwrite" in str(err.value)


class _Task:
    """Logs what it is given and commits one impulse through it."""

    name = "probe"
    interval_ns = 0
    first_ns = 3600 * NS

    def __init__(self):
        self.seen = []

    def run(self, context, t_ns):
        self.seen.append((type(context), context.t_ns, t_ns, len(context.pending())))
        view = context.view()
        assert not view.state_eci.flags.writeable
        context.emit(view.ids[0], "probe", "looked")
        context.commit(Plan(impulses=ImpulseTable.from_rows([{"sat_id": view.ids[0], "t_ns": t_ns + 60 * NS,
                                                              "dv_t_mps": 0.01, "kind": "probe", "policy": "t"}])))


def test_a_task_gets_the_narrow_context_and_commits_through_it():
    task = _Task()
    rec = Recorder()
    config = EngineConfig(epoch=np.datetime64("2026-01-01T00:00:00", "ns"), duration_ns=2 * 3600 * NS,
                          check_interval_ns=0)
    sim = Simulation(make_fleet([550.0]), ForceModel(EARTH, None), ScriptedPolicy(Plan()), config, recorders=[rec],
                     tasks=[task])
    sim.schedule_initial()
    sim.run()
    assert task.seen == [(EngineContext, 3600 * NS, 3600 * NS, 1)]  # queued: the end (the sample due now is out)
    assert [(e["t_ns"], e["kind"]) for e in rec.events if e["kind"] == "probe"] == [(3600 * NS, "probe")]
    assert [(m["t_ns"], m["status"]) for m in rec.manoeuvres] == [(3660 * NS, "executed")]


def test_one_outage_check_for_the_engine_and_the_policies():
    """A burn is refused exactly where :meth:`Fault.is_outage_at` (what the formation policy reads) says."""
    fault = Fault("thruster_outage", "S0", 3600 * NS, 3 * 3600 * NS)
    times = [600 * NS, 3600 * NS, 7200 * NS, 3 * 3600 * NS]
    plan = Plan(impulses=ImpulseTable.from_rows([{"sat_id": "S0", "t_ns": t, "dv_t_mps": 0.01, "kind": "k",
                                                  "policy": "p"} for t in times]))
    _sim, rec = simulate(make_fleet([550.0]), ScriptedPolicy(plan), 4 * 3600 / 86400, faults=(fault,))
    refused = [m["status"] == "refused_thruster_outage" for m in rec.manoeuvres]
    assert refused == [fault.is_outage_at(t) for t in times] == [False, True, True, False]
