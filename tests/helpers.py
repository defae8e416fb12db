"""Helpers the test modules share: the repository root, ``keepsim`` in a child process, a run stopped partway,
the snapshot of a directory that must not change.

A child process imports ``sim`` from this tree (the repository first on ``PYTHONPATH``, whatever the caller's
environment) and never inherits the fault hook ``KEEPSIM_FAULT_AT`` of the test that starts it (a hook left set
by the test would kill the child at a step it did not ask for).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim.jobs.run import RunInterrupted, run

ROOT = Path(__file__).resolve().parents[1]
#: The published probability-of-collision cases (``tests/reference/pc_cases.json``; sources beside it).
PC_CASES = json.loads((ROOT / "tests" / "reference" / "pc_cases.json").read_text())["cases"]


def root_pythonpath() -> str:
    """``PYTHONPATH`` with the repository first, then the inherited entries (if any)."""
    return os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))


def cli_argv(*args: str) -> list[str]:
    """The command line of ``keepsim <args>`` run by this interpreter."""
    return [sys.executable, "-m", "sim.jobs.cli", *args]


def cli_env(fault_at: str | None = None) -> dict[str, str]:
    """The environment of a ``keepsim`` child: this tree on ``PYTHONPATH``; ``KEEPSIM_FAULT_AT`` set to
    ``fault_at`` (``<step>:<n>[:term]``, :class:`sim.jobs.rundir.Faults`) or removed."""
    env = {**os.environ, "PYTHONPATH": root_pythonpath()}
    env.pop("KEEPSIM_FAULT_AT", None)
    if fault_at:
        env["KEEPSIM_FAULT_AT"] = fault_at
    return env


def run_cli_child(args: list[str], fault_at: str | None = None, timeout_s: float = 300.0
                  ) -> subprocess.CompletedProcess:
    """``keepsim <args>`` in a child process (in the repository, output captured as text) until it ends."""
    return subprocess.run(cli_argv(*args), cwd=ROOT, env=cli_env(fault_at), capture_output=True, text=True,
                          timeout=timeout_s)


def interrupt_run(scenario: Path, out: Path, samples: int, **options) -> Path:
    """Run ``scenario`` into ``out`` and stop it after ``samples`` samples (:class:`RunInterrupted`), leaving the
    directory a kill at a checkpoint leaves; ``options`` go to :func:`sim.jobs.run.run`. The run directory."""
    with pytest.raises(RunInterrupted):
        run(scenario, out, stop_after_samples=samples, progress=False, **options)
    return out


def tree_snapshot(directory: Path) -> list[tuple[str, int]]:
    """The name and modification time (ns) of everything under ``directory``, sorted: equal before and after a
    command that must leave the directory alone."""
    return sorted((p.name, p.stat().st_mtime_ns) for p in directory.rglob("*"))
