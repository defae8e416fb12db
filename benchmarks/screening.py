"""Screening benchmark: an all-vs-all screen of a large catalogue, and the year-long keeping run with debris.

    python benchmarks/screening.py --objects 10000 --days 1          # all-vs-all wall time
    python benchmarks/screening.py --year [--out DIR] [--days 365]    # 24-shell + debris keeping run

1. ``--objects N --days D``: N seeded LEO objects (perigee 400-1500 km altitude, e < 0.01, random planes)
   propagated with vectorised SGP4 (``sgp4.api.SatrecArray`` through :func:`sim.io.tle.propagate_catalogue`)
   on a ``--step-s`` grid in blocks of ``--block-h`` hours (blocks share their boundary sample), every pair
   screened with :func:`sim.conjunction.screen.screen_grid` (k-d tree per sample, linear filter, Hermite TCA) in
   the default 0.5 x 17 x 20 km RTN ellipsoid. Prints the wall time of propagation and screening, the
   process CPU time (the wall time of an otherwise idle machine: the work is single-threaded) and the
   number of conjunctions.
2. ``--year``: ``keepsim run`` of ``constellations/scenarios/walker_24_550_debris.toml`` (24 satellites, deadband
   keeping, 125 debris objects, daily screening over 1.5 days with avoidance and the collision check of
   every keeping plan), then the run's collision figures (:func:`sim.jobs.screen.collision_report`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from constellations.debris import satrec_from_mean  # noqa: E402
from sim.conjunction import ScreeningVolume, screen_grid  # noqa: E402
from sim.io.tle import Catalogue, propagate_catalogue  # noqa: E402

EPOCH = np.datetime64("2026-01-01T00:00:00", "ns")


def leo_catalogue(n: int, seed: int = 10) -> Catalogue:
    rng = np.random.default_rng(seed)
    re = 6378.135e3
    sats = []
    for k in range(n):
        rp = re + rng.uniform(400e3, 1500e3)
        e = rng.uniform(0.0, 0.01)
        sats.append(satrec_from_mean(k + 1, EPOCH, rp / (1 - e), e, np.arccos(rng.uniform(-1, 1)),
                                     *rng.uniform(0, 2 * np.pi, 3)))
    return Catalogue(tuple("" for _ in sats), tuple(str(k + 1) for k in range(n)), tuple("" for _ in sats),
                     tuple(sats), np.array([EPOCH] * n))


def all_vs_all(n: int, days: float, step_s: float, block_h: float) -> dict:
    cat = leo_catalogue(n)
    vol = ScreeningVolume()
    t_end = days * 86400.0
    per_block = int(round(block_h * 3600.0 / step_s))
    t_prop = t_screen = 0.0
    found = 0
    misses = []
    wall0, cpu0 = time.perf_counter(), time.process_time()
    k0 = 0
    n_steps = int(round(t_end / step_s))
    while k0 < n_steps:
        k1 = min(k0 + per_block, n_steps)
        t = step_s * np.arange(k0, k1 + 1)
        a = time.perf_counter()
        s = propagate_catalogue(cat, EPOCH, t).state_teme_m_mps
        b = time.perf_counter()
        enc = screen_grid(s[..., :3], s[..., 3:], t, vol)
        c = time.perf_counter()
        t_prop += b - a
        t_screen += c - b
        found += len(enc)
        misses += enc.miss_m.tolist()
        k0 = k1
    return {"objects": n, "days": days, "step_s": step_s, "conjunctions": found,
            "min_miss_m": float(min(misses)) if misses else None, "propagation_s": round(t_prop, 2),
            "screening_s": round(t_screen, 2), "wall_s": round(time.perf_counter() - wall0, 2),
            "cpu_s": round(time.process_time() - cpu0, 2)}


def year_run(out: Path, days: float) -> dict:
    from sim.jobs.run import run
    from sim.jobs.screen import collision_report

    wall0, cpu0 = time.perf_counter(), time.process_time()
    summary = run(ROOT / "constellations" / "scenarios" / "walker_24_550_debris.toml", out, years=days / 365.25,
                  progress=False)
    rep = collision_report(out)
    rep.update(days=days, wall_s=round(time.perf_counter() - wall0, 1), cpu_s=round(time.process_time() - cpu0, 1),
               dv_total_mps=summary["totals"]["dv_total_mps"], n_executed=summary["totals"]["n_executed"])
    return rep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=10000)
    ap.add_argument("--days", type=float, default=None, help="span (default: 1 for --objects, 365 for --year)")
    ap.add_argument("--step-s", type=float, default=60.0)
    ap.add_argument("--block-h", type=float, default=6.0)
    ap.add_argument("--year", action="store_true", help="run the 24-shell + debris keeping run instead")
    ap.add_argument("--out", default="screening-year-run")
    args = ap.parse_args(argv)
    if args.year:
        print(json.dumps(year_run(Path(args.out), args.days or 365.0), indent=2))
    else:
        print(json.dumps(all_vs_all(args.objects, args.days or 1.0, args.step_s, args.block_h), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
