"""The table of a sweep: one row per run, written as one Parquet part per run, and its summary.

Row columns (fixed schema :func:`row_schema`; ``param.<KEY>`` columns follow, one per ``--vary`` key,
in the key's unit):

=============================  ==============================================================================
``key``                        ``<sample:06d>-<policy>``, the order of the final table
``sample``, ``policy``         sample index, policy kind
``seed``                       scenario seed of the run (the same for every policy of a sample)
``fidelity``                   propagation fidelity of the run (``numerical`` or ``mean``)
``duration_days``, ``n_sats``  simulated span, satellites in the fleet
``dv_total_mps``               dv of the whole fleet
``dv_per_sat_per_year_mps``    fleet mean: dv_total / n_sats / years
``dv_sat_p50_mps`` ...         P50, P90, P99 and max over satellites of each satellite's dv
``sat_dv_mps``                 list: dv of each satellite (fleet order)
``drag_dv_mps``                along-track drag impulse of the fleet (the physical floor of drag make-up)
``propellant_used_kg``         propellant of the fleet
``n_manoeuvres``, ``n_executed``, ``n_refused``   manoeuvre counts
``n_reentered``                satellites re-entered
``n_propellant_exhausted``     satellites that ran out of propellant (then drifted freely)
``n_sats_out_of_box``          satellites that left a box of the policy after acquiring it (or never
                               acquired it)
``min_time_in_box_fraction``   smallest fraction of samples in the box after acquisition (NaN: no boxes)
``max_abs_dev_along_track_m``  largest along-track deviation after acquisition over satellites
``n_conjunctions``             rows of the run's conjunctions table (0 without screening)
``wall_time_s``                wall time of the run (the one column that differs between identical runs)
=============================  ==============================================================================
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sim.core.constants import JULIAN_YEAR_S

PERCENTILES = (50, 90, 99)
#: Columns that vary between two executions of the same run.
NONDETERMINISTIC = ("wall_time_s",)


def row_schema(param_types: dict[str, str]):
    """The pyarrow schema of the runs table; ``param_types`` maps ``param.<KEY>`` to float/int/bool/str."""
    import pyarrow as pa

    f64, i64 = pa.float64(), pa.int64()
    cols = [("key", pa.string()), ("sample", i64), ("policy", pa.string()), ("seed", i64),
            ("fidelity", pa.string()), ("duration_days", f64), ("n_sats", i64), ("dv_total_mps", f64),
            ("dv_per_sat_per_year_mps", f64)]
    cols += [(f"dv_sat_p{p}_mps", f64) for p in PERCENTILES] + [("dv_sat_max_mps", f64)]
    cols += [("sat_dv_mps", pa.list_(f64)), ("drag_dv_mps", f64), ("propellant_used_kg", f64),
             ("n_manoeuvres", i64), ("n_executed", i64), ("n_refused", i64), ("n_reentered", i64),
             ("n_propellant_exhausted", i64), ("n_sats_out_of_box", i64), ("min_time_in_box_fraction", f64),
             ("max_abs_dev_along_track_m", f64), ("n_conjunctions", i64), ("wall_time_s", f64)]
    types = {"float": f64, "int": i64, "bool": pa.bool_(), "str": pa.string()}
    cols += [(name, types[t]) for name, t in param_types.items()]
    return pa.schema(cols)


def _count_rows(path: Path) -> int:
    if not path.exists():
        return 0
    import pyarrow.parquet as pq

    return int(pq.read_metadata(path).num_rows)


def run_row(summary: dict, run_dir: str | Path, *, key: str, sample: int, policy: str, seed: int,
            fidelity: str, params: dict) -> dict:
    """One row of the runs table from a finished run's ``summary.json`` document and its directory."""
    sats = summary["satellites"]
    dv = np.array([s["dv_total_mps"] for s in sats], dtype=float)
    years = summary["duration_days"] * 86400.0 / JULIAN_YEAR_S
    tib = [s["time_in_box_fraction"] for s in sats if s.get("time_in_box_fraction") is not None]
    along = [s["max_abs_dev_along_track_m"] for s in sats if s.get("max_abs_dev_along_track_m") is not None]
    t = summary["totals"]
    row = {"key": key, "sample": int(sample), "policy": policy, "seed": int(seed), "fidelity": fidelity,
           "duration_days": float(summary["duration_days"]), "n_sats": len(sats),
           "dv_total_mps": float(dv.sum()),
           "dv_per_sat_per_year_mps": float(dv.sum() / len(sats) / years) if len(sats) and years > 0 else 0.0}
    for p in PERCENTILES:
        row[f"dv_sat_p{p}_mps"] = float(np.percentile(dv, p)) if len(dv) else float("nan")
    row.update({
        "dv_sat_max_mps": float(dv.max()) if len(dv) else float("nan"),
        "sat_dv_mps": [float(x) for x in dv],
        "drag_dv_mps": float(t["drag_dv_mps"]),
        "propellant_used_kg": float(sum(s["propellant_used_kg"] for s in sats)),
        "n_manoeuvres": int(t["n_manoeuvres"]), "n_executed": int(t["n_executed"]),
        "n_refused": int(t["n_refused"]), "n_reentered": int(t["n_reentered"]),
        "n_propellant_exhausted": int(t.get("n_propellant_exhausted", 0)),
        "n_sats_out_of_box": int(sum(1 for s in sats if s.get("time_in_box_fraction") is not None
                                     and s["time_in_box_fraction"] < 1.0)),
        "min_time_in_box_fraction": float(min(tib)) if tib else float("nan"),
        "max_abs_dev_along_track_m": float(max(along)) if along else float("nan"),
        "n_conjunctions": _count_rows(Path(run_dir) / "conjunctions.parquet"),
        "wall_time_s": float(summary["wall_time_s"]),
    })
    row.update(params)
    return row


# -- parts on disk --------------------------------------------------------------------------------------------
def part_path(runs_dir: Path, key: str) -> Path:
    return runs_dir / f"part-{key}.parquet"


def write_part(runs_dir: Path, row: dict, schema) -> Path:
    """Write one row as ``runs_dir/part-<key>.parquet`` (temporary name, then an atomic rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([row], schema=schema)
    path = part_path(runs_dir, row["key"])
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def finished_keys(runs_dir: Path) -> set[str]:
    """Keys of the runs whose part exists."""
    if not runs_dir.exists():
        return set()
    return {p.name[len("part-"):-len(".parquet")] for p in runs_dir.glob("part-*.parquet")}


def remove_unfinished_parts(runs_dir: Path) -> None:
    """Remove the ``*.tmp`` part files a killed worker left (a part is renamed into place only when complete)."""
    for p in runs_dir.glob("*.tmp"):
        p.unlink(missing_ok=True)


def read_runs(runs_dir: Path, keys, schema):
    """The parts of ``keys`` (those that exist) as one table sorted by key."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [pq.read_table(part_path(runs_dir, k), schema=schema) for k in sorted(keys)
              if part_path(runs_dir, k).exists()]
    return pa.concat_tables(tables) if tables else schema.empty_table()


def write_table(table, path: Path) -> None:
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


# -- summary and plot ---------------------------------------------------------------------------------------
def _pcts(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return {f"p{p}": None for p in PERCENTILES} | {"mean": None, "min": None, "max": None}
    out = {f"p{p}": float(np.percentile(x, p)) for p in PERCENTILES}
    return out | {"mean": float(x.mean()), "min": float(x.min()), "max": float(x.max())}


def summarise_sweep(df, policies: list[str], meta: dict) -> dict:
    """The ``summary.json`` document of a sweep (``df``: the runs table as a DataFrame).

    Per policy: runs, the percentiles of the fleet-mean dv per satellite per year over runs
    (``dv_per_sat_per_year_mps``) and of each satellite's dv per year pooled over every satellite of
    every run (``sat_dv_per_year_mps``), mean manoeuvres per run, and totals of re-entries, box
    violations and conjunctions. With two or more policies, ``paired``: percentiles over samples of the
    difference of the fleet-mean dv per satellite per year of each policy minus the first one's.
    """
    doc = dict(meta)
    per = {}
    for pol in policies:
        g = df[df["policy"] == pol]
        years = g["duration_days"].to_numpy() * 86400.0 / JULIAN_YEAR_S
        pooled = (np.concatenate([np.asarray(v, dtype=float) / y for v, y in zip(g["sat_dv_mps"], years,
                                                                                 strict=True)])
                  if len(g) else np.array([]))
        per[pol] = {"n_runs": int(len(g)),
                    "dv_per_sat_per_year_mps": _pcts(g["dv_per_sat_per_year_mps"].to_numpy()),
                    "sat_dv_per_year_mps": _pcts(pooled),
                    "n_manoeuvres_per_run": float(g["n_manoeuvres"].mean()) if len(g) else None,
                    "n_reentered": int(g["n_reentered"].sum()),
                    "n_propellant_exhausted": int(g["n_propellant_exhausted"].sum()),
                    "n_sats_out_of_box": int(g["n_sats_out_of_box"].sum()),
                    "n_conjunctions": int(g["n_conjunctions"].sum()),
                    "fidelity": sorted(set(g["fidelity"]))}
    doc["policies"] = per
    if len(policies) >= 2:
        base = df[df["policy"] == policies[0]].set_index("sample")["dv_per_sat_per_year_mps"]
        doc["paired"] = {}
        for pol in policies[1:]:
            other = df[df["policy"] == pol].set_index("sample")["dv_per_sat_per_year_mps"]
            common = base.index.intersection(other.index)
            diff = (other.loc[common] - base.loc[common]).to_numpy()
            doc["paired"][f"{pol}-{policies[0]}"] = {"n_samples": int(len(common)),
                                                     "dv_per_sat_per_year_mps": _pcts(diff)}
    return doc


def write_summary(doc: dict, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2))
    os.replace(tmp, path)


def plot_distribution(df, policies: list[str], path: Path, title: str = "") -> Path:
    """``dv_distribution.png``: per policy, the distribution of dv per satellite per year.

    Left: the empirical CDF over runs of the fleet-mean dv per satellite per year, P50/P90/P99 marked.
    Right: histogram of each satellite's dv per year pooled over every run. Drawn on a bare
    ``matplotlib.figure.Figure`` (Agg canvas), so the caller's pyplot backend is not touched.
    """
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is left alone (Agg canvas)

    fig = Figure(figsize=(11, 4.2))
    ax1, ax2 = fig.subplots(1, 2)
    for j, pol in enumerate(policies):
        g = df[df["policy"] == pol]
        if not len(g):
            continue
        color = f"C{j}"
        x = np.sort(g["dv_per_sat_per_year_mps"].to_numpy())
        ax1.step(x, np.arange(1, len(x) + 1) / len(x), where="post", color=color, label=f"{pol} ({len(x)} runs)")
        for p, style in zip(PERCENTILES, (":", "--", "-."), strict=True):
            ax1.axvline(np.percentile(x, p), color=color, ls=style, lw=0.8)
        years = g["duration_days"].to_numpy() * 86400.0 / JULIAN_YEAR_S
        pooled = np.concatenate([np.asarray(v, dtype=float) / y for v, y in zip(g["sat_dv_mps"], years,
                                                                                strict=True)])
        ax2.hist(pooled, bins=40, color=color, alpha=0.5, label=pol)
    ax1.set_xlabel("fleet-mean dv per satellite per year (m/s)")
    ax1.set_ylabel("fraction of runs")
    ax1.set_ylim(0.0, 1.02)
    ax1.set_title("runs (lines: P50 dotted, P90 dashed, P99 dash-dot)", fontsize=9)
    ax1.legend(fontsize=8)
    ax2.set_xlabel("dv per satellite per year (m/s), every satellite of every run")
    ax2.set_ylabel("satellites")
    ax2.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
    return path
