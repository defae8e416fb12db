"""The run directory's lifecycle (:mod:`sim.jobs.rundir`): a run killed at any step, finalisation included, resumes to
the tables of an uninterrupted run (or is refused clearly, never exit 0 with rows missing); the directory is
claimed, locked and checked; damaged run state is an error naming the file; output paths are checked before the
work starts; deeply nested documents are clean errors.

Kill points are deterministic: the fault hook ``KEEPSIM_FAULT_AT=<step>:<n>`` (:class:`sim.jobs.rundir.Faults`) ends
the process with ``os._exit`` at the ``n``-th pass of a named step. Most trials run in-process with the exit
replaced by an exception (the files on disk are what a kill leaves: nothing is written on the way out); a few
run in a child process with the real ``os._exit`` and a real SIGTERM.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

import sim.jobs.finalize
import sim.jobs.run
import sim.jobs.rundir
from sim.jobs.cli import main
from sim.record.parquet import read_table
from tests.helpers import interrupt_run, run_cli_child, tree_snapshot
from tests.scenarios import write_small_scenario

TABLES = ("samples", "manoeuvres", "events")
N_SAMPLES = 2 * (int(0.25 * 86400 / 300) + 1)  # two satellites, one row each per sample
#: Every kill point: parts flushed before the first checkpoint, checkpoints (one per 24 samples; the 4th is the
#: final one, after the last sample) and each step of the finalisation (1-4 before the commit record, 5-9 after).
KILL_POINTS = ("flush:1", "checkpoint:1", "flush:3", "checkpoint:3", "checkpoint:4",
               *(f"finalize:{k}" for k in range(1, 10)))


class Killed(BaseException):
    """The in-process stand-in of ``os._exit``: not an ``Exception``, so nothing in keepsim catches it."""


def _kill(step, n):
    raise Killed(f"{step}:{n}")


@pytest.fixture()
def scn(small_scenario_file) -> Path:
    return small_scenario_file(name="lifecycle")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run with a recording: its tables and summary."""
    base = tmp_path_factory.mktemp("ref")
    write_small_scenario(base / "scn.toml", name="lifecycle")
    assert main(["run", str(base / "scn.toml"), "--out", str(base / "run"), "--rrd", str(base / "run.rrd")]) == 0
    return base / "run"


def same_run(out: Path, reference: Path) -> None:
    """Tables identical to the reference run's, the summary too (but its wall time), nothing left over."""
    for name in TABLES:
        pd.testing.assert_frame_equal(pd.read_parquet(out / f"{name}.parquet"),
                                      pd.read_parquet(reference / f"{name}.parquet"))
    assert len(pd.read_parquet(out / "samples.parquet")) == N_SAMPLES
    got, want = (json.loads((d / "summary.json").read_text()) for d in (out, reference))
    got.pop("wall_time_s"), want.pop("wall_time_s")
    assert got == want
    left = sorted(p.name for p in out.iterdir())
    assert left == [".keepsim-run", ".keepsim.lock", "events.parquet", "manoeuvres.parquet", "run.json",
                    "samples.parquet", "scenario.toml", "summary.json"], left


# -- kills at every step ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("point", KILL_POINTS)
def test_a_kill_at_any_step_resumes_to_identical_tables(tmp_path, scn, reference, point, monkeypatch, capsys):
    monkeypatch.setattr(sim.jobs.rundir, "hard_exit", _kill)
    monkeypatch.setenv("KEEPSIM_FAULT_AT", point)
    out, rrd = tmp_path / "run", tmp_path / "run.rrd"
    with pytest.raises(Killed):
        main(["run", str(scn), "--out", str(out), "--rrd", str(rrd)])
    monkeypatch.delenv("KEEPSIM_FAULT_AT")
    assert not (out / "summary.json").exists() or (out / "finalize.json").exists()  # never looks finished
    assert main(["run", "--resume", str(out)]) == 0, capsys.readouterr().err
    same_run(out, reference)
    assert rrd.is_file() and not list(tmp_path.glob("*.partial"))


def test_a_kill_while_resuming_a_kill_still_resumes(tmp_path, scn, reference, monkeypatch):
    monkeypatch.setattr(sim.jobs.rundir, "hard_exit", _kill)
    out = tmp_path / "run"
    for argv, point in (([str(scn), "--out", str(out)], "checkpoint:2"), (["--resume", str(out)], "finalize:3"),
                        (["--resume", str(out)], "finalize:6")):
        monkeypatch.setenv("KEEPSIM_FAULT_AT", point)
        with pytest.raises(Killed):
            main(["run", *argv])
    monkeypatch.delenv("KEEPSIM_FAULT_AT")
    assert main(["run", "--resume", str(out)]) == 0
    for name in TABLES:
        pd.testing.assert_frame_equal(read_table(out, name), read_table(reference, name))


def test_a_real_exit_and_a_real_sigterm_during_finalisation(tmp_path, scn, reference):
    # os._exit after the commit record and the first rename: the resume completes the commit
    out = tmp_path / "exit"
    proc = run_cli_child(["run", str(scn), "--out", str(out)], "finalize:6")
    assert proc.returncode == sim.jobs.rundir.FAULT_EXIT, proc.stderr
    assert (out / "finalize.json").exists()
    assert main(["run", "--resume", str(out)]) == 0
    same_run(out, reference)
    # SIGTERM while the tables are staged (before the commit point): a clean stop, exit 143, resumable
    out = tmp_path / "term"
    proc = run_cli_child(["run", str(scn), "--out", str(out)], "finalize:3:term")
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.strip().endswith(f"keepsim run --resume {out}"), proc.stderr
    assert not (out / "summary.json").exists() and (out / "checkpoint.npz").exists()
    assert main(["run", "--resume", str(out)]) == 0
    same_run(out, reference)


def test_sigterm_after_the_commit_point_finishes_the_run(tmp_path, scn, reference, monkeypatch):
    monkeypatch.setenv("KEEPSIM_FAULT_AT", "finalize:5:term")  # SIGTERM to this process, handled by the run
    out = tmp_path / "run"
    assert main(["run", str(scn), "--out", str(out)]) == 0
    same_run(out, reference)


# -- the directory: marker, overwrite, lock ---------------------------------------------------------------------
def test_a_directory_that_is_not_a_run_is_left_alone(tmp_path, scn, capsys):
    out = tmp_path / "mine"
    (out / "parts").mkdir(parents=True)
    (out / "parts" / "thesis-000001.parquet").write_text("my data")
    (out / "summary.json").write_text('{"mine": true}')
    assert main(["run", str(scn), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out}: exists, is not empty and is not a keepsim run directory" in err and "--overwrite" in err
    assert sorted(p.name for p in out.rglob("*")) == ["parts", "summary.json", "thesis-000001.parquet"]
    assert (out / "summary.json").read_text() == '{"mine": true}'
    (out / "notes.txt").write_text("keep me")
    assert main(["run", str(scn), "--out", str(out), "--overwrite"]) == 0
    assert (out / "notes.txt").read_text() == "keep me" and (out / ".keepsim-run").is_file()


def test_an_unfinished_run_is_not_started_over_without_overwrite(tmp_path, scn, capsys):
    out = interrupt_run(scn, tmp_path / "run", 48)
    assert main(["run", str(scn), "--out", str(out)]) == 2
    assert "holds an unfinished run" in capsys.readouterr().err
    assert main(["run", str(scn), "--out", str(out), "--overwrite"]) == 0


def test_a_second_process_is_locked_out(tmp_path, scn, capsys):
    out = interrupt_run(scn, tmp_path / "run", 24)
    before = tree_snapshot(out)
    fd = os.open(out / ".keepsim.lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running keepsim holds it
        for argv in (["run", "--resume", str(out)], ["run", str(scn), "--out", str(out), "--overwrite"]):
            assert main(argv) == 2
            assert "another keepsim process is using this run directory" in capsys.readouterr().err
    finally:
        os.close(fd)
    assert tree_snapshot(out) == before
    assert main(["run", "--resume", str(out)]) == 0


# -- --resume: what it refuses, a finished run ---------------------------------------------------------------------
@pytest.mark.parametrize("extra, word", [(["--years", "1"], "--years"), (["--policy", "none"], "--policy"),
                                         (["--seed", "3"], "--seed"), (["--out", "x"], "--out"),
                                         (["SCN"], "SCENARIO"), (["--overwrite"], "--overwrite")])
def test_resume_refuses_what_cannot_apply(tmp_path, scn, extra, word, capsys):
    out = interrupt_run(scn, tmp_path / "run", 24)
    before = tree_snapshot(out)
    argv = ["run", *[str(scn) if a == "SCN" else a for a in extra], "--resume", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("keepsim run: --resume: ") and word in err, err
    assert tree_snapshot(out) == before


def test_resuming_a_finished_run_says_so_and_changes_nothing(tmp_path, scn, capsys):
    out = tmp_path / "run"
    assert main(["run", str(scn), "--out", str(out)]) == 0
    capsys.readouterr()
    before = tree_snapshot(out)
    assert main(["run", "--resume", str(out)]) == 0
    captured = capsys.readouterr()
    assert f"keepsim run: {out}: this run has already finished; nothing changed" in captured.err
    assert "lifecycle  policy=deadband" in captured.out
    assert tree_snapshot(out) == before
    assert not (out / "parts").exists()


# -- damaged run state: clear errors naming the file, checked before anything is simulated ----------------------
@pytest.fixture()
def interrupted(tmp_path, scn):
    return interrupt_run(scn, tmp_path / "run", 72)


def _no_simulation(monkeypatch, why: str = "the damaged directory must be refused before anything is simulated"):
    def fail(*a, **k):
        raise AssertionError(why)

    monkeypatch.setattr(sim.jobs.run, "make_simulation", fail)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize("damage, file, words", [
    (lambda out: (out / "parts" / "samples-000001.parquet").unlink(), "parts/samples-000001.parquet",
     "table part missing"),
    (lambda out: _truncate(out / "parts" / "samples-000002.parquet"), "parts/samples-000002.parquet",
     "checksum mismatch"),
    (lambda out: (out / "parts" / "manoeuvres-000000.parquet").write_bytes(b"PAR1 not really"),
     "parts/manoeuvres-000000.parquet", "checksum mismatch"),
    (lambda out: _truncate(out / "checkpoint.npz"), "checkpoint.npz", "truncated or corrupt checkpoint"),
    (lambda out: (out / "checkpoint.npz").write_bytes(os.urandom(3000)), "checkpoint.npz", "corrupt checkpoint"),
    (lambda out: (out / "checkpoint.npz").write_bytes(b""), "checkpoint.npz", "corrupt checkpoint"),
    (lambda out: np.savez(out / "checkpoint.npz", meta_json=np.array([{"a": 1}], dtype=object)), "checkpoint.npz",
     "corrupt checkpoint"),
    (lambda out: np.savez(out / "checkpoint.npz", x=np.zeros(3)), "checkpoint.npz", "not a keepsim checkpoint"),
    (lambda out: np.savez(out / "checkpoint.npz", meta_json=np.array('{"format": 2}')), "checkpoint.npz",
     "field 'fingerprint' missing"),
    (lambda out: (out / "run.json").write_text('{"policy": "deadband", '), "run.json", "not valid JSON (line 1"),
    (lambda out: (out / "run.json").write_text("[" * 100_000), "run.json", "not valid JSON"),
    (lambda out: (out / "run.json").write_text('{"policy": 3, "seed": 5}'), "run.json", "policy: missing or not"),
])
def test_damaged_run_state_is_refused_naming_the_file(interrupted, damage, file, words, monkeypatch, capsys):
    damage(interrupted)
    _no_simulation(monkeypatch)
    assert main(["run", "--resume", str(interrupted)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.split("\n")) == 1 and "internal error" not in err, err
    assert f"{interrupted / file}" in err and words in err, err
    assert "BadZipFile" not in err and "pickle" not in err and "Traceback" not in err


def test_a_changed_scenario_is_refused(interrupted, capsys):
    path = interrupted / "scenario.toml"
    path.write_text(path.read_text().replace("drag_area_m2 = 10.0", "drag_area_m2 = 11.0"))
    assert main(["run", "--resume", str(interrupted)]) == 2
    assert "checkpoint belongs to a different scenario" in capsys.readouterr().err


def test_parts_beyond_the_checkpoint_are_dropped_and_rewritten(interrupted, reference):
    extra = interrupted / "parts" / "samples-000099.parquet"
    extra.write_bytes(b"written after the checkpoint, then killed")
    (interrupted / "checkpoint.npz.tmp.npz").write_bytes(b"PK half a checkpoint")  # killed while saving one
    (interrupted / "parts" / "events-000007.tmp").write_bytes(b"half a part")
    assert main(["run", "--resume", str(interrupted)]) == 0
    same_run(interrupted, reference)


# -- output paths, checked before the work starts ----------------------------------------------------------------
def _refused_before_work(argv, monkeypatch, capsys, *words):
    _no_simulation(monkeypatch, "output paths must be checked before the work starts")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.split("\n")) == 1 and "internal error" not in err, err
    for w in words:
        assert w in err, err
    return err


def test_rrd_paths_are_checked_before_the_run(tmp_path, scn, monkeypatch, capsys):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    out = str(tmp_path / "run")
    _refused_before_work(["run", str(scn), "--out", out, "--rrd", str(tmp_path / "adir")], monkeypatch, capsys,
                         f"--rrd {tmp_path / 'adir'}: is a directory")
    _refused_before_work(["run", str(scn), "--out", out, "--rrd", str(tmp_path / "afile" / "x.rrd")], monkeypatch,
                         capsys, "--rrd", "afile is not a directory")
    os.mkfifo(tmp_path / "fifo")
    _refused_before_work(["run", str(scn), "--out", out, "--rrd", str(tmp_path / "fifo")], monkeypatch, capsys,
                         "is not a regular file")
    _refused_before_work(["run", str(scn), "--out", str(tmp_path / "afile")], monkeypatch, capsys,
                         f"--out {tmp_path / 'afile'}: exists and is a file")
    assert not (tmp_path / "run").exists()


def test_spawn_without_a_viewer_is_a_clear_error(tmp_path, scn, monkeypatch, capsys):
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setattr(sys, "executable", str(tmp_path / "bin" / "python"))
    _refused_before_work(["run", str(scn), "--out", str(tmp_path / "run"), "--spawn"], monkeypatch, capsys,
                         "--spawn: no Rerun viewer found")


def test_replay_screen_compare_and_propagate_outputs(tmp_path, scn, reference, capsys):
    (tmp_path / "afile").write_text("")
    (tmp_path / "adir").mkdir()
    assert main(["replay", str(reference), "--rrd", str(tmp_path / "adir")]) == 2
    assert "--rrd" in capsys.readouterr().err
    assert main(["replay", str(reference), "--rrd", str(tmp_path / "afile" / "x.rrd")]) == 2
    assert "afile is not a directory" in capsys.readouterr().err
    assert main(["screen", str(scn), "--days", "0.1", "--out", str(tmp_path / "afile")]) == 2
    assert f"--out {tmp_path / 'afile'}: exists and is a file" in capsys.readouterr().err
    assert main(["compare", str(scn), "--policies", "none", "--out", str(tmp_path / "afile" / "c")]) == 2
    assert "afile is not a directory" in capsys.readouterr().err
    target = tmp_path / "target.csv"
    target.write_text("precious")
    (tmp_path / "link.csv").symlink_to(target)
    os.mkfifo(tmp_path / "fifo.csv")
    for name, words in (("link.csv", "is a symbolic link"), ("fifo.csv", "is not a regular file")):
        assert main(["propagate", str(tmp_path / "in.json"), "--out", str(tmp_path / name)]) == 2
        assert words in capsys.readouterr().err
    assert target.read_text() == "precious" and (tmp_path / "link.csv").is_symlink()


# -- deeply nested documents ----------------------------------------------------------------------------------------
def test_deeply_nested_documents_are_clean_errors(tmp_path, capsys):
    deep_json = '{"duration_s": ' + "[" * 50_000 + "]" * 50_000 + "}"
    (tmp_path / "in.json").write_text(deep_json)
    assert main(["propagate", str(tmp_path / "in.json"), "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("keepsim propagate: in.json:1: invalid JSON: nested deeper than 100 levels"), err
    (tmp_path / "case.json").write_text(deep_json)
    assert main(["pc", str(tmp_path / "case.json")]) == 2
    assert "not valid JSON (nested deeper than 100 levels" in capsys.readouterr().err
    deep_toml = '[scenario]\nname = "x"\n\nvalue = ' + "[" * 50_000 + "]" * 50_000 + "\n"
    (tmp_path / "deep.toml").write_text(deep_toml)
    assert main(["run", str(tmp_path / "deep.toml"), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"keepsim run: {tmp_path / 'deep.toml'}:4: toml: nested deeper than 100 levels"), err
    assert main(["screen", str(tmp_path / "deep.toml"), "--days", "1", "--out", str(tmp_path / "s")]) == 2
    assert ":4: toml: nested deeper" in capsys.readouterr().err
    (tmp_path / "case.toml").write_text(deep_toml)
    assert main(["revisit", str(tmp_path / "case.toml"), "--out", str(tmp_path / "rv")]) == 2
    assert "case.toml:4: TOML syntax: nested deeper" in capsys.readouterr().err


@pytest.mark.parametrize("days", ["inf", "1e9", "nan", "0"])
def test_screen_days_are_bounded(tmp_path, scn, days, capsys):
    assert main(["screen", str(scn), "--days", days, "--out", str(tmp_path / "s")]) == 2
    assert "--days: must be > 0 and <= 3652.5 days" in capsys.readouterr().err


def test_summary_json_is_strict_json(tmp_path, scn, monkeypatch):
    real = sim.jobs.finalize.summarise
    monkeypatch.setattr(sim.jobs.finalize, "summarise", lambda *a: {**real(*a), "undefined": float("nan"),
                                                           "numpy": np.float64(1.5), "far": [np.inf]})
    summary = sim.jobs.run.run(scn, tmp_path / "run", progress=False)

    def no_constants(name):
        raise AssertionError(f"summary.json holds {name}, which is not JSON")

    doc = json.loads((tmp_path / "run" / "summary.json").read_text(), parse_constant=no_constants)
    assert doc["undefined"] is None and doc["numpy"] == 1.5 and doc["far"] == [None] and summary == doc


# -- the extra products of [output] formats follow the lifecycle ------------------------------------------------
def _with_products(scn: Path) -> Path:
    scn.write_text(scn.read_text() + 'formats = ["rerun", "oem"]\n')
    return scn


@pytest.mark.parametrize("point", ["finalize:2", "finalize:4", "finalize:6", "finalize:8"])
def test_a_kill_while_finishing_resumes_with_every_product(tmp_path, scn, reference, point, monkeypatch):
    """Killed before the commit point (the recording and OEM files staged or not) or after it: the resume
    finishes with the reference tables, DIR/<name>.rrd and DIR/oem/<id>.oem, and nothing staged left over."""
    monkeypatch.setattr(sim.jobs.rundir, "hard_exit", _kill)
    monkeypatch.setenv("KEEPSIM_FAULT_AT", point)
    out = tmp_path / "run"
    with pytest.raises(Killed):
        main(["run", str(_with_products(scn)), "--out", str(out)])
    monkeypatch.delenv("KEEPSIM_FAULT_AT")
    assert main(["run", "--resume", str(out)]) == 0
    for name in TABLES:
        pd.testing.assert_frame_equal(pd.read_parquet(out / f"{name}.parquet"),
                                      pd.read_parquet(reference / f"{name}.parquet"))
    assert (out / "lifecycle.rrd").is_file() and len(list((out / "oem").glob("*.oem"))) == 2
    assert not list(out.rglob("*.partial")) and not (out / "finalize.json").exists()


def test_a_new_run_removes_the_previous_runs_oem_files(tmp_path, scn):
    out = tmp_path / "run"
    assert main(["run", str(_with_products(scn)), "--out", str(out)]) == 0
    (out / "oem" / "GONE-S01.oem").write_text("a satellite of an older run")
    scn.write_text(scn.read_text().replace('formats = ["rerun", "oem"]', 'formats = ["oem"]'))
    assert main(["run", str(scn), "--out", str(out)]) == 0
    assert sorted(p.name for p in (out / "oem").iterdir()) == ["P1-S01.oem", "P2-S01.oem"]


# -- the output size: printed before the run, refused beyond its bounds -------------------------------------------
def test_the_run_prints_its_output_estimate_first(tmp_path, scn, capsys):
    out = tmp_path / "run"
    assert main(["run", str(scn), "--out", str(out)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    rows = int(re.fullmatch(r"lifecycle: 2 satellites over 0\.2 days sampled every 300 s: ([\d,]+) sample rows, "
                            r"about [\d.]+ kB of samples\.parquet", first).group(1).replace(",", ""))
    assert rows == N_SAMPLES == len(pd.read_parquet(out / "samples.parquet"))


@pytest.mark.parametrize("patch, words", [
    (None, ("more than the 2,000,000,000 rows a run may write",)),
    ("disk", ("has 1 MB free",)),
    ("memory", ("more than this machine's 1 MB",)),
])
def test_an_output_too_large_is_refused_before_the_run(tmp_path, small_scenario_file, patch, words, monkeypatch,
                                                        capsys):
    """One sample a second for 100 years is 6.3e9 rows (1.6 TB); the free space and the memory are bounds too."""
    import shutil

    import sim.jobs.outpaths

    if patch is None:
        scn = small_scenario_file(duration_days=36525.0, sample_step_s=1.0)
    else:
        scn = small_scenario_file(duration_days=30.0)
    if patch == "disk":
        monkeypatch.setattr(shutil, "disk_usage", lambda p: SimpleNamespace(free=10**6))
    if patch == "memory":
        monkeypatch.setattr(sim.jobs.outpaths, "_memory_bytes", lambda: 1e6)
    err = _refused_before_work(["run", str(scn), "--out", str(tmp_path / "run")], monkeypatch, capsys,
                               f"{scn}: output.sample_step_s: 2 satellites over", "sample rows", *words)
    assert "raise [output] sample_step_s" in err
    assert not (tmp_path / "run").exists()


def test_product_paths_are_checked_before_the_run(tmp_path, scn, monkeypatch, capsys):
    """DIR/<name>.rrd of formats = ["rerun"] and DIR/oem/ of ["oem"]: refused before anything is simulated."""
    out = tmp_path / "run"
    (out / "lifecycle.rrd").mkdir(parents=True)
    (out / ".keepsim-run").write_text("{}")
    _refused_before_work(["run", str(_with_products(scn)), "--out", str(out)], monkeypatch, capsys,
                         f"{scn}: output.formats = ['rerun']: {out / 'lifecycle.rrd'}: is a directory")
    (out / "lifecycle.rrd").rmdir()
    (out / "oem").write_text("a file where the OEM directory goes")
    _refused_before_work(["run", str(scn), "--out", str(out)], monkeypatch, capsys,
                         f"{scn}: output.formats = ['oem']: {out / 'oem'}: exists and is a file")
