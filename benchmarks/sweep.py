"""A Monte Carlo keeping-budget sweep on Dask distributed, clean and with a worker killed halfway.

The bundled 24-satellite Walker shell (53 deg, 24/3/1 at 550 km) for one year (``--years``), both
policies (absolute and relative keeping), ``--samples`` samples (32: 64 runs) drawing the ballistic
spread, injection errors, execution errors and the solar-activity level (NRLMSIS with constant
F10.7 = F10.7A drawn log-uniformly in 70-250 sfu; ``--atmosphere exponential`` keeps the scenario's
exponential model and draws its base density instead, about twice as fast).

1. the sweep on a fresh LocalCluster of ``--workers`` processes;
2. the same sweep on another LocalCluster, one worker process SIGKILLed once half of the runs have
   finished (while it runs a task; its nanny restarts it and Dask reruns the lost task).

Prints the wall time of each sweep, the summed wall time of the runs, P50/P90/P99 of the fleet-mean dv
per satellite per year per policy, and whether the two tables are identical (every column but the
per-run wall time).

    PYTHONPATH=. python benchmarks/sweep.py [--samples 32] [--years 1] [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.jobs.sweep import (  # noqa: E402
    NONDETERMINISTIC,  # noqa: E402
    format_summary,
    run_sweep,
)

SCENARIO = ROOT / "constellations" / "scenarios" / "walker_24_550.toml"
COMMON = ["spacecraft.ballistic_spread_frac=uniform(0.02,0.10)", "spacecraft.injection_sigma_a_m=uniform(5,50)",
          "spacecraft.injection_sigma_u_deg=uniform(0.001,0.01)",
          "execution_errors.magnitude_sigma_frac=uniform(0,0.05)",
          "execution_errors.pointing_sigma_deg=uniform(0,1)"]
SOLAR = {"nrlmsis": "solar_level_sfu=loguniform(70,250)",
         "exponential": "force_model.rho0_kgpm3=loguniform(4e-13,1.2e-12)"}


def scenario_file(atmosphere: str, where: Path) -> Path:
    """The bundled scenario, with NRLMSIS (constant solar activity) in place of the exponential model."""
    if atmosphere == "exponential":
        return SCENARIO
    import tomli_w

    data = tomllib.loads(SCENARIO.read_text())
    fm = {k: v for k, v in data["force_model"].items() if k not in ("rho0_kgpm3", "h0_km", "scale_height_km")}
    fm.update(atmosphere="nrlmsis", solar_activity="constant", f107_sfu=150.0, f107a_sfu=150.0, ap=15.0)
    data["force_model"] = fm
    data["scenario"]["name"] = "walker-24-550-nrlmsis"
    path = where / "walker_24_550_nrlmsis.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def kill_halfway(address: str, runs_dir: Path, n_runs: int, report: dict) -> None:
    """SIGKILL one worker process that is running a task, once half of the runs have their part."""
    from distributed import Client

    with Client(address) as c:
        while not report:
            if len(list(runs_dir.glob("part-*.parquet"))) >= n_runs // 2:
                busy = {w: ks for w, ks in c.processing().items() if ks}
                if busy:
                    worker = sorted(busy)[0]
                    pid = c.run(os.getpid, workers=[worker])[worker]
                    os.kill(pid, signal.SIGKILL)
                    report.update(worker=worker, pid=pid, keys=[str(k) for k in busy[worker]],
                                  parts=len(list(runs_dir.glob("part-*.parquet"))), t=time.perf_counter())
            time.sleep(0.05)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--years", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--atmosphere", choices=("nrlmsis", "exponential"), default="nrlmsis")
    ap.add_argument("--out", help="output directory (default: a temporary one, removed)")
    args = ap.parse_args()

    from distributed import LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.out) if args.out else Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        scenario = scenario_file(args.atmosphere, base)
        vary = COMMON + [SOLAR[args.atmosphere]]
        n_runs = 2 * args.samples
        print(f"{scenario.name}: {args.samples} samples x 2 policies = {n_runs} runs of {args.years:g} year(s), "
              f"{args.workers} workers")
        print("vary: " + "  ".join(vary))
        kw = dict(vary=vary, policies="absolute,relative", seed=args.seed, years=args.years, progress=True)

        t0 = time.perf_counter()
        run_sweep(scenario, args.samples, out=base / "clean", workers=args.workers, **kw)
        wall_clean = time.perf_counter() - t0
        clean = json.loads((base / "clean" / "summary.json").read_text())
        print(format_summary(clean))

        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=50)
        report: dict = {}
        killer = threading.Thread(target=kill_halfway, args=(cluster.scheduler_address, base / "killed" / "runs",
                                                             n_runs, report), daemon=True)
        t0 = time.perf_counter()
        killer.start()
        try:
            run_sweep(scenario, args.samples, out=base / "killed", scheduler=cluster.scheduler_address, **kw)
        finally:
            report.setdefault("not_killed", True)
            cluster.close()
        wall_killed = time.perf_counter() - t0

        import pyarrow.parquet as pq

        def table(name):
            t = pq.read_table(base / name / "runs.parquet")
            return t.drop_columns([c for c in NONDETERMINISTIC if c in t.column_names])

        a, b = table("clean"), table("killed")
        identical = a.equals(b)
        print()
        print(f"clean sweep:  {wall_clean:8.1f} s wall, {clean['run_wall_time_s_total']:8.1f} s of runs "
              f"({clean['run_wall_time_s_total'] / wall_clean:.2f} runs in parallel on average)")
        if "worker" in report:
            running = ", ".join(k.split("-", 3)[-1] for k in report["keys"])
            print(f"killed sweep: {wall_killed:8.1f} s wall; worker pid {report['pid']} SIGKILLed after "
                  f"{report['parts']}/{n_runs} runs while it ran {running}")
        else:
            print(f"killed sweep: {wall_killed:8.1f} s wall; NO worker was killed (the sweep ended first)")
        for pol, s in clean["policies"].items():
            d = s["dv_per_sat_per_year_mps"]
            p = s["sat_dv_per_year_mps"]
            print(f"{pol:<10} fleet-mean dv per sat per year over runs: P50 {d['p50']:.3f}  P90 {d['p90']:.3f}  "
                  f"P99 {d['p99']:.3f} m/s;  every satellite: P50 {p['p50']:.3f}  P90 {p['p90']:.3f}  "
                  f"P99 {p['p99']:.3f} m/s")
        print(f"rows: clean {a.num_rows}, killed {b.num_rows}; identical (all columns but wall_time_s): {identical}")
        return 0 if identical and a.num_rows == n_runs else 1


if __name__ == "__main__":
    sys.exit(main())
