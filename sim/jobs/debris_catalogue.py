"""Write a synthetic debris TLE catalogue for a scenario: random shell crossers plus planted encounters.

The crossers are :func:`constellations.debris.crossing_population`; each planted object passes one of the
scenario's satellites (chosen by the seed) at a given day, on that satellite's free-flight trajectory under
the scenario's own force model (:func:`planted_for_scenario`), so it needs the built scenario: a job, not a
builder. Command line (regenerates the bundled ``debris_550.tle``)::

    python -m sim.jobs.debris_catalogue constellations/scenarios/walker_24_550.toml \\
        constellations/scenarios/debris_550.tle --n 120 --seed 550 --plant-days 1.6,3.3,5.2,7.4,9.5
"""

from __future__ import annotations

import argparse

import numpy as np

from constellations.debris import crossing_population, plant_encounter, tle_text
from sim.core.constants import DAY_S
from sim.io.scenario import load_scenario
from sim.jobs.assemble import build_setup
from sim.propagation.fleet import propagate_states


def planted_for_scenario(scenario_path, plant_days, seed: int, first_satnum: int = 90000):
    """Objects planted on the satellites of a scenario at the given days (one satellite each, chosen by the
    seed), from the satellites' free-flight trajectories under the scenario's force model (valid until
    their first manoeuvre). Miss vectors of a few tens of metres, crossing angles 30-150 deg.

    Returns ``(satrecs, target satellite ids)``.
    """

    scenario = load_scenario(scenario_path)
    setup = build_setup(scenario)
    fl = setup.fleet
    rng = np.random.default_rng(seed)
    sats = rng.choice(len(fl), size=len(plant_days), replace=False)
    out = []
    for q, (day, k) in enumerate(zip(plant_days, sats, strict=True)):
        t = float(day) * DAY_S
        traj = propagate_states(setup.force, fl.state_eci[k:k + 1], np.array([0.0, t]), fl.mass_kg[k],
                                fl.cd_area_m2[k], cr_area_m2=fl.cr_area_m2[k])
        miss = rng.uniform(-40.0, 40.0, 3) * np.array([1.0, 0.2, 1.0])
        angle = np.radians(rng.uniform(30.0, 150.0))
        out.append(plant_encounter(traj.state_eci[0, -1], t, scenario.epoch, first_satnum + q, miss_rtn_m=miss,
                                   crossing_angle_rad=angle))
    return out, [fl.ids[k] for k in sats]


def main(argv=None) -> int:
    """The command line of the module docstring; writes the catalogue and returns 0."""
    ap = argparse.ArgumentParser(description="Write a synthetic debris TLE catalogue for a scenario.")
    ap.add_argument("scenario")
    ap.add_argument("out")
    ap.add_argument("--n", type=int, default=120, help="random shell crossers")
    ap.add_argument("--seed", type=int, default=550)
    ap.add_argument("--altitude-km", type=float, default=550.0)
    ap.add_argument("--plant-days", default="", help="comma-separated days of planted encounters")
    args = ap.parse_args(argv)
    epoch = load_scenario(args.scenario).epoch
    sats = crossing_population(args.n, args.seed, epoch, args.altitude_km * 1e3)
    names = [f"DEBRIS {s.satnum}" for s in sats]
    if args.plant_days:
        days = [float(x) for x in args.plant_days.split(",")]
        planted, targets = planted_for_scenario(args.scenario, days, args.seed)
        sats += planted
        names += [f"PLANTED {s.satnum} {t}" for s, t in zip(planted, targets, strict=True)]
    with open(args.out, "w") as fh:
        fh.write(f"# synthetic debris: {args.n} crossers of {args.altitude_km:g} km (seed {args.seed}), "
                 f"{len(sats) - args.n} planted encounters\n")
        fh.write(tle_text(sats, names))
    print(f"wrote {len(sats)} objects to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
