"""``keepsim run``: one scenario, one policy, from a clean start or resumed from a checkpoint.

Output directory layout::

    DIR/.keepsim-run         marker: this is a keepsim run directory
    DIR/.keepsim.lock        held (flock) by the process working in DIR; a second one is refused
    DIR/scenario.toml        the scenario as resolved (every default filled in, SI keys)
    DIR/run.json             run options (policy, seed, years) used by --resume, and the forces beyond
                             J2 + drag (``force_model``: ``third_body``, ``srp``)
    DIR/samples.parquet      one row per satellite per sample
    DIR/manoeuvres.parquet   one row per executed or refused manoeuvre
    DIR/events.parquet       reentries, refused burns, faults, collision checks, ...
    DIR/summary.json         headline numbers
    DIR/<name>.rrd           with ``[output] formats = ["rerun"]`` (and no ``--rrd``): the Rerun recording
    DIR/oem/<id>.oem         with ``[output] formats = ["oem"]``: the OEM files of ``keepsim export DIR --oem``
    DIR/parts/, DIR/checkpoint.npz   while the run is going (removed when it ends)
    DIR/*.partial, DIR/finalize.json while it finishes (see :mod:`sim.jobs.rundir`)

Tables are written as the run goes: an interrupted run keeps everything up to its last checkpoint
(every ``checkpoint_every_samples`` samples) and ``--resume`` finishes it with tables identical to an
uninterrupted run's. Finishing is atomic (:mod:`sim.jobs.rundir` has the states and what ``--resume`` does in
each): a kill or SIGTERM at any point leaves a directory that resumes to the same tables, or is refused
with a message naming the damaged file. ``--resume DIR`` refuses a scenario argument, ``--years``,
``--policy``, ``--seed`` and ``--out`` (a resumed run is the run that was started; to run longer, start a
new run); it honours ``--rrd``, ``--spawn`` and ``--allow-plugin``. Resuming a finished run changes nothing.

Before a new run starts, its output is checked (:mod:`sim.jobs.outpaths`): every path, the size of the sample
table (refused beyond a stated bound, the free space of ``DIR`` or the machine's memory) and, with ``"oem"``, that
the sample step lets the OEM files meet their interpolation tolerance; with ``announce`` the size is printed
first, on stdout (``<name>: 24 satellites over 365.0 days sampled every 3600 s: ...``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

import sim.jobs.finalize as finish
from policies.avoidance import make_collision_hooks
from policies.base import (
    PolicyContext,
    check_plugin_allowed,
    is_plugin,
    make_policy,
    policy_class,
    policy_from_config,
    validate_policy_table,
)
from sim.core.errors import ConfigError, KeepsimError, ScenarioError
from sim.engine import (
    CHECKPOINT_NAME,
    Simulation,
    fingerprint,
    load_checkpoint,
    restore_simulation,
    save_checkpoint,
    verify_parts,
)
from sim.forces.third_body import BODIES
from sim.io.scenario import Scenario, apply_overrides, load_scenario
from sim.io.text import nesting_message
from sim.jobs.assemble import build_setup
from sim.jobs.export import oem_step_problem
from sim.jobs.outpaths import check_output_dir, check_output_file, check_output_size
from sim.jobs.progress import Progress
from sim.jobs.report import print_summary
from sim.jobs.rundir import (
    COMMIT_NAME,
    MARKER_NAME,
    OEM_DIR,
    DirLock,
    Faults,
    RunInterrupted,
    claim_dir,
    clean_temporaries,
    complete_commit,
    is_run_dir,
    prepare_dir,
    read_run_json,
    write_text,
)
from sim.record.parquet import STAGED_SUFFIX, ParquetRecorder, read_table


def load_run_scenario(path: str | Path, years: float | None = None, policy: str | None = None,
                      seed: int | None = None):
    """Load and validate a scenario (policy sub-tables validated by the policy registry; a ``module:Class``
    plugin's table is kept as written and validated only if it is the policy that runs, see
    :func:`policies.base.validate_policy_table`)."""

    try:
        scenario = load_scenario(path, validate_policy=validate_policy_table)
    except RecursionError:
        line, message = nesting_message(path, toml=True)
        raise ScenarioError([f"{path}:{line}: toml: {message}"]) from None
    if years is not None or policy is not None or seed is not None:
        scenario = apply_overrides(scenario, years=years, policy=policy, seed=seed,
                                   validate_policy=validate_policy_table)
    return scenario


def make_simulation(scenario, recorders=(), plan_screen=None, allow_plugin: bool = False, setup=None):
    """Build the engine, fleet and policy of a scenario (no output written); a ``module:Class`` policy
    only with ``allow_plugin``. ``setup``: its :func:`sim.jobs.assemble.build_setup` if already built (used
    once: the run moves its fleet)."""

    setup = build_setup(scenario) if setup is None else setup
    earth = setup.force.earth
    fleet = setup.fleet
    ctx = PolicyContext(earth=earth, epoch=scenario.epoch, check_interval_s=scenario.policy.check_interval_s,
                        seed=scenario.seed, ids=fleet.ids, group=fleet.group.copy(), slot=fleet.slot.copy(),
                        nominal_mean=fleet.nominal_mean.copy(), atmosphere=setup.force.atmosphere,
                        third_body=tuple(scenario.force_model.third_body or ()), formation=scenario.formation,
                        faults=setup.engine.faults, policy_configs=dict(scenario.policy.configs),
                        extras={"initial_state_eci": fleet.state_eci.copy(), "initial_mass_kg": fleet.mass_kg.copy()})
    kind, config = scenario.policy.kind, scenario.policy.config
    if isinstance(config, dict):  # a scenario loaded without the policy hook keeps its table raw: validate it now
        policy = make_policy(kind, config, ctx, allow_plugin=allow_plugin)
    else:  # validated at load (load_run_scenario): used as it is
        policy = policy_from_config(kind, config, ctx, allow_plugin=allow_plugin)
    tasks = []
    if plan_screen is None and scenario.screening.enabled:
        plan_screen, tasks = make_collision_hooks(scenario, setup, ctx)
    sim = Simulation(fleet, setup.force, policy, setup.engine, recorders=recorders, seed=scenario.seed,
                     plan_screen=plan_screen, tasks=tasks)
    return sim, setup


class _Progress:
    """The run's progress bar (:class:`sim.jobs.progress.Progress`): simulated days with ETA, satellites alive,
    manoeuvres so far; called by the engine after each step."""

    def __init__(self, duration_ns: int, enabled: bool) -> None:
        self.duration_ns = duration_ns
        self.bar = Progress(duration_ns / 86400e9, "keepsim run", unit="d", enabled=enabled,
                            fmt="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} d simulated "
                                "[{elapsed} elapsed, ETA {remaining}]{postfix}")
        self.enabled = self.bar.enabled
        self.t_last = 0.0

    def __call__(self, sim) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.t_last < 0.2 and sim.t_ns < self.duration_ns:
            return
        self.t_last = now
        alive = int(np.sum(sim.fleet.status == 0))
        self.bar.set_postfix(f"alive {alive}/{len(sim.fleet)}, manoeuvres {int(sim.fleet.n_manoeuvres.sum())}")
        self.bar.update_to(min(sim.t_ns, self.duration_ns) / 86400e9)

    def close(self) -> None:
        self.bar.close()


def _resume_refusals(scenario_path, years, policy, seed) -> None:
    given = [name for name, v in (("a SCENARIO argument", scenario_path), ("--years", years),
                                  ("--policy", policy), ("--seed", seed)) if v is not None]
    if given:
        raise KeepsimError(f"--resume: {', '.join(given)} cannot apply to a run in progress (a resumed run keeps "
                           "its scenario, duration, policy and seed, so that its tables are those of an "
                           "uninterrupted run); drop them, or start a new run with --out")


def run(scenario_path: str | Path | Scenario | None, out_dir: str | Path, *, years: float | None = None,
        policy: str | None = None, seed: int | None = None, rrd: str | None = None, spawn: bool = False,
        resume: bool = False, progress: bool | None = None, stop_after_samples: int | None = None,
        overwrite: bool = False, allow_plugin: bool = False, spawn_bind: str = "127.0.0.1",
        announce: bool = False) -> dict:
    """Run (or resume) a scenario and write the output directory; returns the summary document.

    ``scenario_path`` is a scenario file, or a :class:`sim.io.scenario.Scenario` already loaded with
    :func:`load_run_scenario` (used as it is; ``None`` with ``resume``).

    ``stop_after_samples`` interrupts the run after that many samples (tests use it to simulate a kill).
    ``overwrite`` writes into a non-empty directory that is not a keepsim run (or over an unfinished one);
    ``allow_plugin`` lets a ``module:Class`` policy be imported (never taken from ``run.json``);
    ``spawn_bind`` is the address the ``--spawn`` viewer listens on; ``announce`` prints the run's output
    estimate (stdout) before it starts. Resuming a finished run changes nothing and returns its summary with
    ``"already_finished": True``.
    """

    out = check_output_dir(out_dir, "--resume" if resume else "--out")
    if rrd is not None:
        check_output_file(rrd, "--rrd")
    viewer = None
    if spawn:
        from sim.record.rerun import check_bind, find_viewer

        check_bind(spawn_bind)
        viewer = find_viewer()
    if resume:
        _resume_refusals(scenario_path, years, policy, seed)
        if not out.is_dir() or not is_run_dir(out):
            if out.is_dir() and (out / "summary.json").exists():
                raise KeepsimError(f"{out}: this run has already finished (summary.json exists)")
            raise KeepsimError(f"{out}: not a keepsim run directory (no {MARKER_NAME} or run.json)")
        lock = DirLock(out)
    else:
        if isinstance(scenario_path, Scenario):  # loaded and validated by the caller (a sweep task): not read again
            scenario = scenario_path
            if years is not None or policy is not None or seed is not None:
                scenario = apply_overrides(scenario, years=years, policy=policy, seed=seed,
                                           validate_policy=validate_policy_table)
            scenario_path = scenario.source_path
        else:
            scenario = load_run_scenario(scenario_path, years=years, policy=policy, seed=seed)
        check_plugin_allowed(scenario.policy.kind, allow_plugin,
                             "--policy" if policy is not None else f"{scenario_path}: policy.kind")
        _validate_active_policy(scenario, allow_plugin)
        setup, estimate = _check_outputs(scenario, out, rrd)
        claim_dir(out, overwrite)
        lock = DirLock(out)
    try:
        if resume:
            return _resume(out, rrd, spawn, viewer, spawn_bind, progress, stop_after_samples, allow_plugin,
                           announce)
        try:
            prepare_dir(out, overwrite)
        except OSError as exc:
            raise KeepsimError(f"{out}: cannot prepare the output directory ({exc.strerror or exc})") from None
        return _start(scenario, scenario_path, out, rrd, spawn, viewer, spawn_bind, progress, stop_after_samples,
                      allow_plugin, setup, estimate.line() if announce else None)
    finally:
        lock.close()


def _check_product_paths(scenario, out: Path, rrd: str | None, source) -> None:
    """The paths of the extra products of ``[output] formats`` (``source``: the scenario file, for messages):
    the recording ``DIR/<name>.rrd`` unless ``rrd`` (``--rrd``, checked by the caller) replaces it, and
    ``DIR/oem/``."""
    if rrd is None and finish.recording_path(scenario, out, None):
        check_output_file(finish.recording_path(scenario, out, None), f"{source}: output.formats = ['rerun']:")
    if "oem" in (scenario.output.formats or ()):
        check_output_dir(out / OEM_DIR, f"{source}: output.formats = ['oem']:")


def _check_outputs(scenario, out: Path, rrd: str | None):
    """Before a new run claims its directory: the recording path of ``formats = ["rerun"]``, the output size,
    and that ``formats = ["oem"]`` can be met; returns the run's setup (built here, used by the run) and its
    output estimate."""
    source = scenario.source_path
    _check_product_paths(scenario, out, rrd, source)
    est = finish.output_estimate(scenario, out, rrd)
    check_output_size(est, out, str(source))
    setup = build_setup(scenario)
    if "oem" in (scenario.output.formats or ()):
        problem = oem_step_problem(setup.fleet.ids, setup.fleet.state_eci, scenario.output.sample_step_s)
        if problem is not None:
            raise KeepsimError(f"{source}: output.formats: 'oem': {problem}")
    return setup, est


def _validate_active_policy(scenario, allow_plugin: bool) -> None:
    """Import (a plugin only when allowed) and validate the policy that will run, before any output."""

    kind = scenario.policy.kind
    try:
        cls = policy_class(kind, allow_plugin=allow_plugin)
        if is_plugin(kind) and hasattr(cls, "make_config"):  # a registered policy's table was validated at load
            cls.make_config(scenario.policy.tables.get(kind, {}))
    except ConfigError as exc:
        field = f"policy.{kind}.{exc.field}" if exc.field and exc.field != "kind" else "policy.kind"
        raise KeepsimError(f"{scenario.source_path}: {field}: {exc.message}") from None


def _start(scenario, scenario_path, out, rrd, spawn, viewer, spawn_bind, progress, stop_after_samples,
           allow_plugin, setup, header) -> dict:
    import tomli_w

    fm = scenario.force_model
    opts = {"policy": scenario.policy.kind, "seed": scenario.seed, "rrd": rrd, "source": str(scenario_path),
            "force_model": {"third_body": [b for b in BODIES if b in (fm.third_body or ())],  # validated on load
                            "srp": bool(fm.srp)}}
    resolved = scenario.resolved_dict()
    try:
        write_text(out / MARKER_NAME, json.dumps({"keepsim_run": 1, "created_unix_s": time.time()}) + "\n")
        write_text(out / "scenario.toml", tomli_w.dumps(toml_safe(resolved)))
        write_text(out / "run.json", json.dumps(opts, indent=2))
    except OSError as exc:
        raise KeepsimError(f"{out}: cannot create the output directory ({exc.strerror or exc})") from None
    return _simulate(scenario, opts, out, rrd, spawn, viewer, spawn_bind, progress, stop_after_samples,
                     allow_plugin, checkpoint=None, setup=setup, header=header)


def _resume(out, rrd, spawn, viewer, spawn_bind, progress, stop_after_samples, allow_plugin, announce) -> dict:
    """Resume ``out`` (locked): finish a commit in progress, continue from the checkpoint, restart a run
    that stopped before its first checkpoint, or report a finished run (the states: :mod:`sim.jobs.rundir`)."""
    clean_temporaries(out)
    if (out / COMMIT_NAME).exists():
        return complete_commit(out)
    has_checkpoint = (out / CHECKPOINT_NAME).exists()
    if not has_checkpoint and (out / "summary.json").exists():
        return _finished(out)
    opts = read_run_json(out)
    checkpoint = None  # none: stopped before its first checkpoint, start again from the beginning
    if has_checkpoint:
        checkpoint = load_checkpoint(out)
        verify_parts(out, checkpoint[1])
    check_plugin_allowed(opts["policy"], allow_plugin, f"{out / 'run.json'}: policy")
    scenario = load_run_scenario(out / "scenario.toml", policy=opts["policy"], seed=opts["seed"])
    _validate_active_policy(scenario, allow_plugin)
    rrd = rrd if rrd is not None else opts.get("rrd")
    if rrd is not None:
        check_output_file(rrd, "--rrd")
    _check_product_paths(scenario, out, rrd, out / "scenario.toml")
    if checkpoint is None:
        sys.stderr.write(f"keepsim run: {out}: no checkpoint yet; running from the start\n")
    header = finish.output_estimate(scenario, out, rrd).line() if announce else None
    return _simulate(scenario, opts, out, rrd, spawn, viewer, spawn_bind, progress, stop_after_samples,
                     allow_plugin, checkpoint=checkpoint, header=header)


def _finished(out: Path) -> dict:
    path = out / "summary.json"
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        raise KeepsimError(f"{path}: this run has finished but its summary is unreadable") from None
    if not isinstance(summary, dict):
        raise KeepsimError(f"{path}: this run has finished but its summary is not a JSON object")
    summary["already_finished"] = True
    return summary


def _simulate(scenario, opts, out, rrd, spawn, viewer, spawn_bind, progress, stop_after_samples, allow_plugin,
              checkpoint, setup=None, header=None) -> dict:
    """Run (or continue from ``checkpoint``) and finish; ``header`` (the output estimate) is printed (stdout)
    once the directory is known to be usable, just before the work starts."""
    faults = Faults(os.environ.get("KEEPSIM_FAULT_AT"))
    rrd = finish.recording_path(scenario, out, rrd)
    resolved = scenario.resolved_dict()
    fp = fingerprint({"scenario": resolved, "policy": opts["policy"], "seed": opts["seed"]})
    if checkpoint is not None and checkpoint[1]["fingerprint"] != fp:
        raise KeepsimError(f"{out / CHECKPOINT_NAME}: checkpoint belongs to a different scenario or options "
                           "(scenario.toml or run.json changed); cannot resume")
    if header is not None:
        print(f"{scenario.name}: {header}", flush=True)
    try:
        recorder = ParquetRecorder(out)
    except OSError as exc:
        raise KeepsimError(f"{out}: cannot create the output directory ({exc.strerror or exc})") from None
    sim, setup = make_simulation(scenario, [recorder], allow_plugin=allow_plugin, setup=setup)
    live = None
    if spawn:
        from sim.record.rerun import RerunRecorder

        live = RerunRecorder()
        live.start(finish.rrd_meta(scenario), spawn=True, rrd_path=None, viewer=viewer, bind=spawn_bind)
    complete = False
    if checkpoint is not None:
        arrays, meta = checkpoint
        restore_simulation(sim, arrays, meta, out / CHECKPOINT_NAME)
        recorder.truncate_to(meta["recorder_seq"], meta["parts"])
        wall_before = float(meta["extra"].get("wall_time_s", 0.0))
        complete = bool(meta["extra"].get("complete", False))
    else:
        recorder.truncate_to({})
        sim.schedule_initial()
        wall_before = 0.0
    t0 = time.perf_counter()
    interrupted = {"flag": False, "term": False}

    def _on_term(signum, frame):  # flush and leave a resumable directory
        interrupted["flag"] = interrupted["term"] = True
        sim.request_stop()

    old = signal.signal(signal.SIGTERM, _on_term) if _main_thread() else None

    def _checkpoint(s, done: bool = False):
        recorder.flush()
        faults("flush")
        if live is not None:
            live.flush_from(recorder)
        save_checkpoint(s, out, recorder.committed(), fp,
                        {"wall_time_s": wall_before + time.perf_counter() - t0, "complete": done},
                        parts=recorder.manifest())
        faults("checkpoint")
        if stop_after_samples is not None and s.n_samples >= stop_after_samples and not done:
            interrupted["flag"] = True
            s.request_stop()

    try:
        bar = _Progress(setup.engine.duration_ns, os.isatty(2) if progress is None else progress)
        if checkpoint is not None:
            bar(sim)                                            # a resumed run starts where it stopped
        try:
            if not complete:
                sim.run(on_checkpoint=_checkpoint, progress=bar)
        except OSError as exc:
            raise KeepsimError(f"{out}: cannot write results ({exc.strerror}); the tables written so far are "
                               f"readable and the run can be resumed with --resume {out}") from None
        finally:
            bar.close()
        try:
            if interrupted["flag"] and sim.t_ns < setup.engine.duration_ns:
                _checkpoint(sim)
                raise RunInterrupted(f"{out}: run interrupted at {sim.t_ns / 86400e9:.2f} days; "
                                     f"continue with: keepsim run --resume {out}")
            if not complete:
                _checkpoint(sim, done=True)  # finalisation can always restart from here
            faults("finalize", 1)
            wall = wall_before + time.perf_counter() - t0
            summary = finish.finalize_run(scenario, opts, sim, setup, out, recorder, wall, rrd, interrupted, faults)
        except OSError as exc:
            raise KeepsimError(f"{out}: cannot write results ({exc.strerror or exc}); the run can be finished "
                               f"with --resume {out}") from None
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    if live is not None:  # everything was sent at the final checkpoint
        live.close()
    return summary


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def toml_safe(obj):
    """TOML has no null: drop None values (the loader fills the same defaults back)."""
    if isinstance(obj, dict):
        return {k: toml_safe(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list | tuple):
        return [toml_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def replay(out_dir: str | Path, rrd_path: str | Path) -> Path:
    """Build a Rerun recording from a run directory's saved tables (``keepsim replay``)."""
    from sim.record.rerun import write_rrd

    out = Path(out_dir)
    if not (out / "samples.parquet").exists() and not (out / "parts").exists():
        raise KeepsimError(f"{out}: no run tables to replay (samples.parquet missing)")
    scenario = load_scenario(out / "scenario.toml")
    samples = read_table(out, "samples")
    manoeuvres = read_table(out, "manoeuvres")
    events = read_table(out, "events")
    formation = read_table(out, "formation") if (out / "formation.parquet").exists() else None
    path = Path(rrd_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    kwargs = {"formation": formation} if formation is not None and len(formation) else {}
    staged = path.with_name(path.name + STAGED_SUFFIX)  # a complete recording or none
    meta = finish.rrd_meta(scenario)
    try:  # the policy's boxes, drawn as limit lines on the chosen satellite's deviation
        meta["boxes"] = json.loads((out / "summary.json").read_text(encoding="utf-8")).get("boxes") or None
    except (OSError, ValueError, AttributeError):
        pass
    write_rrd(staged, samples, manoeuvres, events, meta, **kwargs)
    os.replace(staged, path)
    return path


def run_main(args: argparse.Namespace) -> int:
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
                      allow_plugin=args.allow_plugin, spawn_bind=args.spawn_bind, announce=True)
    except RunInterrupted as exc:
        print(f"keepsim run: {exc}", file=sys.stderr)
        return 143
    if summary.get("already_finished"):
        print(f"keepsim run: {out}: this run has already finished; nothing changed", file=sys.stderr)
    print_summary(summary)
    return 0


def replay_main(args: argparse.Namespace) -> int:
    """``keepsim replay DIR --rrd FILE``."""

    check_output_file(args.rrd, "--rrd")
    path = replay(args.dir, args.rrd)
    print(f"wrote {path}")
    return 0
