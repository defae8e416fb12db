"""Output paths checked before the work starts: every ``--out``, ``--rrd`` of every command.

A command that would fail to write its result only after minutes of computing calls these first; each
raises :class:`sim.core.errors.KeepsimError` (exit 2) naming the option and the path. Running as root ignores
file permissions, so the checks are about what the path *is* (a directory, a regular file, a symbolic
link, a FIFO) and whether its nearest existing ancestor is a writable directory.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from sim.core.errors import KeepsimError

__all__ = ["check_output_dir", "check_output_file"]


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
