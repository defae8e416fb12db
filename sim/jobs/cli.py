"""The ``keepsim`` command line.

Every subcommand validates its input and reports problems as one line on stderr with exit code 2;
unexpected failures exit with 1 and a short message (``KEEPSIM_DEBUG=1`` shows the traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from sim import __version__
from sim.conjunction.pc import pc_from_case_file, pc_from_cdm_file
from sim.core.errors import KeepsimError
from sim.forces.atmosphere import make_atmosphere
from sim.io.propagate_input import load_propagate_input, write_states_csv
from sim.io.text import nesting_message
from sim.jobs.compare import compare_main
from sim.jobs.demo import print_summary, run_demo
from sim.jobs.export import add_export_arguments, export_main
from sim.jobs.outpaths import check_output_file
from sim.jobs.revisit import revisit_main
from sim.jobs.run import RunInterrupted, replay, run
from sim.jobs.screen import screen_main
from sim.jobs.sweep import add_sweep_arguments
from sim.propagation.fleet import ForceModel, propagate_states

EXIT_BAD_INPUT = 2


def _make_atmosphere(spec: dict | None, epoch, source: str, path: str = "force_model.drag.atmosphere",
                     base_dir=None):
    if spec is None:
        return None

    return make_atmosphere(spec, epoch, source, path=path, base_dir=base_dir)


def cmd_propagate(args: argparse.Namespace) -> int:
    """``keepsim propagate INPUT.json --out OUT.csv``."""

    check_output_file(args.out, "--out")
    job = load_propagate_input(args.input)
    atmosphere = _make_atmosphere(job.atmosphere_spec, job.epoch, Path(args.input).name,
                                  base_dir=Path(args.input).resolve().parent)
    force = ForceModel(job.earth, atmosphere, tol=job.tol, third_body=job.third_body, srp=job.srp, epoch=job.epoch)
    t_out = job.output_times_s()
    traj = propagate_states(force, job.state_eci, t_out, job.mass_kg, job.cd_area_m2, cr_area_m2=job.cr_area_m2)
    failed = [job.ids[i] for i in range(len(job.ids)) if traj.status[i] != 0]
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_states_csv(out, job.ids, t_out, traj.state_eci)
    except OSError as exc:
        raise KeepsimError(f"{out}: cannot write output: {exc.strerror}") from None
    if failed:
        print(f"keepsim propagate: {len(failed)} satellite(s) failed numerically (rows are NaN): "
              + ", ".join(failed[:10]), file=sys.stderr)
        return 1
    return 0


def cmd_pc(args: argparse.Namespace) -> int:
    """``keepsim pc CASE.json`` or ``keepsim pc --cdm FILE.cdm ...``: 2-D probability of collision as JSON."""
    import json

    if getattr(args, "cdm", None):
        if args.case is not None:
            raise KeepsimError("give either CASE.json or --cdm FILE, not both")
        for path in args.cdm:
            doc = pc_from_cdm_file(path, hbr_m=args.hbr_m, method=args.method, strict=not args.lenient)
            for w in doc["warnings"]:
                print(f"keepsim pc: warning: {w}", file=sys.stderr)
            print(json.dumps(doc))
        return 0
    if args.case is None:
        raise KeepsimError("give a conjunction CASE.json or --cdm FILE.cdm")
    if args.hbr_m is not None or args.lenient or args.method != "foster":
        raise KeepsimError("--hbr-m, --method and --lenient apply to --cdm (CASE.json gives its own hbr_m, method)")

    print(json.dumps(pc_from_case_file(args.case)))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """``keepsim run SCENARIO.toml --out DIR`` (or ``--resume DIR``)."""

    if args.resume is None and args.scenario is None:
        raise KeepsimError("give a SCENARIO.toml (with --out DIR) or --resume DIR")
    if args.resume is not None and args.out is not None:
        raise KeepsimError("--resume: give the run directory once (--resume DIR), without --out")
    if args.resume is not None and args.overwrite:
        raise KeepsimError("--resume: --overwrite cannot apply (it starts a run again); drop one of them")
    out = args.resume if args.resume is not None else args.out
    if out is None:
        raise KeepsimError("--out DIR is required")
    try:
        summary = run(args.scenario, out, years=args.years, policy=args.policy, seed=args.seed, rrd=args.rrd,
                      spawn=args.spawn, resume=args.resume is not None, overwrite=args.overwrite,
                      allow_plugin=args.allow_plugin, spawn_bind=args.spawn_bind)
    except RunInterrupted as exc:
        print(f"keepsim run: {exc}", file=sys.stderr)
        return 143
    if summary.get("already_finished"):
        print(f"keepsim run: {out}: this run has already finished; nothing changed", file=sys.stderr)
    print_summary(summary)
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """``keepsim replay DIR --rrd FILE``."""

    check_output_file(args.rrd, "--rrd")
    path = replay(args.dir, args.rrd)
    print(f"wrote {path}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """``keepsim compare SCENARIO.toml --policies absolute,relative --years Y --out DIR``."""

    return compare_main(args)


def cmd_revisit(args: argparse.Namespace) -> int:
    """``keepsim revisit CASE.toml --out DIR``."""

    return revisit_main(args)


def cmd_screen(args: argparse.Namespace) -> int:
    """``keepsim screen SCENARIO.toml [--catalog FILE.tle] --days D --out DIR``."""

    return screen_main(args)


def cmd_export(args: argparse.Namespace) -> int:
    """``keepsim export DIR --oem OUTDIR --opm OUTDIR --csv FILE``."""

    return export_main(args)


def cmd_demo(args: argparse.Namespace) -> int:
    """``keepsim demo``: the main job on the bundled default scenario."""

    return run_demo(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="keepsim",
        description="Constellation operations simulator: whole-fleet J2 + drag propagation, station-keeping "
                    "policies planned with OSQP, collision screening and avoidance, formation flying.")
    parser.add_argument("--version", action="version", version="keepsim " + _version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("propagate", help="propagate satellites from a JSON input to a CSV ephemeris",
                       description="Propagate every satellite of INPUT.json (inertial states, SI units) under "
                                   "point mass + J2 (+ optional zonals), drag and optionally the Sun's and Moon's "
                                   "gravity and solar radiation pressure, and write one CSV row per satellite per "
                                   "output time: id,t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps.")
    p.add_argument("input", help="input JSON file (see README: 'keepsim propagate')")
    p.add_argument("--out", required=True, help="output CSV file")
    p.set_defaults(func=cmd_propagate)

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
    p.set_defaults(func=cmd_pc)

    p = sub.add_parser("run", help="run a scenario with a keeping policy and write its tables",
                       description="Run SCENARIO.toml (or resume an interrupted run) and write summary.json, "
                                   "samples/manoeuvres/events Parquet tables and the resolved scenario to DIR.")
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
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("replay", help="build a Rerun recording from a run directory",
                       description="Read DIR's saved tables and write a Rerun 0.41 recording.")
    p.add_argument("dir", help="run output directory")
    p.add_argument("--rrd", required=True, help="output .rrd file")
    p.set_defaults(func=cmd_replay)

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
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("revisit", help="plan and fly a finite-thrust plane rotation for a ground-point revisit",
                       description="Plan the orbit-plane rotation of CASE.toml (Veselovskiy's algorithm, both "
                                   "switch-on approximations, central-field and J2 versions), fly each plan with "
                                   "full J2 and write DIR/revisit.json with the measured misses.")
    p.add_argument("case", help="revisit case TOML file ([satellite], [target], [model])")
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=cmd_revisit)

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
    p.set_defaults(func=cmd_screen)


    p = sub.add_parser("export", help="export a run's ephemerides (CCSDS OEM) and manoeuvres (OPM, CSV)",
                       description="Export the samples of run directory DIR as CCSDS OEM files (one per satellite, "
                                   "a segment per burn) and its manoeuvres as CCSDS OPM files and/or a CSV table, "
                                   "for Orekit, GMAT and STK users.")
    add_export_arguments(p)
    p.set_defaults(func=cmd_export)


    add_sweep_arguments(sub.add_parser("sweep", help="Monte Carlo sweep of a scenario on Dask distributed"))

    p = sub.add_parser("demo", help="run the main job on the bundled default scenario",
                       description="Run the bundled Walker 24/3/1 scenario and print its summary.")
    p.add_argument("--out", default="out/demo", help="output directory (default: out/demo)")
    p.set_defaults(func=cmd_demo)
    return parser


#: The input file argument of each command and whether it is TOML (for the nesting error).
_INPUTS = {"propagate": ("input", False), "pc": ("case", False), "revisit": ("case", True), "run": ("scenario", True),
           "screen": ("scenario", True), "compare": ("scenario", True), "sweep": ("scenario", True)}


def _nesting_error(args: argparse.Namespace) -> str:
    """The message for a document too deeply nested for the parser (a RecursionError), in the format of the
    command's other syntax errors, naming the file."""

    attr, toml = _INPUTS.get(args.command, (None, True))
    src = getattr(args, attr, None) if attr else None
    if src is None:
        return "an input document is nested too deeply to be read"
    line, message = nesting_message(src, toml=toml)
    if args.command == "propagate":
        return f"{Path(src).name}:{line}: invalid JSON: {message}"
    if args.command == "pc":
        return f"{src}: not valid JSON ({message.replace(f' (at line {line}', f' at line {line}').rstrip(')')})"
    if args.command == "revisit":
        return f"{Path(src).name}:{line}: TOML syntax: {message}"
    return f"{src}:{line}: toml: {message}"


def _version() -> str:
    return __version__


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    t0 = time.perf_counter()
    try:
        rc = args.func(args)
    except (KeepsimError, ValueError) as exc:
        print(f"keepsim {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RecursionError:
        print(f"keepsim {args.command}: {_nesting_error(args)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"keepsim {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - last-resort guard: one line, never a traceback
        if os.environ.get("KEEPSIM_DEBUG"):
            raise
        print(f"keepsim {args.command}: internal error: {type(exc).__name__}: {exc} "
              f"(set KEEPSIM_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1
    if os.environ.get("KEEPSIM_TIMING"):
        print(f"keepsim {args.command}: {time.perf_counter() - t0:.3f} s", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())
