"""The long commands' progress display: drawn on a terminal (tested under a pseudo-terminal), silent
elsewhere; and the run summary table prints only the columns the policy fills, with units."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import time

import pytest

from tests.helpers import ROOT, cli_argv

SCENARIO = ROOT / "constellations" / "scenarios" / "walker_24_550.toml"
#: A run of about 0.4 simulated days: a few seconds of wall time.
YEARS = "0.001"


def _under_pty(argv: list[str], timeout_s: float = 90.0) -> tuple[int, str]:
    """Run ``argv`` with stdout and stderr on a pseudo-terminal; its exit code and everything it drew."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))     # a 120 x 30 terminal
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, cwd=ROOT,
                            env={**os.environ, "COLUMNS": "120"})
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
