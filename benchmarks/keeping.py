"""Keeping benchmark: the 1,584-satellite shell for years under each policy, and the 24-satellite budgets.

    python benchmarks/keeping.py                       # 1,584 sats x 5 years, absolute and relative
    python benchmarks/keeping.py --fidelity numerical  # the same with heyoka throughout (the reference)
    python benchmarks/keeping.py --years 1 --policies absolute
    python benchmarks/keeping.py --shell24 --years 2   # the 24-satellite comparison (both common modes)
    python benchmarks/keeping.py --horizons 0.5,1,2,5  # the 24-satellite budgets cut at several horizons
    python benchmarks/keeping.py --mega --years 0.1    # the 10,008-satellite, six-shell constellation

Each policy runs as its own process (the two together use the machine's two cores); the wall time of
each run and of the pair are printed, with the dv budgets. The 1,584-satellite runs use the
mean-element fast path by default (``[force_model] fidelity = "mean"``, the propagation meant for
years-long budgets of large shells: coasting arcs semi-analytic, burns and catch-ups numerical); its
dv budgets agree with ``--fidelity numerical`` to 0.1 %.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _one(args):
    scenario, out, years, policy = args
    import resource

    from sim.jobs.run import run

    t0 = time.perf_counter()
    summary = run(scenario, out, years=years, policy=policy, progress=False)
    summary["peak_rss_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB on Linux
    return policy, time.perf_counter() - t0, summary


def _per_shell(summary: dict) -> dict[str, tuple[int, float, float]]:
    """Satellites, raw and corrected dv per satellite per year of each shell (the id prefix before the first '-')."""
    years = summary["duration_days"] * 86400.0 / (365.25 * 86400.0)
    shells: dict[str, list] = {}
    for sat in summary["satellites"]:
        shells.setdefault(sat["id"].split("-")[0], []).append(sat)
    return {name: (len(sats), sum(s["dv_total_mps"] for s in sats) / len(sats) / years,
                   sum(s.get("dv_corrected_mps", s["dv_total_mps"]) for s in sats) / len(sats) / years)
            for name, sats in shells.items()}


def _side_by_side(scenario: Path, years: float, policies: list[str], tmp: str) -> tuple[list, float]:
    """Run ``scenario`` under each policy, each in its own process (two at a time): the ``_one`` results and the
    wall time of them all."""
    jobs = [(str(scenario), str(Path(tmp) / p), years, p) for p in policies]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=min(2, len(jobs))) as pool:
        results = list(pool.map(_one, jobs))
    return results, time.perf_counter() - t0


def mega(years: float, policies: list[str]) -> None:
    """The 10,008-satellite constellation (``mega_10008.toml``, mean path), each policy in its own process."""
    with tempfile.TemporaryDirectory() as tmp:
        results, total = _side_by_side(ROOT / "constellations" / "scenarios" / "mega_10008.toml", years, policies,
                                       tmp)
    print(f"== 10,008 satellites in six shells x {years:g} years, mean-element propagation ==")
    for policy, wall, s in results:
        t = s["totals"]
        print(f"{policy:<10} wall {wall:8.1f} s   peak memory {s['peak_rss_gib']:.2f} GiB   "
              f"dv/sat/yr {t['dv_per_sat_per_year_mps']:.3f} raw, "
              f"{t.get('dv_corrected_per_sat_per_year_mps', float('nan')):.3f} corrected   "
              f"manoeuvres {t['n_manoeuvres']}   reentered {t.get('n_reentered', 0)}")
        for name, (n, raw, corrected) in _per_shell(s).items():
            print(f"    shell {name:<6} {n:5d} sats   dv/sat/yr {raw:.3f} raw, {corrected:.3f} corrected")
    print(f"all policies together (parallel): {total:.1f} s")


def _with_fidelity(scenario: Path, fidelity: str, tmp: str) -> Path:
    """A copy of the scenario with ``[force_model] fidelity`` set."""
    if fidelity == "numerical":
        return scenario
    text = scenario.read_text().replace("[force_model]\n", f'[force_model]\nfidelity = "{fidelity}"\n', 1)
    path = Path(tmp) / scenario.name
    path.write_text(text)
    return path


def shell_1584(years: float, policies: list[str], fidelity: str = "mean") -> None:
    with tempfile.TemporaryDirectory() as tmp:
        scenario = _with_fidelity(ROOT / "constellations" / "scenarios" / "shell_1584_550.toml", fidelity, tmp)
        results, total = _side_by_side(scenario, years, policies, tmp)
    print(f"== 1,584-satellite shell (72 x 22, 550 km, 53 deg) x {years:g} years, {fidelity} propagation ==")
    for policy, wall, s in results:
        t = s["totals"]
        print(f"{policy:<10} wall {wall:8.1f} s   dv/sat/yr {t['dv_per_sat_per_year_mps']:.3f} m/s raw, "
              f"{t.get('dv_corrected_per_sat_per_year_mps', float('nan')):.3f} corrected for the orbit change   "
              f"manoeuvres {t['n_manoeuvres']}   reentered {t.get('n_reentered', 0)}")
    print(f"all policies together (parallel): {total:.1f} s")


def shell_24(years: float) -> None:
    from sim.jobs.compare import compare

    scenario = ROOT / "constellations" / "scenarios" / "walker_24_550.toml"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        table = compare(scenario, ["absolute", "relative", "relative[common_mode=floor]"], Path(tmp), years=years)
        wall = time.perf_counter() - t0
    print(f"== 24-satellite shell x {years:g} years (compare, {wall:.1f} s) ==")
    cols = ["policy", "dv_per_sat_per_year_mps", "dv_corrected_per_sat_per_year_mps", "drag_dv_per_sat_per_year_mps",
            "fallback_plans", "manoeuvres_per_sat_per_year",
            "max_abs_dev_along_track_m", "time_in_box_fraction"]
    print(table[cols].to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    # the raw figure depends on where the window ends (a group raise just before the end is paid, its orbit
    # not yet used); the policies are compared on the budget corrected for the change of the orbit
    ab = table.set_index("policy")["dv_corrected_per_sat_per_year_mps"]
    for p in ab.index:
        if p != "absolute":
            print(f"{p} against absolute, corrected for the orbit change: {100 * (ab[p] / ab['absolute'] - 1):+.1f} %")
    print(json.dumps({"wall_s": wall}))


def shell_24_horizons(horizons_years: list[float], policies: list[str]) -> None:
    """The 24-satellite shell run once per policy to the longest horizon and cut at every horizon: the raw
    budget jumps where a group raise falls, the corrected one does not depend on where the window ends."""
    from sim.core.constants import JULIAN_YEAR_S, EarthModel
    from sim.jobs.compare import budgets_at_horizon, compare, parse_policy_spec

    scenario = ROOT / "constellations" / "scenarios" / "walker_24_550.toml"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        table = compare(scenario, policies, Path(tmp), years=max(horizons_years))
        wall = time.perf_counter() - t0
        print(f"== 24-satellite shell, budgets cut at {', '.join(f'{h:g}' for h in horizons_years)} years "
              f"(one {max(horizons_years):g}-year run per policy, {wall:.1f} s) ==")
        print(f"{'policy':<28}{'years':>6}{'raw':>9}{'corrected':>11}{'h_avg km':>10}{'h_end km':>10}"
              "   (m/s/sat/yr)")
        for spec in policies:
            label = parse_policy_spec(spec)[0]
            for h in horizons_years:
                b = budgets_at_horizon(Path(tmp) / label, h * JULIAN_YEAR_S, EarthModel())
                print(f"{label:<28}{h:>6g}{b['raw']:>9.3f}{b['corrected']:>11.3f}{b['h_avg_km']:>10.2f}"
                      f"{b['h_end_km']:>10.2f}")
        for _, row in table.iterrows():
            rate = row["dv_per_sat_per_year_over_band_cycles_mps"]
            if rate == rate:  # a policy with a band and at least one complete band cycle
                print(f"{row['policy']}: {rate:.3f} m/s/sat/yr over its complete band cycles")
            print(f"  {row['rank']}. {row['policy']}: {row['why']}")
    print(json.dumps({"wall_s": wall}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--years", type=float, default=5.0)
    ap.add_argument("--policies", default="absolute,relative")
    ap.add_argument("--shell24", action="store_true", help="run the 24-satellite comparison instead")
    ap.add_argument("--horizons", default=None,
                    help="comma-separated horizons in years: the 24-satellite budgets cut at each (one run per policy)")
    ap.add_argument("--mega", action="store_true", help="run the 10,008-satellite six-shell constellation")
    ap.add_argument("--fidelity", default="mean", choices=("numerical", "mean"),
                    help="propagation of the 1,584-satellite runs (mean: the semi-analytic fast path, default; "
                         "numerical: heyoka throughout)")
    args = ap.parse_args()
    if args.horizons:
        shell_24_horizons([float(h) for h in args.horizons.split(",")],
                          [p.strip() for p in args.policies.split(",")])
    elif args.shell24:
        shell_24(args.years)
    elif args.mega:
        mega(args.years, [p.strip() for p in args.policies.split(",")])
    else:
        shell_1584(args.years, [p.strip() for p in args.policies.split(",")], args.fidelity)


if __name__ == "__main__":
    main()
