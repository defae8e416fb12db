"""sim.jobs.export."""

from __future__ import annotations

from sim.jobs.export.job import (
    CSV_COLUMNS,
    add_export_arguments,
    export_main,
    export_run,
    oem_segments,
    safe_file_stem,
)

__all__ = [
    "CSV_COLUMNS",
    "add_export_arguments",
    "export_main",
    "export_run",
    "oem_segments",
    "safe_file_stem",
]
