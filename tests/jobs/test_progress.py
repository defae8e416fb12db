"""The long commands' progress display: drawn on a terminal (tested under a pseudo-terminal), silent
elsewhere; and the run summary table prints only the columns the policy fills, with units.

Every long command (run, compare, sweep, screen, revisit) is run on a tiny input twice: under a pseudo-terminal,
where its bar must be drawn from 0 % with an unknown ETA to 100 % with an elapsed time and an ETA; and with
stdout and stderr piped, where no bar, no ETA and no carriage return may appear.
"""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import struct
import subprocess
import sys
import termios
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.helpers import ROOT, cli_argv, cli_env
from tests.scenarios import write_small_scenario

SCENARIO = ROOT / "constellations" / "scenarios" / "walker_24_550.toml"
#: A run of about 0.4 simulated days: a few seconds of wall time.
YEARS = "0.001"
#: The fastest bundled revisit case (about 2.5 s for its seven plans).
REVISIT_CASE = ROOT / "constellations" / "scenarios" / "revisit_leo400_i52_south.toml"


def _under_pty(argv: list[str], timeout_s: float = 90.0) -> tuple[int, str]:
    """Run ``argv`` with stdout and stderr on a pseudo-terminal; its exit code and everything it drew."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))     # a 120 x 30 terminal
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, cwd=ROOT,
                            env={**cli_env(), "COLUMNS": "120"})
    os.close(slave)
    out = bytearray()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:                      # the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(timeout=10), out.decode(errors="replace")


_BAR = """
import sys, time
from sim.jobs.progress import Progress
with Progress(4, "demo bar", unit="runs") as bar:
    for k in range(4):
        bar.set_postfix(f"step {k}")
        bar.update(1)
        time.sleep(0.05)
    bar.write("a message above the bar")
print("done", file=sys.stderr)
"""


def test_bar_is_drawn_on_a_terminal_with_eta():
    code, text = _under_pty([sys.executable, "-c", _BAR])
    assert code == 0, text
    assert "demo bar" in text and "ETA" in text and "4/4 runs" in text and "100%" in text
    assert "a message above the bar" in text and "done" in text


def test_bar_is_silent_off_a_terminal():
    proc = subprocess.run([sys.executable, "-c", _BAR], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 0
    assert proc.stderr == "a message above the bar\ndone\n"           # no bar, no stray carriage returns


@pytest.fixture(scope="module")
def pty_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "walker"
    return _under_pty(cli_argv("run", str(SCENARIO), "--years", YEARS, "--out", str(out)))


def test_run_shows_simulated_days_and_eta_on_a_terminal(pty_run):
    code, text = pty_run
    assert code == 0, text
    assert "keepsim run:" in text and "d simulated" in text and "ETA" in text and "alive 24/24" in text


def test_run_table_prints_only_what_the_policy_tracks(pty_run):
    """The deadband policy tracks no along-track deviation: no such column, units in the header."""
    _, text = pty_run
    header = next(line for line in text.splitlines() if line.startswith("satellite"))
    assert "along-track" not in header and "max|dAT|" not in header
    for unit in ("dv (m/s)", "drag dv (m/s)", "propellant (kg)"):
        assert unit in header


def test_run_is_quiet_in_a_pipe(tmp_path):
    proc = subprocess.run(cli_argv("run", str(SCENARIO), "--years", YEARS, "--out", str(tmp_path / "w")),
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "ETA" not in proc.stderr and "\r" not in proc.stderr


def test_summary_lines_keep_a_tracked_column():
    from sim.jobs.report import summary_lines

    summary = {"scenario": "s", "policy": "absolute", "seed": 1, "duration_days": 1.0, "wall_time_s": 0.5,
               "totals": {"dv_total_mps": 0.2, "dv_per_sat_per_year_mps": 36.5, "n_manoeuvres": 2},
               "satellites": [{"id": "A", "dv_total_mps": 0.1, "drag_dv_mps": 0.1, "n_manoeuvres": 1,
                               "propellant_used_kg": 0.01, "max_abs_dev_along_track_m": 812.4,
                               "time_in_box_fraction": None, "reentered": False}]}
    lines = summary_lines(summary)
    assert "max |along-track| (m)" in lines[1] and "time in box" not in lines[1]      # no satellite has one
    assert lines[2].split()[-1] == "812"


# -- compare, sweep, screen and revisit on tiny inputs ---------------------------------------------------------
#: ``keepsim sweep`` of 2 samples on a Dask scheduler and one worker thread inside the same process (no worker
#: process to start, no port off the loopback interface); argv: the scenario, the output directory.
_SWEEP_IN_PROCESS = """
import logging, sys
from distributed import LocalCluster
from sim.jobs.cli import main
scenario, out = sys.argv[1:]
loopback = "127.0.0.1:0"  # the HTTP servers on random loopback ports (the scheduler's would take port 8787)
with LocalCluster(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None,
                  scheduler_kwargs={"dashboard_address": loopback}, worker_dashboard_address=loopback,
                  silence_logs=logging.ERROR) as cluster:
    code = main(["sweep", scenario, "--samples", "2", "--policies", "deadband", "--out", out,
                 "--scheduler", cluster.scheduler_address])
sys.exit(code)
"""


@dataclass(frozen=True)
class LongCommand:
    """A long command on a tiny input: its bar's description, what the finished bar counts, the file it writes,
    and its command line given the two-satellite scenario of a few hours and an output directory."""

    desc: str
    done: str
    product: str
    argv: Callable[[Path, Path], list[str]]


LONG_COMMANDS = {
    "compare": LongCommand("keepsim compare", "2/2 runs", "comparison.csv", lambda scn, out: cli_argv(
        "compare", str(scn), "--policies", "deadband,absolute", "--workers", "1", "--out", str(out))),
    "sweep": LongCommand("keepsim sweep", "2/2 runs", "runs.parquet",
                         lambda scn, out: [sys.executable, "-c", _SWEEP_IN_PROCESS, str(scn), str(out)]),
    "screen": LongCommand("keepsim screen", "0.25/0.25 d screened", "conjunctions.parquet", lambda scn, out: cli_argv(
        "screen", str(scn), "--days", "0.25", "--out", str(out))),
    "revisit": LongCommand("keepsim revisit", "7/7 plans", "revisit.json", lambda scn, out: cli_argv(
        "revisit", str(REVISIT_CASE), "--out", str(out))),
}


@pytest.fixture(scope="module")
def tiny_scenario(tmp_path_factory) -> Path:
    """The two-satellite deadband scenario of 0.25 simulated days (:func:`tests.scenarios.small_scenario`)."""
    return write_small_scenario(tmp_path_factory.mktemp("tiny") / "tiny.toml")


def bar_frames(text: str, desc: str) -> list[str]:
    """The successive drawings of the bar ``desc`` in what a terminal received (tqdm redraws after a CR)."""
    return [frame for frame in re.split(r"[\r\n]+", text) if frame.startswith(desc + ":")]


@pytest.mark.parametrize("name", sorted(LONG_COMMANDS))
def test_long_command_draws_its_bar_with_eta_on_a_terminal(name, tiny_scenario, tmp_path):
    command = LONG_COMMANDS[name]
    code, text = _under_pty(command.argv(tiny_scenario, tmp_path / name))
    assert code == 0, text
    frames = bar_frames(text, command.desc)
    assert frames, text
    assert re.search(r":   0%\|.*\[00:00 elapsed, ETA \?\]", frames[0]), frames[0]
    finished = rf": 100%\|█+\| {re.escape(command.done)} \[\d\d:\d\d elapsed, ETA \d\d:\d\d\]"
    assert re.search(finished, frames[-1]), frames[-1]
    assert (tmp_path / name / command.product).is_file()


@pytest.mark.parametrize("name", sorted(LONG_COMMANDS))
def test_long_command_is_quiet_in_a_pipe(name, tiny_scenario, tmp_path):
    command = LONG_COMMANDS[name]
    proc = subprocess.run(command.argv(tiny_scenario, tmp_path / name), capture_output=True, text=True, cwd=ROOT,
                          env=cli_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    for stream in (proc.stdout, proc.stderr):
        assert command.desc + ":" not in stream and "ETA" not in stream and "\r" not in stream and "█" not in stream
    assert (tmp_path / name / command.product).is_file()
