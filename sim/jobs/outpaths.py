"""Output paths and sizes checked before the work starts: every ``--out``, ``--rrd`` of every command, and the
size of a run's sample table.

A command that would fail to write its result only after minutes of computing calls these first; each
raises :class:`sim.core.errors.KeepsimError` (exit 2) naming the option and the path. Running as root ignores
file permissions, so the checks are about what the path *is* (a directory, a regular file, a symbolic
link, a FIFO) and whether its nearest existing ancestor is a writable directory.

Size (:func:`estimate_output`, :func:`check_output_size`): a run writes ``satellites x (ceil(duration /
sample_step_s) + 1)`` sample rows (a sample every step from 0, and one at the end) of about
:data:`SAMPLE_ROW_BYTES` each. It is refused before it starts when
that is more than :data:`MAX_SAMPLE_ROWS` rows, when twice the table (the parts and the final table coexist
until the commit) and the recording do not fit the free space of the output file system, or when the table
(about :data:`SAMPLE_ROW_MEMORY_BYTES` a row in memory: finishing the run reads it whole) exceeds the
machine's memory.
"""

from __future__ import annotations

import math
import os
import shutil
import stat
from dataclasses import dataclass
from pathlib import Path

from sim.core.errors import KeepsimError

__all__ = ["MAX_SAMPLE_ROWS", "SAMPLE_ROW_BYTES", "SAMPLE_ROW_MEMORY_BYTES", "OutputEstimate", "check_output_dir",
           "check_output_file", "check_output_size", "estimate_output"]

#: Bytes of ``samples.parquet`` per row (Snappy Parquet, 27 to 31 columns), measured on bundled scenarios run
#: for 0.05 to 0.1 years: ``walker_24_550.toml`` (deadband) 206, ``sso_microsat.toml --policy absolute`` 244,
#: ``tandem_x.toml --policy absolute`` 249 (file size / rows); rounded up.
SAMPLE_ROW_BYTES = 250
#: Bytes per sample row in memory (the pandas table that finishing the run and its summary read whole),
#: measured on the same runs (``DataFrame.memory_usage(deep=True)``: 228, 247, 257); rounded up.
SAMPLE_ROW_MEMORY_BYTES = 260
#: Most sample rows a run may plan: 2e9 rows is 500 GB of Parquet and 520 GB of memory to finish the run,
#: beyond any machine keepsim runs on (100,000 satellites sampled hourly for two years are 1.8e9 rows).
MAX_SAMPLE_ROWS = 2_000_000_000


def _nearest_existing(path: Path) -> Path:
    p = path
    while not os.path.lexists(p):
        if p.parent == p:
            break
        p = p.parent
    return p


def _check_creatable(path: Path, option: str) -> None:
    """``path`` does not exist: its nearest existing ancestor must be a writable directory."""
    anc = _nearest_existing(path.parent if path.parent != path else path)
    if not anc.is_dir():
        raise KeepsimError(f"{option} {path}: cannot write output there ({anc} is not a directory)")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise KeepsimError(f"{option} {path}: cannot write output there ({anc} is not writable)")


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """A directory to write into: an existing, writable directory (a symbolic link to one is fine) or a path
    that can be created. Returns it as a :class:`~pathlib.Path`."""
    p = Path(path)
    if str(path) == "":
        raise KeepsimError(f"{option}: give a directory, got an empty path")
    if os.path.lexists(p):
        if not p.is_dir():
            kind = "a file" if p.is_file() else "not a directory"
            raise KeepsimError(f"{option} {p}: exists and is {kind}; give a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise KeepsimError(f"{option} {p}: directory is not writable")
        return p
    _check_creatable(p, option)
    return p


def check_output_file(path: str | Path, option: str) -> Path:
    """A file to (re)write: a regular file or a path that can be created; never a directory, a FIFO, a
    device or a symbolic link (which writing by rename would replace). Returns it as a Path."""
    p = Path(path)
    if str(path) == "":
        raise KeepsimError(f"{option}: give a file name, got an empty path")
    if os.path.lexists(p):
        mode = os.lstat(p).st_mode
        if stat.S_ISLNK(mode):
            raise KeepsimError(f"{option} {p}: is a symbolic link; give the path of the file itself")
        if stat.S_ISDIR(mode):
            raise KeepsimError(f"{option} {p}: is a directory; give a file name")
        if not stat.S_ISREG(mode):
            raise KeepsimError(f"{option} {p}: is not a regular file (a FIFO, socket or device)")
        if not os.access(p.parent if str(p.parent) else Path("."), os.W_OK | os.X_OK):
            raise KeepsimError(f"{option} {p}: its directory is not writable")
        return p
    _check_creatable(p, option)
    return p


@dataclass(frozen=True)
class OutputEstimate:
    """What a run will write: ``rows`` of the sample table, its ``table_bytes`` and the ``recording_bytes`` of
    its ``.rrd`` (0 without one), before it starts."""

    n_sats: int
    duration_s: float
    sample_step_s: float
    rows: int
    table_bytes: float
    recording_bytes: float = 0.0

    def line(self) -> str:
        """One line for the run's header: satellites, span, rows and sizes."""
        rrd = f" and {_size(self.recording_bytes)} of recording" if self.recording_bytes else ""
        return (f"{self.n_sats} satellites over {self.duration_s / 86400:.1f} days sampled every "
                f"{self.sample_step_s:g} s: {self.rows:,} sample rows, about {_size(self.table_bytes)} of "
                f"samples.parquet{rrd}")


def _size(n_bytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes:.0f} B"


def estimate_output(n_sats: int, duration_s: float, sample_step_s: float, recording_bytes: float = 0.0):
    """The :class:`OutputEstimate` of a run of ``n_sats`` satellites over ``duration_s`` sampled every
    ``sample_step_s`` (s): ``n_sats * (ceil(duration_s / sample_step_s) + 1)`` rows (the engine's sample times,
    counted in its integer nanoseconds) of :data:`SAMPLE_ROW_BYTES`."""
    duration_ns, step_ns = round(duration_s * 1e9), round(sample_step_s * 1e9)
    rows = int(n_sats) * (-(-duration_ns // step_ns) + 1)
    return OutputEstimate(int(n_sats), float(duration_s), float(sample_step_s), rows, rows * SAMPLE_ROW_BYTES,
                          float(recording_bytes))


def _memory_bytes() -> float:
    """The machine's physical memory, bytes (inf where the system does not say)."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return math.inf


def check_output_size(est: OutputEstimate, out: str | Path, where: str) -> None:
    """Refuse a run whose output cannot be written or finished (module docstring); ``where`` names the input
    that sets the size (the scenario file) in the message."""
    fix = "raise [output] sample_step_s, shorten the run or split the fleet"
    if est.rows > MAX_SAMPLE_ROWS:
        raise KeepsimError(f"{where}: output.sample_step_s: {est.line()}: more than the {MAX_SAMPLE_ROWS:,} rows "
                           f"a run may write; {fix}")
    need = 2.0 * est.table_bytes + est.recording_bytes
    free = shutil.disk_usage(_nearest_existing(Path(out))).free
    if need > free:
        raise KeepsimError(f"{where}: output.sample_step_s: {est.line()}: needs about {_size(need)} while the run "
                           f"finishes, and {out} has {_size(free)} free; {fix}")
    memory = est.rows * SAMPLE_ROW_MEMORY_BYTES
    if memory > _memory_bytes():
        raise KeepsimError(f"{where}: output.sample_step_s: {est.line()}: finishing the run reads the table into "
                           f"about {_size(memory)} of memory, more than this machine's {_size(_memory_bytes())}; "
                           f"{fix}")
