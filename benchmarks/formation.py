"""TanDEM-X formation figures: the uncontrolled J2 drift of the helix and one year of formation keeping.

    PYTHONPATH=. python benchmarks/formation.py [--years 1] [--free-days 40] [--out DIR]

Prints, for the uncontrolled D'Amico & Montenbruck case, the rotation rate of de, the day the e/i angle
passes 90 deg and the minimum radial-normal separation; for the controlled run, the figures of
``summary.json``'s ``formation`` block (minimum separation, RMS errors, dv per year, manoeuvre counts)
next to the ~1 cm/s per day that holding de against J2 implies, and the wall time.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from sim.core.constants import DEFAULT_EARTH
from sim.jobs.run import run
from sim.record.formation import formation_table
from sim.record.parquet import read_table

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "constellations" / "scenarios"


def uncontrolled(out: Path, days: float) -> None:
    t0 = time.perf_counter()
    run(SCENARIOS / "tandem_x_uncontrolled.toml", out, years=days / 365.25, progress=False)
    wall = time.perf_counter() - t0
    table = formation_table(read_table(out, "samples"), [("TSX", "TDX")], DEFAULT_EARTH, 150.0)
    d = table["t_ns"].to_numpy() / 86400e9
    rate = np.polyfit(d, np.rad2deg(np.unwrap(np.arctan2(table["de_y_m"], table["de_x_m"]))), 1)[0]
    crossed = table["ei_angle_deg"].to_numpy() >= 90.0
    print(f"uncontrolled ({days:g} days, wall {wall:.1f} s)")
    print(f"  de rotation                 {rate:8.3f} deg/day")
    print(f"  e/i angle reaches 90 deg    {d[np.argmax(crossed)] if crossed.any() else float('nan'):8.2f} days")
    print(f"  min R-N separation          {table['rn_sep_m'].min():8.2f} m (start {table['rn_sep_m'].iloc[0]:.1f} m)")


def controlled(out: Path, years: float) -> None:
    t0 = time.perf_counter()
    summary = run(SCENARIOS / "tandem_x.toml", out, years=years, rrd=str(out / "run.rrd"), progress=False)
    wall = time.perf_counter() - t0
    pair = summary["formation"]["pairs"][0]
    print(f"controlled ({years:g} years, wall {wall:.1f} s, engine {summary['wall_time_s']:.1f} s)")
    for key in ("min_rn_separation_m", "min_rn_instant_m", "min_distance_m", "rms_cross_track_error_m",
                "rms_along_track_error_m", "rms_radial_error_m", "max_ei_angle_deg", "dv_per_year_mps",
                "n_manoeuvres", "formation_dv_per_year_mps", "n_formation_manoeuvres", "chief_dv_per_year_mps",
                "chief_n_manoeuvres"):
        print(f"  {key:28s} {pair[key]:10.4g}")
    est = pair["de_keeping_estimate_mps_per_day"]
    print(f"  formation dv per day         {pair['formation_dv_per_year_mps'] / 365.25 * 100:10.4g} cm/s "
          f"(de against J2: {est * 100:.3g} cm/s)")
    print(f"  refused burns                {summary['totals']['n_refused']:10d}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--years", type=float, default=1.0)
    p.add_argument("--free-days", type=float, default=40.0)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="keepsim_formation_"))
    uncontrolled(out / "uncontrolled", a.free_days)
    controlled(out / "controlled", a.years)


if __name__ == "__main__":
    main()
