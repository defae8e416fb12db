"""Parquet recorder: long-format tables written as the run goes, readable after an interruption.

Rows are buffered in memory and flushed as numbered part files ``DIR/parts/<table>-<seq>.parquet``
(each written to a temporary name and renamed, so a part is either complete or absent). At the end of
the run the parts are concatenated into ``DIR/samples.parquet``, ``DIR/manoeuvres.parquet`` and
``DIR/events.parquet``. An interrupted run leaves its parts, which :func:`read_table` reads as one
table, and a checkpoint that records how many parts of each table it covers (and each part's row count
and SHA-256, :meth:`ParquetRecorder.manifest`); a resumed run deletes later parts and continues.

Finalisation is in two steps so that a run stopped in between loses nothing: :meth:`ParquetRecorder.stage_final`
writes the final tables under temporary names (``<table>.parquet.partial``) and leaves the parts alone; the
caller commits (renames) them and only then removes the parts (:func:`sim.jobs.rundir.complete_commit`).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sim.engine import STATUS_NAMES

TABLES = ("samples", "manoeuvres", "events")
#: Suffix of a final table written but not committed yet (see the module docstring).
STAGED_SUFFIX = ".partial"
_PART = re.compile(r"^(?P<table>[A-Za-z0-9_]+)-(?P<seq>\d{6})\.parquet$")
MANOEUVRE_SCHEMA = pa.schema([
    ("t_ns", pa.int64()), ("sat_id", pa.string()), ("type", pa.string()), ("kind", pa.string()),
    ("policy", pa.string()), ("status", pa.string()), ("dv_r_mps", pa.float64()), ("dv_t_mps", pa.float64()),
    ("dv_n_mps", pa.float64()), ("dv_mps", pa.float64()), ("planned_dv_r_mps", pa.float64()),
    ("planned_dv_t_mps", pa.float64()), ("planned_dv_n_mps", pa.float64()), ("duration_s", pa.float64()),
    ("mass_before_kg", pa.float64()), ("mass_after_kg", pa.float64())])
EVENT_SCHEMA = pa.schema([("t_ns", pa.int64()), ("sat_id", pa.string()), ("kind", pa.string()),
                          ("message", pa.string()), ("value", pa.float64())])


class ParquetRecorder:
    """Observe a run and write its tables under ``out_dir`` (see the module docstring)."""

    def __init__(self, out_dir: str | Path, flush_rows: int = 500_000) -> None:
        self.out_dir = Path(out_dir)
        self.parts_dir = self.out_dir / "parts"
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        self.flush_rows = flush_rows
        self._buf: dict[str, list] = {t: [] for t in TABLES}
        self._rows = 0
        self.seq = {t: 0 for t in TABLES}
        self.extra: dict[str, list] = {}  # extra tables (conjunctions, formation, ...) as lists of row dicts
        self.sample_schema: pa.Schema | None = None
        self.parts: dict[str, dict] = {}  # committed part file name -> {"rows": n, "sha256": hex}

    # -- observer interface
    def on_sample(self, t_ns: int, cols: dict) -> None:
        n = len(cols["sat_id"])
        data = {"t_ns": np.full(n, t_ns, dtype=np.int64)}
        for name, values in cols.items():
            if name == "status":
                data[name] = np.array([STATUS_NAMES[int(s)] for s in values], dtype=object)
            else:
                data[name] = np.asarray(values)
        table = pa.table({k: pa.array(v.tolist() if v.dtype == object else v) for k, v in data.items()})
        if self.sample_schema is None:
            self.sample_schema = table.schema
        self._buf["samples"].append(table)
        self._rows += n
        if self._rows >= self.flush_rows:
            self.flush()

    def on_manoeuvre(self, row: dict) -> None:
        self._buf["manoeuvres"].append(row)

    def on_event(self, row: dict) -> None:
        self._buf["events"].append(row)

    def on_row(self, table: str, row: dict) -> None:
        """A row of an extra table (its columns are whatever the rows carry, unit-suffixed)."""
        if table in TABLES:
            raise ValueError(f"table: {table!r} is a core table")
        self.extra.setdefault(table, []).append(row)
        self.seq.setdefault(table, 0)

    # -- persistence
    def _write_part(self, table_name: str, table: pa.Table) -> None:
        path = self.parts_dir / f"{table_name}-{self.seq[table_name]:06d}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(table, tmp)
        digest = _sync_and_hash(tmp)
        os.replace(tmp, path)
        self.parts[path.name] = {"rows": int(table.num_rows), "sha256": digest}
        self.seq[table_name] += 1

    def flush(self) -> None:
        """Write buffered rows as new part files."""
        if self._buf["samples"]:
            self._write_part("samples", pa.concat_tables(self._buf["samples"]))
        if self._buf["manoeuvres"]:
            self._write_part("manoeuvres", pa.Table.from_pylist(self._buf["manoeuvres"], schema=MANOEUVRE_SCHEMA))
        if self._buf["events"]:
            self._write_part("events", pa.Table.from_pylist(self._buf["events"], schema=EVENT_SCHEMA))
        for name, rows in self.extra.items():
            if rows:
                self._write_part(name, pa.Table.from_pylist(rows))
        self._buf = {t: [] for t in TABLES}
        self.extra = {name: [] for name in self.extra}
        self._rows = 0

    def committed(self) -> dict:
        return dict(self.seq)

    def manifest(self) -> dict:
        """``{part file name: {"rows": n, "sha256": hex}}`` of every committed part (for the checkpoint)."""
        return {k: dict(v) for k, v in self.parts.items()}

    def truncate_to(self, seq: dict, manifest: dict | None = None) -> None:
        """Delete parts written after a checkpoint (used on resume); ``manifest`` is the checkpoint's."""
        self.seq = {t: int(seq.get(t, 0)) for t in TABLES}
        self.seq.update({t: int(v) for t, v in seq.items() if t not in TABLES})
        for path in self.parts_dir.glob("*.parquet"):
            m = _PART.match(path.name)
            if m and int(m["seq"]) >= self.seq.get(m["table"], 0):
                path.unlink()
        for path in self.parts_dir.glob("*.tmp"):
            path.unlink()
        self.parts = {k: dict(v) for k, v in (manifest or {}).items()
                      if (m := _PART.match(k)) and int(m["seq"]) < self.seq.get(m["table"], 0)}
        self._buf = {t: [] for t in TABLES}
        self._rows = 0

    def _committed_parts(self, name: str) -> list[Path]:
        return [self.parts_dir / f"{name}-{k:06d}.parquet" for k in range(self.seq.get(name, 0))]

    def stage_final(self) -> dict[str, tuple[Path, Path]]:
        """Write the final tables under temporary names; ``{table: (staged path, final path)}``.

        Buffered rows must have been flushed (a checkpoint does it). The parts stay; nothing final is
        replaced yet.
        """
        self.flush()
        out = {}
        extra = sorted(set(self.seq) - set(TABLES))
        for name in list(TABLES) + extra:
            parts = self._committed_parts(name)
            if parts:
                table = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="permissive")
            elif name not in TABLES:
                continue
            else:
                schema = {"manoeuvres": MANOEUVRE_SCHEMA, "events": EVENT_SCHEMA}.get(name, self.sample_schema)
                table = (schema or pa.schema([("t_ns", pa.int64()), ("sat_id", pa.string())])).empty_table()
            path = self.out_dir / f"{name}.parquet"
            staged = path.with_name(path.name + STAGED_SUFFIX)
            pq.write_table(table, staged)
            _sync_and_hash(staged)
            out[name] = (staged, path)
        return out


def _sync_and_hash(path: Path) -> str:
    """fsync a file just written and return its SHA-256 (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
        os.fsync(fh.fileno())
    return h.hexdigest()


def read_table(out_dir: str | Path, name: str):
    """A run's table as a pandas DataFrame, whether the run finished (one file) or not (parts)."""
    import pandas as pd

    out_dir = Path(out_dir)
    path = out_dir / f"{name}.parquet"
    if path.exists():
        return pd.read_parquet(path)
    parts = sorted((out_dir / "parts").glob(f"{name}-*.parquet"))
    if not parts:
        return pd.DataFrame()
    return pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default").to_pandas()
