"""The command line's surface: every ``keepsim`` command, its options and the defaults they show.

argparse only, so that ``keepsim --help`` and the start of every command load nothing heavy; the jobs
take their defaults from here (:data:`DEFAULT_POLICIES`, :data:`FRAMES`, :data:`DEFAULT_TOLERANCE_M`),
so that the help and the behaviour cannot disagree. The handlers are looked up by name in
:data:`sim.jobs.cli.COMMANDS`.
"""

from __future__ import annotations

import argparse

from sim import __version__

#: The policies a sweep runs unless ``--policies`` says otherwise.
DEFAULT_POLICIES = ("absolute", "relative")
#: REF_FRAME of exported OEM/OPM states: keepsim's inertial frame unrotated, or rotated to EME2000.
FRAMES = ("TEME", "EME2000")
#: Largest allowed departure of the OEM's Hermite interpolation from the run's trajectory, m.
DEFAULT_TOLERANCE_M = 1.0
DIST_HELP = """\
--vary KEY=DIST (repeatable): draw scenario value KEY from DIST for every sample.
  KEY   a scenario key as written in the file, with its section and unit suffix; the value is in that
        unit: spacecraft.ballistic_spread_frac, spacecraft.injection_sigma_a_m,
        spacecraft.injection_sigma_u_deg, execution_errors.magnitude_sigma_frac,
        execution_errors.pointing_sigma_deg, force_model.f107_sfu, force_model.rho0_kgpm3,
        shells[0].altitude_km (no index: every shell), spacecraft.injection_bias_i_deg (a launch-batch
        offset), plane_biases[0].injection_bias_a_m, policy.absolute.along_track_box_km, ...
        [spacecraft] keys also change the shells and satellites that inherit them.
        Shortcuts (NRLMSIS): solar_level_sfu (F10.7 and F10.7A together, solar_activity = "constant"),
        solar_cycle_phase (fraction of a cycle at the epoch, 0 = minimum, 0.5 = maximum;
        solar_activity = "cycle").
  DIST  uniform(lo,hi) | normal(mu,sigma) | loguniform(lo,hi) | choice(a,b,...) | const(x)
Both policies of a sample run with the same values and the same seed (derived from --seed and the
sample index). Example: --vary "spacecraft.ballistic_spread_frac=uniform(0.02,0.1)" --vary
"solar_level_sfu=loguniform(70,250)".
"""


def add_export_arguments(parser) -> None:
    """Add the ``keepsim export`` arguments to an ``argparse`` (sub)parser."""
    parser.add_argument("dir", help="run directory written by 'keepsim run' (finished or interrupted)")
    parser.add_argument("--oem", metavar="OUTDIR", help="write one CCSDS OEM (KVN) per satellite: OUTDIR/<id>.oem")
    parser.add_argument("--opm", metavar="OUTDIR",
                        help="write one CCSDS OPM per satellite (state at the first sample + MANEUVER blocks)")
    parser.add_argument("--csv", metavar="FILE", help="write every manoeuvre as one CSV row (columns: see docs)")
    parser.add_argument("--frame", choices=FRAMES, default="TEME",
                        help="REF_FRAME of OEM/OPM states (default: TEME, keepsim's inertial frame, unrotated)")
    parser.add_argument("--no-split", action="store_true",
                        help="one OEM segment per satellite (default: a new segment at every impulsive burn)")
    parser.add_argument("--interp-tolerance-m", type=float, default=DEFAULT_TOLERANCE_M, metavar="M",
                        help="OEM: Hermite interpolation between nodes must stay within M metres of the run's "
                             f"trajectory, or the export is refused (default: {DEFAULT_TOLERANCE_M:g} m)")
    parser.add_argument("--step", type=float, metavar="S",
                        help="OEM: keep samples S seconds apart (a multiple of the run's sample step; default: all)")


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Declare the ``keepsim sweep`` options on ``parser`` (its description and epilog too)."""
    parser.description = ("Run N seeded variants of SCENARIO.toml per policy on Dask distributed and write one\n"
                          "Parquet row per run, a summary (P50/P90/P99 of dv per satellite per year per policy)\n"
                          "and a plot to DIR. An interrupted sweep continues with the same command.")
    parser.epilog = DIST_HELP
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("scenario", help="scenario TOML file")
    parser.add_argument("--samples", type=int, required=True, metavar="N",
                        help="number of samples N (runs: N per policy)")
    parser.add_argument("--vary", action="append", default=[], metavar="KEY=DIST",
                        help="draw scenario value KEY from DIST per sample (repeatable; see below)")
    parser.add_argument("--policies", default=",".join(DEFAULT_POLICIES),
                        help="comma-separated policy kinds (default: absolute,relative)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output directory (an existing sweep there is continued)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="use a running Dask scheduler")
    where.add_argument("--workers", type=int, default=2, metavar="K",
                       help="worker processes of the local cluster (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="sweep seed (default 0)")
    parser.add_argument("--years", type=float, help="override the scenario duration, years")
    parser.add_argument("--keep-runs", action="store_true", help="keep each run's directory under DIR/run_dirs/")
    parser.add_argument("--retries", type=int, default=2, help="reruns of a task that raised (default 2)")
    parser.add_argument("--allow-plugin", action="store_true",
                        help="allow 'module:Class' plugin policies: keepsim (and every worker) imports and runs that "
                             "Python code")
    return parser


def build_parser() -> argparse.ArgumentParser:
    """The ``keepsim`` parser: every command and its options (the handlers are in :data:`sim.jobs.cli.COMMANDS`)."""
    parser = argparse.ArgumentParser(
        prog="keepsim",
        description="Constellation operations simulator: whole-fleet J2 + drag propagation, station-keeping "
                    "policies planned with OSQP, collision screening and avoidance, formation flying.")
    parser.add_argument("--version", action="version", version="keepsim " + __version__)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("propagate", help="propagate satellites from a JSON input to a CSV ephemeris",
                       description="Propagate every satellite of INPUT.json (inertial states, SI units) under "
                                   "point mass + J2 (+ optional zonals), drag and optionally the Sun's and Moon's "
                                   "gravity and solar radiation pressure, and write one CSV row per satellite per "
                                   "output time: id,t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps.")
    p.add_argument("input", help="input JSON file (see README: 'keepsim propagate')")
    p.add_argument("--out", required=True, help="output CSV file")

    p = sub.add_parser("pc", help="probability of collision of one conjunction (JSON in, JSON out)",
                       description="Compute the 2-D short-term-encounter probability of collision of CASE.json "
                                   "({r1_m, v1_mps, cov1_m2, r2_m, v2_mps, cov2_m2, hbr_m, method}) and print "
                                   "{\"pc\", \"method\", \"miss_distance_m\"} as JSON; or, with --cdm, the Pc of "
                                   "CCSDS CDMs beside the CDM's own COLLISION_PROBABILITY.")
    p.add_argument("case", nargs="?", help="conjunction JSON file")
    p.add_argument("--cdm", nargs="+", metavar="FILE",
                   help="CCSDS CDM file(s), KVN or XML: print keepsim's Pc beside the CDM's COLLISION_PROBABILITY, "
                        "one JSON line per file")
    p.add_argument("--hbr-m", type=float, help="hard-body radius, m (default: the CDM's HBR)")
    p.add_argument("--method", choices=("foster", "chan", "montecarlo"), default="foster",
                   help="Pc estimator for --cdm (default: foster)")
    p.add_argument("--lenient", action="store_true",
                   help="read CDM keywords the standard does not define with a warning instead of an error")

    p = sub.add_parser("run", help="run a scenario with a keeping policy and write its tables",
                       description="Run SCENARIO.toml (or resume an interrupted run) and write summary.json, "
                                   "samples/manoeuvres/events Parquet tables and the resolved scenario to DIR. "
                                   "The output size is printed first; a run of more than 2e9 sample rows, or "
                                   "too large for DIR's free space or the machine's memory, is refused.")
    p.add_argument("scenario", nargs="?", help="scenario TOML file (see README: scenario format)")
    p.add_argument("--out", help="output directory")
    p.add_argument("--years", type=float, help="override the scenario duration, years")
    p.add_argument("--policy", help="override [policy] kind (registered name or module:Class)")
    p.add_argument("--seed", type=int, help="override [scenario] seed")
    p.add_argument("--rrd", help="also write a Rerun recording to this .rrd file")
    p.add_argument("--spawn", action="store_true", help="stream live to a Rerun viewer (started on 127.0.0.1)")
    p.add_argument("--spawn-bind", default="127.0.0.1", metavar="ADDR",
                   help="address the --spawn viewer listens on (default: %(default)s; 0.0.0.0 exposes it to "
                        "every network the machine is on)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue the interrupted run in DIR (its scenario, duration, policy and seed: SCENARIO, "
                        "--years, --policy and --seed are refused)")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty --out that is not a keepsim run, or over an unfinished run")
    p.add_argument("--allow-plugin", action="store_true",
                   help="allow a 'module:Class' plugin policy: keepsim imports and runs that Python code (also "
                        "needed on --resume; never taken from the run directory)")

    p = sub.add_parser("replay", help="build a Rerun recording from a run directory",
                       description="Read DIR's saved tables and write a Rerun 0.41 recording.")
    p.add_argument("dir", help="run output directory")
    p.add_argument("--rrd", required=True, help="output .rrd file")

    p = sub.add_parser("compare", help="run one scenario under several policies and compare their dv budgets",
                       description="Run SCENARIO.toml with each policy (same seed, in parallel processes) into "
                                   "DIR/<policy>/, then write DIR/comparison.csv and PNG plots (cumulative dv, "
                                   "deviation envelopes, dv per satellite).")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--policies", default="absolute,relative",
                   help="comma-separated policies (default: %(default)s); a variant overrides keys of the "
                        "policy's sub-table: 'relative[common_mode=floor]'")
    p.add_argument("--years", type=float, help="override the scenario duration, years")
    p.add_argument("--seed", type=int, help="override [scenario] seed")
    p.add_argument("--workers", type=int, help="parallel processes (default: one per policy, up to the cores)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--allow-plugin", action="store_true",
                   help="allow 'module:Class' plugin policies: keepsim imports and runs that Python code")

    p = sub.add_parser("revisit", help="plan and fly a finite-thrust plane rotation for a ground-point revisit",
                       description="Plan the orbit-plane rotation of CASE.toml (Veselovskiy's algorithm, both "
                                   "switch-on approximations, central-field and J2 versions), fly each plan with "
                                   "full J2 and write DIR/revisit.json with the measured misses.")
    p.add_argument("case", help="revisit case TOML file ([satellite], [target], [model])")
    p.add_argument("--out", required=True, help="output directory")

    p = sub.add_parser("screen", help="screen a constellation (and a catalogue) for conjunctions, with Pc",
                       description="Propagate the scenario's satellites (no keeping burns) for D days, screen all "
                                   "pairs and satellite-catalogue pairs inside the [screening] volume, refine TCA, "
                                   "compute Pc and write DIR/conjunctions.parquet and CDM files for those above the "
                                   "threshold.")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--catalog", help="TLE/OMM file of external objects (default: [screening] catalog_file)")
    p.add_argument("--days", type=float, required=True, help="screening horizon, days (at most 3652.5)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--pc-threshold", type=float, help="Pc above which CDMs are written (default: [screening])")

    p = sub.add_parser("export", help="export a run's ephemerides (CCSDS OEM) and manoeuvres (OPM, CSV)",
                       description="Export the samples of run directory DIR as CCSDS OEM files (one per satellite, "
                                   "a segment per burn) and its manoeuvres as CCSDS OPM files and/or a CSV table, "
                                   "for Orekit, GMAT and STK users.")
    add_export_arguments(p)

    add_sweep_arguments(sub.add_parser("sweep", help="Monte Carlo sweep of a scenario on Dask distributed"))

    p = sub.add_parser("demo", help="run the main job on the bundled default scenario",
                       description="Run the bundled Walker 24/3/1 scenario and print its summary.")
    p.add_argument("--out", default="out/demo", help="output directory (default: out/demo)")
    return parser
