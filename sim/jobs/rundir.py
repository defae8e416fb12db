"""The run directory's lifecycle: claim, lock, fault points, and the atomic commit of the results.

A run directory (see :mod:`sim.jobs.run`) holds a marker file ``.keepsim-run``; ``keepsim run --out`` refuses a
non-empty directory without one unless ``--overwrite``. While a process works in it, it holds an exclusive
``flock`` on ``DIR/.keepsim.lock``; a second process is refused. Its states, in order:

=====================================  ===================================================================
files present                          ``--resume`` does
=====================================  ===================================================================
run.json, no checkpoint, no summary    starts again from the beginning (stopped before its first checkpoint)
checkpoint.npz (+ parts)               verifies the parts, restores, continues (or only finalises if the
                                       checkpoint is the final one) and finalises
finalize.json (the commit record)      completes the commit: renames the staged results, removes the parts,
                                       the checkpoint and the record
summary.json, no checkpoint            nothing: says the run has finished
=====================================  ===================================================================

Results are staged under ``<name>.partial`` and only the commit record makes them final, so an
interruption at any point either resumes to the tables of an uninterrupted run or is refused clearly.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

from sim.core.errors import KeepsimError
from sim.engine import CHECKPOINT_NAME
from sim.record.parquet import STAGED_SUFFIX

#: Marker of a keepsim run directory.
MARKER_NAME = ".keepsim-run"
#: Lock file (an exclusive ``flock`` while a process works in the directory).
LOCK_NAME = ".keepsim.lock"
#: Commit record of the finalisation (present only between the commit point and its completion).
COMMIT_NAME = "finalize.json"
#: Directory of the OEM files of ``[output] formats = ["oem"]``, inside the run directory.
OEM_DIR = "oem"
#: Exit code of a process ended by the fault-injection hook (:class:`Faults`).
FAULT_EXIT = 86
RUN_FILES = ("samples.parquet", "manoeuvres.parquet", "events.parquet", "summary.json", "formation.parquet",
             "conjunctions.parquet", CHECKPOINT_NAME)


class RunInterrupted(KeepsimError):
    """The run stopped before its end (SIGTERM or a requested stop); the directory is resumable."""


def prepare_dir(out: Path, overwrite: bool) -> None:
    """Make ``out`` ready for a fresh run (the caller holds its lock): refuse an unfinished run unless
    ``overwrite``, then remove the files of a previous run (only keepsim's own: the OEM files of ``oem/`` only
    in a keepsim run directory, so that a satellite the new run does not have leaves no ephemeris behind)."""
    if not overwrite and ((out / CHECKPOINT_NAME).exists() or (out / COMMIT_NAME).exists()):
        raise KeepsimError(f"{out}: holds an unfinished run; continue it with --resume {out}, "
                           "or pass --overwrite to start again, or choose another --out")
    oem = out / OEM_DIR
    if is_run_dir(out) and oem.is_dir():
        for path in list(oem.glob("*.oem")) + list(oem.glob("*.oem" + STAGED_SUFFIX)):
            path.unlink()
    for name in RUN_FILES + (COMMIT_NAME, "run.json", "scenario.toml"):
        (out / name).unlink(missing_ok=True)
    clean_temporaries(out)
    for path in out.glob("*" + STAGED_SUFFIX):
        path.unlink()
    parts = out / "parts"
    if parts.is_dir():
        for p in list(parts.glob("*.parquet")) + list(parts.glob("*.tmp")):
            p.unlink()


def clean_temporaries(out: Path) -> None:
    """Remove what a process killed while writing leaves: temporary files of the checkpoint and of keepsim's
    own small files (never needed: each is renamed into place only when complete)."""
    names = [CHECKPOINT_NAME + ".tmp.npz"] + [n + ".tmp" for n in (MARKER_NAME, "run.json", "scenario.toml",
                                                                    COMMIT_NAME, "summary.json")]
    for name in names:
        (out / name).unlink(missing_ok=True)


def is_run_dir(out: Path) -> bool:
    """A keepsim run directory: its marker file (or, from older versions, ``run.json`` + ``scenario.toml``)."""
    return (out / MARKER_NAME).is_file() or ((out / "run.json").is_file() and (out / "scenario.toml").is_file())


def claim_dir(out: Path, overwrite: bool) -> None:
    """Create ``out``, or accept it if it is empty or a keepsim run (or ``overwrite``); before any lock."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise KeepsimError(f"{out}: cannot create the output directory ({exc.strerror or exc})") from None
    if overwrite or is_run_dir(out):
        return
    if any(out.iterdir()):
        raise KeepsimError(f"{out}: exists, is not empty and is not a keepsim run directory (no {MARKER_NAME}); "
                           "choose a new or empty --out, or pass --overwrite to write into it anyway "
                           "(keepsim's own file names are replaced, other files are kept)")


class DirLock:
    """An exclusive ``flock`` on ``DIR/.keepsim.lock`` for the life of a run (released on close or exit)."""

    def __init__(self, out: Path) -> None:
        import fcntl

        self.path = out / LOCK_NAME
        try:
            self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise KeepsimError(f"{out}: cannot create the lock file {LOCK_NAME} ({exc.strerror or exc})") from None
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            raise KeepsimError(f"{out}: another keepsim process is using this run directory (it holds "
                               f"{self.path}); wait for it to end or choose another --out") from None

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor releases the flock
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Faults:
    """The fault-injection hook of the tests: ``KEEPSIM_FAULT_AT=step:n[:term]`` (several joined by ``,``).

    At the ``n``-th time the run passes the named step (``flush``: parts written, checkpoint not yet;
    ``checkpoint``: a checkpoint saved; ``finalize``: finalisation step ``n``, see
    :func:`sim.jobs.finalize.finalize_run`) the process ends at once with ``os._exit(FAULT_EXIT)`` (as a kill
    would: nothing flushed, no handler run), or with ``:term`` sends itself SIGTERM and carries on. Unset, the
    hook does nothing.
    """

    def __init__(self, spec: str | None) -> None:
        self.at: dict[str, list[tuple[int, str]]] = {}
        self.count: dict[str, int] = {}
        for item in (spec or "").split(","):
            bits = item.strip().split(":")
            if len(bits) >= 2 and bits[1].isdigit():
                self.at.setdefault(bits[0], []).append((int(bits[1]), bits[2] if len(bits) > 2 else "exit"))

    def __call__(self, step: str, n: int | None = None) -> None:
        if step not in self.at:
            return
        if n is None:
            n = self.count[step] = self.count.get(step, 0) + 1
        for when, how in self.at[step]:
            if when == n:
                if how == "term":
                    os.kill(os.getpid(), signal.SIGTERM)
                else:
                    hard_exit(step, n)


def hard_exit(step: str, n: int) -> None:
    """End the process at once, as a kill would (the fault hook's action; tests may replace it)."""
    os._exit(FAULT_EXIT)


def read_run_json(out: Path) -> dict:
    """``DIR/run.json``, checked; a damaged file is an error naming it and the field."""
    path = out / "run.json"
    try:
        opts = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, RecursionError):
        raise KeepsimError(f"{path}: not valid JSON; the run directory is damaged") from None
    except json.JSONDecodeError as exc:
        raise KeepsimError(f"{path}: not valid JSON (line {exc.lineno} column {exc.colno}); the run directory "
                           "is damaged") from None
    except OSError as exc:
        raise KeepsimError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not isinstance(opts, dict):
        raise KeepsimError(f"{path}: expected a JSON object; the run directory is damaged")
    if not isinstance(opts.get("policy"), str):
        raise KeepsimError(f"{path}: policy: missing or not a string; the run directory is damaged")
    if isinstance(opts.get("seed"), bool) or not isinstance(opts.get("seed"), int):
        raise KeepsimError(f"{path}: seed: missing or not an integer; the run directory is damaged")
    if opts.get("rrd") is not None and not isinstance(opts["rrd"], str):
        raise KeepsimError(f"{path}: rrd: not a string; the run directory is damaged")
    return opts


def complete_commit(out: Path, faults=None) -> dict:
    """Carry out a commit record: rename the staged files into place (idempotent), remove the parts and the
    checkpoint, then the record. Returns the run's summary."""
    faults = faults or (lambda *a: None)
    path = out / COMMIT_NAME
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        renames = [(out / a, out / b) for a, b in doc["renames"]]  # relative to out, or absolute
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        raise KeepsimError(f"{path}: damaged commit record; the run directory cannot be finished") from None
    for k, (src, dst) in enumerate(renames):
        if src.exists():
            os.replace(src, dst)
        elif not dst.exists():
            raise KeepsimError(f"{src}: staged result missing and {dst} not written; the run directory is "
                               "damaged")
        if k == 0:
            faults("finalize", 6)
    faults("finalize", 7)
    parts = out / "parts"
    if parts.is_dir():
        for p in list(parts.glob("*.parquet")) + list(parts.glob("*.tmp")):
            p.unlink()
        try:
            parts.rmdir()
        except OSError:
            pass
    faults("finalize", 8)
    (out / CHECKPOINT_NAME).unlink(missing_ok=True)
    faults("finalize", 9)
    path.unlink()
    fsync_dir(out)
    return json.loads((out / "summary.json").read_text(encoding="utf-8"))


def fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_text(path: Path, text: str, replace: bool = True) -> None:
    """Write ``text`` to ``path`` through a temporary file, fsynced (``replace=False``: straight to ``path``,
    for files that are themselves staged)."""
    tmp = path.with_name(path.name + ".tmp") if replace else path
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    if replace:
        os.replace(tmp, path)


def commit_record(out: Path, staged: list[tuple[Path, Path]]) -> Path:
    """Write the commit record of ``staged`` ``(staged path, final path)`` pairs (the commit point)."""
    def rel(p: Path) -> str:
        try:
            return str(p.resolve().relative_to(out.resolve()))
        except ValueError:
            return str(p.resolve())

    path = out / COMMIT_NAME
    write_text(path, json.dumps({"renames": [[rel(a), rel(b)] for a, b in staged]}, indent=1))
    fsync_dir(out)
    return path
