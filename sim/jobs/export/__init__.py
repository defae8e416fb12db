"""``keepsim export``: a finished (or interrupted) run directory as CCSDS OEM and OPM files and a manoeuvre CSV.

:mod:`.job` reads the run's tables and writes the files (:func:`export_run`; the command line
:func:`export_main`; the CSV columns :data:`CSV_COLUMNS`, the file names
:func:`safe_file_stem`; a run's OEM segments :func:`oem_segments`); :mod:`.oem` cuts the ephemeris into coast
arcs that a reader can interpolate within a stated tolerance. Import from here
(``from sim.jobs.export import export_run``; a run's ``[output] formats = ["oem"]`` uses :func:`oem_files`
and :func:`oem_step_problem`), never from the modules: this face is the family's only entry
(``tests/test_architecture.py``).
"""

from __future__ import annotations

from sim.jobs.export.job import (
    CSV_COLUMNS,
    export_main,
    export_run,
    oem_files,
    oem_segments,
    oem_step_problem,
    safe_file_stem,
)

__all__ = [
    "CSV_COLUMNS",
    "export_main",
    "export_run",
    "oem_files",
    "oem_segments",
    "oem_step_problem",
    "safe_file_stem",
]
