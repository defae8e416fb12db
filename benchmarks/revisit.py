"""Figures of Veselovskiy's plane-rotation planner on the bundled revisit cases, flown in full J2.

For every ``constellations/scenarios/revisit_*.toml`` case: the measured misses of the central-field and
J2 versions with the first and second switch-on approximations (and of the J2 version with the report's
own time relation, eq. 3.47), the burn durations, the propellant of each approximation and the saving of
the second, and the gap of the finite-burn dv to the impulsive optimum. Then the saving against burn
duration on the low-thrust case, sweeping the thrust down to where the first approximation can no longer
meet the target before the pass (the conditions of the report's "~30 % and more").

    PYTHONPATH=. python benchmarks/revisit.py [--sweep-only | --cases-only]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from policies.plane_rotation import PlanError, PlannerOptions, plan_revisit  # noqa: E402
from sim.jobs.revisit import fly_plan, load_case, make_problem, plan_case, run_revisit  # noqa: E402

SCENARIOS = ROOT / "constellations" / "scenarios"
SWEEP_CASE = SCENARIOS / "revisit_leo300_i65_low_thrust.toml"
SWEEP_THRUST_N = (20000.0, 5000.0, 2000.0, 1200.0, 900.0, 750.0, 660.0, 620.0, 600.0, 590.0, 585.0,
                  582.0, 581.0, 580.0, 579.0)


def _f(x, fmt="8.3f") -> str:
    return format(x, fmt) if x is not None else " " * (int(fmt.split(".")[0]) - 3) + "n/a"


def constant_mass_miss_km(path: Path) -> float | None:
    """Miss of the J2 planner (approximation 2) when it models the thrust as constant acceleration (B = 0)."""
    case = load_case(path)
    try:
        opts = PlannerOptions(variable_mass=False, lead_angle_rad=case.lead_angle_rad)
        p = plan_revisit(make_problem(case), opts)
    except PlanError:
        return None
    return fly_plan(case, p.t_on_s, p.t_off_s, p.thrust_sign, p.t_encounter_s)["miss_km"]


def cases_table() -> None:
    print("Per case: measured miss (km) at closest approach on the targeted pass, full-J2 propagation")
    print(f"{'case':28s} {'cen1':>7s} {'cen2':>7s} {'j2_1':>7s} {'j2_2':>7s} {'j2eq347':>8s} {'j2B=0':>7s} | "
          f"{'burn1 s':>8s} {'burn2 s':>8s} {'prop1 kg':>9s} {'prop2 kg':>9s} {'save %':>7s} | "
          f"{'dv2 m/s':>8s} {'imp m/s':>8s} {'gap m/s':>8s} {'run s':>6s}")
    with tempfile.TemporaryDirectory() as tmp:
        for path in sorted(SCENARIOS.glob("revisit_*.toml")):
            t0 = time.perf_counter()
            out = run_revisit(path, Path(tmp) / path.stem)
            dt = time.perf_counter() - t0
            r = {(c["field"], c["approximation"]): c for c in out["cases"]}
            rep = {c["approximation"]: c for c in out["j2_report_time"]}
            j1, j2 = r[("j2", 1)], r[("j2", 2)]
            save = (100.0 * (1.0 - j2["propellant_kg"] / j1["propellant_kg"])
                    if j1["status"] == j2["status"] == "ok" else None)
            imp = out["impulsive_dv_mps"]
            gap = j2["dv_mps"] - imp if j2["dv_mps"] is not None and imp is not None else None
            eq347 = max((c["miss_km"] for c in rep.values() if c["miss_km"] is not None), default=None)
            cells = [_f(r[("central", 1)]["miss_km"], "7.2f"), _f(r[("central", 2)]["miss_km"], "7.2f"),
                     _f(j1["miss_km"], "7.3f"), _f(j2["miss_km"], "7.3f"), _f(eq347, "8.2f"),
                     _f(constant_mass_miss_km(path), "7.2f"), "|", _f(j1["burn_s"], "8.1f"),
                     _f(j2["burn_s"], "8.1f"), _f(j1["propellant_kg"], "9.2f"),
                     _f(j2["propellant_kg"], "9.2f"), _f(save, "7.2f"), "|", _f(j2["dv_mps"], "8.1f"),
                     _f(imp, "8.1f"), _f(gap, "8.2f"), f"{dt:6.1f}"]
            print(f"{path.stem.removeprefix('revisit_'):28s} " + " ".join(cells))
    print("cen*/j2_*: central-field / J2 planner, approximation 1/2; j2eq347: J2 planner with the report's"
          " time relation t = t0' v (worse of approx 1/2); j2B=0: J2 planner, approx 2, modelling constant"
          " acceleration (mass variation neglected); save: propellant saving of approx 2 (J2); gap: dv of"
          " approx 2 (J2) minus the impulsive optimum.")


def saving_sweep() -> None:
    base = load_case(SWEEP_CASE)
    print(f"\nSaving of the second approximation against burn duration ({SWEEP_CASE.stem}, J2 planner, "
          f"{base.mass_kg:.0f} kg, Isp {base.isp_s:.0f} s)")
    print(f"{'thrust N':>9s} {'burn1 s':>8s} {'arc1 deg':>9s} {'burn2 s':>8s} {'prop1 kg':>9s} "
          f"{'prop2 kg':>9s} {'save %':>7s} {'save it5 %':>10s} {'miss1 km':>9s} {'miss2 km':>9s} "
          f"{'gap2 m/s':>9s}")
    for thrust in SWEEP_THRUST_N:
        case = dataclasses.replace(base, thrust_n=thrust)
        try:
            p1 = plan_case(case, "j2", 1)
            p2 = plan_case(case, "j2", 2)
            p5 = plan_case(dataclasses.replace(case, iterations=5), "j2", 2)
        except PlanError:
            print(f"{thrust:9.0f}   the first approximation cannot meet the target before the pass")
            break
        m1 = fly_plan(case, p1.t_on_s, p1.t_off_s, p1.thrust_sign, p1.t_encounter_s)
        m2 = fly_plan(case, p2.t_on_s, p2.t_off_s, p2.thrust_sign, p2.t_encounter_s)
        arc = math.degrees(p1.burn_s * 2.0 * math.pi / (2.0 * math.pi * math.sqrt(
            np.linalg.norm(case.state_eci[:3]) ** 3 / case.earth.mu_m3ps2)))
        print(f"{thrust:9.0f} {p1.burn_s:8.1f} {arc:9.1f} {p2.burn_s:8.1f} {m1['propellant_kg']:9.2f} "
              f"{m2['propellant_kg']:9.2f} {100 * (1 - m2['propellant_kg'] / m1['propellant_kg']):7.2f} "
              f"{100 * (1 - p5.propellant_kg / p1.propellant_kg):10.2f} {m1['miss_km']:9.3f} "
              f"{m2['miss_km']:9.3f} {m2['dv_mps'] - p2.impulsive_dv_mps:9.2f}")
    print("save it5: the centring of the second approximation iterated 5 times (the report does it once).")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep-only", action="store_true")
    parser.add_argument("--cases-only", action="store_true")
    args = parser.parse_args()
    if not args.sweep_only:
        cases_table()
    if not args.cases_only:
        saving_sweep()


if __name__ == "__main__":
    main()
