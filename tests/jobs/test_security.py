"""Nothing runs that the user did not ask for, nothing listens beyond the machine, nothing leaks from files:
plugin policies only with ``--allow-plugin`` (never from a run directory), the Rerun viewer and the Dask cluster on
the loopback interface, no line of an import file echoed in an error, and satellite ids that cannot write CCSDS
header lines of their own."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sim.core.errors import KeepsimError
from sim.jobs.cli import main
from tests.helpers import interrupt_run
from tests.scenarios import import_scenario_head, small_scenario

PLUGIN = '''
from pathlib import Path

Path({sentinel!r}).write_text("imported")  # importing a plugin runs its code


class Quiet:
    name = "quiet"

    def __init__(self, config, context):
        self.config = config

    def check(self, view):
        from sim.engine.manoeuvres import Plan

        return Plan()
'''


@pytest.fixture()
def plugin(tmp_path, monkeypatch):
    """A plugin module ``evil_plugin:Quiet`` on sys.path that leaves a file when imported; its path."""
    sentinel = tmp_path / "IMPORTED"
    (tmp_path / "evil_plugin.py").write_text(textwrap.dedent(PLUGIN.format(sentinel=str(sentinel))))
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("evil_plugin", None)
    yield sentinel
    sys.modules.pop("evil_plugin", None)


def scenario_text(kind="deadband", extra="") -> str:
    """0.4 days of the small scenario under policy ``kind`` (deadband at its defaults), the default force model,
    sampled every 10 min; ``extra``: more ``[policy.<name>]`` sub-tables."""
    return small_scenario(name="security", duration_days=0.4, exponential_atmosphere=False, policy=kind,
                          max_decay_km=None, policy_tables=extra, sample_step_s=600.0)


def scenario(tmp_path, kind="deadband", extra="") -> Path:
    path = tmp_path / f"scn_{abs(hash((kind, extra)))}.toml"
    path.write_text(scenario_text(kind, extra))
    return path


# -- plugins ----------------------------------------------------------------------------------------------------
def test_a_plugin_sub_table_is_not_imported_when_another_policy_runs(tmp_path, plugin):
    from sim.jobs.run import load_run_scenario

    path = scenario(tmp_path, extra='\n[policy."evil_plugin:Quiet"]\nanything = 1\n')
    load_run_scenario(path)
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    assert not plugin.exists()


def test_a_plugin_runs_only_with_allow_plugin(tmp_path, plugin, capsys):
    path = scenario(tmp_path, kind="evil_plugin:Quiet")
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: policy.kind: 'evil_plugin:Quiet' is a plugin policy" in err and "--allow-plugin" in err
    assert not plugin.exists() and not (tmp_path / "run").exists()
    assert main(["run", str(scenario(tmp_path)), "--policy", "evil_plugin:Quiet", "--out", str(tmp_path / "r")]) == 2
    assert "--policy: 'evil_plugin:Quiet' is a plugin policy" in capsys.readouterr().err
    assert not plugin.exists()
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--allow-plugin"]) == 0
    assert plugin.exists()


def test_compare_runs_a_plugin_only_with_allow_plugin(tmp_path, plugin, capsys):
    path = scenario(tmp_path)
    argv = ["compare", str(path), "--policies", "deadband,evil_plugin:Quiet", "--workers", "1"]
    assert main(argv + ["--out", str(tmp_path / "cmp")]) == 2
    assert "--allow-plugin" in capsys.readouterr().err
    assert not plugin.exists() and not (tmp_path / "cmp" / "deadband").exists()  # refused before any run
    assert main(argv + ["--out", str(tmp_path / "cmp2"), "--allow-plugin"]) == 0
    assert plugin.exists() and (tmp_path / "cmp2" / "comparison.csv").exists()


def test_resume_never_imports_a_plugin_named_in_the_run_directory(tmp_path, plugin, capsys):
    out = interrupt_run(scenario(tmp_path), tmp_path / "run", 24)
    opts = json.loads((out / "run.json").read_text())
    opts["policy"] = "evil_plugin:Quiet"  # a tampered run directory
    (out / "run.json").write_text(json.dumps(opts))
    assert main(["run", "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'run.json'}: policy: 'evil_plugin:Quiet' is a plugin policy" in err
    assert not plugin.exists()


def test_a_plugin_run_resumes_only_with_allow_plugin_again(tmp_path, plugin, capsys):
    out = interrupt_run(scenario(tmp_path, kind="evil_plugin:Quiet"), tmp_path / "run", 24, allow_plugin=True)
    plugin.unlink()
    sys.modules.pop("evil_plugin", None)
    assert main(["run", "--resume", str(out)]) == 2
    assert "--allow-plugin" in capsys.readouterr().err and not plugin.exists()
    assert main(["run", "--resume", str(out), "--allow-plugin"]) == 0
    assert plugin.exists()


# -- [[imports]] errors quote a token at most ----------------------------------------------------------------------
def import_scenario(file: str) -> str:
    return import_scenario_head("2006-06-26T00:00:00Z") + f'\n[[imports]]\nfile = "{file}"\n'


@pytest.mark.parametrize("name, text, secret", [
    ("key.txt", "API_KEY=hunter2-very-secret-token\nsecond line\n", "hunter2"),
    ("hostname", "vm-secret\n", "vm-secret"),
    ("short", "vm\n", "'vm'"),
    ("s.oem", "CCSDS_OEM_VERS = 2.0\nSECRET_LINE value here\n", "SECRET_LINE"),
])
def test_an_import_error_does_not_echo_the_file(tmp_path, capsys, name, text, secret):
    (tmp_path / name).write_text(text)
    path = tmp_path / "imp.toml"
    path.write_text(import_scenario(name))
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "imports[0].file: " in err and secret not in err, err


def test_an_import_error_still_names_the_offending_token(tmp_path, capsys):
    (tmp_path / "t.tle").write_text("ISS (ZARYA)\n1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  "
                                    "2927\ngarbage secret line\n")
    path = tmp_path / "imp.toml"
    path.write_text(import_scenario("t.tle"))
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "t.tle:3: TLE line 2 line number (column 1): expected '2 ', got 'ga'" in capsys.readouterr().err


# -- satellite ids -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sat_id, words", [("A\nCENTER_NAME = MARS", "must be printable text"),
                                           ("tab\there", "must be printable text"),
                                           ("x" * 65, "must be at most 64 characters, got 65")])
def test_satellite_ids_are_checked_at_input(tmp_path, sat_id, words):
    from sim.core.errors import ScenarioError
    from sim.jobs.run import load_run_scenario

    extra = f"\n[[satellites]]\nid = {json.dumps(sat_id)}\na_km = 6778.0\ne = 0.001\ni_deg = 53.0\nraan_deg = 0.0\n" \
            "argp_deg = 0.0\nmean_anomaly_deg = 0.0\n"
    path = tmp_path / "ids.toml"
    path.write_text(scenario_text("none") + extra)
    with pytest.raises(ScenarioError) as err:
        load_run_scenario(path)
    assert any(": satellites[0].id: " in m and words in m for m in err.value.messages), err.value.messages
    assert "\nCENTER_NAME" not in str(err.value)


def test_kvn_values_are_escaped_on_output(tmp_path):
    from sim.io.ccsds import OemSegment, parse_oem, write_oem

    t = np.array([0, 60_000_000_000], dtype=np.int64)
    r = np.array([[7e6, 0.0, 0.0], [7e6, 4.5e5, 0.0]])
    v = np.array([[0.0, 7.5e3, 0.0], [0.0, 7.5e3, 0.0]])
    ep = np.datetime64("2026-01-01T00:00:00", "ns")
    write_oem(tmp_path / "x.oem", [OemSegment("A\nCENTER_NAME = MARS", "2026-001A", ep, t, r, v)], creation_date=ep)
    lines = (tmp_path / "x.oem").read_text().splitlines()
    assert [ln.split("=")[1].strip() for ln in lines if ln.startswith("CENTER_NAME")] == ["EARTH"]
    assert parse_oem((tmp_path / "x.oem").read_text(), "x.oem").segments[0].object_name == \
        "A\\x0aCENTER_NAME = MARS"


# -- network: the viewer and the Dask cluster on the loopback interface ---------------------------------------------
def test_the_spawned_viewer_binds_to_loopback_unless_asked(monkeypatch):
    import subprocess

    import sim.record.rerun.recorder as rrec

    calls, up = [], iter([False, True, False, True])

    class FakePopen:
        def __init__(self, argv, **kw):
            calls.append(argv)

        def poll(self):
            return None

    monkeypatch.setattr(subprocess, "Popen", FakePopen)
    monkeypatch.setattr(rrec, "_listening", lambda host, port: next(up))
    assert rrec.spawn_viewer("/x/rerun") == "rerun+http://127.0.0.1:9876/proxy"
    assert calls[0][:5] == ["/x/rerun", "--port", "9876", "--bind", "127.0.0.1"]
    rrec.spawn_viewer("/x/rerun", bind="0.0.0.0")
    assert calls[1][3:5] == ["--bind", "0.0.0.0"]
    with pytest.raises(KeepsimError, match="--spawn-bind: not an IP address"):
        rrec.spawn_viewer("/x/rerun", bind="everywhere")


def test_run_spawn_uses_the_loopback_viewer(tmp_path, monkeypatch):
    import rerun as rr

    import sim.record.rerun as rerun_face
    import sim.record.rerun.recorder as rrec

    seen = {}

    def fake_spawn(executable=None, bind="127.0.0.1", port=9876):
        seen.update(executable=executable, bind=bind)
        return "rerun+http://127.0.0.1:1/proxy"

    monkeypatch.setattr(rrec, "spawn_viewer", fake_spawn)
    monkeypatch.setattr(rerun_face, "find_viewer", lambda: "/x/rerun")  # run.py calls it through the face
    monkeypatch.setattr(rr.RecordingStream, "spawn", lambda *a, **k: pytest.fail("rr.spawn binds 0.0.0.0"))
    monkeypatch.setattr(rr, "GrpcSink", lambda url=None: rr.FileSink(str(tmp_path / "live.rrd")))
    assert main(["run", str(scenario(tmp_path, kind="none")), "--out", str(tmp_path / "run"), "--spawn"]) == 0
    assert seen == {"executable": "/x/rerun", "bind": "127.0.0.1"}


def test_the_dask_cluster_has_no_dashboard_and_listens_on_loopback():
    import urllib.error
    import urllib.request

    from sim.jobs.sweep.job import dask_client

    with dask_client(workers=1) as client:
        scheduler = client.cluster.scheduler
        assert scheduler.address.startswith("tcp://127.0.0.1:")
        http = scheduler.services.get("dashboard")
        ports = [s.getsockname() for s in http._sockets.values()] if http is not None else []
        assert ports and all(host == "127.0.0.1" and port != 8787 for host, port, *_ in ports), ports
        for host, port, *_ in ports:
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(f"http://{host}:{port}/status", timeout=10)
            assert err.value.code == 404


def test_sweep_runs_a_plugin_only_with_allow_plugin(tmp_path, plugin, capsys):
    """``keepsim sweep`` refuses a plugin policy before any work unless ``--allow-plugin``; a task given the
    permission runs it (in-process here, as a Dask worker would)."""
    from sim.jobs.sweep.job import plan_sweep, run_task

    path = scenario(tmp_path)
    argv = ["sweep", str(path), "--samples", "1", "--policies", "deadband,evil_plugin:Quiet", "--out",
            str(tmp_path / "sw")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--policies: 'evil_plugin:Quiet' is a plugin policy" in err and "--allow-plugin" in err
    assert not plugin.exists() and not (tmp_path / "sw").exists()  # refused before anything ran or was written
    task = next(t for t in plan_sweep(path, 1, policies="deadband,evil_plugin:Quiet").tasks if ":" in t.policy)
    with pytest.raises(KeepsimError, match="--allow-plugin"):
        run_task(task)
    assert not plugin.exists()
    row = run_task(task, allow_plugin=True)
    assert plugin.exists() and row["policy"] == "evil_plugin:Quiet"
