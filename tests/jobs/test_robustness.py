"""Robustness of ``keepsim run`` and ``keepsim propagate`` against their environment: an output path that cannot
be created, a disk that fills up midway, and SIGTERM. Each must stop with one clear line (exit 2, or 143 for
SIGTERM) and leave nothing half-written: the tables written so far stay readable and an interrupted run resumes.

Running as root ignores file permissions, so an unwritable directory is a path whose parent is a file, and a
full disk is ``pyarrow.parquet.write_table`` / ``os.replace`` raising ``OSError(28, "No space left on device")``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from sim.core.constants import EarthModel
from sim.jobs.cli import main
from sim.kernels.elements import keplerian_to_cartesian
from sim.record.parquet import read_table
from tests.helpers import ROOT, cli_argv, cli_env
from tests.scenarios import write_small_scenario

ENOSPC = 28


def scenario(tmp_path, days=0.5) -> Path:
    return write_small_scenario(tmp_path / "scn.toml", name="robust", duration_days=days)


def propagate_input(tmp_path) -> Path:
    earth = EarthModel()
    x = keplerian_to_cartesian(np.array([earth.re_m + 700e3, 0.001, 1.7, 0.0, 0.0, 0.0]), earth.mu_m3ps2)
    doc = {"epoch_utc": "2024-01-01T00:00:00Z", "duration_s": 600.0, "output_step_s": 60.0,
           "force_model": {"mu_m3ps2": earth.mu_m3ps2, "re_m": earth.re_m, "j2": earth.j2,
                           "earth_rotation_radps": earth.rotation_radps, "earth_shape": "sphere", "drag": None},
           "satellites": [{"id": "A", "r_eci_m": x[:3].tolist(), "v_eci_mps": x[3:].tolist()}]}
    path = tmp_path / "in.json"
    path.write_text(json.dumps(doc))
    return path


def one_line(capsys, command: str) -> str:
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 1, err
    assert err[0].startswith(f"keepsim {command}: ") and "internal error" not in err[0], err[0]
    return err[0]


def no_space(*args, **kwargs):
    raise OSError(ENOSPC, "No space left on device")


# -- unwritable output ------------------------------------------------------------------------------------
def test_propagate_into_a_path_under_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    rc = main(["propagate", str(propagate_input(tmp_path)), "--out", str(tmp_path / "file" / "out.csv")])
    assert rc == 2 and "cannot write output" in one_line(capsys, "propagate")


def test_propagate_on_a_full_disk_leaves_no_partial_csv(tmp_path, capsys, monkeypatch):
    import pyarrow.csv as pacsv

    real = pacsv.write_csv

    def half_then_full(table, sink, **kw):  # some rows reach the file, then the disk is full
        real(table.slice(0, 3), sink, **kw)
        raise OSError(ENOSPC, "No space left on device")

    monkeypatch.setattr(pacsv, "write_csv", half_then_full)
    out = tmp_path / "out.csv"
    rc = main(["propagate", str(propagate_input(tmp_path)), "--out", str(out)])
    assert rc == 2 and "No space left on device" in one_line(capsys, "propagate")
    assert not out.exists() and list(tmp_path.glob("out.csv*")) == []


def test_run_into_a_path_under_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    rc = main(["run", str(scenario(tmp_path)), "--out", str(tmp_path / "file" / "run")])
    line = one_line(capsys, "run")
    assert rc == 2 and "file/run" in line


# -- full disk during a run ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("ref")
    assert main(["run", str(scenario(base)), "--out", str(base / "run")]) == 0
    return base / "run"


def test_full_disk_mid_run_stops_cleanly_and_resumes(tmp_path, capsys, monkeypatch, reference_run):
    real = pq.write_table
    calls = {"n": 0}

    def fills_up(table, where, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:  # a part file half written, then the disk is full
            Path(where).write_bytes(b"PAR1 truncated")
            raise OSError(ENOSPC, "No space left on device")
        return real(table, where, *args, **kwargs)

    monkeypatch.setattr(pq, "write_table", fills_up)
    out = tmp_path / "run"
    rc = main(["run", str(scenario(tmp_path)), "--out", str(out)])
    line = one_line(capsys, "run")
    assert rc == 2 and "No space left on device" in line and "--resume" in line
    part = read_table(out, "samples")  # what was written before stays readable
    assert len(part) > 0 and set(part["sat_id"]) == {"P1-S01", "P2-S01"}
    assert not (out / "summary.json").exists() and (out / "checkpoint.npz").exists()
    monkeypatch.setattr(pq, "write_table", real)  # space freed
    assert main(["run", "--resume", str(out)]) == 0
    done, ref = read_table(out, "samples"), read_table(reference_run, "samples")
    pd.testing.assert_frame_equal(done.reset_index(drop=True), ref.reset_index(drop=True))
    assert not (out / "checkpoint.npz").exists() and not list(out.glob("**/*.tmp"))


def test_failing_rename_keeps_the_committed_parts_readable(tmp_path, capsys, monkeypatch):
    real = os.replace
    calls = {"n": 0}

    def rename_fails(src, dst):
        calls["n"] += 1
        if str(dst).endswith(".parquet") and calls["n"] >= 5:
            raise OSError(ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", rename_fails)
    out = tmp_path / "run"
    rc = main(["run", str(scenario(tmp_path)), "--out", str(out)])
    assert rc == 2 and "No space left on device" in one_line(capsys, "run")
    for name in ("samples", "manoeuvres", "events"):
        read_table(out, name)  # every committed part is a complete Parquet file
    for p in (out / "parts").glob("*.parquet"):
        pq.read_metadata(p)


# -- SIGTERM -------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_sigterm_flushes_and_leaves_a_resumable_directory(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(cli_argv("run", str(scenario(tmp_path, days=1.5)), "--out", str(out)), cwd=ROOT,
                            env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60.0
    while not (out / "checkpoint.npz").exists():  # the handler is installed before the first checkpoint
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no checkpoint within 60 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip().endswith(f"continue with: keepsim run --resume {out}"), err
    assert (out / "checkpoint.npz").exists() and not (out / "summary.json").exists()
    partial = read_table(out, "samples")
    assert len(partial) > 0
    assert main(["run", "--resume", str(out)]) == 0
    samples = read_table(out, "samples")
    n_expected = int(1.5 * 86400 / 300) + 1
    assert len(samples) == 2 * n_expected and samples["t_ns"].is_monotonic_increasing
    assert (out / "summary.json").exists() and not (out / "checkpoint.npz").exists()
