"""``keepsim demo`` (``make demo``): the main job on the bundled default scenario.

Runs the bundled Walker 24/3/1 shell at 550 km for one simulated year with the ``deadband`` policy,
prints the per-satellite dv table and a per-plane decay/drift summary, and writes the run directory
(tables, summary, resolved scenario) and a Rerun recording ``run.rrd`` into it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from sim.jobs.report import print_summary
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


def run_demo(args) -> int:
    out = Path(args.out)
    rrd = out / "run.rrd"
    summary = run(bundled_scenario(), out, rrd=str(rrd))
    print_summary(summary)
    print()
    print("\n".join(plane_summary(out)))
    print(f"\noutputs in {out}/ (summary.json, samples/manoeuvres/events.parquet, scenario.toml, run.rrd)")
    return 0
