"""``keepsim demo`` (``make demo``): the main job on the bundled default scenario.

Runs the bundled Walker 24/3/1 shell at 550 km for one simulated year with the ``deadband`` policy,
prints the per-satellite dv table and a per-plane decay/drift summary, and writes the run directory
(tables, summary, resolved scenario) and a Rerun recording ``run.rrd`` into it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from sim.jobs.run import run
from sim.record.parquet import read_table


def bundled_scenario(name: str = "walker_24_550.toml") -> Path:
    """Path of a scenario shipped in ``constellations/scenarios``."""
    return Path(str(resources.files("constellations") / "scenarios" / name))


def plane_summary(out_dir: Path) -> list[str]:
    """Per plane: mean decay of mean a between deadband restores and mean nodal drift, from the samples."""

    s = read_table(out_dir, "samples")
    lines = [f"{'plane':<10}{'sats':>5}{'mean a decay m/day':>20}{'RAAN drift deg/day':>20}"]
    s = s.sort_values(["sat_id", "t_ns"])
    s["plane"] = s["sat_id"].str.split("-").str[0]
    for plane, g in s.groupby("plane"):
        decay, drift = [], []
        for _sid, h in g.groupby("sat_id"):
            t_d = h["t_ns"].to_numpy() / 86400e9
            a = h["mean_a_m"].to_numpy()
            da = np.diff(a)
            dt = np.diff(t_d)
            natural = da < 0  # exclude the steps with a restore burn
            if natural.any():
                decay.append(-np.sum(da[natural]) / np.sum(dt[natural]))
            raan = np.unwrap(h["mean_raan_rad"].to_numpy())
            if t_d[-1] > t_d[0]:
                drift.append(np.degrees(raan[-1] - raan[0]) / (t_d[-1] - t_d[0]))
        lines.append(f"{plane:<10}{g['sat_id'].nunique():>5}{np.mean(decay):>20.2f}{np.mean(drift):>20.4f}")
    return lines


#: The per-satellite table's columns: (summary key, header with unit, width, format). A column is printed
#: only when some satellite has a value for it (the deadband policy tracks no along-track deviation).
SUMMARY_COLUMNS = (("dv_total_mps", "dv (m/s)", 10, ".3f"), ("drag_dv_mps", "drag dv (m/s)", 15, ".3f"),
                   ("n_manoeuvres", "burns", 7, "d"), ("propellant_used_kg", "propellant (kg)", 17, ".3f"),
                   ("max_abs_along_track_dev_m", "max |along-track| (m)", 23, ".0f"),
                   ("time_in_box_fraction", "time in box", 13, ".3f"))


def _cell(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def print_summary(summary: dict) -> None:
    """Print :func:`summary_lines` of a run's ``summary.json`` contents."""
    print("\n".join(summary_lines(summary)))


def summary_lines(summary: dict) -> list[str]:
    """The run summary as text lines: a header line, the per-satellite table (only the columns the policy
    fills, units in the header) and the totals."""
    t = summary["totals"]
    sats = summary["satellites"]
    cols = [c for c in SUMMARY_COLUMNS if any(s.get(c[0]) is not None for s in sats)]
    width = max([len("satellite")] + [len(str(s["id"])) for s in sats]) + 2
    lines = [f"{summary['scenario']}  policy={summary['policy']}  seed={summary['seed']}  "
             f"{_cell(summary['duration_days'], '.1f')} days  wall {_cell(summary['wall_time_s'], '.1f')} s",
             f"{'satellite':<{width}}" + "".join(f"{h:>{w}}" for _, h, w, _ in cols)]
    for s in sats:
        lines.append(f"{s['id']:<{width}}" + "".join(f"{_cell(s.get(k), f):>{w}}" for k, _, w, f in cols)
                     + ("  reentered" if s.get("reentered") else ""))
    lines.append(f"total dv {_cell(t['dv_total_mps'], '.3f')} m/s, {_cell(t['dv_per_sat_per_year_mps'], '.3f')} "
                 f"m/s per satellite per year ({_cell(t.get('dv_corrected_per_sat_per_year_mps'), '.3f')} corrected "
                 f"for the change of the orbit over the run), {t['n_manoeuvres']} manoeuvres")
    return lines


def run_demo(args) -> int:
    out = Path(args.out)
    rrd = out / "run.rrd"
    summary = run(bundled_scenario(), out, rrd=str(rrd))
    print_summary(summary)
    print()
    print("\n".join(plane_summary(out)))
    print(f"\noutputs in {out}/ (summary.json, samples/manoeuvres/events.parquet, scenario.toml, run.rrd)")
    return 0
