"""Engine benchmark: wall time of whole runs.

    python benchmarks/run.py

Prints the wall time of (1) the bundled 24-satellite Walker shell x 1 year with the ``deadband`` policy
(hourly samples) and (2) a 1,584-satellite shell (72 x 22 at 550 km, 53 deg) x 30 days with ``deadband``
(daily samples), each as one in-process run including output writing.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def timed_run(scenario: Path, years: float, policy: str) -> tuple[float, dict]:
    from sim.jobs.run import run

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run(scenario, Path(tmp) / "run", years=years, policy=policy, progress=False)
        return time.perf_counter() - t0, summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-24", action="store_true")
    ap.add_argument("--skip-1584", action="store_true")
    args = ap.parse_args()
    scen = ROOT / "constellations" / "scenarios"
    if not args.skip_24:
        wall, s = timed_run(scen / "walker_24_550.toml", 1.0, "deadband")
        print(f"24-satellite shell x 1 year, deadband: {wall:.1f} s wall "
              f"({s['totals']['n_manoeuvres']} manoeuvres, {s['totals']['dv_per_sat_per_year_mps']:.3f} m/s/sat/yr)")
    if not args.skip_1584:
        wall, s = timed_run(scen / "shell_1584_550.toml", 30.0 / 365.25, "deadband")
        print(f"1,584-satellite shell x 30 days, deadband: {wall:.1f} s wall "
              f"({s['totals']['n_manoeuvres']} manoeuvres, {1584 * 30 / wall:.0f} satellite-days/s)")


if __name__ == "__main__":
    main()
